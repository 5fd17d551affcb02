"""Tests for optuna_cmfbo.comparison: best-at-z_max curves, bands over seeds, fidelity spread."""

from __future__ import annotations

import math
from datetime import datetime, timedelta

import numpy as np
import optuna
import pytest
from optuna.distributions import FloatDistribution
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo.comparison import (
    BestCurve,
    answer_trial,
    best_curve,
    cost_to_reach,
    curve_band,
    fidelity_spread,
)

optuna.logging.set_verbosity(optuna.logging.WARNING)

Z = FloatDistribution(0.0, 1.0)
X = FloatDistribution(0.0, 1.0)
T0 = datetime(2026, 1, 1)


def _add(
    study: optuna.Study,
    z: float,
    value: float | None,
    cost: float,
    minute: int,
    state: TrialState = TrialState.COMPLETE,
) -> None:
    """A finished trial that completed ``minute`` minutes after T0 (the finishing order)."""
    study.add_trial(
        FrozenTrial(
            number=0,
            state=state,
            value=value,
            datetime_start=T0,
            datetime_complete=T0 + timedelta(minutes=minute),
            params={"x": 0.5, "z": z},
            distributions={"x": X, "z": Z},
            user_attrs={"cost": cost},
            system_attrs={},
            intermediate_values={},
            trial_id=0,
        )
    )


def _study() -> optuna.Study:
    study = optuna.create_study(direction="maximize")
    _add(study, 0.0, 5.0, 100.0, 1)  # a high low-fidelity value: never the answer
    _add(study, 1.0, 0.3, 400.0, 2)
    _add(study, 0.5, None, 50.0, 3, TrialState.PRUNED)
    _add(study, 1.0, 0.2, 400.0, 4)
    _add(study, 1.0, 0.6, 400.0, 5)
    return study


def test_best_curve_counts_every_cost_but_only_values_at_z_max() -> None:
    curve = best_curve(_study())
    np.testing.assert_allclose(curve.cost, [100, 500, 550, 950, 1350])
    np.testing.assert_allclose(curve.best, [math.nan, 0.3, 0.3, 0.3, 0.6])
    assert curve.final == pytest.approx(0.6)
    np.testing.assert_allclose(
        curve.at(np.array([0, 99, 100, 600, 2000])), [math.nan, math.nan, math.nan, 0.3, 0.6]
    )


def test_best_curve_follows_the_finishing_order() -> None:
    study = optuna.create_study(direction="minimize")
    _add(study, 1.0, 3.0, 10.0, 5)  # trial 0 finished last
    _add(study, 1.0, 1.0, 10.0, 1)
    curve = best_curve(study)
    assert curve.trials == [1, 0]
    np.testing.assert_allclose(curve.best, [1.0, 1.0])  # minimize: the lowest so far


def test_answer_trial_is_the_trial_behind_the_curve_at_the_budget() -> None:
    study = _study()  # z = 1 values 0.3 (cum. cost 500), 0.2 (950), 0.6 (1350)
    assert answer_trial(study, 99.0) is None  # nothing finished within it
    assert answer_trial(study, 499.0) is None  # only the low-fidelity trial: not an answer
    for budget, number in ((500.0, 1), (1349.0, 1), (1350.0, 4), (math.inf, 4)):
        trial = answer_trial(study, budget)
        assert trial is not None and trial.number == number
        assert trial.value == best_curve(study).at(np.array([min(budget, 1e9)]))[0]
    minimize = optuna.create_study(direction="minimize")
    _add(minimize, 1.0, 3.0, 10.0, 5)  # finished last
    _add(minimize, 1.0, 1.0, 10.0, 1)
    assert answer_trial(minimize, 10.0).number == 1  # type: ignore[union-attr]
    with pytest.raises(ValueError, match="budget"):
        answer_trial(study, -1.0)


def test_curve_band_median_and_quartiles_where_enough_seeds_have_values() -> None:
    curves = [
        BestCurve(np.array([10.0, 20.0]), np.array([1.0, 2.0]), [0, 1]),
        BestCurve(np.array([10.0, 20.0]), np.array([3.0, 4.0]), [0, 1]),
        BestCurve(np.array([15.0]), np.array([5.0]), [0]),
    ]
    grid = np.array([5.0, 10.0, 15.0, 20.0])
    median, low, high = curve_band(curves, grid)
    assert math.isnan(median[0])  # no seed has a value yet
    assert median[1] == pytest.approx(2.0)  # 2 of 3 seeds: over those two
    np.testing.assert_allclose(median[2:], [3.0, 4.0])
    assert low[3] == pytest.approx(3.0) and high[3] == pytest.approx(4.5)
    strict, _, _ = curve_band(curves, grid, min_fraction=1.0)
    assert math.isnan(strict[1]) and strict[2] == pytest.approx(3.0)
    with pytest.raises(ValueError, match="min_fraction"):
        curve_band(curves, grid, min_fraction=0.0)


def test_cost_to_reach() -> None:
    curve = best_curve(_study())
    assert cost_to_reach(curve, 0.3) == pytest.approx(500)
    assert cost_to_reach(curve, 0.5) == pytest.approx(1350)
    assert cost_to_reach(curve, 0.7) == math.inf


def test_fidelity_spread_bins_the_cost() -> None:
    spread = fidelity_spread(_study())
    assert spread.labels == ["[0, 0.25)", "[0.25, 0.5)", "[0.5, 0.75)", "[0.75, 1)", "1"]
    assert spread.cost == [100.0, 0.0, 50.0, 0.0, 1200.0]
    assert spread.trials == [1, 0, 1, 0, 3]
    assert spread.low_fidelity_fraction == pytest.approx(150 / 1350)
    with pytest.raises(ValueError, match="bins"):
        fidelity_spread(_study(), bins=(0.5, 0.9))
