"""Per-trial sampler overhead: CMFBOSampler against Optuna's GPSampler, in the same run.

Issue 2's figures: at 100 finished trials in 7 dimensions plus z, CMFBO's overhead is no more than
GPSampler's; at 200 finished trials in 12 dimensions plus z, it is under 2 s.

Each case pre-fills a fresh study with ``n`` finished trials of the curriculum-shaped
function of ``optuna_cmfbo.test_functions`` (x uniform in [0, 1]^d, z uniform in [0, 1], each
with its ``cost``) by
``study.add_trials``, then times ``--asks`` trials: ``study.ask()`` plus the objective's
``suggest_float`` calls (where the sampler does its work), and ``study.tell`` (its
``after_trial``). The objective's own evaluation is not timed. GPSampler sees z as one more
parameter. The first timed trial is reported apart: it fits the surrogate from scratch, the later
ones may warm-start from it. One untimed trial per sampler on a tiny study first pays for the lazy
imports (torch for GPSampler, GPy for CMFBO).

Usage::

    python benchmarks/sampler_overhead.py                     # the issue's three cases
    python benchmarks/sampler_overhead.py --cases gp:200:12 --asks 3
    python benchmarks/sampler_overhead.py --cases cmfbo~noise:200:12,gp:200:12   # an option set
    OMP_NUM_THREADS=1 python benchmarks/sampler_overhead.py --clock cpu   # on a loaded machine
    OMP_NUM_THREADS=1 python benchmarks/sampler_overhead.py --clock cpu --split --cases cmfbo:100:7

``--split`` adds, for the CMFBO cases, the mean of the timed trials (the first included) and
how much of it went to the GP fit (``FidelityGP.fit``) and to the acquisition
(``progressive_acquisition``, Algorithm 1 with its pre-screen and local searches).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
import warnings
from dataclasses import dataclass

import numpy as np
import optuna
from optuna.distributions import BaseDistribution, FloatDistribution

from optuna_cmfbo.attributes import COST
from optuna_cmfbo.test_functions import Curriculum

DEFAULT_CASES = "cmfbo:100:7,gp:100:7,cmfbo:200:12"


@dataclass(frozen=True)
class Case:
    sampler: str
    n_trials: int
    dim: int


@dataclass(frozen=True)
class Timing:
    case: Case
    first: float
    rest: list[float]


def make_sampler(name: str, seed: int) -> optuna.samplers.BaseSampler:
    if name == "cmfbo" or name.startswith("cmfbo~"):
        from optuna_cmfbo import CMFBOSampler

        options: dict[str, object] = {}
        if "~" in name:  # a variant of benchmarks/cmfbo_variants.py, e.g. cmfbo~noise+ei
            from cmfbo_variants import options_of

            options = options_of(name.split("~", 1)[1])
        sampler: optuna.samplers.BaseSampler = CMFBOSampler(seed=seed, **options)  # type: ignore[arg-type]
        return sampler
    if name == "gp":
        return optuna.samplers.GPSampler(seed=seed)
    raise ValueError(f"sampler must be 'cmfbo', 'cmfbo~<variant>' or 'gp', got sampler={name!r}")


def prefilled_study(
    case: Case, seed: int, z_max_share: float = 0.0
) -> tuple[optuna.Study, Curriculum]:
    fn = Curriculum(dim=case.dim)
    rng = np.random.default_rng(seed)
    X = rng.random((case.n_trials, case.dim))
    z = rng.random(case.n_trials)
    z[: int(round(z_max_share * case.n_trials))] = 1.0  # trials at z_max, as real studies have
    values = fn.value(X, z)
    costs = fn.cost(z)
    distributions: dict[str, BaseDistribution] = {"z": FloatDistribution(0.0, 1.0)}
    distributions |= {name: FloatDistribution(0.0, 1.0) for name in fn.param_names}
    trials = [
        optuna.trial.create_trial(
            params={"z": float(z[i]), **dict(zip(fn.param_names, map(float, X[i]), strict=True))},
            distributions=distributions,
            value=float(values[i]),
            user_attrs={COST: float(costs[i])},
        )
        for i in range(case.n_trials)
    ]
    study = optuna.create_study(direction="maximize", sampler=make_sampler(case.sampler, seed))
    study.add_trials(trials)
    return study, fn


def warm_up(sampler: str) -> None:
    """One trial on a tiny study, so that lazy imports (torch, GPy) are not timed."""
    study, fn = prefilled_study(Case(sampler=sampler, n_trials=5, dim=2), seed=12345)
    study.optimize(fn.make_objective(), n_trials=1)


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


class Parts:
    """CPU-clock seconds spent in the GP fit and in the acquisition while it is on, per case."""

    def __init__(self, clock: str) -> None:
        self.now = CLOCKS[clock]
        self.current: str | None = None
        self.seconds: dict[str, dict[str, float]] = {}
        self.originals: list[tuple[object, str, object]] = []

    def wrap(self, owner: object, name: str, part: str) -> None:
        original = getattr(owner, name)

        def timed(*args: object, **kwargs: object) -> object:
            start = self.now()
            try:
                return original(*args, **kwargs)
            finally:
                if self.current is not None:
                    spent = self.seconds.setdefault(self.current, {})
                    spent[part] = spent.get(part, 0.0) + self.now() - start

        self.originals.append((owner, name, original))
        setattr(owner, name, timed)

    def __enter__(self) -> Parts:
        import optuna_cmfbo.sampler as sampler_module
        from optuna_cmfbo.core.gp import FidelityGP

        self.wrap(FidelityGP, "fit", "fit")
        self.wrap(sampler_module, "progressive_acquisition", "acquisition")
        return self

    def __exit__(self, *exc: object) -> None:
        for owner, name, original in reversed(self.originals):
            setattr(owner, name, original)


def time_cases(
    cases: list[Case],
    asks: int,
    seed: int,
    z_max_share: float = 0.0,
    clock: str = "wall",
    parts: Parts | None = None,
) -> list[Timing]:
    """``asks`` timed trials of each case, interleaved (one of each case per round), so that a
    change in the machine's load falls on every case alike. ``parts``: where the time of the
    timed trials goes, keyed by the case's label."""
    now = CLOCKS[clock]
    studies = [prefilled_study(case, seed, z_max_share) for case in cases]
    overheads: list[list[float]] = [[] for _ in cases]
    for _ in range(asks):
        for case, (study, fn), spent in zip(cases, studies, overheads, strict=True):
            if parts is not None:
                parts.current = label(case)
            start = now()
            trial = study.ask()
            z = trial.suggest_float("z", 0.0, 1.0)
            x = np.array([trial.suggest_float(name, 0.0, 1.0) for name in fn.param_names])
            asked = now()
            value = float(fn.value(x[None, :], z)[0])  # the objective: not timed
            trial.set_user_attr(COST, float(fn.cost(z)[0]))
            told = now()
            study.tell(trial, value)
            spent.append((asked - start) + (now() - told))
            if parts is not None:
                parts.current = None
    return [
        Timing(case=case, first=spent[0], rest=spent[1:])
        for case, spent in zip(cases, overheads, strict=True)
    ]


