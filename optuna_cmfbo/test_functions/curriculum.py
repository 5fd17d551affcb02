"""Curriculum-shaped synthetic functions: where low fidelities guide, and where they mislead.

- ``Curriculum``: curriculum-shaped (the paper's section 3.2 observation): the optimal regions at
  different z overlap, the optimum sharpens and local optima appear as z grows, and low fidelities
  compress and warp the value scale, so the values shift with z in a way neither a flat (BOCA) nor a
  quadratic (FABOLAS) fidelity model predicts.
- ``Misleading``: the optimum at low z is far from the one at z_max.

Notations as in :mod:`optuna_cmfbo.test_functions.base`.
"""

from __future__ import annotations

import numpy as np

from optuna_cmfbo.test_functions.base import MultiFidelityFunction, _gaussian_bump, _quadratic_cost

__all__ = ["Curriculum", "Misleading"]


# Centre of the optimum at z_max for Curriculum, for up to 12 dimensions (the first d are used).
_CURRICULUM_CENTRE = (0.62, 0.28, 0.71, 0.43, 0.35, 0.57, 0.24, 0.66, 0.48, 0.31, 0.74, 0.53)


class Curriculum(MultiFidelityFunction):
    r"""Curriculum-shaped: the optimum sharpens as z grows, low fidelities compress the values.

    .. math::

        f(x, z) = l(z) + (1 - l(z))\,\phi_{\kappa(z)}\big(q(x, z)\big),\qquad
        q(x, z) = \max\big(u(x, z),\; z\,D(x)\big)

        u(x, z) = \exp\!\big(-\lVert x - c(z)\rVert^2 / (2 w(z)^2)\big),\quad
        c(z) = c^* + (1 - z)\,\delta,\quad w(z) = w_0^{1-z} w_1^{z}

        D(x) = \max_k h_k \exp\!\big(-\lVert x - p_k\rVert^2 / (2\omega^2)\big),\quad
        p_k = c^* \pm 0.5\,e_k \ (\text{towards the centre of the box}),\ k < \min(d, 4)

        \phi_\kappa(q) = \frac{1 - e^{-\kappa q}}{1 - e^{-\kappa}}\ (\phi_0(q) = q),\quad
        \kappa(z) = 4 (1 - z),\quad l(z) = 0.5 (1 - z)

    on x in [0, 1]^d, with w_0 = 0.4, w_1 = 0.15, |delta| = 0.1 (alternating signs), h_k = 0.55 +
    0.05 k, omega = 0.08. At z = 0 the function is one broad bump whose top half covers most of the
    box, its values squeezed into [0.5, 1] and saturated by phi (many x look nearly optimal, as an
    easy task that most hyperparameters solve); as z grows the bump narrows, drifts by 0.1 onto c*
    (the optimal regions overlap) and local optima D appear. At z = 1, f = max(u, D) whose unique
    maximum is f(c*, 1) = 1 (the distractors' heights are <= 0.7 and u(p_k, 1) < 0.005).

    Cost: lambda(z) = 0.1 + 0.9 z^2 (the shape of BOCA's costs; lambda(z_max) = 1).
    """

    name = "curriculum"
    reference = "this project (after the paper's section 3.2 and Fig. 3: overlapping optima)"
    default_targets = (0.1, 0.05, 0.02)
    _W0 = 0.4
    _W1 = 0.15
    _DRIFT = 0.1
    _KAPPA0 = 4.0
    _LOW = 0.5
    _OMEGA = 0.08

    def __init__(self, dim: int = 3, *, noise_std: float = 0.0) -> None:
        super().__init__(noise_std=noise_std)
        if not (isinstance(dim, int) and 1 <= dim <= len(_CURRICULUM_CENTRE)):
            max_dim = len(_CURRICULUM_CENTRE)
            raise ValueError(f"dim must be an int in [1, {max_dim}], got dim={dim!r}")
        self.dim = dim
        self.bounds = np.tile([0.0, 1.0], (dim, 1))
        centre = np.array(_CURRICULUM_CENTRE[:dim])
        signs = np.array([(-1.0) ** i for i in range(dim)])
        self._centre = centre
        self._drift = self._DRIFT * signs / np.linalg.norm(signs)
        n_distractors = min(dim, 4)
        towards_middle = np.where(centre[:n_distractors] < 0.5, 1.0, -1.0)
        self._distractors = centre + 0.5 * np.eye(dim)[:n_distractors] * towards_middle[:, None]
        self._heights = 0.55 + 0.05 * np.arange(n_distractors)
        self.optimizers = centre[None, :].copy()
        self.optimal_value = 1.0

    def _value(self, X: np.ndarray, z: np.ndarray) -> np.ndarray:
        centre = self._centre + (1.0 - z)[:, None] * self._drift  # (m, d)
        width = self._W0 ** (1.0 - z) * self._W1**z  # (m,)
        u = _gaussian_bump(X, centre, width)
        bumps = _gaussian_bump(X[:, None, :], self._distractors[None, :, :], self._OMEGA)
        distractor = np.max(self._heights * bumps, axis=1)  # (m,)
        q = np.maximum(u, z * distractor)
        kappa = self._KAPPA0 * (1.0 - z)
        safe_kappa = np.where(kappa > 1e-9, kappa, 1.0)
        warped = np.where(kappa > 1e-9, np.expm1(-safe_kappa * q) / np.expm1(-safe_kappa), q)
        low = self._LOW * (1.0 - z)
        return low + (1.0 - low) * warped

    def _cost(self, z: np.ndarray) -> np.ndarray:
        return _quadratic_cost(z, 0.1, 0.9)


