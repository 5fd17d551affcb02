"""Progressive acquisition of CMFBO (paper Algorithm 1, section 3.3).

    z_t <- z_min
    x_t <- argmax_x a(x; z_t)                     multi-start L-BFGS-B            (paper eq. 8)
    while z_t < z_max and sigma(x_t, z_t) < epsilon:
        z_t <- min(z_t + alpha, z_max)            alpha = l_z by default
        x_t <- argmax_x a(x; z_t)                 L-BFGS-B started at the previous x_t
    return (x_t, z_t)

The fidelity rises only while the model already knows (x_t, z_t) well: low-fidelity results
locate the promising region, and each raised step only refines x_t locally, inside it.
`epsilon` is in objective units; `epsilon_in_objective_units` gives the scaling used by the
sampler (the paper's 0.02 is relative to returns normalised to [0, 1]).

Notations: d is the dimension of x; x vectors have shape (d,).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from optuna_cmfbo.core.acquisition import UCB, Acquisition, maximize, optimize_acquisition, ucb_beta
from optuna_cmfbo.core.gp import FidelityGP

LocalOptimizer = Callable[[Acquisition, np.ndarray], tuple[np.ndarray, float]]
"""(acquisition, x0 (d,)) -> (x (d,), value): the local maximiser of a raised step."""

Projection = Callable[[np.ndarray], np.ndarray]
"""x (d,) -> the nearest x (d,) the sampler can evaluate (integer, stepped, one-hot columns)."""

# Steps closer than this to z_max count as z_max (guards z_min + k * alpha round-off).
_Z_TOLERANCE = 1e-12


@dataclass(frozen=True)
class ProgressiveResult:
    """Outcome of Algorithm 1.

    x: (d,) chosen point; z: chosen fidelity; z_path: fidelities visited, first is z_min;
    x_path: the argmax x at each visited fidelity (x_path[-1] is x); sigma: std at (x, z),
    objective units; acquisition: a(x; z).
    """

    x: np.ndarray
    z: float
    z_path: list[float]
    sigma: float
    acquisition: float
    x_path: list[np.ndarray] = field(default_factory=list)


def epsilon_in_objective_units(epsilon: float, y_range: float) -> float:
    """The paper's threshold (0.02 for returns in [0, 1]) scaled by the observed range of y.

    NOTE: the paper sets epsilon = 0.02 for objectives normalised to [0, 1], i.e. 2% of the
    value range. Here the range is the observed max(y) - min(y) over all fidelities, so the
    rule is unit-free; while the observed range is still 0, epsilon is 0 and z stays at z_min.
    """
    if not epsilon >= 0:
        raise ValueError(f"epsilon must be >= 0, got epsilon={epsilon!r}")
    if not y_range >= 0:
        raise ValueError(f"y_range must be >= 0, got y_range={y_range!r}")
    return float(epsilon * y_range)


def _default_local_optimizer(max_iters: int) -> LocalOptimizer:
    def local(acquisition: Acquisition, x0: np.ndarray) -> tuple[np.ndarray, float]:
        return maximize(acquisition, x0[None, :], max_iters=max_iters)

    return local


def _projected(
    x: np.ndarray, value: float, acquisition: Acquisition, project: Projection | None
) -> tuple[np.ndarray, float]:
    if project is None:
        return x, value
    x_p = np.asarray(project(x), dtype=float).reshape(x.shape)
    return x_p, float(acquisition(x_p[None, :])[0])


def progressive_acquisition(
    gp: FidelityGP,
    *,
    t: int,
    epsilon: float,
    alpha: float | None = None,
    z_min: float = 0.0,
    z_max: float = 1.0,
    n_starts: int = 10,
    n_candidates: int = 2000,
    rng: np.random.Generator,
    beta: float | None = None,
    max_iters: int = 100,
    local_optimizer: LocalOptimizer | None = None,
    project: Projection | None = None,
) -> ProgressiveResult:
    """Choose (x_t, z_t) by paper Algorithm 1.

    Args:
        gp: a fitted FidelityGP with a fidelity dimension.
        t: iteration index (>= 1) of beta_t = 0.2 d log(2t), unless beta is given.
        epsilon: std threshold in objective units (see epsilon_in_objective_units).
        alpha: fidelity step; defaults to the fitted length scale l_z (paper 3.3).
        z_min, z_max: fidelity range.
        n_starts, n_candidates: multi-start search at z_min (random pre-screen size).
        rng: source of the random candidates.
        beta: overrides beta_t.
        max_iters: L-BFGS-B iterations of each maximisation.
        local_optimizer: the maximiser of raised steps, called with the previous x_t as start;
            defaults to L-BFGS-B from that single start.
        project: maps each argmax onto the points that can be evaluated (discrete columns)
            before sigma(x_t, z_t) is compared with epsilon and before the next raised step
            starts from it; the acquisition value is then taken at the projected point.

    NOTE: without a projection on a space with discrete columns, the continuous argmax lies
    between grid points, where sigma stays above epsilon however often the grid point itself
    was observed, so z would never rise.
    """
    if not gp.has_fidelity:
        raise ValueError(
            "progressive_acquisition needs a GP with a fidelity, got has_fidelity=False"
        )
    if not epsilon >= 0:  # 0 (nothing observed spans a range yet): z stays at z_min
        raise ValueError(f"epsilon must be >= 0, got epsilon={epsilon!r}")
    if not z_min <= z_max:
        raise ValueError(f"need z_min <= z_max, got z_min={z_min!r}, z_max={z_max!r}")
    step = gp.hyperparameters.lengthscale_z if alpha is None else alpha
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"alpha must be finite and > 0, got alpha={step!r}")
    beta_t = ucb_beta(t, gp.dim_x) if beta is None else beta
    local = _default_local_optimizer(max_iters) if local_optimizer is None else local_optimizer

    with gp.blas_limit():
        z = float(z_min)
        acquisition = UCB(gp, z, beta_t, z_max)
        x, value = optimize_acquisition(
            acquisition,
            dim=gp.dim_x,
            rng=rng,
            n_starts=n_starts,
            n_candidates=n_candidates,
            extra_candidates=gp.X_train,
            max_iters=max_iters,
        )
        x, value = _projected(x, value, acquisition, project)
        sigma = float(gp.predict(x[None, :], z)[1][0])
        z_path, x_path = [z], [x]
        while z < z_max and sigma < epsilon:
            z = min(z + step, z_max)
            if z_max - z <= _Z_TOLERANCE:
                z = float(z_max)
            acquisition = UCB(gp, z, beta_t, z_max)
            x, value = local(acquisition, x.copy())
            x, value = _projected(x, value, acquisition, project)
            sigma = float(gp.predict(x[None, :], z)[1][0])
            z_path.append(z)
            x_path.append(x)
    return ProgressiveResult(
        x=x, z=z, z_path=z_path, sigma=sigma, acquisition=float(value), x_path=x_path
    )
