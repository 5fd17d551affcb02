"""Tests of optuna_cmfbo.core.likelihood: the likelihood of the fidelity-dependent GP."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import approx_fprime

from optuna_cmfbo.core.gp import FidelityGP, GPHyperparameters
from optuna_cmfbo.core.likelihood import Layout, negative_log_likelihood


@pytest.mark.parametrize(
    "layout",
    [Layout(3, True, True), Layout(3, True, False, priors=True), Layout(3, False, True)],
)
def test_gradient_matches_finite_differences(layout: Layout) -> None:
    rng = np.random.default_rng(0)
    X, z, y = rng.random((25, 3)), rng.random(25), rng.standard_normal(25)
    theta = rng.normal(0.0, 0.3, layout.size)
    if layout.slope:
        theta[6] = 0.7
    if layout.noise_slope:
        theta[-1] = 0.2
    value, grad = negative_log_likelihood(theta, X, z, y, layout)
    numeric = approx_fprime(theta, lambda t: negative_log_likelihood(t, X, z, y, layout)[0], 1e-6)
    np.testing.assert_allclose(grad, numeric, rtol=1e-4, atol=1e-4)
    assert np.isfinite(value)


def test_value_is_the_gp_log_marginal_likelihood() -> None:
    rng = np.random.default_rng(1)
    X, z, y = rng.random((12, 2)), rng.random(12), rng.standard_normal(12)
    hp = GPHyperparameters(np.array([0.3, 0.5]), 0.6, 1.2, 0.05, 0.8, 0.3)
    gp = FidelityGP(2)
    gp.set_hyperparameters(hp)
    gp.fit(X, z, y, optimize=False)
    layout = Layout(2, True, True)
    theta = layout.pack(hp.lengthscales_x, 0.6, 1.2, 0.05, 0.8, 0.3)
    y_s = (y - y.mean()) / y.std()
    value, _ = negative_log_likelihood(theta, X, z, y_s, layout)
    assert -value == pytest.approx(gp.log_marginal_likelihood(), rel=1e-9)
    assert layout.unpack(theta)[4:] == pytest.approx((0.8, 0.3))
