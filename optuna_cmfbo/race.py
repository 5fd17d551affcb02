"""The race: optimizers against each other on a synthetic multi-fidelity function.

Each (sampler, seed) pair is one real Optuna study (in memory, or on ``--storage``) of a function
from :mod:`optuna_cmfbo.test_functions`, stopped by :class:`optuna_cmfbo.callbacks.CostBudget` at
the same budget for every sampler. The runs go to a process pool (one process per core by
default) and a tqdm bar counts the finished runs. The command line is ``cmfbo race``
(:mod:`cmfbo_cli.race`).

Samplers: ``cmfbo`` (:class:`CMFBOSampler`), ``boca`` (:class:`BOCASampler`), ``gp-ucb``
(:class:`GPUCBSampler`, which queries z_max by construction), Optuna's ``tpe``, ``gp``
(GPSampler) and ``random``, which are single-fidelity: ``PartialFixedSampler`` fixes their z at
z_max, and the optional peer ``mfkg`` (:class:`optuna_cmfbo.peers.mfkg.MFKGSampler`, BoTorch's
multi-fidelity knowledge gradient; needs the ``peers`` extra). Only values observed at z_max count
(paper Algorithm 2: the answer is never a low-fidelity value); the cost is the sum over all
trials, whatever their fidelity.

Scoring: a sampler's answer after each trial is the z_max trial with the best *observed* value so
far; it is scored by that trial's *noise-free* value f(x, z_max), so observation noise cannot
flatter anyone (a lucky draw makes a point the answer; it does not raise the score above the
point's true value). Without noise the two are the same.

Units: costs are in multiples of ``cost(z_max)``, the price of one full-fidelity evaluation, so a
budget of 30 buys 30 evaluations at z_max; regret = optimal_value - score, in the function's own
units; ``noise`` is a fraction of the function's range at z_max (``value_range()``), so 0.05 adds
Gaussian noise of std 5% of the range to every observation, seeded per trial.

Outputs (``write_outputs``): ``race_<function>.md`` (the tables), ``race_<function>.csv`` (the same
figures, one per row), ``race_<function>_trials.csv`` (every trial of every run) and
``race_<function>.png`` (best value and regret at z_max against cumulative cost: median and
interquartile band over seeds, one line per sampler).

Notations: n trials in a run; ``cum_cost`` (n,) cumulative cost after each trial; ``best`` (n,) the
score after each trial (NaN before the first z_max trial).
"""

from __future__ import annotations

import contextlib
import csv
import functools
import logging
import math
import os
import platform
import time
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from optuna_cmfbo.fidelity import FULL_FIDELITY_TOLERANCE

if TYPE_CHECKING:
    import optuna

    from optuna_cmfbo.test_functions import MultiFidelityFunction

__all__ = [
    "SAMPLERS",
    "RaceConfig",
    "RaceResult",
    "RunResult",
    "SamplerSummary",
    "format_markdown",
    "make_sampler",
    "numerics",
    "plot_race",
    "read_trials_csv",
    "regret_target",
    "result_of_study",
    "run_one",
    "run_race",
    "summarize",
    "write_outputs",
]

_logger = logging.getLogger(__name__)

SAMPLERS = ("mfkg", "cmfbo", "boca", "gp-ucb", "tpe", "gp", "random")
"""Sampler names, in the order runs are submitted (the slow ones first) and tables list them."""

DEFAULT_SAMPLERS = ("cmfbo", "boca", "gp-ucb", "tpe", "gp", "random")
"""What a race runs by default: every sampler but the optional, slow peer ``mfkg``."""

SAMPLER_SECONDS = "race_sampler_seconds"
"""User attribute of a race trial: seconds spent in the sampler until the objective returned."""

DEFAULT_TARGET_FRACTIONS = (0.1, 0.05, 0.01)
"""Default regret targets, as fractions of the function's range at z_max."""

