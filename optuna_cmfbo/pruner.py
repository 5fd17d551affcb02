"""A percentile pruner that compares trials only at (about) the same fidelity and samples.

In a curriculum study the objective's values shift with the difficulty z: a policy trained with
strong hand-of-God assistance (low z) scores higher than the same hyperparameters at z_max, and a
short episode horizon changes the return scale. Optuna's ``MedianPruner`` / ``PercentilePruner``
compare a trial's intermediate value with those of every completed trial, so at mixed fidelities
they prune hard tasks for being hard. :class:`FidelityAwarePruner` keeps their rule (prune when
the trial's best intermediate value so far is worse than the given percentile of the completed
trials' values at the same step) but takes the percentile over the completed trials whose
normalised fidelity lies within ``fidelity_tolerance`` of the trial's own, and, with
``match_warm_start``, that started the same way (from scratch, or from a transferred policy).

Steps are training samples (the RL objectives report ``trial.report(value, samples)``), so that
a step means the same amount of training in every trial; a peer's value "at step s" is its
value at the reported step nearest to s within ``step_tolerance`` (relative). ``margin`` makes
the rule "clearly dominated": the trial must be worse than the threshold by more than it.

Normalised fidelity: ``z = (v - low) / (high - low)`` of the fidelity parameter ``v`` in each
trial's own distribution (log scale for a log distribution), the same mapping as the samplers
(:mod:`optuna_cmfbo.search_space`). A trial that has not suggested the fidelity parameter is
compared with completed trials that have none either.

The pruner only answers ``should_prune``; the objective's own stop rules (a threshold reached,
no improvement for ``patience`` iterations) end a trial as COMPLETE, not PRUNED.
"""

from __future__ import annotations

import math

import numpy as np
import optuna
from optuna.pruners import BasePruner
from optuna.study import StudyDirection
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo import attributes
from optuna_cmfbo.fidelity import normalized_fidelity

__all__ = ["FidelityAwarePruner"]


