"""What ``cmfbo optimize`` shows while it runs: one progress bar and one line per trial.

The bar (to stderr) counts simulation samples against the study's budget: the finished trials'
cost plus the samples the running trial has trained so far, so it moves from the first PPO
iteration on rather than once per trial. Its description says what the command is doing:
``starting: loading PyTorch and PyBullet``, ``trial 3: the sampler chooses z and x``,
``trial 3 at z = 0.420: starting the environments (1 worker process)``,
``trial 3 at z = 0.420: 12.3k/61.4k samples``. Everything else goes above the bar, through
``tqdm.write``: each finished trial's line (:func:`trial_line`: its z, value, samples, stop
reason and warm-start source), and the log records and warnings of the libraries
(:meth:`StudyProgress.redirect_logging`).

With ``--no-progress`` there is no bar; the trial lines are printed all the same.
"""

from __future__ import annotations

import contextlib
import logging
import math
import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from optuna_cmfbo import attributes

if TYPE_CHECKING:
    import optuna
    from optuna.trial import FrozenTrial

__all__ = ["StudyProgress", "format_samples", "trial_line"]

# User attributes the objectives and the sampler write (docs/attributes.md).
_COST = attributes.COST
_STOP_REASON = attributes.STOP_REASON
_WARM_STARTED_FROM = attributes.WARM_STARTED_FROM
_WARM_START_TRIAL = attributes.WARM_START_TRIAL
_FAIL_REASON = attributes.FAIL_REASON


def format_samples(n: float) -> str:
    """``61440 -> '61.4k'``, ``900000 -> '900k'``, ``1.2e6 -> '1.2M'``."""
    for scale, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(n) >= scale:
            return f"{n / scale:.3g}{suffix}"
    return f"{n:.0f}"


def trial_line(trial: FrozenTrial) -> str:
    """One line for a finished trial: number, z, value, samples, stop reason, warm start."""
    z = trial.params.get("z")
    head = f"trial {trial.number}" + ("" if z is None else f" at z = {float(z):.3f}")
    cost = trial.user_attrs.get(_COST)
    samples = "" if cost is None else f", {format_samples(float(cost))} samples"
    reason = trial.user_attrs.get(_STOP_REASON)
    stop = "" if reason is None else f" (stop: {reason})"
    source = trial.user_attrs.get(_WARM_STARTED_FROM)
    if source is not None:
        start = f", warm-started from trial {source}"
    elif (named := trial.user_attrs.get(_WARM_START_TRIAL)) is not None:
        start = f", trained from scratch (source trial {named} named, not loaded)"
    else:
        start = ", trained from scratch"
    state = trial.state.name
    if state == "COMPLETE" and trial.value is not None:
        return f"{head}: value {trial.value:.4f}{samples}{stop}{start}"
    if state == "FAIL":
        why = trial.user_attrs.get(_FAIL_REASON) or "no value (an exception or NaN)"
        return f"{head}: FAILED, {why}{samples}"
    return f"{head}: {state}{samples}{stop}{start}"