_OURS = {"cmfbo": "CMFBOSampler", "boca": "BOCASampler", "gp-ucb": "GPUCBSampler"}
_LABELS = {
    "cmfbo": "CMFBO",
    "boca": "BOCA",
    "gp-ucb": "GP-UCB",
    "tpe": "TPE (z = z_max)",
    "gp": "Optuna GPSampler (z = z_max)",
    "random": "random (z = z_max)",
    "mfkg": "BoTorch MFKG",
}
_COLOURS = {
    "cmfbo": "tab:red",
    "boca": "tab:blue",
    "gp-ucb": "tab:green",
    "tpe": "tab:purple",
    "gp": "tab:orange",
    "random": "tab:gray",
    "mfkg": "tab:brown",
}
_Z_NAME = "z"
_Z_MAX = 1.0
_Z_TOL = FULL_FIDELITY_TOLERANCE  # z_max is 1: the relative tolerance is absolute here
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class RaceConfig:
    """What one race runs.

    Attributes:
        function: a name in ``optuna_cmfbo.test_functions.FUNCTIONS``.
        samplers: names from ``SAMPLERS``.
        seeds: the seeds; each sampler runs once per seed (the objective's noise uses it too).
        budget: cost per run, in multiples of cost(z_max).
        targets: regrets (function units) the table reports the cost to reach; empty: 10%, 5%
            and 1% of the function's range at z_max (``DEFAULT_TARGET_FRACTIONS``).
        costs: costs (multiples of cost(z_max)) at which the table reports the regret; empty:
            budget/4, budget/2 and budget.
        noise: std of the observation noise as a fraction of the function's range at z_max
            (0: noise-free; 0.05: std 5% of the range), Gaussian, seeded per trial.
        storage: an Optuna storage URL, or None for in-memory studies. A study named
            ``race-<function>-<sampler>-seed<seed>`` that exists already is resumed.
        jobs: worker processes (1: run in this process).
    """

    function: str
    samplers: tuple[str, ...] = DEFAULT_SAMPLERS
    seeds: tuple[int, ...] = tuple(range(10))
    budget: float = 30.0
    targets: tuple[float, ...] = ()
    costs: tuple[float, ...] = ()
    noise: float = 0.0
    storage: str | None = None
    jobs: int = 1

    def __post_init__(self) -> None:
        from optuna_cmfbo.test_functions import FUNCTIONS

        if self.function not in FUNCTIONS:
            raise ValueError(
                f"function must be one of {sorted(FUNCTIONS)}, got function={self.function!r}"
            )
        unknown = [s for s in self.samplers if s not in SAMPLERS]
        if not self.samplers or unknown:
            raise ValueError(f"samplers must be among {SAMPLERS}, got samplers={self.samplers!r}")
        if len(set(self.samplers)) != len(self.samplers):
            raise ValueError(f"samplers must not repeat, got samplers={self.samplers!r}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or min(self.seeds) < 0:
            raise ValueError(f"seeds must be distinct ints >= 0, got seeds={self.seeds!r}")
        if not (math.isfinite(self.budget) and self.budget > 0):
            raise ValueError(f"budget must be a finite number > 0, got budget={self.budget!r}")
        if any(not (math.isfinite(t) and t > 0) for t in self.targets):
            raise ValueError(f"targets must be finite and > 0, got targets={self.targets!r}")
        if any(not (0 < c <= self.budget) for c in self.costs):
            raise ValueError(f"costs must lie in (0, budget], got costs={self.costs!r}")
        if not (math.isfinite(self.noise) and self.noise >= 0):
            raise ValueError(f"noise must be a finite number >= 0, got noise={self.noise!r}")
        if self.jobs < 1:
            raise ValueError(f"jobs must be >= 1, got jobs={self.jobs!r}")

    @property
    def regret_targets(self) -> tuple[float, ...]:
        """``targets``, or 10%, 5% and 1% of the function's range at z_max (decreasing)."""
        if self.targets:
            return tuple(sorted(self.targets, reverse=True))
        return tuple(regret_target(self.function, f) for f in DEFAULT_TARGET_FRACTIONS)

    @property
    def noise_std(self) -> float:
        """The observation noise std in the function's units: noise x its range at z_max."""
        return self.noise * _value_range(self.function) if self.noise > 0 else 0.0

    @property
    def cost_points(self) -> tuple[float, ...]:
        """``costs``, or budget/4, budget/2, budget."""
        if self.costs:
            return tuple(sorted(self.costs))
        return (self.budget / 4, self.budget / 2, self.budget)


def regret_target(function: str, fraction: float) -> float:
    """``fraction`` of the function's range at z_max, to 4 significant digits: the race's
    regret target (``RaceConfig.regret_targets``)."""
    return float(f"{fraction * _value_range(function):.4g}")


def _value_range(function: str) -> float:
    from optuna_cmfbo.test_functions import get_function

    return get_function(function).value_range()


@dataclass(frozen=True)
class RunResult:
    """One finished study: its trials in order (arrays of shape (n,)) and how long it took.

    ``value`` is the observed value (NaN for a trial that did not complete); ``true_value`` the
    noise-free f(x, z) of the same trial (None: the same as ``value``, a noise-free race);
    ``cost`` is in multiples of cost(z_max); ``seconds`` (None: unknown) the time each trial spent
    in the sampler's methods (a resumed study's earlier trials: their ``SAMPLER_SECONDS`` user
    attribute, which leaves out only their ``after_trial``).
    """

    sampler: str
    seed: int
    z: np.ndarray
    value: np.ndarray
    cost: np.ndarray
    wall_seconds: float
    true_value: np.ndarray | None = None
    seconds: np.ndarray | None = None

    @property
    def score_value(self) -> np.ndarray:
        """(n,) the noise-free value of each trial (``value`` when the race is noise-free)."""
        return self.value if self.true_value is None else self.true_value

    @property
    def n_trials(self) -> int:
        return int(self.z.shape[0])

    @property
    def cum_cost(self) -> np.ndarray:
        """(n,) cumulative cost after each trial."""
        return np.cumsum(self.cost)

    @property
    def at_z_max(self) -> np.ndarray:
        """(n,) bool: trials evaluated at z_max that returned a value."""
        return (np.abs(self.z - _Z_MAX) <= _Z_TOL) & np.isfinite(self.value)

    @functools.cached_property
    def answer(self) -> np.ndarray:
        """(n,) int: index of the z_max trial with the best observed value so far (-1: none).

        Ties keep the earlier trial.
        """
        index = np.full(self.n_trials, -1)
        best_index, best_value = -1, -math.inf
        for i in range(self.n_trials):
            if self.at_z_max[i] and self.value[i] > best_value:
                best_index, best_value = i, float(self.value[i])
            index[i] = best_index
        return index

    @functools.cached_property
    def best(self) -> np.ndarray:
        """(n,) the score after each trial: the noise-free value of the answer; NaN before any."""
        answer = self.answer
        truth = self.score_value
        return np.where(answer >= 0, truth[np.maximum(answer, 0)], np.nan)

    def cost_to_reach(self, threshold: float) -> float:
        """Cumulative cost when the score first reached ``threshold`` (inf: never)."""
        hits = np.nonzero(self.best >= threshold)[0]
        return float(self.cum_cost[hits[0]]) if hits.size else math.inf

    def best_at_cost(self, cost: float) -> float:
        """The score after the last trial finished within ``cost`` (NaN: no z_max trial yet)."""
        within = np.nonzero(self.cum_cost <= cost + 1e-9)[0]
        if within.size == 0:
            return math.nan
        return float(self.best[within[-1]])

    @property
    def seconds_per_trial(self) -> float:
        """Mean of ``seconds`` (NaN: unknown)."""
        if self.seconds is None or not np.any(np.isfinite(self.seconds)):
            return math.nan
        return float(np.nanmean(self.seconds))


@dataclass
class RaceResult:
    """All runs of a race, and the runs that raised (``failed``: (sampler, seed, traceback))."""

    config: RaceConfig
    optimal_value: float
    runs: list[RunResult]
    failed: list[tuple[str, int, str]] = field(default_factory=list)

    def runs_of(self, sampler: str) -> list[RunResult]:
        return sorted((r for r in self.runs if r.sampler == sampler), key=lambda r: r.seed)


def make_sampler(
    name: str, seed: int, *, cost: Callable[[np.ndarray], np.ndarray] | None = None
) -> optuna.samplers.BaseSampler:
    """The sampler called ``name`` (see ``SAMPLERS``), seeded with ``seed``.

    Optuna's samplers are single-fidelity: they are wrapped in ``PartialFixedSampler`` with
    z = z_max. The project's samplers are imported here, by name, so that this module stays light.
    ``cost`` (z (m,) -> cost (m,)) is the function's cost, given to ``mfkg`` as its cost model
    (the others read each trial's ``cost`` attribute, or ignore cost).
    """
    import optuna

    if name == "mfkg":
        from optuna_cmfbo.peers.mfkg import MFKGSampler

        return MFKGSampler(seed=seed, fidelity_cost=cost)
    if name in _OURS:
        import optuna_cmfbo

        cls = getattr(optuna_cmfbo, _OURS[name], None)
        if cls is None:
            raise ImportError(f"optuna_cmfbo does not export {_OURS[name]} (sampler {name!r})")
        sampler: optuna.samplers.BaseSampler = cls(seed=seed)
        return sampler
    base: optuna.samplers.BaseSampler
    if name == "tpe":
        base = optuna.samplers.TPESampler(seed=seed)
    elif name == "gp":
        base = optuna.samplers.GPSampler(seed=seed)
    elif name == "random":
        base = optuna.samplers.RandomSampler(seed=seed)
    else:
        raise ValueError(f"sampler must be one of {SAMPLERS}, got sampler={name!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.PartialFixedSampler({_Z_NAME: _Z_MAX}, base)


class _TimedSampler:
    """Delegates to a sampler and adds up, per trial number, the seconds spent in its methods.

    Built by ``_timed``, which makes it a subclass of Optuna's ``BaseSampler`` (imported lazily).
    """

    def __init__(self, base: optuna.samplers.BaseSampler) -> None:
        self.base = base
        self.seconds: dict[int, float] = {}

    def _timed(self, number: int, method: Callable[..., Any], *args: Any) -> Any:
        start = time.perf_counter()
        try:
            return method(*args)
        finally:
            spent = time.perf_counter() - start
            self.seconds[number] = self.seconds.get(number, 0.0) + spent

    def infer_relative_search_space(self, study: optuna.Study, trial: Any) -> Any:
        method = self.base.infer_relative_search_space
        return self._timed(trial.number, method, study, trial)

    def sample_relative(self, study: optuna.Study, trial: Any, search_space: Any) -> Any:
        return self._timed(trial.number, self.base.sample_relative, study, trial, search_space)

    def sample_independent(
        self, study: optuna.Study, trial: Any, param_name: str, distribution: Any
    ) -> Any:
        method = self.base.sample_independent
        return self._timed(trial.number, method, study, trial, param_name, distribution)

    def before_trial(self, study: optuna.Study, trial: Any) -> None:
        self._timed(trial.number, self.base.before_trial, study, trial)

    def after_trial(self, study: optuna.Study, trial: Any, state: Any, values: Any) -> None:
        self._timed(trial.number, self.base.after_trial, study, trial, state, values)

    def reseed_rng(self) -> None:
        self.base.reseed_rng()


def _timed(base: optuna.samplers.BaseSampler) -> _TimedSampler:
    """``base`` wrapped so that its time per trial is measured (a ``BaseSampler``)."""
    import optuna

    cls = type("TimedSampler", (_TimedSampler, optuna.samplers.BaseSampler), {})
    sampler: _TimedSampler = cls(base)
    return sampler


def _parse_cpuinfo(text: str, default: str) -> tuple[str, bool]:
    """(the first "model name", whether the first "flags" line has avx512f) of /proc/cpuinfo."""
    model, avx512 = default, False
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "model name" and value.strip() and model == default:
            model = value.strip()
        elif key.strip() == "flags":
            avx512 = "avx512f" in value.split()
            break
    return model, avx512


def _cpu_model() -> tuple[str, bool]:
    """(the CPU's model name, whether it has AVX-512) from /proc/cpuinfo where there is one."""
    default = platform.processor() or platform.machine()
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return default, False
    return _parse_cpuinfo(text, default)


def numerics() -> str:
    """What decides the last bits of a run: CPU, AVX-512, BLAS kernel, numpy and scipy versions.

    NOTE: the same sampler, seed and package versions gave other runs on another machine
    (docs/race.md, twelfth and thirteenth sessions of issue 6: an Intel Xeon and an AMD EPYC,
    both with OpenBLAS's Haswell kernels), and the GP fits amplify the last bits. OpenBLAS
    (DYNAMIC_ARCH) and numpy's own loops pick their kernels by CPU, AVX-512 among them; which
    of them made the difference is not known. Screens print this line so that figures from two
    machines are compared only where it is the same.
    """
    import numpy
    import scipy

    model, avx512 = _cpu_model()
    blas = "BLAS unknown"
    try:
        from threadpoolctl import threadpool_info

        # numpy and scipy each bundle their own OpenBLAS: every loaded one, by its file
        found = [
            f"{Path(str(info.get('filepath', '?'))).parent.name}: "
            f"{info.get('internal_api', '?')} {info.get('version', '?')} "
            f"{info.get('architecture', '?')}"
            for info in threadpool_info()
            if info.get("user_api") == "blas"
        ]
        if found:
            blas = "BLAS " + ", ".join(sorted(set(found)))
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        pass
    return (
        f"{model}; {'AVX-512' if avx512 else 'no AVX-512'}; {blas}; "
        f"numpy {numpy.__version__}, scipy {scipy.__version__}"
    )


def study_name(function: str, sampler: str, seed: int, noise: float = 0.0) -> str:
    """``race-<function>-<sampler>-seed<seed>``, with ``-noise<noise>`` when noise > 0."""
    name = f"race-{function}-{sampler}-seed{seed}"
    return f"{name}-noise{noise:g}" if noise > 0 else name


def _fail_stale_trials(study: optuna.Study) -> None:
    """Mark FAIL the trials a killed race left RUNNING or WAITING in ``study``.

    One process runs a race study, so at its start any such trial is a leftover: left as it is,
    a CMFBO sampler would count its point as pending and wait for its proposal turn on every
    trial (10 s each) of the resumed run.
    """
    from optuna.trial import TrialState

    from optuna_cmfbo._optuna_private import fail_trial

    stale = study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.WAITING))
    for trial in stale:
        fail_trial(study, trial)
    if stale:
        _logger.info(
            "%s: failed %d trial(s) left running by an earlier run: %s",
            study.study_name,
            len(stale),
            [t.number for t in stale],
        )


