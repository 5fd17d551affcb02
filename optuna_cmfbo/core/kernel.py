"""Squared-exponential kernels on scaled inputs, and the product kernel of CMFBO (paper eq. 7).

The surrogate of CMFBO models f(x, z) with the factorised kernel

    k((x, z), (x', z')) = s^2 * k_SE(x, x') * k_SE(z, z')                      (paper eq. 7)
    k_SE(a, b)          = exp(-0.5 * sum_j ((a_j - b_j) / l_j)^2)              (paper 3.1, SE)

with ARD length scales l_x on x and one length scale l_z on the fidelity z. The signal variance
s^2 is carried once, by the product. All inputs are already scaled: x in [0,1]^d, z in [0,1].

Notations:
    n, m: numbers of points in the first and second argument.
    k:    number of columns of a generic SE input; d: dimension of x.
    A (n, k), B (m, k): generic SE inputs;  X1 (n, d), X2 (m, d): points x;  z1 (n,), z2 (m,).
"""

from __future__ import annotations

import numpy as np


def _check_lengthscales(lengthscales: np.ndarray, k: int) -> np.ndarray:
    ls = np.asarray(lengthscales, dtype=float).reshape(-1)
    if ls.shape != (k,):
        raise ValueError(f"lengthscales must have shape ({k},), got lengthscales.shape={ls.shape}")
    if not np.all(ls > 0):
        raise ValueError(f"lengthscales must be > 0, got lengthscales={ls!r}")
    return ls