class Misleading(MultiFidelityFunction):
    r"""Low fidelities mislead: the optimum for z < 0.8 is far from the one at z_max.

    .. math::

        f(x, z) = \max\big((1 - 0.4 z)\,A(x),\; z^3 B(x)\big),\quad
        A(x) = e^{-\lVert x - a\rVert^2 / (2 \cdot 0.2^2)},\quad
        B(x) = e^{-\lVert x - b\rVert^2 / (2 \cdot 0.2^2)}

    on x in [0, 1]^2, a = (0.25, 0.3), b = (0.75, 0.8) (0.71 apart). Below z ~ 0.8 (where z^3 =
    1 - 0.4 z) the maximum is A's, at a; at z = 1 it is B's, f(b, 1) = 1, while A's bump is a local
    optimum of height 0.6. The two bumps are equally broad, so that at z_max alone the optimum is
    as easy to find as the decoy (an earlier B of width 0.1 was a needle that no GP sampler found
    within 80 evaluations at z_max, which left nothing to compare). Cost: lambda(z) = 0.1 + 0.9 z^2,
    as for ``Curriculum``.
    """

    name = "misleading"
    reference = "this project (issue 2: a function whose low fidelities mislead)"
    default_targets = (0.1, 0.05, 0.02)
    _A = np.array([0.25, 0.3])
    _B = np.array([0.75, 0.8])

    def __init__(self, *, noise_std: float = 0.0) -> None:
        super().__init__(noise_std=noise_std)
        self.dim = 2
        self.bounds = np.tile([0.0, 1.0], (2, 1))
        self.optimizers = self._B[None, :].copy()
        self.optimal_value = 1.0

    @property
    def decoys(self) -> np.ndarray:
        """The local optimum a at z_max (height 0.6) that the low fidelities favour."""
        return self._A[None, :].copy()

    def _value(self, X: np.ndarray, z: np.ndarray) -> np.ndarray:
        low = (1.0 - 0.4 * z) * _gaussian_bump(X, self._A, 0.2)
        high = z**3 * _gaussian_bump(X, self._B, 0.2)
        return np.maximum(low, high)

    def _cost(self, z: np.ndarray) -> np.ndarray:
        return _quadratic_cost(z, 0.1, 0.9)