def run_one(
    function: str,
    sampler: str,
    seed: int,
    budget: float,
    *,
    noise: float = 0.0,
    storage: str | None = None,
) -> RunResult:
    """One study of ``function`` with ``sampler``, stopped once it has spent ``budget``.

    ``budget`` is in multiples of cost(z_max). Returns every trial of the study (a resumed study's
    earlier trials included).
    """
    import optuna

    from optuna_cmfbo.callbacks import CostBudget
    from optuna_cmfbo.test_functions import get_function

    fn = get_function(function)
    noise_std = noise * fn.value_range() if noise > 0 else 0.0
    unit = float(fn.cost(_Z_MAX)[0])
    max_cost = budget * unit
    # Safety net against a sampler that never spends: no run needs more trials than this.
    max_trials = int(math.ceil(max_cost / float(fn.cost(0.0)[0]))) + 1
    callback = CostBudget(max_cost)
    timed = _timed(make_sampler(sampler, seed, cost=fn.cost))
    function_objective = fn.make_objective(noise=noise_std, seed=seed)

    def objective(trial: optuna.Trial) -> float:
        value = function_objective(trial)
        # The sampler's seconds so far (its after_trial comes later), kept for resumed races.
        trial.set_user_attr(SAMPLER_SECONDS, timed.seconds.get(trial.number, math.nan))
        return value

    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = optuna.create_study(
            direction="maximize",
            sampler=timed,  # type: ignore[arg-type]
            storage=storage,
            study_name=study_name(function, sampler, seed, noise),
            load_if_exists=True,
        )
        _fail_stale_trials(study)
        start = time.perf_counter()
        if not callback.exhausted(study):
            study.optimize(
                objective,
                n_trials=max_trials,
                callbacks=[callback],
            )
    finally:
        optuna.logging.set_verbosity(verbosity)
    wall = time.perf_counter() - start
    result = result_of_study(study, function, sampler, seed, wall, timed.seconds)
    _logger.debug("%s seed %d: %d trials in %.1f s", sampler, seed, result.n_trials, wall)
    return result


