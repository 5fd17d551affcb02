"""Tests of optuna_cmfbo.core.boca: cost model, BOCA's fidelity rule, threshold adaptation."""

from __future__ import annotations

import numpy as np
import pytest

from optuna_cmfbo.core.boca import (
    CostModel,
    ThresholdAdapter,
    boca_fidelity,
    boca_threshold,
    information_gap,
)
from optuna_cmfbo.core.gp import FidelityGP, GPHyperparameters

Z_GRID = np.array([0.0, 0.25, 0.5, 0.75])


def _cost_model() -> CostModel:
    model = CostModel()
    z = np.linspace(0, 1, 5)
    model.fit(z, 10.0 * np.exp(2.0 * z))
    return model


def _gp(X: np.ndarray, z: np.ndarray, l_z: float = 0.25) -> FidelityGP:
    y = np.sin(3 * X[:, 0]) + 0.5 * z
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.2]), l_z, 1.0, 1e-6))
    gp.fit(X, z, y, optimize=False)
    return gp


def test_cost_model_recovers_log_linear_cost() -> None:
    model = _cost_model()
    np.testing.assert_allclose(model.predict(np.array([0.0, 0.5, 1.0])), 10 * np.exp([0, 1, 2]))
    assert model.log_slope == pytest.approx(2.0)
    assert model.n_observations == 5


def test_cost_model_is_monotone_and_constant_before_two_fidelities() -> None:
    model = CostModel()
    assert float(model.predict(0.3)) == 1.0
    model.fit(np.array([0.5]), np.array([7.0]))
    assert float(model.predict(0.0)) == pytest.approx(7.0)
    assert float(model.predict(1.0)) == pytest.approx(7.0)
    model.fit(np.array([0.0, 1.0]), np.array([9.0, 3.0]))  # cheaper at high z: slope clipped
    assert float(model.predict(0.0)) <= float(model.predict(1.0))
    with_prior = CostModel(prior_log_slope=1.0)
    with_prior.fit(np.array([1.0, 1.0]), np.array([5.0, 5.0]))
    assert float(with_prior.predict(1.0)) == pytest.approx(5.0)
    assert float(with_prior.predict(0.0)) == pytest.approx(5.0 / np.e)


def test_cost_model_rejects_bad_costs() -> None:
    with pytest.raises(ValueError, match="cost"):
        CostModel().fit(np.array([0.0, 1.0]), np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        CostModel().fit(np.array([0.0, 1.0]), np.array([1.0]))


def test_information_gap() -> None:
    xi = information_gap(np.array([1.0, 0.75, 0.0]), 0.25)
    assert xi[0] == pytest.approx(0.0)
    assert xi[1] == pytest.approx(np.sqrt(1 - np.exp(-1.0)))  # k = exp(-0.5), k^2 = exp(-1)
    assert xi[1] < xi[2] <= 1.0


def test_threshold_formula() -> None:
    model = _cost_model()
    gamma = boca_threshold(
        np.array([0.5]), cost_model=model, lengthscale_z=0.25, kappa0=4.0, coefficient=3.0
    )
    expected = 3.0 * 2.0 * information_gap(np.array([0.5]), 0.25) * np.sqrt(np.exp(-1.0))
    np.testing.assert_allclose(gamma, expected)


def test_unknown_region_goes_to_cheapest_fidelity() -> None:
    gp = _gp(np.array([[0.9], [0.95]]), np.array([1.0, 1.0]))
    z = boca_fidelity(gp, np.array([0.1]), cost_model=_cost_model(), z_grid=Z_GRID, kappa0=1e-4)
    assert z == 0.0


def test_cheapest_fidelity_with_std_above_threshold() -> None:
    # Dense data at z = 0 and 0.25 near x = 0.5: tiny std there, large std from z = 0.5 on.
    X = np.linspace(0.3, 0.7, 9)[:, None]
    gp = _gp(np.vstack([X, X]), np.repeat([0.0, 0.25], 9))
    x = np.array([0.5])
    model = _cost_model()
    kappa0 = 0.05**2
    sigma = gp.predict(np.repeat(x[None], 4, axis=0), Z_GRID)[1]
    gamma = boca_threshold(Z_GRID, cost_model=model, lengthscale_z=0.25, kappa0=kappa0)
    assert sigma[0] < gamma[0] and sigma[1] < gamma[1]  # preconditions of the hand-made case
    assert sigma[2] > gamma[2] and sigma[3] > gamma[3]
    z = boca_fidelity(gp, x, cost_model=model, z_grid=Z_GRID, kappa0=kappa0)
    assert z == 0.5


def test_high_threshold_or_flat_cost_gives_z_max() -> None:
    gp = _gp(np.array([[0.9]]), np.array([1.0]))
    model = _cost_model()
    x = np.array([0.1])
    assert boca_fidelity(gp, x, cost_model=model, z_grid=Z_GRID, kappa0=1e6) == 1.0
    assert (
        boca_fidelity(gp, x, cost_model=model, z_grid=Z_GRID, kappa0=1e-4, coefficient=1e5) == 1.0
    )
    assert boca_fidelity(gp, x, cost_model=CostModel(), z_grid=Z_GRID, kappa0=1e-4) == 1.0


def test_boca_fidelity_validates_arguments() -> None:
    gp = _gp(np.array([[0.9]]), np.array([1.0]))
    with pytest.raises(ValueError, match="kappa0"):
        boca_fidelity(gp, np.array([0.1]), cost_model=_cost_model(), z_grid=Z_GRID, kappa0=-1.0)


def test_threshold_adapter_follows_dragonfly_rule() -> None:
    adapter = ThresholdAdapter(initial=1.0, window=4)
    adapter.update(False)  # fraction 0/4 <= 0.25: coefficient up
    assert adapter.coefficient == pytest.approx(1.1)
    adapter.update(True)  # 1/4 <= 0.25: up again
    assert adapter.coefficient == pytest.approx(1.21)
    adapter.update(False)  # still 1/4
    adapter.update(True)  # 2/4 >= 0.5: down
    assert adapter.coefficient == pytest.approx(1.331 / 1.1)
    for _ in range(4):
        adapter.update(True)  # all at z_max: keeps going down
    assert adapter.coefficient < 1.0
    assert adapter.fraction_at_z_max == 1.0


def test_threshold_adapter_holds_inside_target_band() -> None:
    adapter = ThresholdAdapter(initial=2.0, window=3, low=0.25, high=0.7)
    for chose in (True, False, False, True, False):  # always 1/3 of the window at z_max
        adapter.update(chose)
        assert adapter.coefficient == 2.0
    with pytest.raises(ValueError, match="window"):
        ThresholdAdapter(window=0)
