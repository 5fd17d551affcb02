"""Progressive acquisition of CMFBO (paper Algorithm 1, section 3.3).

    z_t <- z_min
    x_t <- argmax_x a(x; z_t)                     multi-start L-BFGS-B            (paper eq. 8)
    while z_t < z_max and sigma(x_t, z_t) < epsilon:
        z_t <- min(z_t + alpha, z_max)            alpha = l_z by default
        x_t <- argmax_x a(x; z_t)                 L-BFGS-B started at the previous x_t,
                                                  within x_prev +- l_x / 2 (local_radius)
    return (x_t, z_t)

Optionally (``redundant_fallback``, the sampler's default), a z_max query whose sigma is already
below ``redundant_epsilon`` is replaced by the global argmax of a(x; z_max), or, if that is known
too, by Algorithm 1's climb at the most uncertain x of z_max (see progressive_acquisition).

The fidelity rises only while the model already knows (x_t, z_t) well: low-fidelity results
locate the promising region, and each raised step only refines x_t locally, inside it.
`epsilon` is in objective units; `epsilon_in_objective_units` gives the scaling used by the
sampler (the paper's 0.02 is relative to returns normalised to [0, 1]).

Notations: d is the dimension of x; x vectors have shape (d,).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import Bounds, minimize
from scipy.stats import qmc

from optuna_cmfbo.core.acquisition import (
    UCB,
    Acquisition,
    Ask,
    LogEI,
    Maximizer,
    batched_calls,
    best_of,
    flat_dimensions,
    maximize,
    optimize_acquisition,
    start_boxes,
    ucb_beta,
)
from optuna_cmfbo.core.gp import FidelityGP

LocalOptimizer = Callable[[Acquisition, np.ndarray], tuple[np.ndarray, float]]
"""(acquisition, x0 (d,)) -> (x (d,), value): the local maximiser of a raised step."""

Projection = Callable[[np.ndarray], np.ndarray]
"""x (d,) -> the nearest x (d,) the sampler can evaluate (integer, stepped, one-hot columns)."""

# Steps closer than this to z_max count as z_max. NOTE: not only round-off of z_min + k alpha:
# alpha = l_z is clipped strictly inside its bounds by the fit, so with l_z at an upper bound
# of 0.5 two steps gave z = 0.99999, an evaluation that costs a full one but is not at z_max
# (it never counts as the answer).
_SLSQP_ITERATIONS = 20  # per start, ``promising_method="constraint"``
_SPREAD_CANDIDATES = 512  # ``spread_flat``'s candidate values of the flat coordinates (2^9)
_Z_TOLERANCE = 1e-4


@dataclass(frozen=True)
class ProgressiveResult:
    """Outcome of Algorithm 1.

    x: (d,) chosen point; z: chosen fidelity; z_path: fidelities visited, first is z_min;
    x_path: the argmax x at each visited fidelity (x_path[-1] is x unless redundant); sigma:
    std at (x, z), objective units; acquisition: a(x; z); redundant: Algorithm 1 ended at z_max
    at a point already known (sigma < epsilon) and x is the global argmax of a(x; z_max)
    instead (``redundant_fallback=True``); skipped_from: the fidelity at which Algorithm 1
    stopped when ``skip_levels`` sent the query to a higher one (None: not skipped);
    refocused_from: the same when ``refocus`` replaced an unpromising intermediate stop;
    confirmed: the query is ``confirm``'s z_max evaluation of the best observed x;
    jumped_from: the fidelity at which Algorithm 1 stopped when ``jump_cost`` sent the query
    to z_max (None: no jump); from_z_max_fallback: x is ``z_max_fallback``'s query (the
    redundant query's replacement); known_start: the z_min argmax was known at z_max
    (``known_start``) and the query is ``known_start_step``'s instead of the climb from it;
    flat: the mask (d,) of the x coordinates that ``flat_lengthscale`` kept out of the search
    (None: none).
    """

    x: np.ndarray
    z: float
    z_path: list[float]
    sigma: float
    acquisition: float
    x_path: list[np.ndarray] = field(default_factory=list)
    redundant: bool = False
    skipped_from: float | None = None
    jumped_from: float | None = None
    refocused_from: float | None = None
    confirmed: bool = False
    from_z_max_fallback: bool = False
    known_start: bool = False
    flat: np.ndarray | None = None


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


def _raised(
    z: float, step: float, z_max: float, warp: FidelityGP | None = None, snap: float = 0.0
) -> float:
    """min(z + step, z_max) (Algorithm 1, step 1); within _Z_TOLERANCE of z_max is z_max.

    With ``snap`` > 0 (no warp), a level less than ``snap`` steps below z_max is z_max too
    (``progressive_acquisition(snap_to_z_max=True)``: half a step).

    With ``warp`` (a GP whose fidelity kernel is on a warped w(z), z in [0, 1]) the step is
    taken in w: z <- w^-1(min(w(z) + step, 1)), so that a step of l_z is one length scale of
    the kernel wherever z is; a level less than half a step (in w) below z_max is z_max.

    NOTE: without that rounding, a warping that stretches the top end (b_w < 1) put the levels
    at z = 0.97-0.999 on `curriculum`: evaluations that cost 0.94-1.0 of a full one and never
    count as the answer (one run of three never evaluated z_max at all).
    """
    if warp is not None:
        w = float(warp.warp_fidelity(z)[0]) + step
        z = z_max if w >= 1.0 - 0.5 * step else max(z, float(warp.unwarp_fidelity(w)[0]))
    else:
        z = z + step
        if z_max - z < snap * step:
            z = z_max
    z = min(z, z_max)
    return float(z_max) if z_max - z <= _Z_TOLERANCE else z


class _StdAtFidelity:
    """sigma(x, z) (objective units) as an acquisition: the most uncertain x at fidelity z."""

    def __init__(self, gp: FidelityGP, z: float) -> None:
        self.gp = gp
        self.z = z

    @property
    def value_scale(self) -> float:
        """Values are in objective units: the GP's y standardisation scale."""
        return self.gp.y_scale

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return self.gp.mean_and_std(X, self.z, self.z)[1]

    def value_and_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _, std, _, dstd = self.gp.mean_and_std(X, self.z, self.z, with_grad=True)
        assert dstd is not None
        return std, dstd


def _default_local_optimizer(
    max_iters: int, radius: np.ndarray | None, fixed: np.ndarray | None = None
) -> LocalOptimizer:
    def local(acquisition: Acquisition, x0: np.ndarray) -> tuple[np.ndarray, float]:
        bounds = None
        if radius is not None:
            bounds = np.column_stack(
                [np.clip(x0 - radius, 0.0, 1.0), np.clip(x0 + radius, 0.0, 1.0)]
            )
        return maximize(acquisition, x0[None, :], bounds=bounds, max_iters=max_iters, fixed=fixed)

    return local