def label(case: Case) -> str:
    return f"{case.sampler}:{case.n_trials}:{case.dim}"


def parse_cases(text: str) -> list[Case]:
    cases = []
    for part in text.split(","):
        try:
            sampler, n, dim = part.split(":")
            cases.append(Case(sampler=sampler, n_trials=int(n), dim=int(dim)))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"cases must look like 'cmfbo:100:7,gp:100:7', got {part!r}"
            ) from None
    return cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--cases",
        type=parse_cases,
        default=parse_cases(DEFAULT_CASES),
        help=f"sampler:finished_trials:dims,... (default {DEFAULT_CASES})",
    )
    parser.add_argument("--asks", type=int, default=6, help="timed trials per case (>= 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--z-max-share",
        type=float,
        default=0.0,
        help="share of the pre-filled trials at z = 1 (default 0: z uniform, as before; the "
        "rules that act once a trial reached z_max, e.g. promising_start, need some)",
    )
    parser.add_argument(
        "--clock",
        choices=sorted(CLOCKS),
        default="wall",
        help="wall: elapsed seconds; cpu: this process's CPU seconds, which other processes on "
        "a shared machine inflate far less (run with one BLAS thread: OMP_NUM_THREADS=1)",
    )
    parser.add_argument(
        "--split",
        action="store_true",
        help="also print, for the CMFBO cases, the mean trial and its GP fit and acquisition",
    )
    args = parser.parse_args()
    if args.asks < 2:
        raise SystemExit(f"--asks must be >= 2, got {args.asks}")
    if not 0.0 <= args.z_max_share <= 1.0:
        raise SystemExit(f"--z-max-share must be in [0, 1], got {args.z_max_share}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)

    for name in dict.fromkeys(case.sampler for case in args.cases):
        warm_up(name)
    load_before = os.getloadavg()
    parts = Parts(args.clock) if args.split else None
    if parts is None:
        timings = time_cases(args.cases, args.asks, args.seed, args.z_max_share, args.clock)
    else:
        with parts:
            timings = time_cases(
                args.cases, args.asks, args.seed, args.z_max_share, args.clock, parts
            )
    load_after = os.getloadavg()

    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f} (1 min)"
    )
    print(
        f"optuna {optuna.__version__}; {args.asks} timed trials per case (ask + suggests + tell), "
        f"the cases interleaved; {args.clock} clock; "
        f"{args.z_max_share:g} of the pre-filled trials at z = 1"
    )
    print()
    print(
        "| sampler | finished trials | dims | first trial (s) | median of the rest (s) "
        "| max of the rest (s) |"
    )
    print("|---|---|---|---|---|---|")
    for t in timings:
        print(
            f"| {t.case.sampler} | {t.case.n_trials} | {t.case.dim} + z | {t.first:.3f} "
            f"| {statistics.median(t.rest):.3f} | {max(t.rest):.3f} |"
        )
    if parts is not None:
        print()
        print(
            "| sampler | finished trials | dims | mean trial (s) | GP fit (s) | acquisition (s) |"
        )
        print("|---|---|---|---|---|---|")
        for t in timings:
            if not t.case.sampler.startswith("cmfbo"):
                continue
            spent = parts.seconds.get(label(t.case), {})
            n = 1 + len(t.rest)
            mean = (t.first + sum(t.rest)) / n
            print(
                f"| {t.case.sampler} | {t.case.n_trials} | {t.case.dim} + z | {mean:.3f} "
                f"| {spent.get('fit', 0.0) / n:.3f} | {spent.get('acquisition', 0.0) / n:.3f} |"
            )


if __name__ == "__main__":
    main()
