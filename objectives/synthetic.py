"""Synthetic multi-fidelity functions with a continuous fidelity z in [0, 1], to MAXIMISE.

Each function is declared as data in the style of BoTorch's test functions: a name, the
dimension ``dim`` of x, ``bounds`` of x, the known maximisers ``optimizers`` and ``optimal_value``
at z_max = 1 (the original task), a cost ``cost(z)`` that grows with z, an optional noise level,
and the formula in its docstring. ``value(X, z)`` is the noise-free value; ``make_objective`` wraps
a function as an Optuna objective that asks for x and z with ``trial.suggest_float`` and records
the evaluation's cost as the ``cost`` user attribute (docs/attributes.md).

Three kinds (SPEC section 4 and issue 2):

- ``Curriculum``: curriculum-shaped (the paper's section 3.2 observation): the optimal regions at
  different z overlap, the optimum sharpens and local optima appear as z grows, and low fidelities
  compress and warp the value scale, so the values shift with z in a way neither a flat (BOCA) nor a
  quadratic (FABOLAS) fidelity model predicts.
- ``Misleading``: the optimum at low z is far from the one at z_max.
- Standard functions with a continuous fidelity from the multi-fidelity literature, as in BOCA
  (Kandasamy et al., "Multi-fidelity Bayesian optimisation with continuous approximations", ICML
  2017, and its code in dragonfly): ``CurrinExponential``, ``Branin``, ``Hartmann3``, ``Hartmann6``.

Notations: m query points, d = ``dim``; ``X`` is (m, d) in the function's own units (inside
``bounds``), ``z`` a float or (m,) array in [0, 1]; values and costs are (m,).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from optuna_cmfbo.attributes import COST

if TYPE_CHECKING:
    import optuna

__all__ = [
    "FUNCTIONS",
    "Branin",
    "Curriculum",
    "CurrinExponential",
    "Hartmann3",
    "Hartmann6",
    "Misleading",
    "MultiFidelityFunction",
    "get_function",
]

Z_MIN = 0.0
Z_MAX = 1.0


class MultiFidelityFunction(ABC):
    """A function f(x, z) to maximise, with a cost lambda(z) and a known optimum at z_max = 1.

    Attributes (data, set by each subclass):
        name: registry name (see ``FUNCTIONS``).
        dim: d, the dimension of x.
        bounds: (d, 2) lower and upper bounds of x.
        optimizers: (k, d) the known maximisers of f(., z_max).
        optimal_value: f(optimizers, z_max).
        default_targets: regrets (optimal_value - best value at z_max) the race reports by default.
        reference: where the formula comes from.
        noise_std: std of the Gaussian noise ``evaluate`` and ``make_objective`` add (default 0).
    """

    name: ClassVar[str]
    reference: ClassVar[str]
    default_targets: ClassVar[tuple[float, ...]]
    dim: int
    bounds: np.ndarray
    optimizers: np.ndarray
    optimal_value: float

    def __init__(self, *, noise_std: float = 0.0) -> None:
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f"noise_std must be a finite number >= 0, got noise_std={noise_std!r}")
        self.noise_std = float(noise_std)

    @abstractmethod
    def _value(self, X: np.ndarray, z: np.ndarray) -> np.ndarray:
        """f(X (m, d), z (m,)) -> (m,), inputs already checked."""

    @abstractmethod
    def _cost(self, z: np.ndarray) -> np.ndarray:
        """lambda(z (m,)) -> (m,), non-decreasing in z."""

    def value(self, X: np.ndarray, z: float | np.ndarray) -> np.ndarray:
        """The noise-free value f(X, z), shape (m,), for X (m, d) and z a float or (m,)."""
        X_arr = np.asarray(X, dtype=float)
        if X_arr.ndim != 2 or X_arr.shape[1] != self.dim:
            raise ValueError(f"X must have shape (m, {self.dim}), got X.shape={X_arr.shape!r}")
        return self._value(X_arr, self._check_z(z, X_arr.shape[0]))

    def cost(self, z: float | np.ndarray) -> np.ndarray:
        """The cost lambda(z) of one evaluation at fidelity z (a float or (m,)), shape (m,)."""
        z_arr = np.atleast_1d(np.asarray(z, dtype=float))
        return self._cost(self._check_z(z_arr, z_arr.shape[0]))

    def evaluate(
        self, X: np.ndarray, z: float | np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """f(X, z) plus N(0, noise_std^2) noise from ``rng`` (noise-free when noise_std = 0)."""
        values = self.value(X, z)
        if self.noise_std > 0.0:
            generator = rng if rng is not None else np.random.default_rng()
            values = values + generator.normal(0.0, self.noise_std, size=values.shape)
        return values

    def regret(self, value: float | np.ndarray) -> np.ndarray:
        """Simple regret optimal_value - value (>= 0 for noise-free values at z_max)."""
        return self.optimal_value - np.asarray(value, dtype=float)

    @property
    def param_names(self) -> list[str]:
        """Names of the x parameters the objective suggests: x_0 .. x_{d-1}."""
        return [f"x_{i}" for i in range(self.dim)]

    def make_objective(
        self,
        *,
        noise: float | None = None,
        seed: int | None = None,
        fidelity_name: str = "z",
    ) -> Callable[[optuna.Trial], float]:
        """An Optuna objective evaluating this function.

        It asks ``z = trial.suggest_float(fidelity_name, 0.0, 1.0)`` first, then
        ``x_i = trial.suggest_float("x_i", low_i, high_i)``, sets the ``cost`` user attribute to
        lambda(z) and returns f(x, z) plus noise. ``noise`` overrides ``noise_std``; with ``seed``
        the noise of trial number n is drawn from ``default_rng([seed, n])``, so it does not depend
        on the order in which workers run trials.
        """
        noise_std = self.noise_std if noise is None else noise
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f"noise must be a finite number >= 0, got noise={noise!r}")
        if seed is not None and seed < 0:
            raise ValueError(f"seed must be >= 0, got seed={seed!r}")
        bounds = self.bounds
        names = self.param_names
        fallback_rng = np.random.default_rng()

        def objective(trial: optuna.Trial) -> float:
            z = trial.suggest_float(fidelity_name, Z_MIN, Z_MAX)
            x = np.array(
                [
                    trial.suggest_float(n, float(lo), float(hi))
                    for n, (lo, hi) in zip(names, bounds, strict=True)
                ]
            )
            trial.set_user_attr(COST, float(self.cost(z)[0]))
            value = float(self.value(x[None, :], z)[0])
            if noise_std > 0.0:
                rng = fallback_rng if seed is None else np.random.default_rng([seed, trial.number])
                value += float(rng.normal(0.0, noise_std))
            return value

        return objective

    def _check_z(self, z: float | np.ndarray, m: int) -> np.ndarray:
        z_arr = np.asarray(z, dtype=float)
        if z_arr.ndim == 0:
            z_arr = np.full(m, float(z_arr))
        if z_arr.shape != (m,):
            raise ValueError(f"z must be a float or have shape ({m},), got z.shape={z_arr.shape!r}")
        if not np.all((z_arr >= Z_MIN) & (z_arr <= Z_MAX)):
            raise ValueError(f"z must lie in [0, 1], got z={z!r}")
        return z_arr

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dim={self.dim}, noise_std={self.noise_std})"


def _quadratic_cost(z: np.ndarray, min_cost: float, scale: float) -> np.ndarray:
    """lambda(z) = min_cost + scale * z^2 (BOCA's single-fidelity cost shape)."""
    return min_cost + scale * z**2


def _gaussian_bump(X: np.ndarray, centre: np.ndarray, width: np.ndarray | float) -> np.ndarray:
    """exp(-||x - centre||^2 / (2 width^2)); X (m, d), centre (d,) or (m, d), width () or (m,)."""
    sq_dist = np.sum((X - centre) ** 2, axis=-1)
    return np.exp(-0.5 * sq_dist / np.asarray(width) ** 2)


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

    def _value(self, X: np.ndarray, z: np.ndarray) -> np.ndarray:
        low = (1.0 - 0.4 * z) * _gaussian_bump(X, self._A, 0.2)
        high = z**3 * _gaussian_bump(X, self._B, 0.2)
        return np.maximum(low, high)

    def _cost(self, z: np.ndarray) -> np.ndarray:
        return _quadratic_cost(z, 0.1, 0.9)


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


FUNCTIONS: dict[str, type[MultiFidelityFunction]] = {
    cls.name: cls
    for cls in (Curriculum, Misleading, CurrinExponential, Branin, Hartmann3, Hartmann6)
}


def get_function(name: str, **kwargs: Any) -> MultiFidelityFunction:
    """The function registered as ``name`` (a key of ``FUNCTIONS``), built with ``kwargs``."""
    if name not in FUNCTIONS:
        raise ValueError(f"function must be one of {sorted(FUNCTIONS)}, got function={name!r}")
    return FUNCTIONS[name](**kwargs)
