"""Tests of optuna_cmfbo.core.likelihood: the likelihood of the fidelity-dependent GP."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import approx_fprime

from optuna_cmfbo.core.gp import FidelityGP, GPHyperparameters
from optuna_cmfbo.core.likelihood import (
    Layout,
    amplitude_weight,
    component_phi,
    component_weight,
    negative_log_likelihood,
)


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


@pytest.mark.parametrize(
    "layout",
    [
        Layout(3, False, False, component=True),
        Layout(3, False, True, priors=True, component=True),
    ],
)
def test_gradient_with_the_z_weighted_component_matches_finite_differences(
    layout: Layout,
) -> None:
    rng = np.random.default_rng(4)
    X, z, y = rng.random((25, 3)), rng.random(25), rng.standard_normal(25)
    z[:3] = (0.0, 1.0, 0.5)  # phi(0) = 0, where the log of the power's gradient vanishes
    theta = rng.normal(0.0, 0.3, layout.size)
    if layout.noise_slope:
        theta[6] = 0.2
    theta[-1] = np.log(1.7)  # the power p
    _assert_gradient_matches_finite_differences(theta, X, z, y, layout)


def _brute_force_kernel(
    X1: np.ndarray, z1: np.ndarray, X2: np.ndarray, z2: np.ndarray, hp: GPHyperparameters
) -> np.ndarray:
    """The component kernel written out pair by pair."""
    assert hp.component_lengthscales is not None
    K = np.empty((len(X1), len(X2)))
    for i in range(len(X1)):
        for j in range(len(X2)):
            d0 = np.sum(((X1[i] - X2[j]) / hp.lengthscales_x) ** 2)
            d1 = np.sum(((X1[i] - X2[j]) / hp.component_lengthscales) ** 2)
            kz = np.exp(-0.5 * (z1[i] - z2[j]) ** 2 / hp.lengthscale_z**2)
            weight = (z1[i] * z2[j]) ** hp.component_power
            K[i, j] = (
                hp.variance * np.exp(-0.5 * d0) * kz
                + hp.component_variance * np.exp(-0.5 * d1) * weight
            )
    return K


COMPONENT_HP = GPHyperparameters(
    np.array([2.0, 0.4]),
    0.7,
    1.2,
    0.01,
    component_lengthscales=np.array([0.3, 3.0]),
    component_variance=0.6,
    component_power=2.0,
)


def test_the_component_gp_is_the_gp_of_its_kernel() -> None:
    rng = np.random.default_rng(5)
    X, z, y = rng.random((14, 2)), rng.random(14), rng.standard_normal(14)
    gp = FidelityGP(2, fidelity_component=True)
    gp.set_hyperparameters(COMPONENT_HP)
    gp.fit(X, z, y, optimize=False)
    y_s = (y - y.mean()) / y.std()
    K = _brute_force_kernel(X, z, X, z, COMPONENT_HP) + 0.01 * np.eye(14)
    sign, logdet = np.linalg.slogdet(K)
    expected = -0.5 * y_s @ np.linalg.solve(K, y_s) - 0.5 * logdet - 7.0 * np.log(2 * np.pi)
    assert sign > 0
    assert gp.log_marginal_likelihood() == pytest.approx(expected, rel=1e-9)
    layout = Layout(2, False, False, component=True)
    theta = layout.pack(
        COMPONENT_HP.lengthscales_x,
        0.7,
        1.2,
        0.01,
        0.0,
        0.0,
        component=(np.array([0.3, 3.0]), 0.6, 2.0),
    )
    power_prior = 0.5 * np.log(2.0) ** 2 / 0.75  # log p ~ N(0, 0.75), always on
    value = negative_log_likelihood(theta, X, z, y_s, layout)[0]
    assert -value == pytest.approx(expected - power_prior)
    Xq, zq = rng.random((5, 2)), rng.random(5)
    Kq = _brute_force_kernel(X, z, Xq, zq, COMPONENT_HP)
    mean_s = Kq.T @ np.linalg.solve(K, y_s)
    prior = 1.2 + 0.6 * zq**4
    var_s = prior - np.einsum("ij,ij->j", Kq, np.linalg.solve(K, Kq))
    mean, std = gp.predict(Xq, zq)
    np.testing.assert_allclose(mean, y.mean() + y.std() * mean_s, rtol=1e-8)
    np.testing.assert_allclose(std, y.std() * np.sqrt(var_s), rtol=1e-7)
    # the covariance of one x at two fidelities, and the normalised correlation
    cov = gp.posterior_covariance(Xq, zq, 1.0)
    K1 = _brute_force_kernel(X, z, Xq, np.ones(5), COMPONENT_HP)
    prior_cross = np.diag(_brute_force_kernel(Xq, zq, Xq, np.ones(5), COMPONENT_HP))
    expected_cov = prior_cross - np.einsum("ij,ij->j", Kq, np.linalg.solve(K, K1))
    np.testing.assert_allclose(cov, y.std() ** 2 * expected_cov, rtol=1e-7, atol=1e-12)
    corr = gp.correlation(Xq, zq, Xq[:2], np.ones(2))
    Kc = _brute_force_kernel(Xq, zq, Xq[:2], np.ones(2), COMPONENT_HP)
    np.testing.assert_allclose(corr, Kc / np.sqrt(np.outer(prior, [1.8, 1.8])), rtol=1e-9)


def _assert_posterior_gradients_match(gp: FidelityGP, z_mean: float, seed: int) -> None:
    """gp.mean_and_std's x gradients (mean at z_mean, std at z_max) against central
    differences at four random queries."""
    Xq = np.random.default_rng(seed).random((4, gp.dim_x))
    _, _, dmean, dstd = gp.mean_and_std(Xq, z_mean, 1.0, with_grad=True)
    assert dmean is not None and dstd is not None
    h = 1e-6
    for j in range(gp.dim_x):
        step = np.zeros(gp.dim_x)
        step[j] = h
        up = gp.mean_and_std(Xq + step, z_mean, 1.0)
        down = gp.mean_and_std(Xq - step, z_mean, 1.0)
        np.testing.assert_allclose(dmean[:, j], (up[0] - down[0]) / (2 * h), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(dstd[:, j], (up[1] - down[1]) / (2 * h), rtol=1e-5, atol=1e-7)


def test_the_component_gp_gradients_match_finite_differences() -> None:
    rng = np.random.default_rng(6)
    X, z, y = rng.random((14, 2)), rng.random(14), rng.standard_normal(14)
    gp = FidelityGP(2, fidelity_component=True)
    gp.set_hyperparameters(COMPONENT_HP)
    gp.fit(X, z, y, optimize=False)
    _assert_posterior_gradients_match(gp, 0.6, 6)


def test_component_phi_is_the_weight_of_component_weight_with_z_clipped() -> None:
    z = np.array([-0.5, 0.0, 0.25, 0.9, 1.0, 1.5])
    phi = component_phi(z, 2.5)
    np.testing.assert_array_equal(phi, component_weight(z, 2.5)[0])
    np.testing.assert_allclose(phi, [0.0, 0.0, 0.25**2.5, 0.9**2.5, 1.0, 1.0])


def test_a_fit_with_the_component_finds_the_parameter_that_matters_only_near_z_max() -> None:
    # f = a(x_0) (1 - z^2 + z^2 b(x_1)): x_1 matters only near z_max (race function `partial`)
    rng = np.random.default_rng(7)
    z = np.concatenate([rng.uniform(0.0, 0.3, 50), np.ones(15)])
    X = rng.random((65, 2))
    a = np.exp(-((X[:, 0] - 0.4) ** 2) / (2 * 0.15**2))
    b = np.exp(-((X[:, 1] - 0.7) ** 2) / (2 * 0.12**2))
    y = a * (1.0 - z**2 + z**2 * b)
    gp = FidelityGP(2, fidelity_component=True, seed=0)
    gp.fit(X, z, y)
    hp = gp.hyperparameters
    assert hp.component_lengthscales is not None
    assert hp.component_lengthscales[1] < 0.5  # x_1 matters to the component
    assert hp.lengthscales_x[1] > 2 * hp.component_lengthscales[1]
    assert hp.component_variance > 0.05
    plain = FidelityGP(2, numpy_fit=True, seed=0)
    plain.fit(X, z, y)
    assert gp.log_marginal_likelihood() > plain.log_marginal_likelihood()


def test_the_component_cannot_be_combined_with_fidelity_lengthscales() -> None:
    with pytest.raises(ValueError, match="fidelity_component"):
        FidelityGP(2, fidelity_component=True, fidelity_lengthscales=True)


def test_the_likelihoods_own_solves_and_distances_equal_scipys_and_the_kernels() -> None:
    # core.likelihood's check-free helpers: the same values as scipy's cho_solve and
    # core.kernel.scaled_sqdist, bit for bit
    from scipy.linalg import cho_solve

    from optuna_cmfbo.core.kernel import scaled_sqdist
    from optuna_cmfbo.core.likelihood import _cho_solve, _sqdist

    rng = np.random.default_rng(8)
    X = rng.random((40, 5))
    ls = rng.uniform(0.1, 2.0, 5)
    np.testing.assert_array_equal(_sqdist(X, ls), scaled_sqdist(X, X, ls))
    K = np.exp(-0.5 * scaled_sqdist(X, X, ls)) + 0.1 * np.eye(40)
    L = np.linalg.cholesky(K)
    for B in (rng.random(40), np.eye(40)):
        np.testing.assert_array_equal(_cho_solve(L, B), cho_solve((L, True), B))


def test_precomputed_fidelity_pairs_give_the_same_likelihood() -> None:
    # a fit computes the (z_i - z_j)^2 of its data once (fidelity_pairs) for every evaluation:
    # the same value and gradient as computing them in each call, bit for bit
    from optuna_cmfbo.core.likelihood import fidelity_pairs

    rng = np.random.default_rng(9)
    X, z, y = rng.random((30, 2)), rng.random(30), rng.standard_normal(30)
    for layout in (
        Layout(2, False, False),
        Layout(2, True, True),
        Layout(2, False, True, component=True),
    ):
        theta = rng.normal(0.0, 0.3, layout.size)
        alone = negative_log_likelihood(theta, X, z, y, layout)
        shared = negative_log_likelihood(theta, X, z, y, layout, fidelity_pairs(z))
        assert alone[0] == shared[0]
        np.testing.assert_array_equal(alone[1], shared[1])


def test_factor_and_solve_gives_the_solve_log_determinant_and_inverse_or_none() -> None:
    from optuna_cmfbo.core.likelihood import _factor_and_solve

    rng = np.random.default_rng(10)
    A = rng.random((50, 50))
    K = A @ A.T + 5.0 * np.eye(50)
    y = rng.standard_normal(50)
    result = _factor_and_solve(K.copy(), y)
    assert result is not None
    alpha, log_det_half, K_inv = result
    np.testing.assert_allclose(alpha, np.linalg.solve(K, y), rtol=1e-9)
    assert log_det_half == pytest.approx(0.5 * np.linalg.slogdet(K)[1], rel=1e-12)
    np.testing.assert_allclose(K_inv, np.linalg.inv(K), rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(K_inv, K_inv.T)
    not_pd = K.copy()
    not_pd[7, 7] = -1.0
    assert _factor_and_solve(not_pd, y) is None


@pytest.mark.parametrize(
    "layout",
    [
        Layout(3, False, False, amplitude=True),
        Layout(3, False, True, priors=True, component=True, amplitude=True),
    ],
)
def test_gradient_with_the_amplitude_matches_finite_differences(layout: Layout) -> None:
    rng = np.random.default_rng(8)
    X, z, y = rng.random((25, 3)), rng.random(25), rng.standard_normal(25)
    z[:3] = (0.0, 1.0, 0.5)
    theta = rng.normal(0.0, 0.3, layout.size)
    theta[layout.amplitude_index] = 1.3
    _assert_gradient_matches_finite_differences(theta, X, z, y, layout)
    assert layout.unpack_amplitude(theta) == 1.3
    assert Layout(3, False, False).unpack_amplitude(theta) == 0.0


def test_amplitude_weight_is_one_at_z_max_and_shrinks_towards_z_min() -> None:
    z = np.array([-0.5, 0.0, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(amplitude_weight(z, 2.0), np.exp(-2.0 * np.array([1, 1, 0.5, 0, 0])))
    np.testing.assert_array_equal(amplitude_weight(z, 0.0), np.ones(5))


AMPLITUDE_HP = dataclasses.replace(  # the component's, shorter in x_0, with g(z) = exp(-1.5 u)
    COMPONENT_HP, lengthscales_x=np.array([0.5, 0.4]), amplitude_slope=1.5
)


def _brute_force_amplitude_kernel(
    X1: np.ndarray, z1: np.ndarray, X2: np.ndarray, z2: np.ndarray
) -> np.ndarray:
    """AMPLITUDE_HP's kernel: the component kernel written out, g(z) g(z') on its product term
    (the same kernel without the component)."""
    product = _brute_force_kernel(
        X1, z1, X2, z2, dataclasses.replace(AMPLITUDE_HP, component_variance=0.0)
    )
    component = _brute_force_kernel(X1, z1, X2, z2, AMPLITUDE_HP) - product
    g = np.outer(np.exp(-1.5 * (1.0 - z1)), np.exp(-1.5 * (1.0 - z2)))
    return product * g + component


def test_the_amplitude_gp_is_the_gp_of_its_kernel() -> None:
    rng = np.random.default_rng(9)
    X, z, y = rng.random((14, 2)), rng.random(14), rng.standard_normal(14)
    gp = FidelityGP(2, fidelity_component=True, fidelity_amplitude=True)
    gp.set_hyperparameters(AMPLITUDE_HP)
    gp.fit(X, z, y, optimize=False)
    y_s = (y - y.mean()) / y.std()
    K = _brute_force_amplitude_kernel(X, z, X, z) + 0.01 * np.eye(14)
    sign, logdet = np.linalg.slogdet(K)
    expected = -0.5 * y_s @ np.linalg.solve(K, y_s) - 0.5 * logdet - 7.0 * np.log(2 * np.pi)
    assert sign > 0
    assert gp.log_marginal_likelihood() == pytest.approx(expected, rel=1e-9)
    layout = Layout(2, False, False, component=True, amplitude=True)
    theta = layout.pack(
        AMPLITUDE_HP.lengthscales_x,
        0.7,
        1.2,
        0.01,
        0.0,
        0.0,
        component=(np.array([0.3, 3.0]), 0.6, 2.0),
        amplitude=1.5,
    )
    power_prior = 0.5 * np.log(2.0) ** 2 / 0.75
    value = negative_log_likelihood(theta, X, z, y_s, layout)[0]
    assert -value == pytest.approx(expected - power_prior)
    Xq, zq = rng.random((5, 2)), rng.random(5)
    for queries in (zq, np.full(5, 0.3)):  # several fidelities, and one for every query
        Kq = _brute_force_amplitude_kernel(X, z, Xq, queries)
        mean_s = Kq.T @ np.linalg.solve(K, y_s)
        prior = 1.2 * np.exp(-3.0 * (1.0 - queries)) + 0.6 * queries**4
        var_s = prior - np.einsum("ij,ij->j", Kq, np.linalg.solve(K, Kq))
        for z_arg in (queries, float(queries[0])) if np.all(queries == queries[0]) else (queries,):
            mean, std = gp.predict(Xq, z_arg)
            np.testing.assert_allclose(mean, y.mean() + y.std() * mean_s, rtol=1e-8)
            np.testing.assert_allclose(std, y.std() * np.sqrt(var_s), rtol=1e-7)
    assert gp.prior_std(0.0) == pytest.approx(y.std() * np.sqrt(1.2 * np.exp(-3.0)))
    cov = gp.posterior_covariance(Xq, zq, 1.0)
    K1 = _brute_force_amplitude_kernel(X, z, Xq, np.ones(5))
    Kq = _brute_force_amplitude_kernel(X, z, Xq, zq)  # the loop's last Kq was at 0.3
    prior_cross = np.diag(_brute_force_amplitude_kernel(Xq, zq, Xq, np.ones(5)))
    expected_cov = prior_cross - np.einsum("ij,ij->j", Kq, np.linalg.solve(K, K1))
    np.testing.assert_allclose(cov, y.std() ** 2 * expected_cov, rtol=1e-7, atol=1e-12)
    corr = gp.correlation(Xq, zq, Xq[:2], np.ones(2))
    Kc = _brute_force_amplitude_kernel(Xq, zq, Xq[:2], np.ones(2))
    prior = 1.2 * np.exp(-3.0 * (1.0 - zq)) + 0.6 * zq**4
    np.testing.assert_allclose(corr, Kc / np.sqrt(np.outer(prior, [1.8, 1.8])), rtol=1e-9)


def test_the_amplitude_gp_gradients_match_finite_differences() -> None:
    rng = np.random.default_rng(10)
    X, z, y = rng.random((14, 2)), rng.random(14), rng.standard_normal(14)
    gp = FidelityGP(2, fidelity_component=True, fidelity_amplitude=True)
    gp.set_hyperparameters(AMPLITUDE_HP)
    gp.fit(X, z, y, optimize=False)
    _assert_posterior_gradients_match(gp, 0.2, 10)


def test_a_fit_with_the_amplitude_finds_low_fidelities_compressed() -> None:
    # f(x, z) = g(z) h(x): the same bump at every z, its scale exp(-2 (1 - z))
    rng = np.random.default_rng(11)
    z = np.concatenate([rng.uniform(0.0, 0.3, 40), np.ones(10)])
    X = rng.random((50, 2))
    h = np.exp(-np.sum((X - 0.6) ** 2, axis=1) / (2 * 0.2**2))
    y = np.exp(-2.0 * (1.0 - z)) * h
    gp = FidelityGP(2, fidelity_amplitude=True, seed=0)
    gp.fit(X, z, y)
    assert 1.0 < gp.hyperparameters.amplitude_slope <= 3.0
    plain = FidelityGP(2, numpy_fit=True, seed=0)
    plain.fit(X, z, y)
    assert gp.log_marginal_likelihood() > plain.log_marginal_likelihood()
    # a small difference at z = 0 predicts a large one at z_max
    Xq = np.array([[0.6, 0.6], [0.3, 0.3]])
    mean, _ = gp.predict(Xq, 1.0)
    assert mean[0] - mean[1] > 0.5
