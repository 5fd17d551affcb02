"""Tests of optuna_cmfbo.core.gp: posterior against closed forms, gradients, GPy fitting."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from optuna_cmfbo.core.gp import FidelityGP, GPHyperparameters, limit_blas_threads
from optuna_cmfbo.core.kernel import product_kernel

HP = GPHyperparameters(np.array([0.3, 0.6]), 0.4, 1.5, 0.01)


def _fixed_gp(
    X: np.ndarray, z: np.ndarray, y: np.ndarray, hp: GPHyperparameters = HP
) -> FidelityGP:
    gp = FidelityGP(X.shape[1], seed=0)
    gp.set_hyperparameters(hp)
    gp.fit(X, z, y, optimize=False)
    return gp


def _closed_form(
    X: np.ndarray,
    z: np.ndarray,
    y: np.ndarray,
    Xq: np.ndarray,
    zq: np.ndarray,
    hp: GPHyperparameters,
) -> tuple[np.ndarray, np.ndarray]:
    """The GP posterior of paper 3.1 with the explicit inverse, on standardised y, mapped back."""
    y_mean, y_scale = y.mean(), y.std()
    y_s = (y - y_mean) / y_scale
    K = product_kernel(X, z, X, z, hp.lengthscales_x, hp.lengthscale_z, hp.variance)
    K_inv = np.linalg.inv(K + hp.noise * np.eye(len(y)))
    k_star = product_kernel(X, z, Xq, zq, hp.lengthscales_x, hp.lengthscale_z, hp.variance)
    mean = y_mean + y_scale * (k_star.T @ K_inv @ y_s)
    var = hp.variance - np.einsum("im,ij,jm->m", k_star, K_inv, k_star)
    return mean, y_scale * np.sqrt(var)


def test_one_point_posterior_by_hand() -> None:
    # One observation: y_s = 0, so mean = y everywhere; var = s2 - k^2 / (s2 + noise).
    gp = FidelityGP(1, has_fidelity=False)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.5]), np.inf, 1.0, 0.25))
    gp.fit(np.array([[0.2]]), None, np.array([3.0]), optimize=False)
    mean, std = gp.predict(np.array([[0.2], [0.7]]), None)
    np.testing.assert_allclose(mean, [3.0, 3.0])
    k_far = np.exp(-0.5 * (0.5 / 0.5) ** 2)
    expected_std = np.sqrt([1.0 - 1.0 / 1.25, 1.0 - k_far**2 / 1.25])  # y_scale = 1 for n = 1
    np.testing.assert_allclose(std, expected_std)


def test_three_point_posterior_matches_closed_form() -> None:
    X = np.array([[0.1, 0.2], [0.5, 0.9], [0.8, 0.4]])
    z = np.array([0.0, 0.5, 1.0])
    y = np.array([1.0, -2.0, 4.0])
    gp = _fixed_gp(X, z, y)
    rng = np.random.default_rng(0)
    Xq, zq = rng.random((7, 2)), rng.random(7)
    mean, std = gp.predict(Xq, zq)
    mean_cf, std_cf = _closed_form(X, z, y, Xq, zq, HP)
    np.testing.assert_allclose(mean, mean_cf, rtol=1e-8)
    np.testing.assert_allclose(std, std_cf, rtol=1e-7)
    assert gp.y_range == pytest.approx(6.0)
    assert gp.n_observations == 3


def test_mean_and_std_at_different_fidelities() -> None:
    X = np.array([[0.1, 0.2], [0.5, 0.9], [0.8, 0.4]])
    z = np.array([0.0, 0.0, 0.2])
    y = np.array([1.0, -2.0, 4.0])
    gp = _fixed_gp(X, z, y)
    Xq = np.array([[0.3, 0.3], [0.6, 0.7]])
    mean, std, _, _ = gp.mean_and_std(Xq, 0.0, 1.0)
    np.testing.assert_allclose(mean, gp.predict(Xq, 0.0)[0])
    np.testing.assert_allclose(std, gp.predict(Xq, 1.0)[1])
    # Data at low z say little about z = 1: the std there is larger.
    assert np.all(gp.predict(Xq, 1.0)[1] > gp.predict(Xq, 0.0)[1])


@pytest.mark.parametrize(("z_mean", "z_std"), [(0.3, 0.3), (0.0, 1.0)])
def test_gradients_match_finite_differences(z_mean: float, z_std: float) -> None:
    rng = np.random.default_rng(1)
    X, z, y = rng.random((6, 2)), rng.random(6), rng.standard_normal(6)
    gp = _fixed_gp(X, z, y)
    Xq = rng.random((4, 2))
    _, _, dmean, dstd = gp.mean_and_std(Xq, z_mean, z_std, with_grad=True)
    assert dmean is not None and dstd is not None
    h = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        mp, sp, _, _ = gp.mean_and_std(Xq + e, z_mean, z_std)
        mm, sm, _, _ = gp.mean_and_std(Xq - e, z_mean, z_std)
        np.testing.assert_allclose(dmean[:, j], (mp - mm) / (2 * h), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(dstd[:, j], (sp - sm) / (2 * h), rtol=1e-5, atol=1e-7)


def test_predict_with_grad_consistent_with_predict() -> None:
    rng = np.random.default_rng(2)
    X, z, y = rng.random((5, 2)), rng.random(5), rng.standard_normal(5)
    gp = _fixed_gp(X, z, y)
    Xq, zq = rng.random((3, 2)), rng.random(3)
    mean, std, dmean, dstd = gp.predict_with_grad(Xq, zq)
    np.testing.assert_allclose(mean, gp.predict(Xq, zq)[0])
    np.testing.assert_allclose(std, gp.predict(Xq, zq)[1])
    assert dmean.shape == dstd.shape == (3, 2)


def _smooth_data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # Depends strongly on x0, not at all on x1; mildly on z.
    rng = np.random.default_rng(seed)
    X, z = rng.random((n, 2)), rng.random(n)
    y = 10.0 * np.sin(4.0 * X[:, 0]) + 2.0 * z + 0.05 * rng.standard_normal(n)
    return X, z, y


def test_fit_learns_relevance_and_matches_gpy_prediction() -> None:
    X, z, y = _smooth_data(30, 0)
    gp = FidelityGP(2, seed=0, min_noise=1e-4)
    gp.fit(X, z, y)
    hp = gp.hyperparameters
    assert hp.lengthscales_x[0] < hp.lengthscales_x[1]
    assert hp.noise >= 1e-4
    assert np.all((hp.lengthscales_x >= 0.05) & (hp.lengthscales_x <= 20.0))
    # The numpy posterior equals GPy's, mapped back to objective units.
    assert gp._model is not None
    Xq, zq = np.random.default_rng(1).random((5, 2)), np.linspace(0, 1, 5)
    mean, std = gp.predict(Xq, zq)
    gm, gv = gp._model.predict_noiseless(np.column_stack([Xq, zq]))
    np.testing.assert_allclose(mean, gp.y_mean + gp.y_scale * gm[:, 0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(std, gp.y_scale * np.sqrt(gv[:, 0]), rtol=1e-4, atol=1e-6)
    # Predictions are in objective units: near the data, close to the data.
    assert np.max(np.abs(gp.predict(X, z)[0] - y)) < 0.5


def test_fit_is_warm_started_from_previous_hyperparameters() -> None:
    X, z, y = _smooth_data(20, 1)
    # Plain maximum likelihood: with the priors, the irrelevant column's length scale sits on a
    # flat ridge of the posterior, where one more iteration still moves it by a few percent.
    warm = FidelityGP(2, seed=0, warm_max_iters=1, cold_refit_every=0, priors=False)
    warm.fit(X, z, y)
    first = warm.hyperparameters
    warm.fit(X, z, y)  # one iteration from the optimum stays there
    np.testing.assert_allclose(warm.hyperparameters.lengthscales_x, first.lengthscales_x, rtol=1e-2)

    cold = FidelityGP(2, seed=0, warm_start=False, max_iters=200, priors=False)
    cold.fit(X, z, y)
    np.testing.assert_allclose(cold.hyperparameters.lengthscales_x, first.lengthscales_x, rtol=1e-2)
    cold_short = FidelityGP(2, seed=0, warm_start=False, max_iters=2, priors=False)
    cold_short.fit(X, z, y)
    cold_short.fit(X, z, y)  # starts again from the default, so it is still far away
    assert not np.allclose(
        cold_short.hyperparameters.lengthscales_x, first.lengthscales_x, rtol=0.1
    )


def test_warm_start_leaves_a_degenerate_optimum() -> None:
    # Constant data push the signal variance to its lower bound; informative data afterwards
    # must still reach the likelihood of a cold fit. (Maximum likelihood: the variance prior
    # keeps a MAP fit off the bound.)
    gp = FidelityGP(2, seed=0, cold_refit_every=0, priors=False)
    gp.fit(np.full((5, 2), 0.5), np.zeros(5), np.full(5, 2.0))
    assert gp.hyperparameters.variance == pytest.approx(0.05, rel=1e-3)  # at its lower bound
    X = np.random.default_rng(0).random((30, 2))
    X = np.vstack([X, X])  # repeated evaluations
    y = X[:, 0]
    gp.fit(X, np.zeros(60), y)
    cold = FidelityGP(2, seed=0, priors=False)
    cold.fit(X, np.zeros(60), y)
    assert gp.log_marginal_likelihood() > cold.log_marginal_likelihood() - 1.0


def test_single_fidelity_gp() -> None:
    rng = np.random.default_rng(3)
    X = rng.random((15, 2))
    y = np.cos(3 * X[:, 0])
    gp = FidelityGP(2, has_fidelity=False, seed=0)
    gp.fit(X, None, y)
    assert np.isinf(gp.hyperparameters.lengthscale_z)
    mean, std = gp.predict(X, None)
    assert mean.shape == std.shape == (15,)
    assert np.max(np.abs(mean - y)) < 0.1


def test_with_pending_shrinks_std_at_pending_point() -> None:
    X = np.array([[0.1, 0.1], [0.9, 0.9]])
    z = np.array([0.0, 1.0])
    y = np.array([0.0, 1.0])
    gp = _fixed_gp(X, z, y)
    x_p = np.array([[0.5, 0.2]])
    mean0, std0 = gp.predict(x_p, 1.0)
    believer = gp.with_pending(x_p, np.array([1.0]))
    mean1, std1 = believer.predict(x_p, 1.0)
    assert std1[0] < 0.5 * std0[0]
    np.testing.assert_allclose(mean1, mean0, atol=1e-8)
    assert believer.hyperparameters == gp.hyperparameters
    assert believer.n_pending == 1 and believer.n_observations == 2
    np.testing.assert_allclose(gp.predict(x_p, 1.0)[1], std0)  # original unchanged


def test_y_train_gives_back_the_observed_values_and_a_pending_point_s_mean() -> None:
    rng = np.random.default_rng(3)
    X = rng.random((12, 2))
    z = np.repeat([0.0, 0.5, 1.0], 4)
    y = np.sin(3.0 * X[:, 0]) + 2.0 * z + 0.1 * rng.standard_normal(12)
    for trend in (False, True):  # the prior mean a + b z is added back too
        gp = FidelityGP(2, seed=0, z_trend=trend)
        gp.set_hyperparameters(HP)
        gp.fit(X, z, y, optimize=False)
        np.testing.assert_allclose(gp.y_train, y, atol=1e-12)
        x_p = np.array([[0.4, 0.6]])
        believer = gp.with_pending(x_p, np.array([1.0]))
        np.testing.assert_allclose(believer.y_train[:12], y, atol=1e-12)
        assert believer.y_train[12] == pytest.approx(gp.predict(x_p, 1.0)[0][0])


def test_set_hyperparameters_recomputes_posterior() -> None:
    X = np.array([[0.1, 0.1], [0.9, 0.9]])
    z = np.array([0.0, 1.0])
    y = np.array([0.0, 1.0])
    gp = _fixed_gp(X, z, y)
    std_before = gp.predict(np.array([[0.5, 0.5]]), 0.5)[1]
    gp.set_hyperparameters(GPHyperparameters(np.array([3.0, 3.0]), 3.0, 1.5, 0.01))
    std_after = gp.predict(np.array([[0.5, 0.5]]), 0.5)[1]
    assert std_after[0] < std_before[0]  # longer length scales: the data explain the middle


def test_correlation_is_one_on_the_diagonal() -> None:
    gp = FidelityGP(2)
    gp.set_hyperparameters(HP)
    X = np.array([[0.1, 0.1], [0.9, 0.9]])
    C = gp.correlation(X, np.array([0.2, 0.3]), X, np.array([0.2, 0.3]))
    np.testing.assert_allclose(np.diag(C), 1.0)
    assert C[0, 1] < 1.0


def test_lengthscale_z_bounds_apply_to_l_z_only() -> None:
    X, z, y = _smooth_data(30, 0)
    free = FidelityGP(2, seed=0)
    free.fit(X, z, y)
    assert free.hyperparameters.lengthscale_z > 0.3  # the data's own l_z lies above the bound
    bounded = FidelityGP(2, seed=0, lengthscale_z_bounds=(0.05, 0.3))
    bounded.fit(X, z, y)
    assert 0.05 <= bounded.hyperparameters.lengthscale_z <= 0.3
    assert np.all(bounded.hyperparameters.lengthscales_x >= 0.05)


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="dim_x"):
        FidelityGP(0)
    with pytest.raises(ValueError, match="lengthscale_z_bounds"):
        FidelityGP(2, lengthscale_z_bounds=(0.5, 0.1))
    gp = FidelityGP(2)
    with pytest.raises(ValueError, match="X"):
        gp.fit(np.zeros((3, 3)), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="z"):
        gp.fit(np.zeros((3, 2)), None, np.zeros(3))
    with pytest.raises(ValueError, match="y"):
        gp.fit(np.zeros((3, 2)), np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="noise"):
        gp.set_hyperparameters(GPHyperparameters(np.ones(2), 1.0, 1.0, 0.0))
    with pytest.raises(RuntimeError):
        gp.predict(np.zeros((1, 2)), 0.0)


def test_blas_thread_limit() -> None:
    with pytest.raises(ValueError, match="blas_threads"):
        FidelityGP(2, blas_threads=0)
    try:
        from threadpoolctl import threadpool_info
    except ImportError:  # without threadpoolctl the limit is documented to do nothing
        with limit_blas_threads(1):
            pass
        return
    with limit_blas_threads(1):
        inside = [info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas"]
    assert inside and all(n == 1 for n in inside)


def _hartmann6_like(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    # Hartmann-6 constants: a 6-d function with a few narrow bumps, on n random points.
    A = np.array(
        [[10, 3, 17, 3.5, 1.7, 8], [0.05, 10, 17, 0.1, 8, 14], [3, 3.5, 1.7, 10, 17, 8],
         [17, 8, 0.05, 10, 0.1, 14]]
    )  # fmt: skip
    P = 1e-4 * np.array(
        [[1312, 1696, 5569, 124, 8283, 5886], [2329, 4135, 8307, 3736, 1004, 9991],
         [2348, 1451, 3522, 2883, 3047, 6650], [4047, 8828, 8732, 5743, 1091, 381]]
    )  # fmt: skip
    X = np.random.default_rng(seed).random((n, 6))
    y = np.sum([1.0, 1.2, 3.0, 3.2] * np.exp(-np.sum(A * (X[:, None, :] - P) ** 2, -1)), 1)
    return X, y


def test_priors_keep_length_scales_off_the_bounds_with_few_points() -> None:
    # NOTE: the failure the priors fix: by maximum likelihood on 12 points in 6-d, length
    # scales go to the bounds [0.05, 20] (a needle in some columns, others ignored).
    at_bounds = 0
    for seed in range(3):
        X, y = _hartmann6_like(12, seed)
        ml = FidelityGP(6, has_fidelity=False, seed=0, priors=False)
        ml.fit(X, None, y)
        ls = ml.hyperparameters.lengthscales_x
        at_bounds += int(np.sum((ls < 0.06) | (ls > 19.0)))
        gp = FidelityGP(6, has_fidelity=False, seed=0)
        gp.fit(X, None, y)
        hp = gp.hyperparameters
        assert np.all((hp.lengthscales_x > 0.1) & (hp.lengthscales_x < 10.0)), hp
        assert 1e-5 < hp.noise < 0.1
    assert at_bounds >= 3  # the maximum-likelihood fits were degenerate


def test_map_fit_gradients_match_finite_differences() -> None:
    X, z, y = _smooth_data(15, 4)
    for has_fidelity in (True, False):
        gp = FidelityGP(2, has_fidelity=has_fidelity, seed=0)
        gp.fit(X, z if has_fidelity else None, y)
        assert gp._model is not None
        assert gp._model.checkgrad()
        # The objective is the log-likelihood plus the log prior.
        assert gp._model.log_prior() != 0.0


# ---------------------------------------------------------------- fidelity-dependent model
HP_Z = GPHyperparameters(np.array([0.3, 0.6]), 0.4, 1.5, 0.01, 1.5, 0.2)


def _gibbs_closed_form(
    X: np.ndarray, z: np.ndarray, y: np.ndarray, Xq: np.ndarray, zq: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Posterior with l_x(z) = l0 (1 + a (1 - z)) and noise eta + c (1 - z)^2, written out."""
    hp = HP_Z
    d = X.shape[1]

    def k(A: np.ndarray, za: np.ndarray, B: np.ndarray, zb: np.ndarray) -> np.ndarray:
        out = np.empty((len(A), len(B)))
        for i in range(len(A)):
            for j in range(len(B)):
                li = hp.lengthscales_x * (1 + hp.lengthscale_slope * (1 - za[i]))
                lj = hp.lengthscales_x * (1 + hp.lengthscale_slope * (1 - zb[j]))
                s = li**2 + lj**2
                pref = np.prod(np.sqrt(2 * li * lj / s))
                kx = pref * np.exp(-np.sum((A[i] - B[j]) ** 2 / s))
                out[i, j] = hp.variance * kx * np.exp(-0.5 * (za[i] - zb[j]) ** 2 / 0.4**2)
        assert d == 2
        return out

    y_mean, y_scale = y.mean(), y.std()
    y_s = (y - y_mean) / y_scale
    noise = hp.noise + hp.noise_slope * (1 - z) ** 2
    K_inv = np.linalg.inv(k(X, z, X, z) + np.diag(noise))
    ks = k(X, z, Xq, zq)
    mean = y_mean + y_scale * (ks.T @ K_inv @ y_s)
    var = hp.variance - np.einsum("im,ij,jm->m", ks, K_inv, ks)
    return mean, y_scale * np.sqrt(var)


