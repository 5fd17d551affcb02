"""Tests for optuna_cmfbo.analysis: best trial at z_max and fitted length scales."""

from __future__ import annotations

from typing import Literal

import numpy as np
import optuna
import pytest
from optuna.distributions import (
    BaseDistribution,
    CategoricalDistribution,
    FloatDistribution,
    IntDistribution,
)
from optuna.trial import TrialState, create_trial

from optuna_cmfbo.analysis import (
    LENGTHSCALE_BOUNDS,
    LengthScaleFit,
    best_trial,
    fitted_lengthscales,
    full_fidelity_trials,
    lengthscale_fits,
    predicted_best_trial,
    sensitivity_report,
)

optuna.logging.set_verbosity(optuna.logging.WARNING)

Z = FloatDistribution(0.0, 2.0)
X = FloatDistribution(0.0, 1.0)


def _add(study: optuna.Study, z: float | None, value: float, x: float = 0.5) -> None:
    params: dict[str, float] = {"x": x}
    dists: dict[str, BaseDistribution] = {"x": X}
    if z is not None:
        params["z"], dists["z"] = z, Z
    study.add_trial(create_trial(params=params, distributions=dists, value=value))


def test_best_trial_is_the_best_at_full_difficulty_not_the_best_overall() -> None:
    study = optuna.create_study(direction="maximize")
    _add(study, 0.0, 100.0)  # an easy task scores high: not the answer
    _add(study, 2.0, 3.0, x=0.1)
    _add(study, 2.0, 5.0, x=0.2)
    _add(study, 1.0, 50.0)
    study.add_trial(
        create_trial(
            params={"x": 0.3, "z": 2.0},
            distributions={"x": X, "z": Z},
            state=TrialState.FAIL,
        )
    )
    assert study.best_trial.value == 100.0
    best = best_trial(study)
    assert best.value == 5.0 and best.params["x"] == 0.2
    assert [t.value for t in full_fidelity_trials(study)] == [3.0, 5.0]


def test_best_trial_minimize_and_custom_fidelity_name() -> None:
    study = optuna.create_study(direction="minimize")
    level = IntDistribution(1, 5)
    for lvl, value in [(1, -10.0), (5, 2.0), (5, 1.0), (4, 0.0)]:
        study.add_trial(
            create_trial(params={"level": lvl}, distributions={"level": level}, value=value)
        )
    assert best_trial(study, fidelity_param="level").value == 1.0


def test_best_trial_of_a_single_fidelity_study() -> None:
    study = optuna.create_study(direction="maximize")
    _add(study, None, 1.0)
    _add(study, None, 2.0)
    assert best_trial(study).value == 2.0


def test_best_trial_ignores_infinite_values() -> None:
    study = optuna.create_study(direction="maximize")
    _add(study, 2.0, float("inf"))
    _add(study, 2.0, 1.0)
    assert best_trial(study).value == 1.0


def test_no_trial_at_full_difficulty_is_a_clear_error() -> None:
    study = optuna.create_study(direction="maximize")
    _add(study, 0.0, 1.0)
    _add(study, 1.9, 1.0)
    with pytest.raises(ValueError, match="no COMPLETE trial at full difficulty.*2 COMPLETE"):
        best_trial(study)
    with pytest.raises(ValueError, match="no COMPLETE trial"):
        best_trial(optuna.create_study())


def test_best_trial_rejects_multi_objective() -> None:
    with pytest.raises(ValueError, match="single-objective"):
        best_trial(optuna.create_study(directions=["maximize", "minimize"]))


def _sensitivity_study() -> optuna.Study:
    """f depends strongly on `fast`, weakly on `slow`, not at all on `flat` (besides noise)."""
    rng = np.random.default_rng(0)
    study = optuna.create_study(direction="maximize")
    dists: dict[str, BaseDistribution] = {
        "fast": FloatDistribution(0.0, 1.0),
        "slow": FloatDistribution(1e-3, 1e3, log=True),
        "flat": IntDistribution(0, 10),
        "act": CategoricalDistribution(["tanh", "relu"]),
        "z": FloatDistribution(0.0, 1.0),
    }
    for _ in range(40):
        fast, u_slow, flat = rng.random(), rng.random(), int(rng.integers(0, 11))
        act, z = str(rng.choice(["tanh", "relu"])), float(rng.choice([0.0, 0.5, 1.0]))
        value = np.sin(12.0 * fast) + 0.5 * u_slow**2 + 0.3 * (act == "tanh") + 0.2 * z
        params = {"fast": fast, "slow": 1e-3 * 1e6**u_slow, "flat": flat, "act": act, "z": z}
        study.add_trial(create_trial(params=params, distributions=dists, value=float(value)))
    return study


