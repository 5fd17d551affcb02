"""Comparing samplers on one objective: best-at-z_max curves over cost, and where the cost went.

What the paper's comparison figures and tables are made of (Yang & Yin 2021, Fig. 8/9 and
Table 4), computed from Optuna studies and nothing else (no knowledge of the objective):

* :func:`best_curve`: for one study, the best value observed at full difficulty (z_max) so far
  against the cumulative cost (``cost`` user attribute, simulation samples) of the finished
  trials, in the order they finished. Trials at z < z_max add their cost but never a value: a
  low-fidelity value is not an answer (paper Algorithm 2).
* :func:`curve_band`: curves of several studies (seeds) on a common cost grid, as a median and
  an interquartile band (paper Fig. 8/9: one line per sampler).
* :func:`fidelity_spread`: how a study's cost spread over bins of normalised fidelity (paper
  Table 4: training samples on the original task and on low fidelities).
* :func:`cost_to_reach`: the cost at which a curve first reaches a value.
* :func:`answer_trial`: the trial behind a curve's value at a budget: what a user of the study
  would take as its answer.

Notations:
    n: finished trials of a study; s: studies (seeds); g: points of the cost grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import optuna
from optuna.study import StudyDirection
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo.analysis import full_fidelity_trials
from optuna_cmfbo.callbacks import trial_cost
from optuna_cmfbo.fidelity import normalized_fidelity

__all__ = [
    "DEFAULT_BINS",
    "BestCurve",
    "FidelitySpread",
    "answer_trial",
    "best_curve",
    "cost_to_reach",
    "curve_band",
    "fidelity_spread",
    "finished_trials",
]

#: Upper edges of the fidelity bins of :func:`fidelity_spread`: [0, 0.25), [0.25, 0.5),
#: [0.5, 0.75), [0.75, 1) and the original task z = 1 as a bin of its own.
DEFAULT_BINS: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)

_FINISHED = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)


@dataclass(frozen=True)
class BestCurve:
    """Best value at z_max so far after each finished trial of one study.

    cost: (n,) cumulative cost after each finished trial; best: (n,) best value at z_max among
    the trials finished so far (NaN before the first); trials: their numbers, in that order.
    """

    cost: np.ndarray
    best: np.ndarray
    trials: list[int]

    def at(self, grid: np.ndarray) -> np.ndarray:
        """The curve as a step function on ``grid`` (g,): its value at the last cost <= g."""
        grid = np.asarray(grid, dtype=float)
        index = np.searchsorted(self.cost, grid, side="right") - 1
        out = np.full(grid.shape, np.nan)
        ok = index >= 0
        out[ok] = self.best[index[ok]]
        return out

    @property
    def final(self) -> float:
        """The best value at z_max at the end (NaN if none)."""
        return float(self.best[-1]) if len(self.best) else math.nan


def finished_trials(study: optuna.Study) -> list[FrozenTrial]:
    """COMPLETE, PRUNED and FAIL trials in the order they finished (then by number)."""
    trials = study.get_trials(deepcopy=False, states=_FINISHED)
    return sorted(
        trials, key=lambda t: (t.datetime_complete is None, t.datetime_complete, t.number)
    )


def best_curve(
    study: optuna.Study, *, fidelity_param: str = "z", tolerance: float = 1e-9
) -> BestCurve:
    """The best-at-z_max-so-far curve of ``study`` over its cumulative cost (module docstring).

    A finished trial without a ``cost`` attribute adds 0. Values follow the study direction
    (for ``minimize`` the curve is the lowest value so far).
    """
    full = {
        t.number
        for t in full_fidelity_trials(study, fidelity_param=fidelity_param, tolerance=tolerance)
    }
    maximize = study.direction == StudyDirection.MAXIMIZE
    costs, bests, numbers = [], [], []
    spent, best = 0.0, math.nan
    for trial in finished_trials(study):
        cost = trial_cost(trial)
        spent += 0.0 if cost is None else cost
        if trial.number in full and trial.value is not None:
            value = float(trial.value)
            if math.isnan(best) or (value > best if maximize else value < best):
                best = value
        costs.append(spent)
        bests.append(best)
        numbers.append(trial.number)
    return BestCurve(np.asarray(costs, dtype=float), np.asarray(bests, dtype=float), numbers)


def answer_trial(
    study: optuna.Study,
    budget: float = math.inf,
    *,
    fidelity_param: str = "z",
    tolerance: float = 1e-9,
) -> FrozenTrial | None:
    """The study's answer within ``budget``: its best trial at z_max among the trials finished
    before the cumulative cost passed ``budget`` (in the order of :func:`best_curve`, whose
    value at ``budget`` is this trial's), or ``None`` if there is none.
    """
    if not budget >= 0.0:
        raise ValueError(f"budget must be >= 0, got budget={budget!r}")
    full = {
        t.number
        for t in full_fidelity_trials(study, fidelity_param=fidelity_param, tolerance=tolerance)
    }
    maximize = study.direction == StudyDirection.MAXIMIZE
    spent, best, best_value = 0.0, None, math.nan
    for trial in finished_trials(study):
        cost = trial_cost(trial)
        spent += 0.0 if cost is None else cost
        if spent > budget:
            break
        if trial.number not in full or trial.value is None:
            continue
        value = float(trial.value)
        if best is None or (value > best_value if maximize else value < best_value):
            best, best_value = trial, value
    return best


def curve_band(
    curves: Sequence[BestCurve], grid: np.ndarray, *, min_fraction: float = 0.5
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median, 25th and 75th percentile over ``curves`` at each point of ``grid``.

    A curve has no value before its first trial at z_max; a grid point where fewer than
    ``min_fraction`` of the curves have a value is NaN in all three (not drawn), otherwise the
    statistics are over the curves that have one. Returns three (g,) arrays.
    """
    if not curves:
        raise ValueError("curve_band needs at least one curve, got curves=[]")
    if not 0.0 < min_fraction <= 1.0:
        raise ValueError(f"min_fraction must be in (0, 1], got min_fraction={min_fraction!r}")
    grid = np.asarray(grid, dtype=float)
    values = np.stack([c.at(grid) for c in curves])  # (s, g)
    enough = np.isfinite(values).sum(axis=0) >= min_fraction * len(curves)
    median = np.full(grid.shape, np.nan)
    low = np.full(grid.shape, np.nan)
    high = np.full(grid.shape, np.nan)
    if enough.any():
        cols = values[:, enough]
        median[enough] = np.nanmedian(cols, axis=0)
        low[enough] = np.nanpercentile(cols, 25, axis=0)
        high[enough] = np.nanpercentile(cols, 75, axis=0)
    return median, low, high


def cost_to_reach(
    curve: BestCurve, value: float, *, direction: StudyDirection = StudyDirection.MAXIMIZE
) -> float:
    """The cumulative cost at which ``curve`` first reaches ``value`` (``inf`` if never)."""
    if not math.isfinite(value):
        return math.inf
    best = curve.best
    reached = best >= value if direction == StudyDirection.MAXIMIZE else best <= value
    reached &= np.isfinite(best)
    if not reached.any():
        return math.inf
    return float(curve.cost[int(np.argmax(reached))])


@dataclass(frozen=True)
class FidelitySpread:
    """Cost and trials of one study per fidelity bin (paper Table 4).

    labels: bin names ("[0, 0.25)", ..., "1"); cost and trials: per bin, in label order.
    """

    labels: list[str]
    cost: list[float]
    trials: list[int]

    @property
    def total_cost(self) -> float:
        """Cost summed over the bins."""
        return float(sum(self.cost))

    @property
    def low_fidelity_fraction(self) -> float:
        """Fraction of the cost spent below z_max (NaN when nothing was spent)."""
        total = self.total_cost
        return (total - self.cost[-1]) / total if total > 0 else math.nan


def _labels(bins: Sequence[float]) -> list[str]:
    edges = [0.0, *bins[:-1]]
    labels = [f"[{lo:g}, {hi:g})" for lo, hi in zip(edges, bins, strict=True)]
    return [*labels, "1"]


def fidelity_spread(
    study: optuna.Study,
    *,
    fidelity_param: str = "z",
    bins: Sequence[float] = DEFAULT_BINS,
    tolerance: float = 1e-9,
) -> FidelitySpread:
    """Summed cost and trial count of the finished trials per bin of normalised fidelity.

    ``bins`` are increasing upper edges ending with 1.0; a trial at z >= 1 - ``tolerance`` (or
    without the fidelity parameter: a single-fidelity trial) goes into the last bin "1", the
    original task.
    """
    edges = [float(b) for b in bins]
    if not edges or edges[-1] != 1.0 or any(b <= a for a, b in zip(edges, edges[1:], strict=False)):
        raise ValueError(f"bins must be increasing upper edges ending with 1.0, got bins={bins!r}")
    if edges[0] <= 0.0:
        raise ValueError(f"bins must be > 0, got bins={bins!r}")
    n_bins = len(edges) + 1
    cost = [0.0] * n_bins
    count = [0] * n_bins
    for trial in finished_trials(study):
        z = normalized_fidelity(trial, fidelity_param)
        if z is None or z >= 1.0 - tolerance:
            index = n_bins - 1
        else:
            index = int(np.searchsorted(edges, z, side="right"))
        spent = trial_cost(trial)
        cost[index] += 0.0 if spent is None else spent
        count[index] += 1
    return FidelitySpread(_labels(edges), cost, count)
