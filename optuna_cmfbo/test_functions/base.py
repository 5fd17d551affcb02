"""The base class of the synthetic multi-fidelity functions, and their shared shapes.

A function with a continuous fidelity z in [0, 1], to MAXIMISE, is declared as data in the style of
BoTorch's test functions: a name, the dimension ``dim`` of x, ``bounds`` of x, the known maximisers
``optimizers`` and ``optimal_value`` at z_max = 1 (the original task), a cost ``cost(z)`` that grows
with z, an optional noise level, and the formula in its docstring. ``value(X, z)`` is the
noise-free value; ``make_objective`` wraps a function as an Optuna objective that asks for x and z
with ``trial.suggest_float`` and records the evaluation's cost as the ``cost`` user attribute
(docs/attributes.md).

Notations: m query points, d = ``dim``; ``X`` is (m, d) in the function's own units (inside
``bounds``), ``z`` a float or (m,) array in [0, 1]; values and costs are (m,).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from optuna_cmfbo.attributes import COST

if TYPE_CHECKING:
    import optuna

__all__ = ["Z_MAX", "Z_MIN", "MultiFidelityFunction"]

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
        decoys: (k, d) local maximisers of f(., z_max) below the optimum that the low
            fidelities rate at least as high as the optimum (a property; empty (0, d) where the
            function has none): where a multi-fidelity sampler may be led astray.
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
        self._value_range: float | None = None

    @property
    def decoys(self) -> np.ndarray:
        """(k, d) local maximisers at z_max that the low fidelities favour; (0, d) here."""
        return np.empty((0, self.dim))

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

    def fidelity_noise_std(self, z: float | np.ndarray) -> np.ndarray:
        """The function's own observation noise std at fidelity z, shape (m,) (default: none).

        A function whose low fidelities are noisy overrides ``_fidelity_noise_std``; it adds to
        ``noise_std`` in quadrature in ``evaluate`` and ``make_objective``.
        """
        z_arr = np.atleast_1d(np.asarray(z, dtype=float))
        return self._fidelity_noise_std(self._check_z(z_arr, z_arr.shape[0]))

    def _fidelity_noise_std(self, z: np.ndarray) -> np.ndarray:
        return np.zeros_like(z)

    def evaluate(
        self, X: np.ndarray, z: float | np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """f(X, z) plus Gaussian noise from ``rng``, std sqrt(noise_std^2 + fidelity_noise_std^2).

        Noise-free where both are 0.
        """
        values = self.value(X, z)
        std = np.hypot(self.noise_std, self._fidelity_noise_std(self._check_z(z, values.shape[0])))
        if np.any(std > 0.0):
            generator = rng if rng is not None else np.random.default_rng()
            values = values + std * generator.normal(0.0, 1.0, size=values.shape)
        return values

    def value_range(self) -> float:
        """optimal_value - min f(., z_max) over the box, the scale of regrets and of race noise.

        The minimum is searched (cached per instance): the lowest of 4096 scrambled Sobol points
        (seed 0) polished by L-BFGS-B from the 8 lowest.
        """
        if self._value_range is None:
            from scipy.optimize import minimize
            from scipy.stats import qmc

            lo, hi = self.bounds[:, 0], self.bounds[:, 1]
            X = lo + (hi - lo) * qmc.Sobol(self.dim, seed=0).random(4096)
            values = self.value(X, Z_MAX)
            lowest = float(values.min())
            for x0 in X[np.argsort(values)[:8]]:
                res = minimize(
                    lambda x: float(self.value(x[None, :], Z_MAX)[0]),
                    x0,
                    method="L-BFGS-B",
                    bounds=self.bounds,
                )
                lowest = min(lowest, float(res.fun))
            self._value_range = float(self.optimal_value - lowest)
        return self._value_range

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
        lambda(z) and returns f(x, z) plus noise (std sqrt(noise^2 + fidelity_noise_std(z)^2)).
        ``noise`` overrides ``noise_std``; with ``seed``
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
            std = math.hypot(noise_std, float(self._fidelity_noise_std(np.array([z]))[0]))
            if std > 0.0:
                rng = fallback_rng if seed is None else np.random.default_rng([seed, trial.number])
                value += float(rng.normal(0.0, std))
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
