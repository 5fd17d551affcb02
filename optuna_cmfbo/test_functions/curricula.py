"""Three curriculum-shaped multi-fidelity functions the first set lacked (issue 6).

Each is data in the style of BoTorch's test functions (``dim``, ``bounds``, ``optimizers``,
``optimal_value``, a cost), to MAXIMISE over x in [0, 1]^d and z in [0, 1], z_max = 1 the task:

- ``Narrowing``: the optimum narrows fourfold as z rises (width 0.4 at z = 0, 0.1 at z_max) and
  drifts slightly; at z_max alone it is a narrow peak on a low shoulder among local optima.
- ``BiasedNoisy``: the low fidelities are biased (scaled, shifted, tilted) and noisier than z_max:
  their own observation noise has std 0.15 (1 - z), 0 at z_max, which a homoscedastic GP misreads.
- ``PartialInformative``: the low fidelities inform only two of the four parameters; the other two
  matter only as z approaches z_max.

Registered in ``optuna_cmfbo.test_functions.FUNCTIONS`` (``get_function`` and the race's
``--function`` choices). Notations as in :mod:`~optuna_cmfbo.test_functions.base`: X (m, d),
z (m,); values, costs and noise std (m,).
"""

from __future__ import annotations

import numpy as np

from optuna_cmfbo.test_functions.base import MultiFidelityFunction, _gaussian_bump

__all__ = ["BiasedNoisy", "Narrowing", "PartialInformative"]


def _curriculum_cost(z: np.ndarray) -> np.ndarray:
    """lambda(z) = 0.1 + 0.9 z^2 (as ``Curriculum``; lambda(z_max) = 1)."""
    return 0.1 + 0.9 * z**2


class Narrowing(MultiFidelityFunction):
    r"""An optimum that narrows fourfold as z rises, on a low shoulder, among local optima.

    .. math::

        f(x, z) = \max\big(u(x, z),\; S(x),\; z\,D(x)\big),\quad
        u(x, z) = e^{-\lVert x - c(z)\rVert^2 / (2 w(z)^2)},\quad
        c(z) = c^* + (1 - z)\,\delta,\quad w(z) = w_0^{1-z} w_1^{z}

        S(x) = 0.4\, e^{-\lVert x - c^*\rVert^2 / (2 \cdot 0.3^2)},\quad
        D(x) = \max_{k<3} h_k\, e^{-\lVert x - p_k\rVert^2 / (2 \cdot 0.1^2)}

    on x in [0, 1]^4, c* = (0.3, 0.65, 0.45, 0.7), w_0 = 0.4, w_1 = 0.1, delta = 0.025 (1, -1, 1,
    -1) (|delta| = 0.05), h = (0.5, 0.55, 0.6) at p_0 = (0.8, 0.2, 0.5, 0.4), p_1 = (0.15, 0.15,
    0.85, 0.2), p_2 = (0.75, 0.85, 0.1, 0.8) (each more than 0.6 from c*). At z = 0 one broad bump
    (width 0.4; its top half fills a quarter of the box) points at c* to within 0.05; at z_max the
    optimum is a peak of width 0.1 (regret <= 0.05 needs ||x - c*|| <= 0.032), rising from a
    shoulder of height 0.4 and width 0.3 that a z_max-only search can follow, with three narrow
    local optima of 0.5-0.6 that only high fidelities show. Maximum f(c*, 1) = 1; min over the box
    at z_max about 1e-4 (range about 1). Cost: lambda(z) = 0.1 + 0.9 z^2.
    """

    name = "narrowing"
    reference = "this project (issue 6: an optimum that narrows as z rises)"
    default_targets = (0.1, 0.05, 0.02)
    _CENTRE = np.array([0.3, 0.65, 0.45, 0.7])
    _DRIFT = 0.025 * np.array([1.0, -1.0, 1.0, -1.0])
    _W0 = 0.4
    _W1 = 0.1
    _PEAKS = np.array([[0.8, 0.2, 0.5, 0.4], [0.15, 0.15, 0.85, 0.2], [0.75, 0.85, 0.1, 0.8]])
    _HEIGHTS = np.array([0.5, 0.55, 0.6])

    def __init__(self, *, noise_std: float = 0.0) -> None:
        super().__init__(noise_std=noise_std)
        self.dim = 4
        self.bounds = np.tile([0.0, 1.0], (4, 1))
        self.optimizers = self._CENTRE[None, :].copy()
        self.optimal_value = 1.0

    def _value(self, X: np.ndarray, z: np.ndarray) -> np.ndarray:
        centre = self._CENTRE + (1.0 - z)[:, None] * self._DRIFT
        width = self._W0 ** (1.0 - z) * self._W1**z
        u = _gaussian_bump(X, centre, width)
        shoulder = 0.4 * _gaussian_bump(X, self._CENTRE, 0.3)
        bumps = _gaussian_bump(X[:, None, :], self._PEAKS[None], 0.1)  # (m, 3)
        peaks = np.max(self._HEIGHTS * bumps, axis=1)
        return np.maximum(np.maximum(u, shoulder), z * peaks)

    def _cost(self, z: np.ndarray) -> np.ndarray:
        return _curriculum_cost(z)


