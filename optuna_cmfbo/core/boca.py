"""BOCA's fidelity rule (Kandasamy et al. 2017), the baseline of SPEC section 3.

x_t is chosen by UCB at z_max; then the fidelity is the cheapest z with lambda(z) < lambda(z_max)
whose posterior std at x_t exceeds

    gamma(z) = c * sqrt(kappa_0) * xi(z) * (lambda(z) / lambda(z_max))^q,
    xi(z)    = sqrt(1 - k_z(z, z_max)^2)          (normalised fidelity kernel: the information gap)

and z_max otherwise. q = 1/2 as in the authors' code (dragonfly), which also adapts the
coefficient c so that 25-50% of the recent queries land on z_max (ThresholdAdapter). The cost
lambda(z) is learned from the observed costs (CostModel).

Notations: k is the number of candidate fidelities; n the number of observed costs; d = dim x.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from optuna_cmfbo.core.gp import FidelityGP
from optuna_cmfbo.core.kernel import fidelity_kernel


class CostModel:
    """lambda(z): cost as a function of the fidelity, log-linear and non-decreasing.

    log lambda(z) = a + b z fitted by least squares on the observed (z, cost), with b clipped
    at >= 0 so that a higher fidelity never looks cheaper. With fewer than two distinct
    fidelities observed the model is constant (the mean cost, 1 before any observation), or
    follows prior_log_slope b0 around the observed mean when one is given.
    """

    def __init__(self, *, prior_log_slope: float | None = None) -> None:
        if prior_log_slope is not None and not prior_log_slope >= 0:
            raise ValueError(
                f"prior_log_slope must be >= 0, got prior_log_slope={prior_log_slope!r}"
            )
        self._prior_log_slope = prior_log_slope
        self._intercept = 0.0
        self._slope = 0.0
        self._n = 0

    @property
    def n_observations(self) -> int:
        """Number of costs given to the last fit()."""
        return self._n

    @property
    def log_slope(self) -> float:
        """b in log lambda(z) = a + b z."""
        return self._slope

    def fit(self, z: np.ndarray, cost: np.ndarray) -> None:
        """Fit on observed fidelities z (n,) and their costs (n,), costs > 0."""
        z = np.asarray(z, dtype=float).reshape(-1)
        cost = np.asarray(cost, dtype=float).reshape(-1)
        if z.shape != cost.shape:
            raise ValueError(f"z and cost must have the same shape, got {z.shape}, {cost.shape}")
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(cost)) and np.all(cost > 0)):
            raise ValueError(f"costs must be finite and > 0 and z finite, got cost={cost!r}")
        self._n = z.size
        if z.size == 0:
            self._intercept, self._slope = 0.0, 0.0
            return
        log_cost = np.log(cost)
        if np.unique(z).size < 2:
            self._slope = self._prior_log_slope or 0.0
            self._intercept = float(np.mean(log_cost) - self._slope * np.mean(z))
            return
        slope, intercept = np.polyfit(z, log_cost, 1)
        self._slope = max(float(slope), 0.0)
        # With the slope clipped, the least-squares intercept is the mean residual.
        self._intercept = float(np.mean(log_cost - self._slope * z))

    def predict(self, z: np.ndarray | float) -> np.ndarray:
        """lambda(z), same shape as z (a 0-d array for a float)."""
        z_arr = np.asarray(z, dtype=float)
        return np.exp(self._intercept + self._slope * z_arr)


def information_gap(z: np.ndarray, lengthscale_z: float, z_max: float = 1.0) -> np.ndarray:
    """xi(z) = sqrt(1 - k_z(z, z_max)^2) with the normalised SE fidelity kernel, shape (k,)."""
    k = fidelity_kernel(np.asarray(z, dtype=float).reshape(-1), np.array([z_max]), lengthscale_z)
    return np.sqrt(np.maximum(1.0 - k[:, 0] ** 2, 0.0))


def boca_threshold(
    z: np.ndarray,
    *,
    cost_model: CostModel,
    lengthscale_z: float,
    kappa0: float,
    q: float = 0.5,
    z_max: float = 1.0,
    coefficient: float = 1.0,
) -> np.ndarray:
    """gamma(z) = coefficient * sqrt(kappa0) * xi(z) * (lambda(z) / lambda(z_max))^q, (k,)."""
    z = np.asarray(z, dtype=float).reshape(-1)
    ratio = cost_model.predict(z) / float(cost_model.predict(z_max))
    xi = information_gap(z, lengthscale_z, z_max)
    return coefficient * np.sqrt(kappa0) * xi * ratio**q


def boca_fidelity(
    gp: FidelityGP,
    x: np.ndarray,
    *,
    cost_model: CostModel,
    z_grid: np.ndarray,
    kappa0: float,
    q: float = 0.5,
    z_max: float = 1.0,
    coefficient: float = 1.0,
) -> float:
    """BOCA's fidelity for the point x (d,): the cheapest z of z_grid (k,) with
    lambda(z) < lambda(z_max) and sigma(x, z) > gamma(z); z_max when there is none.

    sigma is in objective units, so sqrt(kappa0) * coefficient is too (dragonfly uses
    coefficient * range of y, with its coefficient starting at 0.01).
    """
    if not kappa0 >= 0:
        raise ValueError(f"kappa0 must be >= 0, got kappa0={kappa0!r}")
    if not q >= 0:
        raise ValueError(f"q must be >= 0, got q={q!r}")
    if not coefficient >= 0:
        raise ValueError(f"coefficient must be >= 0, got coefficient={coefficient!r}")
    if not gp.has_fidelity:
        raise ValueError("boca_fidelity needs a GP with a fidelity, got has_fidelity=False")
    z_grid = np.asarray(z_grid, dtype=float).reshape(-1)
    x = np.asarray(x, dtype=float).reshape(1, -1)
    if z_grid.size == 0:
        return float(z_max)
    cost = cost_model.predict(z_grid)
    cheaper = (cost < float(cost_model.predict(z_max))) & (z_grid < z_max)
    if not np.any(cheaper):
        return float(z_max)
    _, sigma = gp.predict(np.repeat(x, z_grid.size, axis=0), z_grid)
    gamma = boca_threshold(
        z_grid,
        cost_model=cost_model,
        lengthscale_z=gp.hyperparameters.lengthscale_z,
        kappa0=kappa0,
        q=q,
        z_max=z_max,
        coefficient=coefficient,
    )
    qualifying = np.flatnonzero(cheaper & (sigma > gamma))
    if qualifying.size == 0:
        return float(z_max)
    # Cheapest first; among equal costs the lowest z.
    order = np.lexsort((z_grid[qualifying], cost[qualifying]))
    return float(z_grid[qualifying[order[0]]])


class ThresholdAdapter:
    """Adapts the coefficient on gamma so that 25-50% of recent queries land on z_max.

    The rule of BOCA's code (dragonfly): over the last `window` queries (missing ones count as
    not at z_max), a fraction at z_max <= low multiplies the coefficient by `multiplier` (a
    larger gamma sends more queries to z_max), a fraction >= high divides it.
    """

    def __init__(
        self,
        *,
        initial: float = 1.0,
        window: int = 20,
        low: float = 0.25,
        high: float = 0.5,
        multiplier: float = 1.1,
    ) -> None:
        if not initial > 0:
            raise ValueError(f"initial must be > 0, got initial={initial!r}")
        if window < 1:
            raise ValueError(f"window must be >= 1, got window={window!r}")
        if not 0 <= low < high <= 1:
            raise ValueError(f"need 0 <= low < high <= 1, got low={low!r}, high={high!r}")
        if not multiplier > 1:
            raise ValueError(f"multiplier must be > 1, got multiplier={multiplier!r}")
        self._coefficient = float(initial)
        self._window = int(window)
        self._low = float(low)
        self._high = float(high)
        self._multiplier = float(multiplier)
        self._recent: deque[bool] = deque(maxlen=self._window)

    @property
    def coefficient(self) -> float:
        """The current coefficient c on gamma."""
        return self._coefficient

    @property
    def fraction_at_z_max(self) -> float:
        """Fraction of the last `window` queries at z_max (missing ones count as not)."""
        return sum(self._recent) / self._window

    def update(self, chose_z_max: bool) -> None:
        """Record whether the latest query was at z_max, then adapt the coefficient."""
        self._recent.append(bool(chose_z_max))
        fraction = self.fraction_at_z_max
        if fraction <= self._low:
            self._coefficient *= self._multiplier
        elif fraction >= self._high:
            self._coefficient /= self._multiplier