def _projected(
    x: np.ndarray, value: float, acquisition: Acquisition, project: Projection | None
) -> tuple[np.ndarray, float]:
    if project is None:
        return x, value
    x_p = np.asarray(project(x), dtype=float).reshape(x.shape)
    return x_p, float(acquisition(x_p[None, :])[0])


class _Promising:
    """a(x) - w relu(best - UCB(x, z_max)): the acquisition, penalised where the UCB at z_max
    cannot reach ``best`` (a posterior mean at z_max: ``promising_start``).

    Both UCBs take the std at z_max, so one GP evaluation gives both (``means_and_std``).
    """

    def __init__(
        self,
        acquisition: UCB,
        top: UCB,
        best: float,
        weight: float,
        smoothing: float = 0.0,
        offset: float = 0.0,
    ) -> None:
        if top.gp is not acquisition.gp or top.z_std != acquisition.z_std:
            raise ValueError("the two UCBs of _Promising must share their GP and std fidelity")
        if not (np.isfinite(smoothing) and smoothing >= 0):
            raise ValueError(f"smoothing must be a finite number >= 0, got smoothing={smoothing!r}")
        if not np.isfinite(offset):
            raise ValueError(f"offset must be a finite number, got offset={offset!r}")
        # the softplus's argument is (best - top) / tau - offset
        self.offset = float(offset)
        self.acquisition = acquisition
        self.top = top
        self.best = best
        self.weight = weight
        self.gp = acquisition.gp
        # the softplus width tau (objective units); 0: the relu itself
        self.tau = float(smoothing) * float(acquisition.value_scale)

    @property
    def value_scale(self) -> float:
        return self.acquisition.value_scale

    def parts(
        self, X: np.ndarray, with_grad: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """The acquisition and UCB(x, z_max) at X, and their gradients with with_grad."""
        a, t = self.acquisition, self.top
        means, std, dmeans, dstd = self.gp.means_and_std(
            X, (a.z_mean, t.z_mean), a.z_std, with_grad=with_grad
        )
        value = means[0] + a.sqrt_beta * std
        top = means[1] + t.sqrt_beta * std
        if dmeans is None or dstd is None:
            return value, top, None, None
        return value, top, dmeans[0] + a.sqrt_beta * dstd, dmeans[1] + t.sqrt_beta * dstd

    def _shortfall(self, top: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """relu(best - top), or its softplus tau log(1 + exp((best - top) / tau)), and its
        derivative with respect to -top (the step, or the logistic sigmoid)."""
        gap = self.best - top
        if self.tau == 0.0:
            short = gap > 0
            return np.where(short, gap, 0.0), short.astype(float)
        scaled = gap / self.tau - self.offset
        return self.tau * np.logaddexp(0.0, scaled), 0.5 * (1.0 + np.tanh(0.5 * scaled))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        value, top, _, _ = self.parts(X, with_grad=False)
        return value - self.weight * self._shortfall(top)[0]

    def value_and_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        value, top, grad, top_grad = self.parts(X, with_grad=True)
        assert grad is not None and top_grad is not None
        shortfall, slope = self._shortfall(top)
        return value - self.weight * shortfall, grad + self.weight * slope[:, None] * top_grad


class _Anchored:
    """a(x) - w relu(floor - mu(x, z_below)): a z_max step's acquisition, penalised where the
    posterior mean at the climb's last level below z_max falls under ``floor``
    (``anchor_z_max_step``): the step stays in the region that the lower fidelity found good.
    """

    def __init__(
        self, acquisition: Acquisition, gp: FidelityGP, z_below: float, floor: float, weight: float
    ) -> None:
        self.acquisition = acquisition
        self.gp = gp
        self.z_below = float(z_below)
        self.floor = float(floor)
        self.weight = float(weight)

    @property
    def value_scale(self) -> float:
        return float(self.gp.y_scale)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        mean = self.gp.mean_and_std(X, self.z_below, self.z_below)[0]
        return self.acquisition(X) - self.weight * np.maximum(self.floor - mean, 0.0)

    def value_and_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        value, grad = self.acquisition.value_and_grad(X)
        mean, _, dmean, _ = self.gp.mean_and_std(X, self.z_below, self.z_below, with_grad=True)
        assert dmean is not None
        short = self.floor - mean
        below = short > 0
        penalty = np.where(below, short, 0.0)
        return value - self.weight * penalty, grad + self.weight * below[:, None] * dmean


def _maximize_promising(
    chooser: _Promising,
    starts: np.ndarray,
    *,
    max_iters: int,
    fixed: np.ndarray | None,
) -> tuple[np.ndarray, float]:
    """The z_min step as the problem its exact penalty stands for (``promising_method=
    "constraint"``): from each start, SLSQP on max a(x) subject to UCB(x, z_max) >= best in
    [0,1]^d (coordinates in ``fixed`` kept at the start's value), at most
    ``_SLSQP_ITERATIONS`` iterations; returns the optimum or start of the largest penalised
    value a(x) - w relu(best - UCB(x, z_max)), and that value.

    Where the constraint's multiplier is below w the two problems share their local optima,
    but L-BFGS-B meets the penalty's kink at the optimum and zigzags along it (about 1,500
    calls in 10 trials at 100 rows, 7 + z: ``benchmarks/promising_evaluations.py``); SLSQP
    steps onto the constraint from its linearisation. The starts run side by side
    (``batched_calls``): one GP evaluation a step for all of them.
    """
    x0, boxes = start_boxes(starts, None, fixed)
    unit = chooser.value_scale
    optima = x0.copy()
    iterations = min(int(max_iters), _SLSQP_ITERATIONS)

    def evaluate(X: np.ndarray) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
        value, top, grad, top_grad = chooser.parts(X, with_grad=True)
        assert grad is not None and top_grad is not None
        return [(float(value[i]), float(top[i]), grad[i], top_grad[i]) for i in range(X.shape[0])]

    def task(i: int) -> Callable[[Ask], None]:
        lower, upper = boxes[i, :, 0], boxes[i, :, 1]

        def run(ask: Ask) -> None:
            last: dict[str, Any] = {}

            def answer_at(x: np.ndarray) -> tuple[float, float, np.ndarray, np.ndarray]:
                if "x" not in last or not np.array_equal(last["x"], x):
                    last["x"], last["answer"] = np.array(x, dtype=float), ask(x)
                answer: tuple[float, float, np.ndarray, np.ndarray] = last["answer"]
                return answer

            origin = answer_at(x0[i])[0]

            def negative(x: np.ndarray) -> tuple[float, np.ndarray]:
                value, _, grad, _ = answer_at(x)
                return -(value - origin) / unit, -grad / unit

            def margin(x: np.ndarray) -> float:
                return (answer_at(x)[1] - chooser.best) / unit

            def margin_grad(x: np.ndarray) -> np.ndarray:
                return answer_at(x)[3][None, :] / unit

            result = minimize(
                negative,
                x0[i],
                jac=True,
                method="SLSQP",
                bounds=Bounds(lower, upper),
                constraints=[{"type": "ineq", "fun": margin, "jac": margin_grad}],
                options={"maxiter": iterations},
            )
            optima[i] = np.clip(result.x, lower, upper)

        return run

    with chooser.gp.blas_limit():
        batched_calls([task(i) for i in range(x0.shape[0])], evaluate)
        return best_of(chooser, optima, x0)


@functools.lru_cache(maxsize=16)
def _spread_candidates(dim: int, n_candidates: int = _SPREAD_CANDIDATES) -> np.ndarray:
    """A fixed space-filling set (n_candidates, dim) in [0, 1]^dim: a scrambled Sobol sequence
    of a fixed seed, the same in every process (read-only)."""
    points = qmc.Sobol(dim, scramble=True, seed=0).random(n_candidates)
    points.setflags(write=False)
    return points


def _spread_flat(gp: FidelityGP, x: np.ndarray, z: float, fixed: np.ndarray | None) -> np.ndarray:
    """x with its flat coordinates (``fixed``) moved to the value farthest from the rows that
    inform fidelity z (fitted fidelity correlation >= 0.5 with z), among a fixed space-filling
    set of candidates (``_spread_candidates``); x itself where nothing is flat or no row
    informs z.

    The model is indifferent to those coordinates, so any value is as good to it; a
    space-filling one lets the data show whether they matter at z after all.

    NOTE: the candidates are fixed, not drawn from the trial's generator: two workers that
    propose from the same data then pick the same value, so the duplicate check sees one
    point and the second worker proposes again with the first's point pending (spread away
    from it). With draws of their own they had picked values a few thousandths apart (the
    same farthest gap), which the check does not count as one point.
    """
    if fixed is None or not np.any(fixed):
        return x
    z_train = gp.z_train
    X_train = gp.X_train
    if z_train is None or X_train.shape[0] == 0:
        return x
    origin = np.zeros((1, gp.dim_x))
    rho = gp.correlation(np.repeat(origin, z_train.size, axis=0), z_train, origin, z)[:, 0]
    informing = X_train[rho >= 0.5][:, fixed]
    if informing.shape[0] == 0:
        return x
    candidates = _spread_candidates(int(np.sum(fixed)))
    gaps = np.min(np.sum((candidates[:, None, :] - informing[None, :, :]) ** 2, axis=2), axis=1)
    spread = x.copy()
    spread[fixed] = candidates[int(np.argmax(gaps))]
    return spread


def _rows_at_z_max(gp: FidelityGP, z_max: float) -> np.ndarray | None:
    """Mask (n,) of the training rows observed at z_max; None if there is none."""
    z_train = gp.z_train
    if z_train is None:
        return None
    at_top = np.abs(z_train - z_max) <= _Z_TOLERANCE
    return at_top if np.any(at_top) else None


def _incumbent(gp: FidelityGP, z_max: float) -> float:
    """max of mu(x_i, z_max) over the training x observed at z_max; -inf if there is none."""
    at_top = _rows_at_z_max(gp, z_max)
    if at_top is None:
        return -np.inf
    return float(np.max(gp.predict(gp.X_train[at_top], z_max)[0]))


def _confirm_candidate(
    gp: FidelityGP, z_max: float, known: float, margin: float
) -> tuple[np.ndarray, float] | None:
    """``confirm``'s query: the observed x of the largest lower bound mu - sigma at z_max, and
    sigma(x, z_max) there, if sigma >= known and the bound beats the incumbent (the prior mean
    at z_max without one) by margin; None otherwise.
    """
    mean, std = gp.predict(gp.X_train, z_max)
    lower = mean - std
    k = int(np.argmax(lower))
    incumbent = _incumbent(gp, z_max)
    if not np.isfinite(incumbent):
        incumbent = float(gp.prior_mean(z_max))
    if std[k] >= known and lower[k] > incumbent + margin:
        return gp.X_train[k].copy(), float(std[k])
    return None


EpsilonAt = Callable[[float], float]
"""z -> the std threshold at fidelity z (objective units)."""


def _constant(epsilon: float) -> EpsilonAt:
    return lambda z: epsilon


def _climb_at(
    gp: FidelityGP,
    x: np.ndarray,
    z_min: float,
    z_max: float,
    step: float,
    epsilon: EpsilonAt,
    warp: FidelityGP | None = None,
    snap: float = 0.0,
) -> tuple[float, float, list[float], list[np.ndarray]]:
    """Algorithm 1's climb at a fixed x: z from z_min up while sigma(x, z) < epsilon(z)."""
    z = float(z_min)
    sigma = float(gp.predict(x[None, :], z)[1][0])
    z_path, x_path = [z], [x]
    while z < z_max and sigma < epsilon(z):
        z = _raised(z, step, z_max, warp, snap)
        sigma = float(gp.predict(x[None, :], z)[1][0])
        z_path.append(z)
        x_path.append(x)
    return z, sigma, z_path, x_path


def variance_reduction(gp: FidelityGP, x: np.ndarray, z_obs: float, z_target: float) -> float:
    """Posterior variance at (x, z_target) that one noisy observation at (x, z_obs) removes.

    cov(target, obs)^2 / (var(obs) + noise(z_obs)), objective units squared (the GP's fitted
    noise at z_obs; the update of a Gaussian posterior by one observation).
    """
    X = np.asarray(x, dtype=float)[None, :]
    cov = float(gp.posterior_covariance(X, z_obs, z_target)[0])
    var = float(gp.posterior_covariance(X, z_obs, z_obs)[0])
    denominator = max(var, 0.0) + gp.noise_std(z_obs) ** 2
    if not denominator > 0:
        return 0.0
    return cov * cov / denominator


def _best_observed_value(gp: FidelityGP, z_max: float) -> float:
    """max of the observed y_i over the training rows at z_max; -inf if there is none."""
    at_top = _rows_at_z_max(gp, z_max)
    return -np.inf if at_top is None else float(np.max(gp.y_train[at_top]))


def _best_observed_mean(gp: FidelityGP, z_max: float) -> float:
    """The best posterior mean at z_max over every observed x (any fidelity)."""
    return float(np.max(gp.predict(gp.X_train, z_max)[0]))


def _ucb_reaches_best_mean(gp: FidelityGP, x: np.ndarray, z_max: float, beta_t: float) -> bool:
    """Whether the UCB of (x, z_max) reaches ``_best_observed_mean`` (``refocus`` and
    ``skip_levels="promising"``)."""
    return float(UCB(gp, z_max, beta_t, z_max)(x[None, :])[0]) >= _best_observed_mean(gp, z_max)


def _levels_above(
    z: float, z_max: float, step: float, mode: str, warp: FidelityGP | None = None
) -> list[float]:
    """The fidelities ``skip_levels`` compares with the stop z: z_max, or every level of
    Algorithm 1's grid above z (z + step, z + 2 step, ..., z_max)."""
    if mode in ("z_max", "promising"):
        return [float(z_max)]
    levels: list[float] = []
    while z < z_max:
        z = _raised(z, step, z_max, warp)
        levels.append(z)
    return levels


# Fidelities a converged study may query at: z_min + k (z_max - z_min) / 20, k = 0..19.
_CONVERGED_GRID = 20


def _cheapest_unknown(
    gp: FidelityGP, x: np.ndarray, z_min: float, z_max: float, epsilon: EpsilonAt
) -> tuple[float, float, list[float], list[np.ndarray]]:
    """The lowest z < z_max of a grid with sigma(x, z) >= epsilon(z); z_min if there is none."""
    grid = z_min + (z_max - z_min) * np.arange(_CONVERGED_GRID) / _CONVERGED_GRID
    sigmas = gp.predict(np.repeat(x[None, :], grid.size, axis=0), grid)[1]
    thresholds = np.array([epsilon(float(g)) for g in grid])
    unknown = np.nonzero(sigmas >= thresholds)[0]
    k = int(unknown[0]) if unknown.size else 0
    return float(grid[k]), float(sigmas[k]), [float(g) for g in grid[: k + 1]], [x] * (k + 1)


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
    local_radius: float | np.ndarray | None = None,
    redundant_fallback: bool = False,
    redundant_epsilon: float | None = None,
    min_gain: float | None = None,
    cheap_fallback: bool = False,
    epsilon_floor: EpsilonAt | None = None,
    z_max_acquisition: str = "ucb",
    ei_threshold: str = "mean",
    global_z_max_step: bool = False,
    cost_ratio: Callable[[float], float] | None = None,
    jump_cost: float | None = None,
    jump_keeps_x: bool = False,
    skip_levels: str | None = None,
    refocus: bool = False,
    flat_lengthscale: float | None = None,
    faint_component: float = 0.0,
    known_surface: bool = False,
    known_surface_prior: float | None = None,
    explore_correlation: bool = False,
    confirm: bool = False,
    z_max_fallback: Callable[[], np.ndarray | None] | None = None,
    spread_flat: bool = False,
    promising_start: str | None = None,
    promising_smoothing: float = 0.0,
    promising_offset: float = 0.0,
    promising_method: str = "penalty",
    snap_to_z_max: bool = False,
    climb_keeps_x: bool = False,
    anchor_z_max_step: bool = False,
    known_start: float | None = None,
    known_start_step: str = "z_max",
    augmented_ei: bool = False,
) -> ProgressiveResult:
    """Choose (x_t, z_t) by paper Algorithm 1.

    Args:
        gp: a fitted FidelityGP with a fidelity dimension.
        t: iteration index (>= 1) of beta_t = 0.2 d log(2t), unless beta is given.
        epsilon: std threshold in objective units (see epsilon_in_objective_units).
        alpha: fidelity step; defaults to the fitted length scale l_z (paper 3.3), taken in
            the warped w(z) when the GP warps z (``FidelityGP(fidelity_warp=True)``; z_min = 0,
            z_max = 1): z <- w^-1(w(z) + l_z).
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
        local_radius: half-width of the box around the previous x_t to which the default local
            maximiser of a raised step is restricted (a float, or (d,) per column); None = the
            fitted x length scales l_x times 0.5; ``np.inf`` = the whole cube.
        redundant_fallback: when Algorithm 1 ends at z_max at an x whose sigma(x, z_max) is
            already below epsilon (a query whose answer the model knows), return the global
            argmax of a(x; z_max) (multi-start, GP-UCB at z_max) instead; if that is known as
            well, climb again from z_min at argmax_x sigma(x, z_max) (Algorithm 1's rule, fixed
            x) and query the first fidelity it does not know.
        redundant_epsilon: the std below which a z_max query counts as known for the fallback
            (objective units); None = epsilon.
        min_gain: with ``redundant_fallback``, a z_max query whose acquisition a(x; z_max) does
            not exceed the incumbent (the largest posterior mean at z_max over the observed x
            at z_max) by ``min_gain`` (objective units) counts as redundant too: even its
            optimistic value cannot improve the answer by that much. When the global argmax of
            a(x; z_max) cannot either (the model has converged), the query is the climb of
            Algorithm 1 at that argmax from z_min (its first fidelity not known), which buys
            information where it is cheap instead of a full evaluation. None: no such rule.
        cheap_fallback: with ``redundant_fallback``, when the UCB argmax at z_max is known as
            well, query the most uncertain x of z_max at the cheapest fidelity below z_max that
            the model does not know there (a grid of 20; z_min if it knows them all) instead of
            Algorithm 1's climb with step alpha, which with l_z >= 1 goes straight to z_max.
        known_surface: with ``redundant_fallback``, when the UCB argmax at z_max is known and
            so is the most uncertain x of z_max (sigma(x, z_max) below epsilon at z_max: the
            model knows the whole z_max surface to Algorithm 1's precision), query that x at the
            cheapest fidelity below z_max the model does not know there (as ``cheap_fallback``;
            z_min if it knows them all) instead of the climb, which ends at z_max. When some x
            of z_max is still uncertain, or no x has been observed at z_max, the climb is kept.
        known_surface_prior: with ``known_surface``, the surface counts as known only where
            that widest sigma is also below this share of the prior std at z_max
            (``FidelityGP.prior_std``): the data, not a small fitted amplitude, must have
            explained it. None: no such test.
        epsilon_floor: z -> a lower bound of the threshold at fidelity z (objective units),
            e.g. the fitted noise std at z of a GP whose noise depends on z: sigma(x_t, z_t)
            is compared with max(epsilon, epsilon_floor(z_t)). None: epsilon at every z.
        z_max_acquisition: ``"ucb"`` (eq. 8) or ``"logei"``: the x of a step at z_max (the
            last raised step, and the fallback's global argmax at z_max) maximises log EI at
            z_max over the incumbent (the best posterior mean at an observed z_max point; the
            best at any observed x before one exists) instead of the UCB. The reported
            acquisition value is the UCB at that x either way.
        augmented_ei: log EI at z_max becomes augmented EI's (``LogEI(noise_std=)``, with the
            fitted noise std at z_max): EI times 1 - noise / sqrt(sigma^2 + noise^2), so that
            a point whose latent std is small against the noise (a decoy evaluated a few times
            under noise) is not evaluated again for the noise's sake. Without noise, log EI.
        ei_threshold: the level log EI improves on: ``"mean"``, the incumbent above;
            ``"observed"``, the best value observed at z_max (Optuna GPSampler's threshold),
            the incumbent before one exists. Without noise the two are the same; with noise
            the observed best lies above the mean, and EI at the incumbent's own x is smaller.
        global_z_max_step: a step that raises z to z_max (a climb's last, a jump's) also
            maximises its acquisition over the whole box (``global_argmax``'s multi-start) and
            takes that x where it scores higher than the local step's from the previous x: the
            climb's z_min start, chosen by the low fidelities, no longer bounds where z_max is
            searched (GPSampler searches the whole box at every trial).
        snap_to_z_max: a raised step that lands less than half a step (alpha, or l_z) below
            z_max goes to z_max (Algorithm 1's climbs, without a warped z): by the fidelity
            kernel's own length scale such a level is nearly z_max, costs nearly a full
            evaluation, and cannot be the answer.
        climb_keeps_x: a climb of Algorithm 1 that reaches z_max evaluates the x of its last
            level below z_max there instead of taking a z_max step (log EI or UCB) from it:
            the x that the lower fidelities chose, not the one the z_max uncertainty draws
            away (the jump's ``jump_keeps_x`` for the climb itself).
        anchor_z_max_step: a climb's step at z_max (log EI or UCB from the last lower level's
            x) may not lower the posterior mean at that lower level by more than its threshold
            (max(epsilon, epsilon_floor) there): an exact penalty of weight 10 / threshold
            (``_Anchored``), so that the z_max uncertainty does not draw x out of the region
            the lower fidelities found good.
        known_start: a std in objective units (e.g. the noise std at z_max): when the z_min
            argmax x_0, where Algorithm 1's climb starts, has sigma(x_0, z_max) below it (the
            model knows its z_max value to within one observation's noise, as it knows a decoy
            of the low fidelities after a few z_max evaluations), the climb from x_0 is not
            taken: with ``known_start_step="z_max"`` the query is the global argmax at z_max
            (log EI or UCB, as ``z_max_acquisition``), with ``"climb"`` Algorithm 1's climb at
            that argmax's x from z_min (fixed x; its first fidelity not known). None: no such
            rule.
        cost_ratio, jump_cost: z -> lambda(z) / lambda(z_max) (a cost model), and a fraction:
            when Algorithm 1 stops at a z < z_max whose cost is at least ``jump_cost`` of a
            full evaluation, the query goes to z_max instead (a z_max step from that x): an
            evaluation that costs nearly a full one but is not at z_max can never be the
            answer. None (either): no such rule. ``jump_keeps_x``: the jump evaluates the
            stop's own x at z_max instead of taking a z_max step (log EI or UCB) from it.
        skip_levels: None (Algorithm 1), ``"z_max"`` or ``"any"``: when Algorithm 1 stops at
            an intermediate level z_min < z < z_max at x, compare, per unit of cost
            (``cost_ratio``), the posterior variance at (x, z_max) that one observation would
            remove (``variance_reduction``) at the stop z with that of an observation at z_max
            (``"z_max"``) or at each level of Algorithm 1's grid above z (``"any"``), and query
            the best one (ties: the lower fidelity), its x chosen as Algorithm 1's step at that
            level from x. Needs ``cost_ratio``; without one the stop is kept. A stop at z_min
            is always kept. ``"promising"``: as ``"z_max"``, and only where the UCB of
            (x, z_max) reaches the best posterior mean at z_max over every observed x (a full
            evaluation there could be the answer; elsewhere the cheap stop is kept).
        refocus: when Algorithm 1 stops at an intermediate level z_min < z < z_max at an x
            whose UCB at z_max, mu(x, z_max) + sqrt(beta_t) sigma(x, z_max), is below the best
            posterior mean at z_max of the observed x (even optimistically no better than a
            point already seen), query instead the global argmax of that UCB at z_max at the
            first fidelity of Algorithm 1's climb from z_min (fixed x) that the model does not
            know there.
        flat_lengthscale: the x coordinates whose fitted length scales are all at least this
            (``core.acquisition.flat_dimensions``) are not optimised: each multi-start keeps
            its random (or observed) value there and a raised step keeps the previous x_t's;
            None: every coordinate is optimised.
        explore_correlation: the exploration term of a(x; z) at a level z < z_max is weighted
            by the fitted correlation of the fidelities, rho(z) = k((x, z), (x, z_max)) / s^2
            (the fidelity kernel at equal x): a(x; z) = mu(x, z) + sqrt(beta_t) rho(z)
            sigma(x, z_max), the part of the z_max uncertainty that the level's correlation
            can carry. False: eq. 8 as written (rho = 1 at every level).
        confirm: before Algorithm 1, take the observed x (any fidelity) with the largest
            lower bound mu(x, z_max) - sigma(x, z_max); if the model is not sure of it there
            (sigma(x, z_max) >= the redundancy threshold, ``redundant_epsilon``) and the bound
            beats the incumbent (the best mean at an x observed at z_max; the prior mean at
            z_max before one exists) by ``epsilon``, query it at z_max: a point the model
            already believes better than every z_max point is evaluated where it counts.
            False: no such step.
        z_max_fallback: with ``redundant_fallback``, a callable giving the x of another
            model's z_max query (e.g. GP-UCB on the z_max observations alone), or None when it
            has none: a redundant z_max query goes there instead of the global argmax of a(x;
            z_max) whenever this GP is not sure of that x at z_max either (sigma >= the
            redundancy threshold). None: no such model.
        faint_component: with ``flat_lengthscale``, a z-weighted component whose variance is
            below this share of the prior variance at z_max does not count in the flat
            test (``core.acquisition.flat_dimensions``); 0: it always counts.
        spread_flat: with ``flat_lengthscale``, the query's flat coordinates take the value
            farthest from the rows that inform its fidelity (fitted fidelity correlation >=
            0.5), among a fixed scrambled Sobol set of 512 values, instead of a start's
            value (``_spread_flat``). Not for ``confirm``'s or ``z_max_fallback``'s queries.
        promising_start: ``"incumbent"``: once some x was observed at z_max, the z_min step
            maximises eq. 8 penalised by 10 x the amount by which UCB(x, z_max) falls short of
            the incumbent's posterior mean at z_max (``_Promising``): Algorithm 1 starts where
            a full evaluation could still beat the incumbent. ``"observed"``: the same with
            the best posterior mean at z_max over every observed x (any fidelity) as the
            reference, as ``refocus`` uses. None: eq. 8 as written.
        promising_smoothing: with ``promising_start``, the shortfall max(best - UCB, 0) is
            replaced by its softplus tau log(1 + exp((best - UCB) / tau)), tau this fraction
            of the GP's y scale (``value_scale``); 0: the shortfall itself.
        promising_method: with ``promising_start`` and no smoothing, how the z_min step is
            solved: ``"penalty"`` (multi-start L-BFGS-B on the penalised acquisition) or
            ``"constraint"`` (SLSQP from each start on max a(x) s.t. UCB(x, z_max) >= best,
            the problem the exact penalty stands for; ``_maximize_promising``).
        promising_offset: the softplus of ``promising_smoothing`` taken of
            (best - UCB) / tau - offset: a positive offset moves its bend to a shortfall of
            offset x tau, so that the penalty where UCB reaches the best (tau log(1 + e^-offset))
            and its slope there (weight x sigmoid(-offset)) are small, and the optimum of the
            z_min step lies near the kink's, on the boundary, not inside the promising region.

    NOTE (promising_smoothing): the shortfall's kink, with its weight 10, made the multi-start
    L-BFGS-B of the z_min step (10 starts optimised as one 10 d vector) search along its line
    again and again: 1524 and 1498 acquisition calls in 10 trials on 100 rows of `curriculum`
    (7 + z, seeds 0 and 1), where the softplus of width 0.01 took 789 and 1204 and of width
    0.05 469 and 771 (benchmarks/promising_evaluations.py, issue 6 item 6).

    NOTE (flat_lengthscale): on `partial` the low fidelities do not show x_2, x_3, whose
    length scales the fit set at the bound 20; the acquisition is then nearly flat in them and
    L-BFGS-B ran each start to a corner: 344 of 350 z_max queries of 10 seeds had x_2, x_3 at 0
    or 1, where f(x, z_max) is about 0, so the z_max data never showed that x_2, x_3 matter
    (final regret 0.995 on every seed; docs/race.md, "Ten-seed races of issue 6").

    NOTE (refocus): on `curriculum` (3 seeds, until the 5 % target) 12-16 of the 15-18 cost
    units spent at intermediate levels went to x whose value at z_max is below 0.5 (the
    optimum is 1): x chosen at z_min for sigma(x, z_max) (unexplored corners), then climbed
    to the first level the model did not know there.

    NOTE (local_radius): the paper restricts a raised step "to be close to known high-utility
    regions obtained from lower-fidelity levels" and does it with L-BFGS from the previous x.
    Unbounded, that L-BFGS follows the gradient of sqrt(beta_t) sigma(x, z_max), which is
    largest where nothing is known, and on a 3-d curriculum function it ran from the z_min
    argmax to the corners of the cube and queried them at z = 0.5-0.9 (a third of the cost of
    a run). A box of half a length scale per column keeps the step where the correlation with
    the previous x is still high (k >= exp(-1/8) = 0.88 per column).

    NOTE (redundant_fallback): Algorithm 1 stops at z_max whatever sigma is there. When
    sigma(x_t, z_max) < epsilon the evaluation teaches nothing (on a function whose low
    fidelities mislead, CMFBO re-evaluated the decoy's top at z_max, sigma 1e-4, for the rest of
    the budget). Eq. 8 at z_t = z_max is GP-UCB; its global argmax is the query then.

    NOTE (min_gain): after the optimum was found, the fallback's global argmax of a(x; z_max)
    lay at corners or far-off points whose a(x; z_max) was below the best value known, and a
    2-d study spent 44 of its 48 cost units on such full evaluations (issue 6). Their
    optimistic value does not beat the incumbent, so a full evaluation there cannot change the
    answer; the first fidelity the model does not know at that x can still teach it something.

    NOTE (skip_levels): a stop at z_min is never skipped. Allowed to (commit 21637d0), the rule
    sent nearly every query to z_max on `curriculum` (83 % of the trials, 0/3 runs within 5 %,
    final regret 0.86): one observation at z_min removes little variance at (x, z_max) when
    l_z is short, and the z_max queries went to the cube's corners; what a z_min observation is
    worth (where to look) is not variance at one point of z_max.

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
    if known_surface_prior is not None and not 0.0 < known_surface_prior <= 1.0:
        raise ValueError(
            "known_surface_prior must be None or in (0, 1], got "
            f"known_surface_prior={known_surface_prior!r}"
        )
    if not z_min <= z_max:
        raise ValueError(f"need z_min <= z_max, got z_min={z_min!r}, z_max={z_max!r}")
    step = gp.hyperparameters.lengthscale_z if alpha is None else alpha
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"alpha must be finite and > 0, got alpha={step!r}")
    # alpha = l_z of a kernel on a warped z: the steps are taken in the warped w(z)
    hp = gp.hyperparameters
    warp = gp if alpha is None and (hp.warp_a, hp.warp_b) != (1.0, 1.0) else None
    beta_t = ucb_beta(t, gp.dim_x) if beta is None else beta
    origin = np.zeros((1, gp.dim_x))

    def beta_at(z: float) -> float:
        """beta_t, times rho(z)^2 with ``explore_correlation`` (1 at z_max)."""
        if not explore_correlation or z >= z_max:
            return beta_t
        rho = float(gp.correlation(origin, z, origin, z_max)[0, 0])
        return beta_t * min(max(rho, 0.0), 1.0) ** 2

    if local_radius is None:
        # with the z-weighted component, what only z_max shows varies on its length scales too
        widths = 0.5 * hp.shortest_lengthscales_x
    else:
        widths = np.broadcast_to(np.asarray(local_radius, dtype=float), (gp.dim_x,)).copy()
    if not np.all(widths > 0):
        raise ValueError(f"local_radius must be > 0, got local_radius={local_radius!r}")
    radius = widths if np.all(np.isfinite(widths)) else None
    if z_max_acquisition not in ("ucb", "logei"):
        raise ValueError(
            "z_max_acquisition must be 'ucb' or 'logei', got "
            f"z_max_acquisition={z_max_acquisition!r}"
        )
    use_ei = z_max_acquisition == "logei"
    if ei_threshold not in ("mean", "observed"):
        raise ValueError(
            f"ei_threshold must be 'mean' or 'observed', got ei_threshold={ei_threshold!r}"
        )
    if promising_start not in (None, "incumbent", "observed"):
        raise ValueError(
            "promising_start must be None, 'incumbent' or 'observed', got "
            f"promising_start={promising_start!r}"
        )
    if not (np.isfinite(promising_smoothing) and promising_smoothing >= 0):
        raise ValueError(
            "promising_smoothing must be a finite number >= 0, got "
            f"promising_smoothing={promising_smoothing!r}"
        )
    if not np.isfinite(promising_offset):
        raise ValueError(
            f"promising_offset must be a finite number, got promising_offset={promising_offset!r}"
        )
    if promising_method not in ("penalty", "constraint"):
        raise ValueError(
            "promising_method must be 'penalty' or 'constraint', got "
            f"promising_method={promising_method!r}"
        )
    if promising_method == "constraint" and promising_smoothing != 0:
        raise ValueError(
            "promising_method='constraint' solves the kinked penalty's problem; it takes no "
            f"smoothing, got promising_smoothing={promising_smoothing!r}"
        )
    if known_start is not None and not (np.isfinite(known_start) and known_start >= 0):
        raise ValueError(
            f"known_start must be None or a finite number >= 0, got known_start={known_start!r}"
        )
    if known_start_step not in ("z_max", "climb"):
        raise ValueError(
            "known_start_step must be 'z_max' or 'climb', got "
            f"known_start_step={known_start_step!r}"
        )
    if skip_levels not in (None, "z_max", "any", "promising"):
        raise ValueError(
            "skip_levels must be None, 'z_max', 'any' or 'promising', got "
            f"skip_levels={skip_levels!r}"
        )
    fixed = flat_dimensions(gp, flat_lengthscale, faint_component)
    if local_optimizer is None:
        local = _default_local_optimizer(max_iters, radius, fixed)
    else:
        local = local_optimizer

    ei_noise = float(gp.noise_std(z_max)) if augmented_ei else 0.0
    if not np.isfinite(ei_noise):
        ei_noise = 0.0

    def ei_best() -> float:
        best = _incumbent(gp, z_max)
        if ei_threshold == "observed" and np.isfinite(best):
            best = max(best, _best_observed_value(gp, z_max))
        return best if np.isfinite(best) else _best_observed_mean(gp, z_max)

    def global_argmax(
        z: float, promising: str | None = None
    ) -> tuple[UCB, np.ndarray, float, float]:
        """Multi-start argmax of a(x; z) (eq. 8), projected; with sigma(x, z)."""
        acquisition = UCB(gp, z, beta_at(z), z_max)
        chooser: Acquisition = acquisition
        maximizer: Maximizer | None = None
        if use_ei and z >= z_max:
            chooser = LogEI(gp, z_max, ei_best(), ei_noise)
        elif promising is not None and z < z_max and np.isfinite(best := _incumbent(gp, z_max)):
            if promising == "observed":  # the incumbent's rows are among them: never lower
                best = _best_observed_mean(gp, z_max)
            chooser = _Promising(
                acquisition,
                UCB(gp, z_max, beta_t, z_max),
                best,
                10.0,
                promising_smoothing,
                promising_offset,
            )
            if promising_method == "constraint":
                maximizer = _maximize_promising
        x, value = optimize_acquisition(
            chooser,
            dim=gp.dim_x,
            rng=rng,
            n_starts=n_starts,
            n_candidates=n_candidates,
            extra_candidates=gp.X_train,
            max_iters=max_iters,
            fixed=fixed,
            maximizer=maximizer,
        )
        x, value = _projected(x, value, acquisition, project)
        if chooser is not acquisition:
            value = float(acquisition(x[None, :])[0])
        return acquisition, x, value, float(gp.predict(x[None, :], z)[1][0])

    def most_uncertain(z: float, acquisition: UCB) -> tuple[np.ndarray, float]:
        """argmax_x sigma(x, z), projected onto the points that can be evaluated; its sigma."""
        x, _ = optimize_acquisition(
            _StdAtFidelity(gp, z),
            dim=gp.dim_x,
            rng=rng,
            n_starts=n_starts,
            n_candidates=n_candidates,
            max_iters=max_iters,
            fixed=fixed,
        )
        x = _projected(x, 0.0, acquisition, project)[0]
        return x, float(gp.predict(x[None, :], z)[1][0])

    if epsilon_floor is None:
        eps_at = _constant(float(epsilon))
    else:
        floor = epsilon_floor

        def eps_at(z: float) -> float:
            return max(float(epsilon), float(floor(z)))

    known = epsilon if redundant_epsilon is None else redundant_epsilon
    with gp.blas_limit():
        if confirm:
            top = _confirm_candidate(gp, z_max, known, float(epsilon))
            if top is not None:
                x, sigma = top
                value = float(UCB(gp, z_max, beta_t, z_max)(x[None, :])[0])
                return ProgressiveResult(
                    x=x,
                    z=float(z_max),
                    z_path=[float(z_max)],
                    sigma=sigma,
                    acquisition=value,
                    x_path=[x],
                    confirmed=True,
                    flat=fixed,
                )
        z = float(z_min)
        acquisition, x, value, sigma = global_argmax(z, promising=promising_start)
        z_path, x_path = [z], [x]

        def climb_to(
            z: float, start: np.ndarray, below: float | None = None
        ) -> tuple[UCB, np.ndarray, float, float]:
            """The argmax at fidelity z started at ``start`` (log EI at z_max when asked);
            ``below``: the climb's last level under z_max, to which ``anchor_z_max_step``
            anchors a z_max step."""
            acquisition = UCB(gp, z, beta_at(z), z_max)
            anchored = anchor_z_max_step and below is not None and z >= z_max
            if z >= z_max and (use_ei or anchored or global_z_max_step):
                chooser: Acquisition = (
                    LogEI(gp, z_max, ei_best(), ei_noise) if use_ei else acquisition
                )
                if anchored and below is not None:
                    threshold = max(eps_at(below), 1e-12)
                    floor = float(gp.predict(start[None, :], below)[0][0]) - threshold
                    chooser = _Anchored(chooser, gp, below, floor, 10.0 / threshold)
                x, _ = local(chooser, start.copy())
                if global_z_max_step:
                    _, x_global, _, _ = global_argmax(z_max)
                    scores = chooser(np.stack([x, x_global]))
                    if scores[1] > scores[0]:
                        x = x_global
                value = float(acquisition(x[None, :])[0])
            else:
                x, value = local(acquisition, start.copy())
            x, value = _projected(x, value, acquisition, project)
            return acquisition, x, value, float(gp.predict(x[None, :], z)[1][0])

        def scored(z: float, x: np.ndarray) -> tuple[UCB, float, float]:
            """The UCB at fidelity z, its value at a given x, and sigma(x, z)."""
            acquisition = UCB(gp, z, beta_at(z), z_max)
            value = float(acquisition(x[None, :])[0])
            return acquisition, value, float(gp.predict(x[None, :], z)[1][0])

        snap = 0.5 if snap_to_z_max else 0.0

        def climb_at_z_max_argmax() -> tuple[np.ndarray, float, list[float], list[np.ndarray]]:
            """Algorithm 1's climb from z_min at the global argmax of a(x; z_max), x fixed:
            (x, the first z it does not know, the path)."""
            _, x, _, _ = global_argmax(z_max)
            z, _, z_path, x_path = _climb_at(gp, x, z_min, z_max, step, eps_at, warp, snap)
            return x, z, z_path, x_path

        start_known = (
            known_start is not None
            and z_min < z_max
            and float(gp.predict(x[None, :], z_max)[1][0]) < known_start
        )
        if start_known and known_start_step == "z_max":
            z = float(z_max)
            acquisition, x, value, sigma = global_argmax(z)
            z_path, x_path = [z], [x]
        elif start_known:
            x, z, z_path, x_path = climb_at_z_max_argmax()
            acquisition, value, sigma = scored(z, x)

        while z < z_max and sigma < eps_at(z):
            below = z
            z = _raised(z, step, z_max, warp, snap)
            if climb_keeps_x and z >= z_max:
                acquisition, value, sigma = scored(z, x)
            else:
                acquisition, x, value, sigma = climb_to(z, x, below)
            z_path.append(z)
            x_path.append(x)
        refocused_from = None
        if refocus and z_min < z < z_max and not _ucb_reaches_best_mean(gp, x, z_max, beta_t):
            refocused_from = z
            x, z, z_path, x_path = climb_at_z_max_argmax()
            acquisition, value, sigma = scored(z, x)
        skipped_from = None
        promising = True
        if skip_levels == "promising" and cost_ratio is not None and z_min < z < z_max:
            promising = _ucb_reaches_best_mean(gp, x, z_max, beta_t)
        if skip_levels is not None and cost_ratio is not None and z_min < z < z_max and promising:
            levels = [z] + _levels_above(z, z_max, step, skip_levels, warp)
            scores = [
                variance_reduction(gp, x, level, z_max) / max(float(cost_ratio(level)), 1e-12)
                for level in levels
            ]
            best = int(np.argmax(scores))  # the first of equal scores: the lowest fidelity
            if best > 0:
                skipped_from = z
                z = levels[best]
                acquisition, x, value, sigma = climb_to(z, x)
                z_path.append(z)
                x_path.append(x)
        jumped_from = None
        if (
            cost_ratio is not None
            and jump_cost is not None
            and z < z_max
            and float(cost_ratio(z)) >= jump_cost
        ):
            jumped_from = z
            z = float(z_max)
            if jump_keeps_x:  # the stop's own x, evaluated at z_max
                acquisition, value, sigma = scored(z, x)
            else:
                acquisition, x, value, sigma = climb_to(z, x)
            z_path.append(z)
            x_path.append(x)
        threshold = -np.inf
        if redundant_fallback and min_gain is not None and z >= z_max:
            threshold = _incumbent(gp, z_max) + min_gain

        redundant = bool(redundant_fallback and z >= z_max and (sigma < known or value < threshold))
        x_other = None
        if redundant and z_max_fallback is not None:
            x_other = z_max_fallback()
            if x_other is not None:
                x_other = np.asarray(x_other, dtype=float).reshape(gp.dim_x)
                if float(gp.predict(x_other[None, :], z_max)[1][0]) < known:
                    x_other = None
        if redundant and x_other is not None:
            x = x_other
            acquisition, value, sigma = scored(z, x)
            x_path[-1] = x
        elif redundant:
            acquisition, x, value, sigma = global_argmax(z)
            x_path[-1] = x
            converged = value < threshold
            surface_known = False
            if sigma < known:
                # Sure of its UCB argmax too: the most uncertain x of the original objective.
                x, widest = most_uncertain(z_max, acquisition)
                # NOTE: only once some x was observed at z_max: a long l_z can make the model
                # sure of z_max from easy tasks alone, and the study would then have no answer.
                surface_known = (
                    known_surface
                    and widest < eps_at(z_max)
                    and (
                        known_surface_prior is None
                        or widest < known_surface_prior * gp.prior_std(z_max)
                    )
                    and bool(np.isfinite(_incumbent(gp, z_max)))
                )
            if converged or (sigma < known and (cheap_fallback or surface_known)):
                # converged: no x may beat the incumbent by min_gain at z_max; no full
                # evaluation: the cheapest fidelity below z_max that the model does not know at
                # x; if it knows them all, the most uncertain x at z_min (not a repeat).
                z, sigma, z_path, x_path = _cheapest_unknown(gp, x, z_min, z_max, eps_at)
                if z <= z_min and sigma < eps_at(z_min):
                    x, sigma = most_uncertain(z_min, acquisition)
                    x_path = [x]
                value = float(UCB(gp, z, beta_at(z), z_max)(x[None, :])[0])
            elif sigma < known:
                # Climb again, from z_min, at that x; query the first z it does not know.
                z, sigma, z_path, x_path = _climb_at(gp, x, z_min, z_max, step, eps_at, warp, snap)
                value = float(UCB(gp, z, beta_at(z), z_max)(x[None, :])[0])
    if spread_flat and x_other is None:
        spread = _spread_flat(gp, x, z, fixed)
        if spread is not x:
            if project is not None:
                spread = np.asarray(project(spread), dtype=float).reshape(gp.dim_x)
            if np.array_equal(x_path[-1], x):
                x_path[-1] = spread
            x = spread
            value = float(UCB(gp, z, beta_at(z), z_max)(x[None, :])[0])
            sigma = float(gp.predict(x[None, :], z)[1][0])
    return ProgressiveResult(
        x=x,
        z=z,
        z_path=z_path,
        sigma=sigma,
        acquisition=float(value),
        x_path=x_path,
        redundant=redundant,
        skipped_from=skipped_from,
        jumped_from=jumped_from,
        refocused_from=refocused_from,
        from_z_max_fallback=x_other is not None,
        known_start=start_known,
        flat=fixed,
    )