def test_fidelity_dependent_posterior_matches_closed_form() -> None:
    rng = np.random.default_rng(3)
    X, z, y = rng.random((8, 2)), rng.random(8), rng.standard_normal(8)
    gp = _fixed_gp(X, z, y, HP_Z)
    Xq, zq = rng.random((5, 2)), rng.random(5)
    mean, std = gp.predict(Xq, zq)
    mean_cf, std_cf = _gibbs_closed_form(X, z, y, Xq, zq)
    np.testing.assert_allclose(mean, mean_cf, rtol=1e-8)
    np.testing.assert_allclose(std, std_cf, rtol=1e-7)
    # k(p, p) / s^2 = 1 and the correlation is symmetric
    c = gp.correlation(Xq, zq, Xq, zq)
    np.testing.assert_allclose(np.diag(c), 1.0)
    np.testing.assert_allclose(c, c.T)
    assert gp.noise_std(0.0) == pytest.approx(np.sqrt(0.01 + 0.2) * y.std())
    assert gp.noise_std(1.0) == pytest.approx(np.sqrt(0.01) * y.std())


@pytest.mark.parametrize(("z_mean", "z_std"), [(0.3, 0.3), (0.0, 1.0)])
def test_fidelity_dependent_gradients_match_finite_differences(z_mean: float, z_std: float) -> None:
    rng = np.random.default_rng(1)
    X, z, y = rng.random((9, 2)), rng.random(9), rng.standard_normal(9)
    gp = _fixed_gp(X, z, y, HP_Z)
    Xq = rng.random((4, 2))
    _, _, dmean, dstd = gp.mean_and_std(Xq, z_mean, z_std, with_grad=True)
    assert dmean is not None and dstd is not None
    h = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        mp, sp, _, _ = gp.mean_and_std(Xq + e, z_mean, z_std)
        mm, sm, _, _ = gp.mean_and_std(Xq - e, z_mean, z_std)
        np.testing.assert_allclose(dmean[:, j], (mp - mm) / (2 * h), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(dstd[:, j], (sp - sm) / (2 * h), rtol=1e-5, atol=1e-7)


def _narrowing_data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """f = exp(-0.5 (x - 0.5)^2 / w(z)^2), w from 0.4 (z = 0) to 0.08 (z = 1), no noise."""
    rng = np.random.default_rng(seed)
    X = rng.random((n, 1))
    z = np.concatenate([np.zeros(n // 2), rng.random(n - n // 2)])
    w = 0.4 - 0.32 * z
    return X, z, np.exp(-0.5 * (X[:, 0] - 0.5) ** 2 / w**2)


def test_fidelity_lengthscales_fit_a_width_that_shrinks_with_z() -> None:
    X, z, y = _narrowing_data(60, 0)
    product = FidelityGP(1, seed=0, priors=False)
    product.fit(X, z, y)
    varying = FidelityGP(1, seed=0, priors=False, fidelity_lengthscales=True)
    varying.fit(X, z, y)
    assert varying.hyperparameters.lengthscale_slope > 0.5  # broader at low z
    assert varying.log_marginal_likelihood() > product.log_marginal_likelihood()
    # and it predicts the narrow z = 1 function better
    Xq = np.linspace(0, 1, 201)[:, None]
    truth = np.exp(-0.5 * (Xq[:, 0] - 0.5) ** 2 / 0.08**2)
    err_v = np.abs(varying.predict(Xq, 1.0)[0] - truth).mean()
    err_p = np.abs(product.predict(Xq, 1.0)[0] - truth).mean()
    assert err_v < err_p


def _noise_falling_with_z(n: int = 80) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n points of a smooth function in 2-d plus noise of std 0.3 (1 - z)."""
    rng = np.random.default_rng(2)
    X = rng.random((n, 2))
    z = rng.random(n)
    y = np.sin(3 * X[:, 0]) + X[:, 1] + rng.standard_normal(n) * 0.3 * (1 - z)
    return X, z, y


def test_fidelity_noise_fits_noise_that_falls_with_z() -> None:
    X, z, y = _noise_falling_with_z()
    gp = FidelityGP(2, seed=0, priors=False, fidelity_noise=True)
    gp.fit(X, z, y)
    assert gp.hyperparameters.noise_slope > 0
    assert gp.noise_std(0.0) > 3 * gp.noise_std(1.0)
    assert gp.noise_std(0.0) == pytest.approx(0.3, rel=0.5)
    # warm refit on one more point keeps a valid model; pending points still shrink sigma
    gp.fit(np.vstack([X, [[0.5, 0.5]]]), np.append(z, 0.9), np.append(y, 1.0))
    Xp = np.array([[0.2, 0.8]])
    assert gp.with_pending(Xp, 1.0).predict(Xp, 1.0)[1][0] < gp.predict(Xp, 1.0)[1][0]


def test_fidelity_noise_keeps_a_constant_noise_on_few_points() -> None:
    # The same data as above, first 12 points: too few to tell a noise that falls with z from
    # signal (on a peaky function the fit called every low-fidelity difference noise), so c = 0
    # below 20 points; from 20 on it is fitted.
    X, z, y = _noise_falling_with_z()
    gp = FidelityGP(2, seed=0, priors=False, fidelity_noise=True)
    gp.fit(X[:12], z[:12], y[:12])
    assert gp.hyperparameters.noise_slope == 0.0
    gp.fit(X[:40], z[:40], y[:40])
    assert gp.hyperparameters.noise_slope > 0


def test_fidelity_options_off_is_the_product_kernel() -> None:
    # a = c = 0: the same posterior as the product kernel of eq. 7
    rng = np.random.default_rng(4)
    X, z, y = rng.random((7, 2)), rng.random(7), rng.standard_normal(7)
    hp0 = GPHyperparameters(HP.lengthscales_x, HP.lengthscale_z, HP.variance, HP.noise, 0.0, 0.0)
    a = _fixed_gp(X, z, y, hp0)
    Xq, zq = rng.random((5, 2)), rng.random(5)
    np.testing.assert_allclose(a.predict(Xq, zq), _closed_form(X, z, y, Xq, zq, HP), rtol=1e-8)
    with pytest.raises(ValueError, match="lengthscale_slope"):
        a.set_hyperparameters(GPHyperparameters(HP.lengthscales_x, 0.4, 1.0, 0.1, -1.5, 0.0))
    with pytest.raises(ValueError, match="noise_slope"):
        a.set_hyperparameters(GPHyperparameters(HP.lengthscales_x, 0.4, 1.0, 0.1, 0.0, -0.1))


def _level_shifted_data(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """60 points at z = 0 and 10 at z = 1 in [0, 0.6]^2 of y = g(x) + 0.5 (1 - z), g a bump of
    width 0.1 at (0.3, 0.3)."""
    X = 0.6 * rng.random((70, 2))
    z = np.r_[np.zeros(60), np.ones(10)]
    g = np.exp(-((X - [0.3, 0.3]) ** 2).sum(1) / (2 * 0.1**2))
    return X, z, g + 0.5 * (1.0 - z)


def test_z_trend_prior_mean_follows_the_level_of_each_fidelity() -> None:
    X, z, y = _level_shifted_data(np.random.default_rng(5))
    trend = FidelityGP(2, seed=0, priors=False, z_trend=True)
    trend.fit(X, z, y)
    constant = FidelityGP(2, seed=0, priors=False)
    constant.fit(X, z, y)
    # the slope of the level of the returns with z: the least-squares line of y on z
    assert trend.z_trend_slope == pytest.approx(np.polyfit(z, y, 1)[0])
    assert trend.z_trend_slope == pytest.approx(-0.5, abs=0.1)
    assert constant.z_trend_slope == 0.0
    # a point whose own x no observation explains at z_max: the trend's level there, not the
    # level of all data (mostly the higher z = 0 returns)
    far = np.array([[1.0, 1.0]])
    mean_far = trend.predict(far, 1.0)[0][0]
    assert mean_far == pytest.approx(trend.y_mean + trend.z_trend_slope, abs=0.1)
    assert trend.predict(far, 0.0)[0][0] - mean_far > 0.3
    # the constant mean predicts it at the mean of all returns, 85 % of them at z = 0
    assert constant.predict(far, 1.0)[0][0] - mean_far > 0.3
    # with the level taken out, the shape in x is the same at every z: a long l_z
    assert trend.hyperparameters.lengthscale_z > 5 * constant.hyperparameters.lengthscale_z
    # both interpolate the data they were fitted on
    np.testing.assert_allclose(trend.predict(X, z)[0], y, atol=0.05)
    np.testing.assert_allclose(constant.predict(X, z)[0], y, atol=0.05)


def test_z_trend_gradients_and_pending_points() -> None:
    X, z, y = _level_shifted_data(np.random.default_rng(7))
    gp = FidelityGP(2, seed=0, priors=False, z_trend=True)
    gp.fit(X, z, y)
    Xq = np.random.default_rng(8).random((4, 2))
    _, _, dmean, dstd = gp.mean_and_std(Xq, 0.0, 1.0, with_grad=True)
    assert dmean is not None and dstd is not None
    h = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        mp, sp, _, _ = gp.mean_and_std(Xq + e, 0.0, 1.0)
        mm, sm, _, _ = gp.mean_and_std(Xq - e, 0.0, 1.0)
        np.testing.assert_allclose(dmean[:, j], (mp - mm) / (2 * h), rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(dstd[:, j], (sp - sm) / (2 * h), rtol=1e-4, atol=1e-6)
    # a pending point at z_max keeps the mean (kriging believer) and shrinks the std there
    x_p = np.array([[0.9, 0.1]])
    believer = gp.with_pending(x_p, 1.0)
    np.testing.assert_allclose(believer.predict(x_p, 1.0)[0], gp.predict(x_p, 1.0)[0], atol=1e-8)
    assert believer.predict(x_p, 1.0)[1][0] < 0.5 * gp.predict(x_p, 1.0)[1][0]


HP_COMPONENT = GPHyperparameters(
    np.array([0.3, 0.6]),
    0.4,
    1.5,
    0.01,
    component_lengthscales=np.array([0.5, 0.2]),
    component_variance=0.5,
)


@pytest.mark.parametrize(("hp", "component"), [(HP, False), (HP_Z, False), (HP_COMPONENT, True)])
def test_means_and_std_is_one_mean_and_std_per_fidelity(
    hp: GPHyperparameters, component: bool
) -> None:
    # several means and one std in one evaluation: what each separate evaluation gives
    rng = np.random.default_rng(4)
    X, z, y = rng.random((9, 2)), rng.random(9), rng.standard_normal(9)
    gp = FidelityGP(2, seed=0, fidelity_component=component)
    gp.set_hyperparameters(hp)
    gp.fit(X, z, y, optimize=False)
    Xq = rng.random((5, 2))
    means, std, dmeans, dstd = gp.means_and_std(Xq, (0.0, 1.0, 0.4), 1.0, with_grad=True)
    assert dmeans is not None and dstd is not None and len(means) == len(dmeans) == 3
    for z_mean, mean, dmean in zip((0.0, 1.0, 0.4), means, dmeans, strict=True):
        m1, s1, dm1, ds1 = gp.mean_and_std(Xq, z_mean, 1.0, with_grad=True)
        assert dm1 is not None and ds1 is not None
        np.testing.assert_allclose(mean, m1, rtol=1e-12)
        np.testing.assert_allclose(dmean, dm1, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(std, s1, rtol=1e-12)
        np.testing.assert_allclose(dstd, ds1, rtol=1e-12, atol=1e-14)
    # the means differ by fidelity (the test would pass trivially otherwise)
    assert np.max(np.abs(means[0] - means[1])) > 1e-3
    plain, _, none_grad, _ = gp.means_and_std(Xq, (0.4,), 1.0)
    np.testing.assert_allclose(plain[0], means[2], rtol=1e-12)
    assert none_grad is None


def test_direct_triangular_solves_equal_scipys_to_the_last_bit() -> None:
    # the posterior's solves call LAPACK's trtrs as solve_triangular does, without its checks:
    # the same values, for C-ordered factors and (through scipy) for others
    from scipy.linalg import solve_triangular

    from optuna_cmfbo.core.gp import _solve_lower, _solve_lower_transposed

    rng = np.random.default_rng(3)
    A = rng.random((30, 30))
    L = np.linalg.cholesky(A @ A.T + 30 * np.eye(30))
    B = rng.random((30, 7))
    for factor in (L, np.asfortranarray(L)):
        np.testing.assert_array_equal(_solve_lower(factor, B), solve_triangular(L, B, lower=True))
        np.testing.assert_array_equal(
            _solve_lower_transposed(factor, B), solve_triangular(L.T, B, lower=False)
        )
    singular = L.copy()
    singular[4, 4] = 0.0
    with pytest.raises(np.linalg.LinAlgError):
        _solve_lower(singular, B)


def test_queries_at_one_fidelity_take_the_same_values_as_an_array_of_fidelities() -> None:
    # a scalar z (one column of the fidelity kernel and of the component's weights, broadcast)
    # and the same z as an array give the same means, std and gradients, bit for bit, with
    # and without the z-weighted component
    rng = np.random.default_rng(4)
    X, z = rng.random((25, 2)), rng.random(25)
    y = np.sin(4 * X[:, 0]) + z * X[:, 1]
    comp = GPHyperparameters(
        np.array([0.3, 0.6]),
        0.4,
        1.5,
        0.01,
        component_lengthscales=np.array([0.2, 0.5]),
        component_variance=0.3,
        component_power=1.5,
    )
    amplitude = dataclasses.replace(comp, amplitude_slope=1.2)  # and the amplitude g(z)
    Xq = rng.random((9, 2))
    for hp in (HP, comp, amplitude):
        gp = _fixed_gp(X, z, y, hp)
        scalar = gp.means_and_std(Xq, (0.3, 1.0), 1.0, with_grad=True)
        array = gp.means_and_std(Xq, (np.full(9, 0.3), np.ones(9)), np.ones(9), with_grad=True)
        assert scalar[2] is not None and array[2] is not None
        for a, b in zip(
            scalar[0] + [scalar[1]] + scalar[2] + [scalar[3]],
            array[0] + [array[1]] + array[2] + [array[3]],
            strict=True,
        ):
            np.testing.assert_array_equal(a, b)
        # mixed fidelities still take the full kernel: each query as if alone
        zq = rng.random(9)
        mixed = gp.means_and_std(Xq, (zq,), zq)
        for j in range(9):
            alone = gp.means_and_std(Xq[j : j + 1], (zq[j],), zq[j])
            np.testing.assert_allclose(mixed[0][0][j], alone[0][0][0], rtol=1e-12)
            np.testing.assert_allclose(mixed[1][j], alone[1][0], rtol=1e-10)


def test_a_query_with_nan_is_refused() -> None:
    rng = np.random.default_rng(5)
    X, z = rng.random((10, 2)), rng.random(10)
    gp = _fixed_gp(X, z, X[:, 0] + z)
    with pytest.raises(ValueError, match="finite"):
        gp.predict(np.array([[0.5, np.nan]]), 1.0)


def test_queries_at_one_fidelity_give_the_values_of_a_fidelity_array_to_the_last_bit() -> None:
    # a float fidelity takes the per-posterior columns and the prior's numbers; an array of the
    # same fidelity the general path: the same values, and a refit starts a new cache
    rng = np.random.default_rng(6)
    X, z = rng.random((12, 2)), rng.random(12)
    y = np.sin(3 * X[:, 0]) + 0.8 * z
    gp = FidelityGP(2, seed=0, fidelity_component=True, z_trend=True)
    gp.set_hyperparameters(HP_COMPONENT)
    gp.fit(X, z, y, optimize=False)
    assert gp.z_trend_slope != 0.0
    Xq = rng.random((6, 2))
    for _ in range(2):  # the second time from the cached columns
        fast = gp.means_and_std(Xq, (0.3, 1.0), 1.0, with_grad=True)
        general = gp.means_and_std(
            Xq, (np.full(6, 0.3), np.full(6, 1.0)), np.full(6, 1.0), with_grad=True
        )
        for a, b in zip(fast, general, strict=True):
            for u, v in zip(
                a if isinstance(a, list) else [a], b if isinstance(b, list) else [b], strict=True
            ):
                np.testing.assert_array_equal(u, v)
    assert set(gp._require_posterior().columns) == {0.3, 1.0}
    gp.fit(X[:10], z[:10], y[:10], optimize=False)
    assert gp._require_posterior().columns == {}
    mean, std = gp.predict(Xq, 0.3)
    fresh = FidelityGP(2, seed=0, fidelity_component=True, z_trend=True)
    fresh.set_hyperparameters(HP_COMPONENT)
    fresh.fit(X[:10], z[:10], y[:10], optimize=False)
    np.testing.assert_array_equal(mean, fresh.predict(Xq, np.full(6, 0.3))[0])
    np.testing.assert_array_equal(std, fresh.predict(Xq, np.full(6, 0.3))[1])


def test_keep_on_heap_asks_once_per_larger_size_and_at_most_32_mib(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import optuna_cmfbo.core.gp as gp_module

    asked: list[int] = []
    real_empty = np.empty

    def empty(n: int) -> np.ndarray:
        asked.append(int(n) * 8)
        return real_empty(n)

    monkeypatch.setattr(gp_module, "_heap_bytes", 0)
    monkeypatch.setattr(gp_module.np, "empty", empty)
    gp_module.keep_on_heap(1 << 20)
    gp_module.keep_on_heap(1 << 19)  # smaller: nothing to do
    gp_module.keep_on_heap(1 << 40)  # capped at glibc's largest dynamic threshold
    gp_module.keep_on_heap(1 << 30)
    assert asked == [1 << 20, 32 << 20]


def test_fit_lets_its_n_by_n_temporaries_onto_the_heap(monkeypatch: pytest.MonkeyPatch) -> None:
    import optuna_cmfbo.core.gp as gp_module

    sizes: list[int] = []
    monkeypatch.setattr(gp_module, "keep_on_heap", sizes.append)
    X, z, y = _smooth_data(300, 0)
    gp = FidelityGP(X.shape[1], seed=0)
    gp.fit(X, z, y, optimize=False)
    assert sizes == [gp_module.HEAP_ARRAYS * 300 * 300 * 8]


def test_prior_std_is_the_kernel_amplitude_in_objective_units() -> None:
    rng = np.random.default_rng(0)
    X, z = rng.random((12, 2)), rng.random(12)
    gp = FidelityGP(2)
    gp.fit(X, z, 5.0 * np.sin(3.0 * X[:, 0]) + z, optimize=False)
    variance = gp.hyperparameters.variance
    assert gp.prior_std(1.0) == pytest.approx(math.sqrt(variance) * gp.y_scale)
    # far from every row the posterior std returns to the prior's
    far = gp.predict(np.array([[40.0, -40.0]]), 1.0)[1][0]
    assert far == pytest.approx(gp.prior_std(1.0), rel=1e-3)


@pytest.mark.parametrize("has_fidelity", [False, True])
def test_leave_one_out_is_the_prediction_of_the_other_rows(has_fidelity: bool) -> None:
    rng = np.random.default_rng(3)
    X = rng.random((7, 2))
    z = rng.random(7) if has_fidelity else None
    y = np.sin(4.0 * X[:, 0]) + X[:, 1] + (0.0 if z is None else 0.5 * z)
    gp = FidelityGP(2, has_fidelity=has_fidelity)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.3, 0.5]), 0.7, 1.3, 0.05))
    gp.fit(X, z, y, optimize=False)
    mean, variance = gp.leave_one_out()
    # the same by conditioning on the other six rows, in standardised units
    hp = gp.hyperparameters
    K = hp.variance * gp.correlation(X, z, X, z) + hp.noise * np.eye(7)
    y_s = (gp.y_train - gp.y_mean) / gp.y_scale
    for i in range(7):
        rest = np.arange(7) != i
        weights = np.linalg.solve(K[np.ix_(rest, rest)], K[rest, i])
        expected_mean = weights @ y_s[rest] * gp.y_scale + gp.y_mean
        expected_variance = (K[i, i] - weights @ K[rest, i]) * gp.y_scale**2
        assert mean[i] == pytest.approx(expected_mean, rel=1e-8, abs=1e-10)
        assert variance[i] == pytest.approx(expected_variance, rel=1e-8)
    some, some_variance = gp.leave_one_out(np.array([4, 1]))
    np.testing.assert_allclose(some, mean[[4, 1]])
    np.testing.assert_allclose(some_variance, variance[[4, 1]])
    with pytest.raises(ValueError, match="rows"):
        gp.leave_one_out(np.array([7]))


def test_component_lengthscale_max_bounds_the_components_length_scales() -> None:
    # z_max lies a constant below the low fidelities: unbounded, the fit explains the offset
    # with a component that is constant in x (l1 at the bound 20); bounded, it stays under
    rng = np.random.default_rng(11)
    X, z = rng.random((30, 2)), rng.choice([0.0, 0.3, 1.0], size=30)
    y = np.exp(-8 * np.sum((X - 0.4) ** 2, axis=1)) - 0.5 * (z == 1.0)
    free = FidelityGP(2, seed=0, fidelity_component=True)
    free.fit(X, z, y)
    assert free.hyperparameters.component_lengthscales is not None
    assert np.max(free.hyperparameters.component_lengthscales) > 1.0
    bounded = FidelityGP(2, seed=0, fidelity_component=True, component_lengthscale_max=0.5)
    bounded.fit(X, z, y)
    assert bounded.hyperparameters.component_lengthscales is not None
    assert np.max(bounded.hyperparameters.component_lengthscales) <= 0.5 + 1e-9
    for bad in (0.01, 0.05, True, "1"):
        with pytest.raises(ValueError, match="component_lengthscale_max"):
            FidelityGP(2, fidelity_component=True, component_lengthscale_max=bad)  # type: ignore[arg-type]