class StudyProgress:
    """The bar and the trial lines of one ``cmfbo optimize`` run.

    Args:
        budget: the study's budget N_total, in samples.
        spent: samples the study's finished trials have already spent.
        sample_cap: the training-sample cap of a trial at difficulty z (for ``12k/61k``).
        workers: the preset's ``num_workers`` (processes stepping environments, the parent
            included), for ``starting the environments (1 worker process)``.
        enabled: show the bar (the trial lines are printed either way).
    """

    def __init__(
        self,
        budget: float,
        *,
        spent: float = 0.0,
        sample_cap: Callable[[float], int] | None = None,
        workers: int = 0,
        enabled: bool = True,
    ) -> None:
        self.budget = float(budget)
        self.spent = float(spent)
        self.sample_cap = sample_cap
        self.workers = workers
        self.enabled = enabled
        self._bar: Any = None
        self._trial_samples = 0

    # -- the bar ---------------------------------------------------------------------------------

    def start(self, what: str = "starting: loading PyTorch and PyBullet") -> None:
        """Show the bar now, before any heavy import, with ``what`` as its description."""
        if not self.enabled or self._bar is not None:
            return
        from tqdm.auto import tqdm

        self._bar = tqdm(
            total=self.budget,
            initial=min(self.spent, self.budget),
            desc=what,
            file=sys.stderr,
            dynamic_ncols=True,
            unit_scale=True,
            bar_format="{desc} |{bar}| {n_fmt}/{total_fmt} samples [{elapsed}<{remaining}]",
        )

    def status(self, what: str) -> None:
        """Say what the command is doing now (the bar's description; a no-op without a bar)."""
        if self._bar is not None:
            self._bar.set_description_str(what, refresh=True)

    def show_spent(self) -> None:
        """Show :attr:`spent` on the bar now (a resumed study's samples, before any event)."""
        self._show(self.spent)

    def _show(self, spent: float) -> None:
        if self._bar is None:
            return
        self._bar.n = min(spent, self.budget)
        self._bar.refresh()

    def write(self, line: str) -> None:
        """Print ``line`` to stdout above the bar."""
        if self._bar is not None:
            from tqdm.auto import tqdm

            tqdm.write(line, file=sys.stdout)
        else:
            print(line, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    @contextlib.contextmanager
    def redirect_logging(self) -> Iterator[None]:
        """Inside the block, log records and warnings print above the bar, not through it."""
        if self._bar is None:
            yield
            return
        from tqdm.contrib.logging import logging_redirect_tqdm

        logging.captureWarnings(True)
        try:
            with logging_redirect_tqdm():
                yield
        finally:
            logging.captureWarnings(False)

    # -- the trial's life ------------------------------------------------------------------------

    def choosing(self, number: int) -> None:
        """The sampler is choosing trial ``number``'s z and x (the GP fit happens here)."""
        self.status(f"trial {number}: the sampler chooses z and x")

    def trial_event(self, trial: optuna.Trial, stats: Any | None) -> None:
        """The objectives' progress hook: ``stats`` is None when training starts, else the
        statistics of the iteration just done (``samples`` cumulative)."""
        z = trial.params.get("z")
        head = f"trial {trial.number}" + ("" if z is None else f" at z = {float(z):.3f}")
        if stats is None:
            self._trial_samples = 0
            # num_workers counts the parent, which steps environments too (objectives.rl.vec_env)
            spawned = self.workers - 1
            plural = "es" if spawned > 1 else ""
            who = f" ({spawned} worker process{plural})" if spawned >= 1 else ""
            self.status(f"{head}: starting the environments{who}")
            self._show(self.spent)
            return
        self._trial_samples = int(stats.samples)
        cap = self.sample_cap(float(z)) if self.sample_cap is not None and z is not None else None
        of = "" if cap is None else f"/{format_samples(cap)}"
        self.status(f"{head}: {format_samples(self._trial_samples)}{of} samples")
        self._show(self.spent + self._trial_samples)

    def trial_finished(self, study: optuna.Study, trial: FrozenTrial) -> None:
        """Optuna callback: the trial's line above the bar, the bar at the study's cost."""
        from optuna_cmfbo.callbacks import total_cost

        self.write(trial_line(trial))
        self.spent = total_cost(study)
        self._trial_samples = 0
        self._show(self.spent)
        self.status("next trial: the sampler chooses z and x")


def sample_cap_of(preset: Any, fidelity_mode: str) -> Callable[[float], int]:
    """The training-sample cap of a trial at z under ``preset`` (as the objectives apply it)."""

    def cap(z: float) -> int:
        if fidelity_mode == "curriculum":
            return int(preset.max_samples)
        per_iteration = math.ceil(preset.samples_per_iteration / preset.num_envs) * preset.num_envs
        return int(preset.iterations(z)) * per_iteration

    return cap
