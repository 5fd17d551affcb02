"""Standard functions with a continuous fidelity from the multi-fidelity literature, as in BOCA.

Kandasamy et al., "Multi-fidelity Bayesian optimisation with continuous approximations", ICML
2017, and its code in dragonfly: ``CurrinExponential``, ``Branin``, ``Hartmann3``, ``Hartmann6``.

Notations as in :mod:`optuna_cmfbo.test_functions.base`.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from optuna_cmfbo.test_functions.base import MultiFidelityFunction, _quadratic_cost

__all__ = ["Branin", "CurrinExponential", "Hartmann3", "Hartmann6"]


class CurrinExponential(MultiFidelityFunction):
    r"""Currin et al.'s exponential function with BOCA's continuous fidelity.

    .. math::

        f(x, z) = \Big(1 - (0.9 + 0.1 z)\, e^{-1/(2 x_2)}\Big)
        \frac{2300 x_1^3 + 1900 x_1^2 + 2092 x_1 + 60}{100 x_1^3 + 500 x_1^2 + 4 x_1 + 20}

    on x in [0, 1]^2 (e^{-1/(2 x_2)} = 0 at x_2 = 0). z = 1 gives the original function (Currin et
    al. 1991); the fidelity perturbs the exponential's coefficient by 0.1 as in dragonfly's
    ``mf_currin_exp`` (there z = 0 is the original). The maximum, at every z, is at x_2 = 0,
    x_1 = 0.21667: 13.79872. Cost: lambda(z) = 0.1 + z^2 (BOCA).
    """

    name = "currin"
    reference = (
        "Currin et al., JASA 1991; multi-fidelity form and cost after Kandasamy et al., ICML 2017"
    )
    default_targets = (0.5, 0.1, 0.02)

    def __init__(self, *, noise_std: float = 0.0) -> None:
        super().__init__(noise_std=noise_std)
        self.dim = 2
        self.bounds = np.tile([0.0, 1.0], (2, 1))
        self.optimizers = np.array([[0.21666666120796818, 0.0]])
        self.optimal_value = 13.798722044728432

    def _value(self, X: np.ndarray, z: np.ndarray) -> np.ndarray:
        x1, x2 = X[:, 0], X[:, 1]
        with np.errstate(divide="ignore"):
            decay = np.exp(-1.0 / (2.0 * x2))  # 0 at x2 = 0
        rational = (2300 * x1**3 + 1900 * x1**2 + 2092 * x1 + 60) / (
            100 * x1**3 + 500 * x1**2 + 4 * x1 + 20
        )
        return (1.0 - (0.9 + 0.1 * z) * decay) * rational

    def _cost(self, z: np.ndarray) -> np.ndarray:
        return _quadratic_cost(z, 0.1, 1.0)


class Branin(MultiFidelityFunction):
    r"""The negated Branin function with BOCA's fidelity shifts, one fidelity z on all three.

    .. math::

        f(x, z) = -\Big(\big(x_2 - b(z) x_1^2 + c(z) x_1 - 6\big)^2
        + 10 (1 - t(z)) \cos x_1 + 10\Big)

        b(z) = \tfrac{5.1}{4\pi^2} - 0.01 (1 - z),\quad c(z) = \tfrac{5}{\pi} - 0.1 (1 - z),\quad
        t(z) = \tfrac{1}{8\pi} + 0.005 (1 - z)

    on x_1 in [-5, 10], x_2 in [0, 15]. BOCA (Kandasamy et al. 2017) gives each shift its own
    fidelity (p = 3); here z_1 = z_2 = z_3 = z. At z = 1 it is the original Branin function, with
    three maximisers (-pi, 12.275), (pi, 2.275), (9.42478, 2.475) of value -0.397887.
    Cost: lambda(z) = 0.05 + 0.95 z^2 (BOCA's cost for one fidelity).
    """

    name = "branin"
    reference = "Branin 1972; multi-fidelity form and cost after Kandasamy et al., ICML 2017"
    default_targets = (1.0, 0.1, 0.02)

    def __init__(self, *, noise_std: float = 0.0) -> None:
        super().__init__(noise_std=noise_std)
        self.dim = 2
        self.bounds = np.array([[-5.0, 10.0], [0.0, 15.0]])
        self.optimizers = np.array([[-math.pi, 12.275], [math.pi, 2.275], [3 * math.pi, 2.475]])
        self.optimal_value = -5.0 / (4.0 * math.pi)  # = -0.397887...

    def _value(self, X: np.ndarray, z: np.ndarray) -> np.ndarray:
        x1, x2 = X[:, 0], X[:, 1]
        b = 5.1 / (4 * math.pi**2) - 0.01 * (1.0 - z)
        c = 5.0 / math.pi - 0.1 * (1.0 - z)
        t = 1.0 / (8 * math.pi) + 0.005 * (1.0 - z)
        return -((x2 - b * x1**2 + c * x1 - 6.0) ** 2 + 10.0 * (1.0 - t) * np.cos(x1) + 10.0)

    def _cost(self, z: np.ndarray) -> np.ndarray:
        return _quadratic_cost(z, 0.05, 0.95)


class _Hartmann(MultiFidelityFunction):
    r"""The Hartmann function with BOCA's fidelity on the first coefficient.

    .. math::

        f(x, z) = \sum_{i=1}^{4} \alpha_i(z) \exp\Big(-\sum_{j=1}^{d} A_{ij} (x_j - P_{ij})^2\Big),
        \quad \alpha(z) = (1.0 - 0.1 (1 - z),\ 1.2,\ 3.0,\ 3.2)

    on x in [0, 1]^d; A and P are the standard Hartmann constants. z = 1 is the original function
    (maximised; the usual form is its negation, minimised). Cost: lambda(z) = 0.05 + 0.95 z^2
    (BOCA, one fidelity).
    """

    reference = "Hartmann; multi-fidelity form and cost after Kandasamy et al., ICML 2017"
    default_targets = (0.1, 0.05, 0.01)
    _ALPHA = np.array([1.0, 1.2, 3.0, 3.2])
    _A: ClassVar[np.ndarray]
    _P: ClassVar[np.ndarray]

    def __init__(self, *, noise_std: float = 0.0) -> None:
        super().__init__(noise_std=noise_std)
        self.dim = self._A.shape[1]
        self.bounds = np.tile([0.0, 1.0], (self.dim, 1))

    def _value(self, X: np.ndarray, z: np.ndarray) -> np.ndarray:
        alpha = np.tile(self._ALPHA, (X.shape[0], 1))  # (m, 4)
        alpha[:, 0] -= 0.1 * (1.0 - z)
        exponent = np.sum(self._A * (X[:, None, :] - self._P) ** 2, axis=-1)  # (m, 4)
        return np.sum(alpha * np.exp(-exponent), axis=1)

    def _cost(self, z: np.ndarray) -> np.ndarray:
        return _quadratic_cost(z, 0.05, 0.95)


class Hartmann3(_Hartmann):
    """Hartmann-3 with a continuous fidelity (see ``_Hartmann``); maximum 3.86278 at z = 1."""

    __doc__ = (__doc__ or "") + "\n" + (_Hartmann.__doc__ or "")
    name = "hartmann3"
    _A = np.array([[3.0, 10, 30], [0.1, 10, 35], [3.0, 10, 30], [0.1, 10, 35]])
    _P = 1e-4 * np.array(
        [[3689, 1170, 2673], [4699, 4387, 7470], [1091, 8732, 5547], [381, 5743, 8828]]
    )

    def __init__(self, *, noise_std: float = 0.0) -> None:
        super().__init__(noise_std=noise_std)
        self.optimizers = np.array([[0.1145888883, 0.5556488894, 0.8525469795]])
        self.optimal_value = 3.862779787332659


class Hartmann6(_Hartmann):
    """Hartmann-6 with a continuous fidelity (see ``_Hartmann``); maximum 3.32237 at z = 1."""

    __doc__ = (__doc__ or "") + "\n" + (_Hartmann.__doc__ or "")
    name = "hartmann6"
    _A = np.array(
        [
            [10, 3, 17, 3.5, 1.7, 8],
            [0.05, 10, 17, 0.1, 8, 14],
            [3, 3.5, 1.7, 10, 17, 8],
            [17, 8, 0.05, 10, 0.1, 14],
        ]
    )
    _P = 1e-4 * np.array(
        [
            [1312, 1696, 5569, 124, 8283, 5886],
            [2329, 4135, 8307, 3736, 1004, 9991],
            [2348, 1451, 3522, 2883, 3047, 6650],
            [4047, 8828, 8732, 5743, 1091, 381],
        ]
    )

    def __init__(self, *, noise_std: float = 0.0) -> None:
        super().__init__(noise_std=noise_std)
        self.optimizers = np.array(
            [[0.2016895097, 0.1500106962, 0.4768739666, 0.2753324309, 0.3116516152, 0.6573005341]]
        )
        self.optimal_value = 3.322368011415514
