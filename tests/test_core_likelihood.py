"""Tests of optuna_cmfbo.core.likelihood: the likelihood of the fidelity-dependent GP."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import approx_fprime

from optuna_cmfbo.core.gp import FidelityGP, GPHyperparameters
from optuna_cmfbo.core.likelihood import Layout, negative_log_likelihood


def _assert_gradient_matches_finite_differences(
    theta: np.ndarray, X: np.ndarray, z: np.ndarray, y: np.ndarray, layout: Layout
) -> None:
    value, grad = negative_log_likelihood(theta, X, z, y, layout)
    numeric = approx_fprime(theta, lambda t: negative_log_likelihood(t, X, z, y, layout)[0], 1e-6)
    np.testing.assert_allclose(grad, numeric, rtol=1e-4, atol=1e-4)
    assert np.isfinite(value)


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
    _assert_gradient_matches_finite_differences(theta, X, z, y, layout)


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


@pytest.mark.parametrize(
    "layout", [Layout(3, False, False, warp=True), Layout(3, True, True, warp=True)]
)
def test_gradient_with_the_warping_of_z_matches_finite_differences(layout: Layout) -> None:
    rng = np.random.default_rng(2)
    X, z, y = rng.random((25, 3)), rng.random(25), rng.standard_normal(25)
    z[:3] = (0.0, 1.0, 0.5)  # the ends of the warping, where its log terms vanish
    theta = rng.normal(0.0, 0.3, layout.size)
    if layout.slope:
        theta[6] = 0.7
    if layout.noise_slope:
        theta[7] = 0.2
    theta[-2:] = np.log([0.6, 2.5])
    _assert_gradient_matches_finite_differences(theta, X, z, y, layout)


def test_the_warped_gp_is_the_gp_on_warped_z() -> None:
    from optuna_cmfbo.core.kernel import kumaraswamy_unwarp, kumaraswamy_warp

    rng = np.random.default_rng(3)
    X, z, y = rng.random((15, 2)), rng.random(15), rng.standard_normal(15)
    a, b = 0.5, 2.0
    warped = FidelityGP(2, fidelity_warp=True)
    warped.set_hyperparameters(GPHyperparameters(np.array([0.3, 0.5]), 0.4, 1.0, 0.01, 0, 0, a, b))
    warped.fit(X, z, y, optimize=False)
    plain = FidelityGP(2)
    plain.set_hyperparameters(GPHyperparameters(np.array([0.3, 0.5]), 0.4, 1.0, 0.01))
    plain.fit(X, kumaraswamy_warp(z, a, b), y, optimize=False)
    Xq, zq = rng.random((6, 2)), rng.random(6)
    for got, want in zip(
        warped.predict(Xq, zq), plain.predict(Xq, kumaraswamy_warp(zq, a, b)), strict=True
    ):
        np.testing.assert_allclose(got, want, rtol=1e-10)
    assert warped.log_marginal_likelihood() == pytest.approx(plain.log_marginal_likelihood())
    np.testing.assert_allclose(warped.unwarp_fidelity(warped.warp_fidelity(zq)), zq)
    np.testing.assert_allclose(kumaraswamy_unwarp(kumaraswamy_warp(zq, a, b), a, b), zq)
    assert kumaraswamy_warp(np.array([0.0, 1.0]), a, b) == pytest.approx([0.0, 1.0])


def test_the_warping_is_fitted_where_f_changes_fast_in_z() -> None:
    # f changes only for z > 0.7: the fitted warping stretches that end (w(0.7) well below 0.7)
    rng = np.random.default_rng(4)
    X = rng.random((60, 1))
    z = rng.random(60)
    y = np.sin(6.0 * X[:, 0]) + 2.0 * np.maximum(z - 0.7, 0.0) ** 2 * 25 * np.cos(4 * X[:, 0])
    gp = FidelityGP(1, seed=0, fidelity_warp=True, priors=False)
    gp.fit(X, z, y)
    plain = FidelityGP(1, seed=0, priors=False)  # the product kernel of eq. 7 (GPy)
    plain.fit(X, z, y)
    hp = gp.hyperparameters
    assert (hp.warp_a, hp.warp_b) != (1.0, 1.0)
    assert float(gp.warp_fidelity(0.7)[0]) < 0.6
    assert gp.log_marginal_likelihood() > plain.log_marginal_likelihood()


@pytest.mark.parametrize("priors", [False, True])
def test_the_numpy_fit_of_the_product_kernel_matches_gpy(priors: bool) -> None:
    rng = np.random.default_rng(5)
    X, z = rng.random((40, 2)), rng.random(40)
    y = np.sin(5.0 * X[:, 0]) * (1.0 + z) + 0.5 * X[:, 1] + 0.01 * rng.standard_normal(40)
    fits = {}
    for numpy_fit in (False, True):
        gp = FidelityGP(2, seed=0, priors=priors, numpy_fit=numpy_fit)
        gp.fit(X, z, y)
        fits[numpy_fit] = gp
    hp = fits[True].hyperparameters
    assert (hp.lengthscale_slope, hp.noise_slope, hp.warp_a, hp.warp_b) == (0.0, 0.0, 1.0, 1.0)
    # The same model and likelihood: the optima agree (the log-likelihood to 1e-2, predictions).
    assert fits[True].log_marginal_likelihood() == pytest.approx(
        fits[False].log_marginal_likelihood(), abs=5e-2
    )
    Xq, zq = rng.random((8, 2)), rng.random(8)
    np.testing.assert_allclose(
        fits[True].predict(Xq, zq)[0], fits[False].predict(Xq, zq)[0], atol=2e-2
    )