def result_of_study(
    study: optuna.Study,
    function: str,
    sampler: str,
    seed: int,
    wall_seconds: float = math.nan,
    seconds: dict[int, float] | None = None,
) -> RunResult:
    """The RunResult of a race study's finished trials (``run_one``'s, or one read back from
    its storage): cost in multiples of cost(z_max), noise-free values from ``function``;
    ``seconds`` the sampler's time per trial number, else the trials' ``SAMPLER_SECONDS``."""
    from optuna.trial import TrialState

    from optuna_cmfbo.attributes import COST
    from optuna_cmfbo.test_functions import get_function

    fn = get_function(function)
    unit = float(fn.cost(_Z_MAX)[0])
    known = {} if seconds is None else seconds
    finished = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
    trials = sorted(study.get_trials(deepcopy=False, states=finished), key=lambda t: t.number)
    z = np.array([float(t.params.get(_Z_NAME, math.nan)) for t in trials])
    value = np.array(
        [
            t.value if t.state == TrialState.COMPLETE and t.value is not None else math.nan
            for t in trials
        ],
        dtype=float,
    )
    cost = np.array([float(t.user_attrs.get(COST, 0.0)) / unit for t in trials])
    true_value = np.array([_noise_free_value(fn, t.params) for t in trials], dtype=float)
    per_trial = np.array(
        [known.get(t.number, float(t.user_attrs.get(SAMPLER_SECONDS, math.nan))) for t in trials]
    )
    return RunResult(
        sampler=sampler,
        seed=seed,
        z=z,
        value=value,
        cost=cost,
        wall_seconds=wall_seconds,
        true_value=np.where(np.isfinite(value), true_value, np.nan),
        seconds=per_trial,
    )