class FidelityAwarePruner(BasePruner):
    """Prune a trial that is worse than a percentile of its peers at the same fidelity and step.

    At a reported step ``s`` of trial ``T`` with normalised fidelity ``z_T``:

    1. peers = COMPLETE trials with ``|z_i - z_T| <= fidelity_tolerance`` (or, when ``T`` has no
       fidelity parameter, COMPLETE trials without one), and with ``match_warm_start`` only those
       that, like ``T``, were (or were not) given a warm-start source (``warm_start_trial``
       attribute, docs/attributes.md): a transferred policy's curve starts where its source's
       ended, so it is no peer of a curve that starts from scratch;
    2. nothing is pruned while there are fewer than ``n_startup_trials`` peers, before
       ``n_warmup_steps``, off the ``interval_steps`` grid, or when fewer than ``n_min_trials``
       peers reported a step within ``step_tolerance * s`` of ``s``;
    3. otherwise ``T`` is pruned when its best intermediate value so far is worse than the
       ``percentile``-th best of the peers' values at step ``s`` by more than ``margin``
       (``percentile=50``: the median; "best" follows the study direction). A trial whose
       reported values are all NaN is pruned, as Optuna's percentile pruner does.

    What the samplers do with a pruned trial is theirs to choose (``pruned_trials`` of the GP
    samplers, docs/sampler.md); its ``cost`` counts in
    :class:`~optuna_cmfbo.callbacks.CostBudget` either way.

    Args:
        fidelity_param: name of the fidelity parameter, as in the samplers.
        percentile: in [0, 100]; a trial below this percentile of its peers is pruned.
        n_startup_trials: peers needed before anything is pruned (>= 0).
        n_warmup_steps: steps before which a trial is never pruned (>= 0).
        interval_steps: check once per this many steps after the warm-up (>= 1).
        n_min_trials: peers that reported the step needed for a decision (>= 1).
        fidelity_tolerance: how far (in normalised z units, >= 0) a peer's fidelity may be.
        step_tolerance: how far (relative to the step, in [0, 1)) a peer's reported step may
            be from the trial's; 0 asks for the same step.
        margin: how much worse than the threshold (objective units, >= 0) a trial must be.
        match_warm_start: compare warm-started trials only with warm-started peers (and trials
            from scratch with trials from scratch).
    """

    def __init__(
        self,
        *,
        fidelity_param: str = "z",
        percentile: float = 50.0,
        n_startup_trials: int = 5,
        n_warmup_steps: int = 0,
        interval_steps: int = 1,
        n_min_trials: int = 1,
        fidelity_tolerance: float = 0.05,
        step_tolerance: float = 0.0,
        margin: float = 0.0,
        match_warm_start: bool = False,
    ) -> None:
        if not 0.0 <= percentile <= 100.0:
            raise ValueError(f"percentile must be in [0, 100], got percentile={percentile!r}")
        if n_startup_trials < 0:
            raise ValueError(
                f"n_startup_trials must be >= 0, got n_startup_trials={n_startup_trials!r}"
            )
        if n_warmup_steps < 0:
            raise ValueError(f"n_warmup_steps must be >= 0, got n_warmup_steps={n_warmup_steps!r}")
        if interval_steps < 1:
            raise ValueError(f"interval_steps must be >= 1, got interval_steps={interval_steps!r}")
        if n_min_trials < 1:
            raise ValueError(f"n_min_trials must be >= 1, got n_min_trials={n_min_trials!r}")
        if not (math.isfinite(fidelity_tolerance) and fidelity_tolerance >= 0.0):
            raise ValueError(
                f"fidelity_tolerance must be finite and >= 0, got "
                f"fidelity_tolerance={fidelity_tolerance!r}"
            )
        if not (math.isfinite(step_tolerance) and 0.0 <= step_tolerance < 1.0):
            raise ValueError(
                f"step_tolerance must be in [0, 1), got step_tolerance={step_tolerance!r}"
            )
        if not (math.isfinite(margin) and margin >= 0.0):
            raise ValueError(f"margin must be finite and >= 0, got margin={margin!r}")
        self._fidelity_param = fidelity_param
        self._step_tolerance = float(step_tolerance)
        self._margin = float(margin)
        self._match_warm_start = bool(match_warm_start)
        self._percentile = float(percentile)
        self._n_startup_trials = n_startup_trials
        self._n_warmup_steps = n_warmup_steps
        self._interval_steps = interval_steps
        self._n_min_trials = n_min_trials
        self._tolerance = float(fidelity_tolerance)

    def peers(self, study: optuna.Study, trial: FrozenTrial) -> list[FrozenTrial]:
        """The COMPLETE trials that ``trial`` is compared with (see the class docstring)."""
        z = normalized_fidelity(trial, self._fidelity_param)
        warm = _warm_started(trial)
        completed = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        result = []
        for other in completed:
            if other.number == trial.number:
                continue
            if self._match_warm_start and _warm_started(other) != warm:
                continue
            z_other = normalized_fidelity(other, self._fidelity_param)
            if z is None or z_other is None:
                if z is None and z_other is None:
                    result.append(other)
            elif abs(z_other - z) <= self._tolerance + 1e-12:
                result.append(other)
        return result

    def value_at(self, trial: FrozenTrial, step: int) -> float | None:
        """``trial``'s intermediate value at the reported step nearest to ``step`` within
        ``step_tolerance * step`` (the earlier step on a tie); ``None`` if there is none."""
        if step in trial.intermediate_values:
            return float(trial.intermediate_values[step])
        if self._step_tolerance == 0.0 or not trial.intermediate_values:
            return None
        nearest = min(trial.intermediate_values, key=lambda s: (abs(s - step), s))
        if abs(nearest - step) > self._step_tolerance * abs(step):
            return None
        return float(trial.intermediate_values[nearest])

    def prune(self, study: optuna.Study, trial: FrozenTrial) -> bool:
        """Whether to prune ``trial`` now: the percentile rule among peers at its fidelity."""
        step = trial.last_step
        if step is None or step < self._n_warmup_steps:
            return False
        if not self._is_check_step(step, list(trial.intermediate_values)):
            return False
        peers = self.peers(study, trial)
        if len(peers) < self._n_startup_trials or len(peers) == 0:
            return False

        maximize = study.direction == StudyDirection.MAXIMIZE
        own = np.asarray(list(trial.intermediate_values.values()), dtype=float)
        if np.isnan(own).all():
            return True
        best_own = float(np.nanmax(own) if maximize else np.nanmin(own))

        values = (self.value_at(p, step) for p in peers)
        at_step = np.array([v for v in values if v is not None], dtype=float)
        at_step = at_step[~np.isnan(at_step)]
        if len(at_step) < self._n_min_trials:
            return False
        # The percentile-th best: for maximisation the (100 - percentile)-th percentile.
        q = 100.0 - self._percentile if maximize else self._percentile
        threshold = float(np.percentile(at_step, q))
        if maximize:
            return best_own < threshold - self._margin
        return best_own > threshold + self._margin

    def _is_check_step(self, step: int, reported: list[int]) -> bool:
        """True at the first reported step of each interval after the warm-up."""
        offset = step - self._n_warmup_steps
        boundary = self._n_warmup_steps + (offset // self._interval_steps) * self._interval_steps
        return not any(boundary <= s < step for s in reported)


def _warm_started(trial: FrozenTrial) -> bool:
    """Whether the sampler named a warm-start source for ``trial`` (or it loaded one)."""
    attrs = trial.user_attrs
    return attributes.WARM_START_TRIAL in attrs or attributes.WARM_STARTED_FROM in attrs