def scaled_sqdist(A: np.ndarray, B: np.ndarray, lengthscales: np.ndarray) -> np.ndarray:
    """Squared distance sum_j ((a_j - b_j) / l_j)^2 between the rows of A (n, k) and B (m, k).

    Returns an (n, m) array, clipped at 0 against round-off.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.atleast_2d(np.asarray(B, dtype=float))
    if A.shape[1] != B.shape[1]:
        raise ValueError(f"A and B must have the same columns, got {A.shape} and {B.shape}")
    ls = _check_lengthscales(lengthscales, A.shape[1])
    As = A / ls
    Bs = B / ls
    sq = (As**2).sum(1)[:, None] + (Bs**2).sum(1)[None, :] - 2.0 * (As @ Bs.T)
    return np.maximum(sq, 0.0)


def sqdist_of_scaled(
    As: np.ndarray, sq_a: np.ndarray, Bs: np.ndarray, sq_b: np.ndarray
) -> np.ndarray:
    """``scaled_sqdist`` from rows already divided by the length scales, As (n, k) and Bs
    (m, k), and their squared norms sq_a (n,) and sq_b (m,): no input checks, the arrays
    written in place (the hot paths of the likelihood and the posterior). (n, m), clipped at 0.
    """
    cross = As @ Bs.T
    cross *= 2.0
    out = sq_a[:, None] + sq_b[None, :]
    out -= cross
    return np.maximum(out, 0.0, out=out)


def se_kernel(
    A: np.ndarray, B: np.ndarray, lengthscales: np.ndarray, variance: float = 1.0
) -> np.ndarray:
    """SE kernel variance * exp(-0.5 * sum_j ((a_j - b_j) / l_j)^2) (paper 3.1), shape (n, m)."""
    if not variance > 0:
        raise ValueError(f"variance must be > 0, got variance={variance!r}")
    return variance * np.exp(-0.5 * scaled_sqdist(A, B, lengthscales))


def fidelity_kernel(z1: np.ndarray, z2: np.ndarray, lengthscale_z: float) -> np.ndarray:
    """Normalised SE kernel on the fidelity, exp(-0.5 ((z - z') / l_z)^2), shape (n, m).

    An infinite length scale gives a kernel of ones (no fidelity dimension).
    """
    z1 = np.asarray(z1, dtype=float).reshape(-1)
    z2 = np.asarray(z2, dtype=float).reshape(-1)
    if not lengthscale_z > 0:
        raise ValueError(f"lengthscale_z must be > 0, got lengthscale_z={lengthscale_z!r}")
    if np.isinf(lengthscale_z):
        return np.ones((z1.size, z2.size))
    if z2.size > 1 and np.all(z2 == z2[0]):
        # NOTE: the acquisition's queries share one fidelity (2000 candidates at z_max, say):
        # one column of n exponentials, repeated, instead of n x m; the same values elementwise.
        # It was a fifth of GP.means_and_std's time on 100 rows and 2000 candidates.
        column = np.exp(-0.5 * ((z1 - z2[0]) / lengthscale_z) ** 2)
        return np.repeat(column[:, None], z2.size, axis=1)
    diff = (z1[:, None] - z2[None, :]) / lengthscale_z
    return np.exp(-0.5 * diff**2)


def product_kernel(
    X1: np.ndarray,
    z1: np.ndarray | None,
    X2: np.ndarray,
    z2: np.ndarray | None,
    ls_x: np.ndarray,
    ls_z: float,
    variance: float,
) -> np.ndarray:
    """k((x,z),(x',z')) = variance * k_SE(x,x') * k_SE(z,z') (paper eq. 7), shape (n, m).

    With z1 or z2 None (or ls_z infinite or nan) the fidelity factor is 1: SE kernel on x only.
    """
    kx = se_kernel(X1, X2, ls_x, variance)
    if z1 is None or z2 is None or not np.isfinite(ls_z):
        return kx
    return kx * fidelity_kernel(z1, z2, ls_z)


def kernel_correlation(
    X1: np.ndarray,
    z1: np.ndarray | None,
    X2: np.ndarray,
    z2: np.ndarray | None,
    ls_x: np.ndarray,
    ls_z: float,
) -> np.ndarray:
    """The product kernel normalised so that k(p, p) = 1, shape (n, m), values in (0, 1].

    Used to pick the policy-transfer source (paper 3.4) and for BOCA's information gap xi.
    """
    return product_kernel(X1, z1, X2, z2, ls_x, ls_z, 1.0)


def lengthscale_factor(z: np.ndarray, slope: float) -> np.ndarray:
    """r(z) = 1 + a (1 - z): the factor of the x length scales at fidelity z (z_max = 1).

    l_x(z) = l_x0 r(z); a > 0 makes the kernel broader in x at low fidelity, r(z_max) = 1.
    """
    z = np.asarray(z, dtype=float).reshape(-1)
    r = 1.0 + slope * (1.0 - z)
    if not np.all(r > 0):
        raise ValueError(f"slope must keep 1 + slope (1 - z) > 0, got slope={slope!r}")
    return r


def fidelity_x_kernel(
    sqdist: np.ndarray, r1: np.ndarray, r2: np.ndarray, dim: int
) -> tuple[np.ndarray, np.ndarray]:
    """Gibbs SE kernel on x with length scales l_x0 r(z), and 2 / (r1^2 + r2^2), both (n, m).

    sqdist: sum_j ((x_j - x'_j) / l_x0_j)^2, shape (n, m); r1 (n,), r2 (m,): r(z) of each row.
    k_x = (2 r r' / (r^2 + r'^2))^(d/2) exp(-sqdist / (r^2 + r'^2))   (Gibbs 1997, Paciorek 2004)
    is positive definite for any positive r (each dimension's length scale l_x0_j r(z)), and is
    exp(-sqdist / 2) when r = r' = 1. The second output is the factor of the x gradients
    (d k_x / d x = -k_x (x - x') / l_x0^2 times it).
    """
    R = r1[:, None] ** 2 + r2[None, :] ** 2
    pref = (2.0 * r1[:, None] * r2[None, :] / R) ** (0.5 * dim)
    return pref * np.exp(-sqdist / R), 2.0 / R


def kumaraswamy_warp(z: np.ndarray | float, a: float, b: float) -> np.ndarray:
    """w(z) = 1 - (1 - z^a)^b, the Kumaraswamy CDF (BoTorch's ``Warp``), z in [0, 1], (m,).

    Monotone, w(0) = 0 and w(1) = 1; a = b = 1 is the identity. The fidelity kernel on w(z)
    lets l_z steps of Algorithm 1 be short where f changes fast in z and long where it does not.
    """
    z = np.clip(np.asarray(z, dtype=float).reshape(-1), 0.0, 1.0)
    if not (a > 0 and b > 0):
        raise ValueError(f"a and b must be > 0, got a={a!r}, b={b!r}")
    return 1.0 - (1.0 - z**a) ** b


def kumaraswamy_unwarp(w: np.ndarray | float, a: float, b: float) -> np.ndarray:
    """The inverse of kumaraswamy_warp: z = (1 - (1 - w)^(1/b))^(1/a), w in [0, 1], (m,)."""
    w = np.clip(np.asarray(w, dtype=float).reshape(-1), 0.0, 1.0)
    if not (a > 0 and b > 0):
        raise ValueError(f"a and b must be > 0, got a={a!r}, b={b!r}")
    return (1.0 - (1.0 - w) ** (1.0 / b)) ** (1.0 / a)


def kumaraswamy_log_gradients(
    z: np.ndarray, a: float, b: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """w(z), d w / d log a and d w / d log b, each (m,) (0 where a term's limit is 0)."""
    z = np.clip(np.asarray(z, dtype=float).reshape(-1), 0.0, 1.0)
    p = z**a
    q = 1.0 - p
    w = 1.0 - q**b
    with np.errstate(divide="ignore", invalid="ignore"):
        log_z = np.where(z > 0, np.log(np.where(z > 0, z, 1.0)), 0.0)
        log_q = np.where(q > 0, np.log(np.where(q > 0, q, 1.0)), 0.0)
        q_b1 = np.where(q > 0, q ** (b - 1.0), 0.0) if b < 1 else q ** (b - 1.0)
    dw_dlog_a = a * b * q_b1 * p * log_z
    dw_dlog_b = -b * q**b * log_q
    return w, dw_dlog_a, dw_dlog_b
