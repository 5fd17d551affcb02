"""Study callbacks: stop a study once its evaluations have cost a given budget (paper Algorithm 2).

The paper's loop stops "when the summed cost reaches N_total" (SPEC section 2), the cost of one
evaluation being the simulation samples it used. Objectives report it as the ``cost`` user
attribute (:data:`optuna_cmfbo.attributes.COST`, see docs/attributes.md); :class:`CostBudget` sums
it over the study's finished trials (COMPLETE, PRUNED and FAIL: a pruned or failed training spent
its samples too) and calls :meth:`optuna.study.Study.stop` once the sum reaches ``max_cost``.

The sum is read from the storage on every call, so it is the same for every worker sharing a
study and it survives a restart: a resumed study continues with the budget that is left.
"""

from __future__ import annotations

import logging
import math
import warnings
from typing import Any, Literal

import optuna
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo.attributes import COST

__all__ = ["CostBudget", "MissingCostError", "total_cost", "trial_cost"]

_logger = logging.getLogger(__name__)

_FINISHED = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)


class MissingCostError(ValueError):
    """A finished trial did not report the ``cost`` user attribute that a cost budget needs."""


def trial_cost(trial: FrozenTrial) -> float | None:
    """The ``cost`` user attribute of ``trial`` as a float, ``None`` when it has none.

    Raises:
        ValueError: if the attribute is not a finite number >= 0.
    """
    if COST not in trial.user_attrs:
        return None
    value: Any = trial.user_attrs[COST]
    try:
        cost = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"trial {trial.number}: the {COST!r} user attribute must be a number, got "
            f"{COST}={value!r}"
        ) from None
    if not math.isfinite(cost) or cost < 0:
        raise ValueError(
            f"trial {trial.number}: the {COST!r} user attribute must be finite and >= 0, got "
            f"{COST}={value!r}"
        )
    return cost


def total_cost(study: optuna.Study) -> float:
    """Summed ``cost`` of the finished (COMPLETE, PRUNED, FAIL) trials; a missing cost counts 0."""
    total = 0.0
    for trial in study.get_trials(deepcopy=False, states=_FINISHED):
        cost = trial_cost(trial)
        total += 0.0 if cost is None else cost
    return total


class CostBudget:
    """Stop the study once the summed ``cost`` of its finished trials reaches ``max_cost``.

    Use it as ``study.optimize(objective, callbacks=[CostBudget(5e7)])``. It is called after each
    trial of this worker; the trial that crosses the budget still finishes (an evaluation cannot be
    cut), so the total may exceed ``max_cost`` by up to one evaluation per worker. Before resuming a
    study, :meth:`exhausted` tells whether any budget is left (``optimize`` always starts at least
    one trial).

    A trial without a ``cost`` attribute:

    * COMPLETE or PRUNED: with ``on_missing="raise"`` (default) the callback raises
      :class:`MissingCostError` (a ``ValueError``) naming the trial, which ends ``optimize``; the
      trial itself is already stored, nothing is lost. With ``on_missing="warn"`` it emits a
      ``UserWarning`` and counts the trial as cost 0.
    * FAIL: counted as cost 0 with a logged warning (a crash often happens before the cost is
      known); an objective that wants a failed run billed sets ``cost`` before raising.

    Trials of other workers are summed as they are (a missing cost counts 0): each worker checks
    its own trials.

    Args:
        max_cost: the budget N_total, in the objective's cost units (simulation samples); > 0.
        on_missing: ``"raise"`` or ``"warn"``, see above.
        show_progress_bar: show a tqdm bar of the spent budget (to stderr) while the study runs.
    """

    def __init__(
        self,
        max_cost: float,
        *,
        on_missing: Literal["raise", "warn"] = "raise",
        show_progress_bar: bool = False,
    ) -> None:
        try:
            budget = float(max_cost)
        except (TypeError, ValueError):
            budget = math.nan
        if not (math.isfinite(budget) and budget > 0):
            raise ValueError(f"max_cost must be a finite number > 0, got max_cost={max_cost!r}")
        if on_missing not in ("raise", "warn"):
            raise ValueError(f"on_missing must be 'raise' or 'warn', got on_missing={on_missing!r}")
        self.max_cost = budget
        self.on_missing = on_missing
        self.show_progress_bar = show_progress_bar
        self._bar: Any = None

    def exhausted(self, study: optuna.Study) -> bool:
        """Whether the finished trials of ``study`` have already spent the budget."""
        return total_cost(study) >= self.max_cost

    def remaining(self, study: optuna.Study) -> float:
        """Budget left, ``max_cost - total_cost(study)``, never below 0."""
        return max(0.0, self.max_cost - total_cost(study))

    def __call__(self, study: optuna.Study, trial: FrozenTrial) -> None:
        self._check_trial(trial)
        spent = total_cost(study)
        self._update_bar(spent)
        if spent >= self.max_cost:
            _logger.info(
                "cost budget reached: %.6g of %.6g spent after trial %d; stopping the study",
                spent,
                self.max_cost,
                trial.number,
            )
            self.close()
            study.stop()

    def close(self) -> None:
        """Close the progress bar, if any (called when the budget is reached)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def _check_trial(self, trial: FrozenTrial) -> None:
        if trial_cost(trial) is not None or trial.state not in _FINISHED:
            return
        if trial.state == TrialState.FAIL:
            _logger.warning(
                "trial %d failed without a %r user attribute; it counts as cost 0 in the budget",
                trial.number,
                COST,
            )
            return
        message = (
            f"trial {trial.number} ({trial.state.name}) has no {COST!r} user attribute; "
            f"CostBudget needs every evaluation to report its cost with "
            f"trial.set_user_attr({COST!r}, n_samples)"
        )
        if self.on_missing == "raise":
            self.close()
            raise MissingCostError(message)
        warnings.warn(message + "; counting it as cost 0", UserWarning, stacklevel=2)

    def _update_bar(self, spent: float) -> None:
        if not self.show_progress_bar:
            return
        if self._bar is None:
            from tqdm.auto import tqdm

            self._bar = tqdm(
                total=self.max_cost,
                desc="cost budget",
                leave=True,
                # costs are floats (samples or multiples of cost(z_max)): show 4 significant digits
                bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} [{elapsed}<{remaining}]",
            )
        self._bar.n = min(spent, self.max_cost)
        self._bar.refresh()