def test_fitted_lengthscales_rank_the_parameters_by_sensitivity() -> None:
    scales = fitted_lengthscales(_sensitivity_study())
    assert set(scales) == {"fast", "slow", "flat", "act", "z"}
    assert list(scales.values()) == sorted(scales.values())  # shortest (most sensitive) first
    assert next(iter(scales)) == "fast"
    assert scales["fast"] < scales["slow"] < scales["flat"]


def test_sensitivity_report_lists_parameters_in_order() -> None:
    report = sensitivity_report(_sensitivity_study())
    lines = report.splitlines()
    assert lines[0].startswith("parameter")
    scales = fitted_lengthscales(_sensitivity_study())
    names = [line.split()[0] for line in lines[2 : 2 + len(scales)]]
    assert names == list(scales)
    assert "log" in report and "one-hot" in report and "fidelity z" in report


def test_a_lengthscale_at_a_bound_reads_as_not_determined() -> None:
    fits = {fit.name: fit for fit in lengthscale_fits(_sensitivity_study())}
    # `flat` has no effect on f: its length scale runs to the upper bound of the fit range.
    assert fits["flat"].at_bound == "upper"
    assert fits["fast"].at_bound is None and fits["fast"].reading == "fitted"
    assert LengthScaleFit("p", 0.0501, *LENGTHSCALE_BOUNDS).at_bound == "lower"
    report = sensitivity_report(_sensitivity_study())
    flat_line = next(line for line in report.splitlines() if line.startswith("flat"))
    assert "not determined by the data" in flat_line
    fast_line = next(line for line in report.splitlines() if line.startswith("fast"))
    assert "not determined" not in fast_line
    assert "length scales sit at a bound" in report.splitlines()[-1]


def test_fitted_lengthscales_needs_two_observations() -> None:
    study = optuna.create_study()
    _add(study, 2.0, 1.0)
    with pytest.raises(ValueError, match="at least 2 COMPLETE trials"):
        fitted_lengthscales(study)


def test_full_fidelity_tolerance_must_be_non_negative() -> None:
    with pytest.raises(ValueError, match="tolerance"):
        full_fidelity_trials(optuna.create_study(), tolerance=-1.0)


def _curriculum_study(direction: Literal["minimize", "maximize"]) -> optuna.Study:
    """f(x, z) = 1 - 4 (x - 0.7)^2 - 0.5 z (z normalised), observed up to z = 0.5 only."""
    sign = 1.0 if direction == "maximize" else -1.0
    study = optuna.create_study(direction=direction)

    def f(x: float, z: float) -> float:
        return sign * (1.0 - 4.0 * (x - 0.7) ** 2 - 0.5 * z)

    for x in (0.0, 0.2, 0.4, 0.6, 0.7, 0.8, 1.0):
        _add(study, 0.0, f(x, 0.0), x=x)
    for x in (0.3, 0.65):
        _add(study, 0.5, f(x, 0.25), x=x)  # raw z 0.5 of [0, 2]: normalised 0.25
    _add(study, 1.0, f(0.1, 0.5), x=0.1)  # the lone trial at the highest z reached
    return study


@pytest.mark.parametrize("direction", ["maximize", "minimize"])
def test_predicted_best_trial_is_the_gps_best_x_at_z_max_not_the_top_z_trial(
    direction: Literal["minimize", "maximize"],
) -> None:
    study = _curriculum_study(direction)
    trial, predicted = predicted_best_trial(study)
    assert 0.6 <= trial.params["x"] <= 0.8  # near the optimum x = 0.7, whatever its z
    # The prediction is in objective units, with the study's sign: about 1 - 0.5 at z = 1.
    assert abs(predicted) == pytest.approx(0.5, abs=0.3)
    assert (predicted > 0) == (direction == "maximize")


def test_predicted_best_trial_needs_two_observations() -> None:
    study = optuna.create_study(direction="maximize")
    _add(study, 0.0, 1.0)
    with pytest.raises(ValueError, match="at least 2"):
        predicted_best_trial(study)
