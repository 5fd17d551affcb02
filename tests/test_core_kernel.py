"""Tests of optuna_cmfbo.core.kernel against direct formulas (paper 3.1 and eq. 7)."""

from __future__ import annotations

import numpy as np
import pytest

from optuna_cmfbo.core.kernel import (
    fidelity_kernel,
    kernel_correlation,
    product_kernel,
    scaled_sqdist,
    se_kernel,
)


def _se_by_loops(A: np.ndarray, B: np.ndarray, ls: np.ndarray, variance: float) -> np.ndarray:
    out = np.empty((A.shape[0], B.shape[0]))
    for i, a in enumerate(A):
        for j, b in enumerate(B):
            out[i, j] = variance * np.exp(-0.5 * np.sum(((a - b) / ls) ** 2))
    return out


def test_se_kernel_matches_formula() -> None:
    rng = np.random.default_rng(0)
    A, B = rng.random((4, 3)), rng.random((5, 3))
    ls = np.array([0.3, 1.0, 2.5])
    np.testing.assert_allclose(se_kernel(A, B, ls, 1.7), _se_by_loops(A, B, ls, 1.7), rtol=1e-12)


def test_se_kernel_hand_value() -> None:
    # |a - b| = (0.5, 0), l = (0.5, 1): exponent -0.5 * 1 -> exp(-0.5).
    value = se_kernel(np.array([[0.0, 0.2]]), np.array([[0.5, 0.2]]), np.array([0.5, 1.0]), 2.0)
    assert value.shape == (1, 1)
    assert value[0, 0] == pytest.approx(2.0 * np.exp(-0.5))


def test_scaled_sqdist_is_symmetric_and_nonnegative() -> None:
    rng = np.random.default_rng(1)
    A = rng.random((6, 2))
    D = scaled_sqdist(A, A, np.array([0.1, 0.2]))
    np.testing.assert_allclose(D, D.T, atol=1e-12)
    assert np.all(D >= 0)
    np.testing.assert_allclose(np.diag(D), 0.0, atol=1e-12)


def test_product_kernel_is_product_of_factors() -> None:
    rng = np.random.default_rng(2)
    X1, X2 = rng.random((3, 2)), rng.random((4, 2))
    z1, z2 = rng.random(3), rng.random(4)
    ls_x, ls_z, var = np.array([0.4, 0.7]), 0.3, 0.9
    expected = _se_by_loops(X1, X2, ls_x, var) * _se_by_loops(
        z1[:, None], z2[:, None], np.array([ls_z]), 1.0
    )
    np.testing.assert_allclose(product_kernel(X1, z1, X2, z2, ls_x, ls_z, var), expected)


def test_product_kernel_without_fidelity_is_se_on_x() -> None:
    rng = np.random.default_rng(3)
    X1, X2 = rng.random((3, 2)), rng.random((2, 2))
    ls_x = np.array([0.5, 0.5])
    np.testing.assert_allclose(
        product_kernel(X1, None, X2, None, ls_x, np.nan, 1.3), se_kernel(X1, X2, ls_x, 1.3)
    )
    np.testing.assert_allclose(fidelity_kernel(np.zeros(2), np.ones(3), np.inf), np.ones((2, 3)))


def test_kernel_correlation_is_normalised() -> None:
    rng = np.random.default_rng(4)
    X, z = rng.random((5, 3)), rng.random(5)
    C = kernel_correlation(X, z, X, z, np.array([0.2, 0.5, 1.0]), 0.4)
    np.testing.assert_allclose(np.diag(C), 1.0)
    assert np.all((C > 0) & (C <= 1.0))
    # Farther in z means less correlated at equal x.
    c = kernel_correlation(X[:1], np.array([0.0]), X[:1], np.array([0.1, 0.5]), np.ones(3), 0.4)
    assert c[0, 0] > c[0, 1]


@pytest.mark.parametrize(
    ("lengthscales", "variance"),
    [(np.array([0.5]), 1.0), (np.array([0.5, -1.0]), 1.0), (np.array([0.5, 0.5]), 0.0)],
)
def test_bad_arguments_raise(lengthscales: np.ndarray, variance: float) -> None:
    with pytest.raises(ValueError):
        se_kernel(np.zeros((1, 2)), np.zeros((1, 2)), lengthscales, variance)


def test_bad_fidelity_lengthscale_raises() -> None:
    with pytest.raises(ValueError, match="lengthscale_z"):
        fidelity_kernel(np.zeros(1), np.zeros(1), 0.0)


def test_fidelity_x_kernel_is_the_se_kernel_at_equal_factors_and_positive_definite() -> None:
    from optuna_cmfbo.core.kernel import fidelity_x_kernel, lengthscale_factor

    rng = np.random.default_rng(0)
    X, z = rng.random((30, 3)), rng.random(30)
    ls = np.array([0.2, 0.5, 1.0])
    D = scaled_sqdist(X, X, ls)
    ones = np.ones(30)
    k, factor = fidelity_x_kernel(D, ones, ones, 3)
    np.testing.assert_allclose(k, np.exp(-0.5 * D))
    np.testing.assert_allclose(factor, 1.0)
    r = lengthscale_factor(z, 3.0)
    np.testing.assert_allclose(r, 1 + 3 * (1 - z))
    k, _ = fidelity_x_kernel(D, r, r, 3)
    assert np.linalg.eigvalsh(k).min() > -1e-10
    np.testing.assert_allclose(np.diag(k), 1.0)
    with pytest.raises(ValueError, match="slope"):
        lengthscale_factor(np.array([0.0]), -1.0)


def test_fidelity_kernel_at_one_query_fidelity_equals_the_elementwise_formula() -> None:
    rng = np.random.default_rng(3)
    z1 = rng.random(37)
    for z2 in (np.full(250, 1.0), np.full(2, 0.3)):
        expected = np.exp(-0.5 * ((z1[:, None] - z2[None, :]) / 0.41) ** 2)
        got = fidelity_kernel(z1, z2, 0.41)
        assert got.shape == (37, z2.size) and got.flags.writeable
        np.testing.assert_array_equal(got, expected)  # the same values, bit for bit
    mixed = np.array([1.0, 0.5, 1.0])
    np.testing.assert_array_equal(
        fidelity_kernel(z1, mixed, 0.41), np.exp(-0.5 * ((z1[:, None] - mixed) / 0.41) ** 2)
    )


def test_sqdist_of_scaled_rows_is_scaled_sqdist() -> None:
    # the unchecked, in-place distance of the likelihood and the posterior: the values of
    # scaled_sqdist, clipped at 0 (a row against itself)
    from optuna_cmfbo.core.kernel import sqdist_of_scaled

    rng = np.random.default_rng(3)
    A, B, ls = rng.random((7, 3)), rng.random((4, 3)), np.array([0.3, 1.0, 2.5])
    As, Bs = A / ls, B / ls
    out = sqdist_of_scaled(As, (As**2).sum(1), Bs, (Bs**2).sum(1))
    np.testing.assert_allclose(out, scaled_sqdist(A, B, ls), rtol=1e-12, atol=1e-15)
    self_d = sqdist_of_scaled(As, (As**2).sum(1), A / ls, (As**2).sum(1))
    assert np.all(self_d >= 0) and np.allclose(np.diag(self_d), 0.0, atol=1e-12)
