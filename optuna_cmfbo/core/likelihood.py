"""Log marginal likelihood, and its gradient, of the fidelity GP with z-dependent x length scales
and z-dependent noise (``FidelityGP(fidelity_lengthscales=True)`` / ``fidelity_noise=True``).

The model (z in [0, 1], z_max = 1, u = 1 - z):

    k((x, z), (x', z')) = s^2 k_x(x, x'; z, z') exp(-0.5 (z - z')^2 / l_z^2)
    k_x = (2 r r' / (r^2 + r'^2))^(d/2) exp(-D / (r^2 + r'^2)),  D = sum_j ((x_j - x'_j) / l0_j)^2
    r(z) = 1 + a u                  x length scales l0 r(z): l0 at z_max, l0 (1 + a) at z_min
    noise variance at z: eta + c u^2      (eta at z_max; c = 0: homoscedastic)

With a = 0 and c = 0 it is the product SE kernel of paper eq. 7 (core.kernel.product_kernel).
With ``component`` the kernel has one more term, s1^2 exp(-0.5 D1) z^p z'^p, D1 the squared
distance of x under its own length scales l1: a part of f that only fidelities near z_max show
(``FidelityGP(fidelity_component=True)``; not with a != 0 or the warping of z).
With ``amplitude`` the first term carries g(z) g(z'), g(z) = exp(-b u), b >= 0 fitted: low
fidelities that compress the values (an easy task that most settings solve) as a smaller
amplitude of the same function, not as decorrelation (``FidelityGP(fidelity_amplitude=True)``).
GPy has no such kernel, so the fit is done here with scipy's L-BFGS-B on

    theta = (log l0 (d), log l_z, log s^2, log eta, [a], [c], [log a_w, log b_w],
             [log l1 (d), log s1^2, log p], [b])

([a] with fidelity_lengthscales, [c] with fidelity_noise, [b] with fidelity_amplitude; a, c
and b linear, so that 0 is inside their bounds and has a gradient), returning the negative log
marginal likelihood (minus the log priors with ``priors``) and its analytic gradient:
d nll / d theta = -0.5 sum_ij (alpha alpha^T - K^-1)_ij dK_ij / d theta.

Notations: n training rows, d dimension of x; X (n, d) in [0, 1]^d, z (n,), y (n,) standardised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import get_lapack_funcs

from optuna_cmfbo.core.kernel import (
    fidelity_x_kernel,
    kumaraswamy_log_gradients,
    sqdist_of_scaled,
)

# Priors with ``priors=True``: those of core.gp (Optuna GPSampler's), on the parameter values.
_LENGTHSCALE_PRIOR_RATE = 0.1
_VARIANCE_PRIOR = (2.0, 1.0)
_NOISE_PRIOR = (1.1, 30.0)
# The warping's concentrations a_w, b_w always carry BoTorch's prior (its Warp tutorial):
# log a_w, log b_w ~ Normal(0, 0.75). Without it the fit ran to the bounds (b_w = 0.2) on
# 40-60 points of `curriculum`, and Algorithm 1's steps near z_max shrank to 0.05 in z.
_WARP_LOG_PRIOR_VARIANCE = 0.75
# The power p of the component's weight z^p carries the same kind of prior, log p ~ N(0, 0.75).
_COMPONENT_LOG_POWER_PRIOR_VARIANCE = 0.75
# A failed Cholesky factorisation returns this value (and a zero gradient) so that L-BFGS-B
# backs off instead of stopping.
_BAD_VALUE = 1e25


@dataclass(frozen=True)
class Layout:
    """Which entries theta has: d log length scales, log l_z, log s^2, log eta, [a], [c],
    [log a_w, log b_w] (the Kumaraswamy warping of z, ``warp``), [log l1 (d), log s1^2, log p]
    (``component``), [b] (the amplitude's slope, ``amplitude``)."""

    dim: int
    slope: bool
    noise_slope: bool
    priors: bool = False
    lengthscale_z_prior: bool = True
    warp: bool = False
    component: bool = False
    amplitude: bool = False

    @property
    def size(self) -> int:
        return self.amplitude_index + int(self.amplitude)

    @property
    def amplitude_index(self) -> int:
        """Index of b in theta (where it would be without ``amplitude``)."""
        return self.component_index + (self.dim + 2) * int(self.component)

    def unpack_amplitude(self, theta: np.ndarray) -> float:
        """b of the amplitude g(z) = exp(-b (1 - z)); 0 without ``amplitude``."""
        return float(theta[self.amplitude_index]) if self.amplitude else 0.0

    @property
    def warp_index(self) -> int:
        """Index of log a_w in theta (where it would be without ``warp``)."""
        return self.dim + 3 + int(self.slope) + int(self.noise_slope)

    @property
    def component_index(self) -> int:
        """Index of the first log l1 in theta (where it would be without ``component``)."""
        return self.warp_index + 2 * int(self.warp)

    def unpack_warp(self, theta: np.ndarray) -> tuple[float, float]:
        """(a_w, b_w) of the warping w(z) = 1 - (1 - z^a_w)^b_w; (1, 1) without ``warp``."""
        if not self.warp:
            return 1.0, 1.0
        i = self.warp_index
        return float(np.exp(theta[i])), float(np.exp(theta[i + 1]))

    def unpack_component(self, theta: np.ndarray) -> tuple[np.ndarray | None, float, float]:
        """(l1 (d,), s1^2, p) of the z-weighted component; (None, 0, 1) without ``component``."""
        if not self.component:
            return None, 0.0, 1.0
        i = self.component_index
        l1 = np.exp(theta[i : i + self.dim])
        s1, p = (float(v) for v in np.exp(theta[i + self.dim : i + self.dim + 2]))
        return l1, s1, p

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, float, float, float, float, float]:
        """(l0 (d,), l_z, s^2, eta, a, c); a = 0 and c = 0 where the layout has no entry."""
        d = self.dim
        l0 = np.exp(theta[:d])
        lz, s2, eta = (float(v) for v in np.exp(theta[d : d + 3]))
        i = d + 3
        a = float(theta[i]) if self.slope else 0.0
        i += int(self.slope)
        c = float(theta[i]) if self.noise_slope else 0.0
        return l0, lz, s2, eta, a, c

    def pack(
        self,
        l0: np.ndarray,
        lz: float,
        s2: float,
        eta: float,
        a: float,
        c: float,
        warp_a: float = 1.0,
        warp_b: float = 1.0,
        component: tuple[np.ndarray, float, float] | None = None,
        amplitude: float = 0.0,
    ) -> np.ndarray:
        """theta from the parameter values; ``component`` is (l1 (d,), s1^2, p), ``amplitude``
        the slope b."""
        parts = [np.log(np.asarray(l0, dtype=float)), np.log([lz, s2, eta])]
        if self.slope:
            parts.append(np.array([a]))
        if self.noise_slope:
            parts.append(np.array([c]))
        if self.warp:
            parts.append(np.log([warp_a, warp_b]))
        if self.component:
            if component is None:
                raise ValueError("a layout with a component needs component=(l1, s1^2, p)")
            l1, s1, p = component
            parts += [np.log(np.asarray(l1, dtype=float)), np.log([s1, p])]
        if self.amplitude:
            parts.append(np.array([amplitude]))
        return np.concatenate(parts)