def _noise_free_value(fn: MultiFidelityFunction, params: dict[str, Any]) -> float:
    """f(x, z) of a trial's parameters, NaN where one is missing."""
    try:
        x = np.array([[float(params[n]) for n in fn.param_names]])
        z = float(params[_Z_NAME])
    except KeyError:
        return math.nan
    return float(fn.value(x, z)[0])


def _run_task(task: tuple[str, str, int, float, float, str | None]) -> RunResult:
    function, sampler, seed, budget, noise, storage = task
    return run_one(function, sampler, seed, budget, noise=noise, storage=storage)


def _init_worker() -> None:
    logging.basicConfig(level=logging.WARNING)


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Make worker processes use one BLAS/OpenMP thread each (the pool already fills the cores).

    The variables must be in the environment when a child starts (its numpy reads them at
    import), so they are set in this process for the pool's lifetime and restored afterwards.
    """
    saved = {name: os.environ.get(name) for name in _THREAD_VARS}
    for name in _THREAD_VARS:
        os.environ.setdefault(name, "1")
    try:
        yield
    finally:
        for name, old in saved.items():
            if old is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = old


def run_race(config: RaceConfig, *, progress: bool = True) -> RaceResult:
    """Run every (sampler, seed) of ``config``; a tqdm bar (to stderr) counts finished runs.

    A run that raises is logged and listed in ``RaceResult.failed``; the others go on.
    """
    import multiprocessing

    from tqdm.auto import tqdm

    from optuna_cmfbo.test_functions import get_function

    fn = get_function(config.function)
    order = [s for s in SAMPLERS if s in config.samplers]
    tasks = [
        (config.function, s, seed, config.budget, config.noise, config.storage)
        for seed in config.seeds
        for s in order
    ]
    result = RaceResult(config=config, optimal_value=fn.optimal_value, runs=[])
    _logger.info(
        "race on %s: %d samplers x %d seeds, budget %g x cost(z_max), %d process(es)",
        config.function,
        len(order),
        len(config.seeds),
        config.budget,
        config.jobs,
    )
    if config.storage is not None:
        # Create the storage's tables once here: workers that each create a new SQLite file's
        # schema at the same time collide (UNIQUE constraint failed: alembic_version).
        import optuna

        optuna.storages.get_storage(config.storage)
    bar = tqdm(total=len(tasks), desc=f"race {config.function}", unit="run", disable=not progress)

    def finish(
        task: tuple[str, str, int, float, float, str | None],
        run: RunResult | None,
        error: str | None,
    ) -> None:
        if run is not None:
            result.runs.append(run)
            bar.set_postfix_str(f"{run.sampler} seed {run.seed}: {run.n_trials} trials")
        else:
            result.failed.append((task[1], task[2], error or ""))
            _logger.error("%s seed %d failed:\n%s", task[1], task[2], error)
        bar.update(1)

    try:
        if config.jobs == 1:
            for task in tasks:
                try:
                    finish(task, _run_task(task), None)
                except Exception:
                    finish(task, None, traceback.format_exc())
        else:
            context = multiprocessing.get_context("spawn")
            with (
                _single_threaded_children(),
                ProcessPoolExecutor(
                    max_workers=config.jobs, mp_context=context, initializer=_init_worker
                ) as pool,
            ):
                futures: dict[Future[RunResult], tuple[str, str, int, float, float, str | None]]
                futures = {pool.submit(_run_task, task): task for task in tasks}
                for future in as_completed(futures):
                    try:
                        finish(futures[future], future.result(), None)
                    except Exception:
                        finish(futures[future], None, traceback.format_exc())
    finally:
        bar.close()
    return result


# ---------------------------------------------------------------------------------------------
# Summaries


def _quantile(values: Sequence[float] | np.ndarray, q: float) -> float:
    """Linear-interpolation quantile that keeps +-inf (a run that never reached a target)."""
    v = np.sort(np.asarray(values, dtype=float))
    if v.size == 0:
        return math.nan
    pos = q * (v.size - 1)
    lo, hi = int(math.floor(pos)), int(math.ceil(pos))
    frac = pos - lo
    if frac == 0.0 or not math.isfinite(v[lo]):
        return float(v[lo])
    if not math.isfinite(v[hi]):
        return float(v[hi])
    return float(v[lo] + frac * (v[hi] - v[lo]))


@dataclass(frozen=True)
class Quartiles:
    """25th, 50th and 75th percentiles over seeds, and how many runs have a finite figure."""

    q25: float
    median: float
    q75: float
    n_finite: int
    n_runs: int

    @classmethod
    def of(cls, values: Sequence[float] | np.ndarray) -> Quartiles:
        arr = np.asarray(values, dtype=float)
        return cls(
            q25=_quantile(arr, 0.25),
            median=_quantile(arr, 0.5),
            q75=_quantile(arr, 0.75),
            n_finite=int(np.sum(np.isfinite(arr))),
            n_runs=int(arr.size),
        )


@dataclass(frozen=True)
class SamplerSummary:
    """Per sampler: cost to reach each regret target, the score at each cost, the time per trial.

    ``cost_to_target[t]``: quartiles of the cost until regret <= t (inf for a run that never got
    there). ``best_at_cost[c]``: quartiles of the score (noise-free value of the best observed
    z_max trial) within cost c (-inf for a run with no z_max value by then). ``final_regret``:
    quartiles of optimal value - score at the end of the run (inf: no z_max trial).
    ``seconds_per_trial``: quartiles over runs of each run's mean time per trial.
    """

    sampler: str
    n_runs: int
    median_trials: float
    z_max_share: float
    median_wall_seconds: float
    cost_to_target: dict[float, Quartiles]
    best_at_cost: dict[float, Quartiles]
    final_regret: Quartiles
    seconds_per_trial: Quartiles


def summarize(result: RaceResult) -> list[SamplerSummary]:
    """One ``SamplerSummary`` per sampler that has runs, in ``SAMPLERS`` order."""
    summaries = []
    for sampler in SAMPLERS:
        runs = result.runs_of(sampler)
        if not runs:
            continue
        to_target = {
            t: Quartiles.of([r.cost_to_reach(result.optimal_value - t) for r in runs])
            for t in result.config.regret_targets
        }
        at_cost = {
            c: Quartiles.of([np.nan_to_num(r.best_at_cost(c), nan=-np.inf) for r in runs])
            for c in result.config.cost_points
        }
        n_trials = [r.n_trials for r in runs]
        share = sum(int(np.sum(r.at_z_max)) for r in runs) / max(1, sum(n_trials))
        final = [
            result.optimal_value - r.best[-1] if r.n_trials and np.isfinite(r.best[-1]) else np.inf
            for r in runs
        ]
        summaries.append(
            SamplerSummary(
                sampler=sampler,
                n_runs=len(runs),
                median_trials=float(np.median(n_trials)),
                z_max_share=share,
                median_wall_seconds=float(np.median([r.wall_seconds for r in runs])),
                cost_to_target=to_target,
                best_at_cost=at_cost,
                final_regret=Quartiles.of(final),
                seconds_per_trial=Quartiles.of([r.seconds_per_trial for r in runs]),
            )
        )
    return summaries


def _fmt(x: float, *, inf: str = "never") -> str:
    if math.isnan(x):
        return "n/a"
    if x == math.inf:
        return inf
    if x == -math.inf:
        return "none"
    return f"{x:.3g}"


def _fmt_regret(q: Quartiles) -> str:
    """Regret quartiles; an infinite regret is a run with no z_max trial yet ("none")."""
    return f"{_fmt(q.median, inf='none')} [{_fmt(q.q25, inf='none')}, {_fmt(q.q75, inf='none')}]"


def _fmt_ratio(x: float) -> str:
    if math.isnan(x):
        return "n/a"
    return "inf" if math.isinf(x) else f"{x:.2f}"


def _fmt_quartiles(q: Quartiles, *, reached: bool) -> str:
    text = f"{_fmt(q.median)} [{_fmt(q.q25)}, {_fmt(q.q75)}]"
    return f"{text} ({q.n_finite}/{q.n_runs})" if reached else text


def ratio_table(
    summaries: Sequence[SamplerSummary], reference: str = "cmfbo"
) -> dict[str, dict[float, float]]:
    """Median cost to each target of ``reference`` divided by each other sampler's median."""
    by_name = {s.sampler: s for s in summaries}
    if reference not in by_name:
        return {}
    ref = by_name[reference]
    ratios: dict[str, dict[float, float]] = {}
    for s in summaries:
        if s.sampler == reference:
            continue
        ratios[s.sampler] = {}
        for t, q in ref.cost_to_target.items():
            mine, theirs = q.median, s.cost_to_target[t].median
            if math.isinf(mine) and math.isinf(theirs):
                ratios[s.sampler][t] = math.nan
            elif math.isinf(theirs):
                ratios[s.sampler][t] = 0.0
            else:
                ratios[s.sampler][t] = mine / theirs
    return ratios