class BiasedNoisy(MultiFidelityFunction):
    r"""Low fidelities biased and noisier than z_max: their noise std falls with z to 0 at z_max.

    .. math::

        f(x, z) = (1 - 0.5 (1 - z))\, g\big(x - (1 - z)\,\delta\big) + 0.15 (1 - z)\, v^\top x,
        \quad g(x) = \max\big(e^{-\lVert x - c\rVert^2 / (2 \cdot 0.2^2)},\;
        0.7\, e^{-\lVert x - a\rVert^2 / (2 \cdot 0.2^2)}\big)

        y = f(x, z) + \varepsilon,\quad \varepsilon \sim N\big(0, s(z)^2\big),\quad
        s(z) = 0.15 (1 - z)

    on x in [0, 1]^3, c = (0.7, 0.3, 0.6), a = (0.25, 0.75, 0.3), delta = (-0.12, 0.1, -0.08),
    v = (-1, 1, -1) / sqrt(3). Low fidelities halve the scale, shift the landscape by up to
    |delta| = 0.18 and tilt it towards the decoy a: at z = 0 the optimum's image, 0.18 from c, is
    worth 0.44 and the decoy 0.40, over a range of 0.61. Every observation below z_max carries
    noise of std up to 0.15 (a quarter of that range), none at z_max. ``fidelity_noise_std(z)`` =
    s(z); it adds to the race's ``--noise`` in quadrature. Maximum f(c, 1) = 1; min over the box
    at z_max about 1e-4 (range about 1). Cost: lambda(z) = 0.1 + 0.9 z^2.
    """

    name = "biased-noisy"
    reference = "this project (issue 6: biased low fidelities whose noise falls with z)"
    default_targets = (0.1, 0.05, 0.02)
    _C = np.array([0.7, 0.3, 0.6])
    _A = np.array([0.25, 0.75, 0.3])
    _SHIFT = np.array([-0.12, 0.1, -0.08])
    _TILT = np.array([-1.0, 1.0, -1.0]) / np.sqrt(3.0)
    _NOISE0 = 0.15

    def __init__(self, *, noise_std: float = 0.0) -> None:
        super().__init__(noise_std=noise_std)
        self.dim = 3
        self.bounds = np.tile([0.0, 1.0], (3, 1))
        self.optimizers = self._C[None, :].copy()
        self.optimal_value = 1.0

    @property
    def decoys(self) -> np.ndarray:
        """The local optimum a at z_max (height 0.7) that the low fidelities favour."""
        return self._A[None, :].copy()

    def _value(self, X: np.ndarray, z: np.ndarray) -> np.ndarray:
        low = 1.0 - z
        shifted = X - low[:, None] * self._SHIFT
        top = _gaussian_bump(shifted, self._C, 0.2)
        g = np.maximum(top, 0.7 * _gaussian_bump(shifted, self._A, 0.2))
        return (1.0 - 0.5 * low) * g + 0.15 * low * (X @ self._TILT)

    def _fidelity_noise_std(self, z: np.ndarray) -> np.ndarray:
        return self._NOISE0 * (1.0 - z)

    def _cost(self, z: np.ndarray) -> np.ndarray:
        return _curriculum_cost(z)


class PartialInformative(MultiFidelityFunction):
    r"""Low fidelities inform only x_0, x_1; x_2, x_3 matter only as z approaches z_max.

    .. math::

        f(x, z) = A(x_0, x_1)\,\big(1 - z^2 + z^2 B(x_2, x_3)\big),\quad
        A = e^{-\lVert (x_0, x_1) - a\rVert^2 / (2 \cdot 0.15^2)},\quad
        B = e^{-\lVert (x_2, x_3) - b\rVert^2 / (2 \cdot 0.12^2)}

    on x in [0, 1]^4, a = (0.35, 0.6), b = (0.7, 0.25). At z = 0, f = A: x_2 and x_3 have no
    effect (as an easy task that some hyperparameters do not touch); their effect grows as z^2
    (a quarter of the value at z = 0.5), so a GP with one set of length scales for every fidelity
    (eq. 7 of the paper) sees them as nearly irrelevant from low-fidelity data. Maximum
    f((a, b), 1) = 1; min at z_max about 0 (range about 1). Cost: lambda(z) = 0.1 + 0.9 z^2.
    """

    name = "partial"
    reference = "this project (issue 6: low fidelities informative for some parameters only)"
    default_targets = (0.1, 0.05, 0.02)
    _A = np.array([0.35, 0.6])
    _B = np.array([0.7, 0.25])

    def __init__(self, *, noise_std: float = 0.0) -> None:
        super().__init__(noise_std=noise_std)
        self.dim = 4
        self.bounds = np.tile([0.0, 1.0], (4, 1))
        self.optimizers = np.concatenate([self._A, self._B])[None, :]
        self.optimal_value = 1.0

    def _value(self, X: np.ndarray, z: np.ndarray) -> np.ndarray:
        a = _gaussian_bump(X[:, :2], self._A, 0.15)
        b = _gaussian_bump(X[:, 2:], self._B, 0.12)
        return a * (1.0 - z**2 + z**2 * b)

    def _cost(self, z: np.ndarray) -> np.ndarray:
        return _curriculum_cost(z)