def amplitude_weight(z: np.ndarray | float, slope: float) -> np.ndarray:
    """g(z) = exp(-slope (1 - z)) (n,), z clipped to [0, 1]: the amplitude of the product
    term at fidelity z relative to z_max (g(z_max) = 1; ones where slope = 0)."""
    z = np.clip(np.asarray(z, dtype=float).reshape(-1), 0.0, 1.0)
    if slope == 0.0:
        return np.ones_like(z)
    return np.exp(-slope * (1.0 - z))


def component_phi(z: np.ndarray | float, p: float) -> np.ndarray:
    """phi(z) = z^p (n,), z clipped to [0, 1]: ``component_weight`` without its derivative."""
    return np.clip(np.asarray(z, dtype=float).reshape(-1), 0.0, 1.0) ** p


def component_weight(z: np.ndarray, p: float) -> tuple[np.ndarray, np.ndarray]:
    """phi(z) = z^p, the weight of the z-weighted component, and d phi / d log p, both (n,).

    z in [0, 1] (clipped), z_max = 1: phi(z_max) = 1, phi(0) = 0 (the component is what only
    fidelities near z_max show); d phi / d log p = p z^p log z (0 at z = 0).
    """
    z = np.clip(np.asarray(z, dtype=float).reshape(-1), 0.0, 1.0)
    phi = component_phi(z, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_z = np.where(z > 0, np.log(np.where(z > 0, z, 1.0)), 0.0)
    return phi, p * phi * log_z


_POTRS, _POTRF, _POTRI = get_lapack_funcs(("potrs", "potrf", "potri"), (np.zeros((1, 1)),))


def _factor_and_solve(K: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float, np.ndarray] | None:
    """(K^-1 y, log det(L), K^-1) of a symmetric positive-definite K (n, n), which is
    overwritten; None if K is not positive definite.

    LAPACK's potrf, potrs and potri on K's own memory (K.T is K in Fortran order): the inverse
    from the factor (2 n^3 / 3 flops) instead of n solves of L L^T (2 n^3).
    """
    c, info = _POTRF(K.T, lower=True, overwrite_a=True, clean=True)
    if info != 0:
        return None
    L = np.asarray(c)
    alpha = _cho_solve(L, y)
    log_det_half = float(np.log(np.diag(L)).sum())
    inv, info = _POTRI(L, lower=True, overwrite_c=True)  # L is not needed after this
    if info != 0:
        return None
    inv = np.asarray(inv)  # its lower triangle; the upper one is L's zeros
    # inv + tril(inv, -1)^T without tril's copy: x + 0 off the diagonal (exactly x), and the
    # diagonal put back
    full = inv + inv.T
    np.fill_diagonal(full, inv.diagonal())
    return alpha, log_det_half, full


def _cho_solve(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(L L^T)^-1 B for the lower Cholesky factor L: ``scipy.linalg.cho_solve((L, True), B)``,
    the same LAPACK call without its input checks (L comes from a successful factorisation)."""
    x, info = _POTRS(L, B, lower=True, overwrite_b=False)
    if info != 0:
        raise np.linalg.LinAlgError(f"Cholesky solve failed (info {info})")
    return np.asarray(x)


def _sqdist(X: np.ndarray, lengthscales: np.ndarray) -> np.ndarray:
    """``scaled_sqdist(X, X, lengthscales)`` without its input checks (the same values)."""
    Xs = X / lengthscales
    sq = (Xs**2).sum(1)
    # NOTE: a second array, not Xs @ Xs.T, which numpy computes by another BLAS routine (syrk)
    return sqdist_of_scaled(Xs, sq, X / lengthscales, sq)


@dataclass(frozen=True)
class FidelityPairs:
    """What ``negative_log_likelihood`` needs of the training fidelities that no parameter
    changes (z itself, not its warping): dz2 = (z_i - z_j)^2 and -0.5 dz2, (n, n). A fit
    computes them once for its many evaluations (``fidelity_pairs``)."""

    dz2: np.ndarray
    half_negative_dz2: np.ndarray


def fidelity_pairs(z: np.ndarray) -> FidelityPairs:
    """The FidelityPairs of the training fidelities z (n,)."""
    dz = z[:, None] - z[None, :]
    dz2 = dz**2
    return FidelityPairs(dz2, -0.5 * dz2)


def negative_log_likelihood(
    theta: np.ndarray,
    X: np.ndarray,
    z: np.ndarray,
    y: np.ndarray,
    layout: Layout,
    pairs: FidelityPairs | None = None,
) -> tuple[float, np.ndarray]:
    """(-log p(y | X, z, theta) [- log prior], its gradient (layout.size,)) at theta.

    pairs: ``fidelity_pairs(z)``, if already computed (not used with ``layout.warp``, whose
    pairs depend on theta); the same values either way.
    """
    n, d = X.shape
    l0, lz, s2, eta, a, c = layout.unpack(theta)
    u = 1.0 - z
    D = _sqdist(X, l0)
    two_over_R: np.ndarray | None = None
    if layout.slope:
        r = 1.0 + a * u
        if not np.all(r > 0):
            return _BAD_VALUE, np.zeros(layout.size)
        kx, two_over_R = fidelity_x_kernel(D, r, r, d)
    else:
        kx = np.multiply(D, -0.5)  # exp(-0.5 D), D's own array kept for nothing else
        np.exp(kx, out=kx)
    if layout.warp:
        wz, dw_da, dw_db = kumaraswamy_log_gradients(z, *layout.unpack_warp(theta))
        dz = wz[:, None] - wz[None, :]
        dz2 = dz**2
        half_negative_dz2 = -0.5 * dz2
    else:
        if pairs is None:
            pairs = fidelity_pairs(z)
        dz2, half_negative_dz2 = pairs.dz2, pairs.half_negative_dz2
    # Ks = s2 kx exp(-0.5 dz2 / l_z^2), the same operations in place
    kz = half_negative_dz2 / lz**2
    np.exp(kz, out=kz)
    Ks = s2 * kx
    Ks *= kz
    if layout.amplitude:
        g = np.exp(-layout.unpack_amplitude(theta) * u)
        Ks *= np.outer(g, g)
    noise = eta + c * u**2
    l1, s1, p = layout.unpack_component(theta)
    if l1 is not None:
        phi, dphi = component_weight(z, p)
        K1 = _sqdist(X, l1)  # s1 exp(-0.5 D1) phi phi^T, in place
        K1 *= -0.5
        np.exp(K1, out=K1)
        K1 *= s1
        K1 *= np.outer(phi, phi)
        K = Ks + K1
    else:
        K = Ks.copy()
    K[np.diag_indices(n)] += noise
    factored = _factor_and_solve(K, y)
    if factored is None:
        return _BAD_VALUE, np.zeros(layout.size)
    alpha, log_det_half, K_inv = factored
    nll = 0.5 * float(y @ alpha) + log_det_half + 0.5 * n * np.log(2 * np.pi)
    W = np.outer(alpha, alpha)
    W -= K_inv
    WK = W * Ks
    grad_ll = np.empty(layout.size)  # d log p / d theta = 0.5 sum(W * dK)
    # length scales of x: dK/dlog l0_j = Ks (2 / R) (x_j - x'_j)^2 / l0_j^2 (2 / R = 1 when the
    # length scales do not depend on z)
    M = WK if two_over_R is None else WK * two_over_R
    Xs = X / l0
    grad_ll[:d] = 0.5 * (2.0 * (M.sum(1) @ Xs**2) - 2.0 * np.sum(Xs * (M @ Xs), axis=0))
    grad_ll[d] = 0.5 * float(np.sum(WK * dz2)) / lz**2  # dK/dlog l_z = Ks dz^2 / l_z^2
    grad_ll[d + 1] = 0.5 * float(WK.sum())  # dK/dlog s^2 = Ks
    w_diag = np.diag(W)
    grad_ll[d + 2] = 0.5 * float(w_diag.sum()) * eta  # dK/dlog eta = eta I
    i = d + 3
    if layout.slope:
        # log k_x = (d/2)(log 2 + log r + log r' - log R) - D / R, R = r^2 + r'^2
        R = r[:, None] ** 2 + r[None, :] ** 2
        dR = 2.0 * (r * u)[:, None] + 2.0 * (r * u)[None, :]
        q = u / r
        dlog = 0.5 * d * (q[:, None] + q[None, :] - dR / R) + D * dR / R**2
        grad_ll[i] = 0.5 * float(np.sum(WK * dlog))
        i += 1
    if layout.noise_slope:
        grad_ll[i] = 0.5 * float(np.sum(w_diag * u**2))
        i += 1
    if layout.warp:
        # dK/dlog a_w = -Ks (w - w') (dw - dw') / l_z^2, the same for b_w
        G = WK * dz / lz**2
        grad_ll[i] = -0.5 * float(np.sum(G * (dw_da[:, None] - dw_da[None, :])))
        grad_ll[i + 1] = -0.5 * float(np.sum(G * (dw_db[:, None] - dw_db[None, :])))
        log_w = theta[i : i + 2]
        nll += 0.5 * float(log_w @ log_w) / _WARP_LOG_PRIOR_VARIANCE
        grad_ll[i : i + 2] -= log_w / _WARP_LOG_PRIOR_VARIANCE
        i += 2
    if l1 is not None:
        # dK1/dlog l1_j = K1 (x_j - x'_j)^2 / l1_j^2; dK1/dlog s1^2 = K1;
        # dK1/dlog p = s1^2 k1 (dphi phi'^T + phi dphi'^T)
        M1 = W * K1
        Xs1 = X / l1
        grad_ll[i : i + d] = M1.sum(1) @ Xs1**2 - np.sum(Xs1 * (M1 @ Xs1), axis=0)
        grad_ll[i + d] = 0.5 * float(M1.sum())
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(phi > 0, dphi / np.where(phi > 0, phi, 1.0), 0.0)
        grad_ll[i + d + 1] = float(np.sum(M1 * ratio[:, None]))  # symmetric: twice the half
        log_p = float(theta[i + d + 1])
        nll += 0.5 * log_p**2 / _COMPONENT_LOG_POWER_PRIOR_VARIANCE
        grad_ll[i + d + 1] -= log_p / _COMPONENT_LOG_POWER_PRIOR_VARIANCE
    if layout.amplitude:
        # dKs/db = -Ks (u + u'): 0.5 sum(W Ks (-(u + u'))) = -sum_i u_i (W Ks 1)_i (symmetric)
        grad_ll[layout.amplitude_index] = -float(WK.sum(1) @ u)
    if layout.priors:
        ls_index = list(range(d)) + ([d] if layout.lengthscale_z_prior else [])
        if l1 is not None:
            ls_index += list(range(layout.component_index, layout.component_index + d))
        ls = np.exp(theta[ls_index])
        rate = _LENGTHSCALE_PRIOR_RATE
        nll += rate * float(np.sum(ls**2 + ls**-2))
        grad_ll[ls_index] -= rate * (2.0 * ls**2 - 2.0 * ls**-2)
        shape, b = _VARIANCE_PRIOR
        nll -= (shape - 1.0) * np.log(s2) - b * s2
        grad_ll[d + 1] += (shape - 1.0) - b * s2
        shape, b = _NOISE_PRIOR
        nll -= (shape - 1.0) * np.log(eta) - b * eta
        grad_ll[d + 2] += (shape - 1.0) - b * eta
        if l1 is not None:
            shape, b = _VARIANCE_PRIOR
            nll -= (shape - 1.0) * np.log(s1) - b * s1
            grad_ll[layout.component_index + d] += (shape - 1.0) - b * s1
    return float(nll), -grad_ll