def _regret_quartiles(optimal_value: float, best: Quartiles) -> Quartiles:
    """Quartiles of optimal_value - best (the order flips: best's 75% is regret's 25%)."""
    return Quartiles(
        q25=optimal_value - best.q75,
        median=optimal_value - best.median,
        q75=optimal_value - best.q25,
        n_finite=best.n_finite,
        n_runs=best.n_runs,
    )


def format_markdown(result: RaceResult, summaries: Sequence[SamplerSummary] | None = None) -> str:
    """The race's tables as markdown."""
    summaries = list(summaries) if summaries is not None else summarize(result)
    cfg = result.config
    scale = _value_range(cfg.function)
    noise = (
        f"noise std {cfg.noise:g} x range = {cfg.noise_std:.3g}" if cfg.noise > 0 else "no noise"
    )
    lines = [
        f"### Race on `{cfg.function}`" + (f", noise {cfg.noise:g}" if cfg.noise > 0 else ""),
        "",
        f"optimal value at z_max {result.optimal_value:.6g}, range at z_max {scale:.4g}; budget "
        f"{cfg.budget:g} x cost(z_max) per run; {len(cfg.seeds)} seeds "
        f"({min(cfg.seeds)}..{max(cfg.seeds)}); {noise}. Costs in multiples of cost(z_max); "
        "regret = optimal value - noise-free value of the best observed z_max point; median "
        "[25%, 75%] over seeds; (k/n): runs that reached the target within the budget "
        '("never": the median run did not); s / trial: sampler time per trial (median over runs '
        "of the run's mean).",
        "",
    ]
    target_cols = [f"cost to regret <= {t:g} ({100 * t / scale:.3g}%)" for t in cfg.regret_targets]
    cost_cols = [f"regret at cost {c:g}" for c in cfg.cost_points if c < cfg.budget]
    header = [
        "sampler",
        "trials",
        "z_max share",
        *target_cols,
        *cost_cols,
        "final regret",
        "s / trial",
        "s / run",
    ]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    for s in summaries:
        regrets = [
            _regret_quartiles(result.optimal_value, s.best_at_cost[c])
            for c in cfg.cost_points
            if c < cfg.budget
        ]
        row = [
            _LABELS[s.sampler],
            f"{s.median_trials:.0f}",
            f"{100 * s.z_max_share:.0f}%",
            *(_fmt_quartiles(s.cost_to_target[t], reached=True) for t in cfg.regret_targets),
            *(_fmt_regret(q) for q in regrets),
            _fmt_regret(s.final_regret),
            f"{s.seconds_per_trial.median:.2g}",
            _fmt(s.median_wall_seconds, inf="n/a").replace("n/a", "-"),
        ]
        lines.append("| " + " | ".join(row) + " |")
    ratios = ratio_table(summaries)
    if ratios:
        lines += [
            "",
            "Median cost to the target of CMFBO divided by that of each other sampler "
            "(< 1: CMFBO cheaper; 0: only CMFBO's median run reached it; inf: only the other's "
            "did; n/a: neither did):",
            "",
            "| vs | " + " | ".join(f"regret <= {t:g}" for t in cfg.regret_targets) + " |",
            "|" + "---|" * (len(cfg.regret_targets) + 1),
        ]
        for name, per_target in ratios.items():
            cells = [_fmt_ratio(per_target[t]) for t in cfg.regret_targets]
            lines.append(f"| {_LABELS[name]} | " + " | ".join(cells) + " |")
    if result.failed:
        lines += [
            "",
            "Failed runs: " + ", ".join(f"{s} seed {seed}" for s, seed, _ in result.failed),
        ]
    return "\n".join(lines) + "\n"


def _write_summary_csv(path: Path, result: RaceResult, summaries: Sequence[SamplerSummary]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            ["sampler", "metric", "level", "q25", "median", "q75", "n_finite", "n_runs"]
        )
        for s in summaries:
            tables: tuple[tuple[str, dict[float, Quartiles]], ...] = (
                ("cost_to_regret", s.cost_to_target),
                ("best_value_at_cost", s.best_at_cost),
                ("final_regret", {result.config.budget: s.final_regret}),
                ("seconds_per_trial", {0.0: s.seconds_per_trial}),
            )
            for metric, table in tables:
                for level, q in table.items():
                    writer.writerow(
                        [s.sampler, metric, level, q.q25, q.median, q.q75, q.n_finite, q.n_runs]
                    )


def _write_trials_csv(path: Path, result: RaceResult) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            [
                "sampler",
                "seed",
                "trial",
                "z",
                "value",
                "true_value",
                "cost",
                "cum_cost",
                "best_z_max",
                "seconds",
            ]
        )
        for sampler in SAMPLERS:
            for run in result.runs_of(sampler):
                for i in range(run.n_trials):
                    writer.writerow(
                        [
                            sampler,
                            run.seed,
                            i,
                            run.z[i],
                            run.value[i],
                            run.score_value[i],
                            run.cost[i],
                            run.cum_cost[i],
                            run.best[i],
                            math.nan if run.seconds is None else run.seconds[i],
                        ]
                    )


def read_trials_csv(path: Path) -> list[RunResult]:
    """The runs of a race from its ``race_<...>_trials.csv`` (as ``write_outputs`` wrote it).

    Re-summarises a race without rerunning it: ``RaceResult(config, optimal_value,
    read_trials_csv(path))``. The CSV has no wall time per run: ``wall_seconds`` is NaN.
    """
    rows: dict[tuple[str, int], list[dict[str, str]]] = {}
    with path.open(newline="") as handle:
        for row in csv.DictReader(handle):
            rows.setdefault((row["sampler"], int(row["seed"])), []).append(row)
    runs = []
    for (sampler, seed), trials in rows.items():
        trials.sort(key=lambda r: int(r["trial"]))

        def column(name: str, trials: list[dict[str, str]] = trials) -> np.ndarray:
            return np.array([float(r[name]) for r in trials])

        runs.append(
            RunResult(
                sampler=sampler,
                seed=seed,
                z=column("z"),
                value=column("value"),
                cost=column("cost"),
                wall_seconds=math.nan,
                true_value=column("true_value"),
                seconds=column("seconds"),
            )
        )
    return runs


def curve_quartiles(runs: Sequence[RunResult], grid: np.ndarray) -> np.ndarray:
    """(3, g) 25/50/75% over runs of the score within each cost of ``grid`` (g,).

    A run with no z_max value yet counts as -inf, so a quantile is -inf until enough runs have one.
    """
    rows = []
    for r in runs:
        last = np.searchsorted(r.cum_cost, grid + 1e-9, side="right") - 1  # (g,)
        score = np.where(last >= 0, r.best[np.maximum(last, 0)], np.nan) if r.n_trials else grid * 0
        rows.append(np.nan_to_num(score, nan=-np.inf))
    curves = np.array(rows)  # (runs, g)
    return np.array(
        [[_quantile(curves[:, j], q) for j in range(grid.size)] for q in (0.25, 0.5, 0.75)]
    )


def plot_race(result: RaceResult, path: Path, *, n_grid: int = 300) -> None:
    """PNG: best z_max value (left) and its regret (right, log) against cumulative cost."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cfg = result.config
    grid = np.linspace(0.0, cfg.budget, n_grid)
    fig = Figure(figsize=(13, 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    ax_value, ax_regret = fig.subplots(1, 2)
    floor = 1e-4 * max(cfg.regret_targets)
    for sampler in SAMPLERS:
        runs = result.runs_of(sampler)
        if not runs:
            continue
        q25, med, q75 = curve_quartiles(runs, grid)
        colour, label = _COLOURS[sampler], f"{_LABELS[sampler]} ({len(runs)})"
        shown = np.isfinite(med)
        band = np.isfinite(q25) & np.isfinite(q75)
        ax_value.plot(grid[shown], med[shown], color=colour, label=label, lw=1.8)
        ax_value.fill_between(grid, q25, q75, where=band, color=colour, alpha=0.18, lw=0)
        regret = [np.maximum(result.optimal_value - q, floor) for q in (q25, med, q75)]
        ax_regret.plot(grid[shown], regret[1][shown], color=colour, label=label, lw=1.8)
        ax_regret.fill_between(
            grid, regret[2], regret[0], where=band, color=colour, alpha=0.18, lw=0
        )
    ax_value.axhline(result.optimal_value, color="k", ls="--", lw=0.8, label="optimum")
    for t in cfg.regret_targets:
        ax_regret.axhline(t, color="k", ls=":", lw=0.8)
    ax_regret.set_yscale("log")
    ax_value.set_ylabel("noise-free value of the best observed z_max point")
    ax_regret.set_ylabel("regret")
    for ax in (ax_value, ax_regret):
        ax.set_xlabel("cumulative cost (multiples of cost(z_max))")
        ax.set_xlim(0.0, cfg.budget)
        ax.grid(alpha=0.3)
    fig.legend(*ax_value.get_legend_handles_labels(), loc="outside right upper", fontsize=8)
    fig.suptitle(
        f"{cfg.function}"
        + (f", noise {cfg.noise:g} x range" if cfg.noise > 0 else "")
        + f": median and interquartile band over {len(cfg.seeds)} seeds (dotted: regret targets)",
        fontsize=10,
    )
    fig.savefig(path, dpi=120)


def output_stem(config: RaceConfig) -> str:
    """``race_<function>``, with ``_noise<noise>`` when noise > 0."""
    stem = f"race_{config.function}"
    return f"{stem}_noise{config.noise:g}" if config.noise > 0 else stem


def write_outputs(result: RaceResult, out: Path) -> dict[str, Path]:
    """Write the markdown, CSV tables and the PNG into folder ``out``; return their paths."""
    out.mkdir(parents=True, exist_ok=True)
    stem = output_stem(result.config)
    paths = {
        "markdown": out / f"{stem}.md",
        "csv": out / f"{stem}.csv",
        "trials": out / f"{stem}_trials.csv",
        "plot": out / f"{stem}.png",
    }
    summaries = summarize(result)
    paths["markdown"].write_text(format_markdown(result, summaries))
    _write_summary_csv(paths["csv"], result, summaries)
    _write_trials_csv(paths["trials"], result)
    plot_race(result, paths["plot"])
    _logger.info("race outputs written to %s", out)
    return paths
