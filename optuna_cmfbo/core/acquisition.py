"""UCB acquisition of CMFBO (paper eq. 8) and its maximisation by multi-start L-BFGS-B.

    a(x; z_t) = mu(x, z_t) + sqrt(beta_t) * sigma(x, z_max)                    (paper eq. 8)
    beta_t    = 0.2 * d * log(2 t)                    (paper, after eq. 8; Kandasamy et al. 2017)

With z_mean = z_std = z_max this is GP-UCB (Srinivas et al. 2010). The maximiser pre-screens
random candidates with one vectorised evaluation, then runs L-BFGS-B (scipy) with analytic
gradients from the best candidates. All starts are optimised in one L-BFGS-B call on their
concatenation: the objective is a sum of independent terms, so its optimum is every start's local
optimum, and one call costs one Python round trip per iteration instead of one per start.

Notations:
    m: number of points evaluated; d: dimension of x; k: number of L-BFGS-B starts.
    X (m, d) points in [0,1]^d; values (m,); grads (m, d).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from greenlet import greenlet
from scipy.optimize import minimize
from scipy.special import erfcx, log_ndtr

from optuna_cmfbo.core.gp import PRESCREEN_ROWS, FidelityGP


class Acquisition(Protocol):
    """An acquisition function on [0,1]^d, vectorised over rows."""

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Values (m,) at X (m, d)."""
        ...

    def value_and_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values (m,) and gradients (m, d) at X (m, d)."""
        ...


def value_scale(acquisition: Acquisition) -> float:
    """The unit of an acquisition's values: its ``value_scale`` attribute, 1 without one.

    ``maximize`` divides values and gradients by it, so that L-BFGS-B's tolerances (an
    absolute one on the projected gradient) act the same for an objective and 1000 times it.
    """
    scale = float(getattr(acquisition, "value_scale", 1.0))
    return scale if np.isfinite(scale) and scale > 0 else 1.0


def _blas_limit(acquisition: Acquisition) -> contextlib.AbstractContextManager[Any]:
    """The BLAS thread limit of the acquisition's GP, if it has one."""
    gp = getattr(acquisition, "gp", None)
    return gp.blas_limit() if isinstance(gp, FidelityGP) else contextlib.nullcontext()


def ucb_beta(t: int, dim: int) -> float:
    """beta_t = 0.2 * d * log(2 t) (paper, after eq. 8); t >= 1 is the iteration index."""
    if t < 1:
        raise ValueError(f"t must be >= 1, got t={t!r}")
    if dim < 1:
        raise ValueError(f"dim must be >= 1, got dim={dim!r}")
    return 0.2 * dim * float(np.log(2.0 * t))


class UCB:
    """a(x) = mu(x, z_mean) + sqrt(beta) * sigma(x, z_std) (paper eq. 8), objective units."""

    def __init__(
        self, gp: FidelityGP, z_mean: float | None, beta: float, z_std: float | None = 1.0
    ) -> None:
        if not beta >= 0:
            raise ValueError(f"beta must be >= 0, got beta={beta!r}")
        self.gp = gp
        self.z_mean = z_mean
        self.z_std = z_std
        self.sqrt_beta = float(np.sqrt(beta))

    @property
    def value_scale(self) -> float:
        """Values are in objective units: the GP's y standardisation scale."""
        return self.gp.y_scale

    def __call__(self, X: np.ndarray) -> np.ndarray:
        mean, std, _, _ = self.gp.mean_and_std(X, self.z_mean, self.z_std)
        return mean + self.sqrt_beta * std

    def value_and_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean, std, dmean, dstd = self.gp.mean_and_std(X, self.z_mean, self.z_std, with_grad=True)
        assert dmean is not None and dstd is not None
        return mean + self.sqrt_beta * std, dmean + self.sqrt_beta * dstd


def ucb(
    gp: FidelityGP, X: np.ndarray, z_mean: float | None, beta: float, z_std: float | None = 1.0
) -> np.ndarray:
    """a(x; z_t) = mu(x, z_t) + sqrt(beta) * sigma(x, z_max) at X (m, d) (paper eq. 8), (m,).

    For GP-UCB use z_mean = z_std = 1 (z_max); for a GP without fidelity pass None.
    """
    return UCB(gp, z_mean, beta, z_std)(X)


_LOG_SQRT_2PI = 0.5 * float(np.log(2.0 * np.pi))


def log_h(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """log h(u) with h(u) = u Phi(u) + phi(u) (EI / sigma), and Phi(u) / h(u) = d log h / du.

    For u < -5 h(u) = phi(u) (1 + u sqrt(pi/2) erfcx(-u / sqrt 2)), which has no underflow.
    """
    u = np.asarray(u, dtype=float)
    log_phi = -0.5 * u**2 - _LOG_SQRT_2PI
    far = u < -5.0
    uf = np.where(far, u, -5.0)
    un = np.where(far, 0.0, u)
    log_far = log_phi + np.log1p(uf * np.sqrt(np.pi / 2) * erfcx(-uf / np.sqrt(2.0)))
    near = un * np.exp(log_ndtr(un)) + np.exp(-0.5 * un**2 - _LOG_SQRT_2PI)
    value = np.where(far, log_far, np.log(np.maximum(near, 1e-300)))
    return value, np.exp(log_ndtr(u) - value)


class LogEI:
    """log EI(x) at fidelity z: log(sigma h((mu - best) / sigma)), mu and sigma at (x, z).

    The acquisition of Optuna's GPSampler (and BoTorch's LogExpectedImprovement) on the latent
    f, with best the incumbent (objective units).

    noise_std > 0 (objective units): augmented EI (Huang et al. 2006, "Global optimization of
    stochastic black-box systems via sequential kriging meta-models"): EI times
    1 - noise_std / sqrt(sigma^2 + noise_std^2), which falls to 0 where the latent sigma is
    small against the noise (one more noisy evaluation there adds little), and is 1 where
    sigma >> noise_std. The log of the factor is taken as 2 log sigma - log s - log(s +
    noise_std), s = sqrt(sigma^2 + noise_std^2), which has no cancellation.
    """

    def __init__(
        self, gp: FidelityGP, z: float | None, best: float, noise_std: float = 0.0
    ) -> None:
        if not np.isfinite(best):
            raise ValueError(f"best must be finite, got best={best!r}")
        if not (np.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f"noise_std must be a finite number >= 0, got noise_std={noise_std!r}")
        self.gp = gp
        self.z = z
        self.best = float(best)
        self.noise_std = float(noise_std)

    def _augmented(self, std: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """log(1 - n / s) and its derivative in sigma, s = sqrt(sigma^2 + n^2), n = noise."""
        n = self.noise_std
        s = np.sqrt(std**2 + n**2)
        value = 2.0 * np.log(std) - np.log(s) - np.log(s + n)
        slope = 2.0 / std - std / s**2 - (std / s) / (s + n)
        return value, slope

    def __call__(self, X: np.ndarray) -> np.ndarray:
        mean, std, _, _ = self.gp.mean_and_std(X, self.z, self.z)
        value = np.log(std) + log_h((mean - self.best) / std)[0]
        if self.noise_std > 0:
            value = value + self._augmented(std)[0]
        return value

    def value_and_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean, std, dmean, dstd = self.gp.mean_and_std(X, self.z, self.z, with_grad=True)
        assert dmean is not None and dstd is not None
        u = (mean - self.best) / std
        value, ratio = log_h(u)
        du = (dmean - u[:, None] * dstd) / std[:, None]
        total, grad = np.log(std) + value, dstd / std[:, None] + ratio[:, None] * du
        if self.noise_std > 0:
            extra, slope = self._augmented(std)
            total, grad = total + extra, grad + slope[:, None] * dstd
        return total, grad


def maximize(
    acquisition: Acquisition,
    starts: np.ndarray,
    *,
    bounds: np.ndarray | None = None,
    max_iters: int = 100,
    fixed: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Multi-start L-BFGS-B with analytic gradients from starts (k, d) within bounds (d, 2).

    bounds defaults to [0,1]^d. fixed: a mask (d,) of coordinates each start keeps at its own
    value (see ``flat_dimensions``). Returns the best local optimum x (d,) and its value.
    """
    if max_iters < 1:
        raise ValueError(f"max_iters must be >= 1, got max_iters={max_iters!r}")
    x0, per_start = start_boxes(starts, bounds, fixed)
    k, d = x0.shape

    # NOTE: in objective units, the optimiser's tolerances (an absolute one on the projected
    # gradient, one relative to max(|f|, 1)) stopped the starts at different points for y and
    # 1000 y - 50 (2.9e-5 apart in x on a 3-point study of tests/test_sampler.py, where a fit
    # with fidelity_noise then took another optimum). It minimises the sum's change from the
    # starts, in the acquisition's unit: the same iterations for any unit and offset of y.
    unit = value_scale(acquisition)
    origin = 0.0

    def negative_sum(flat: np.ndarray) -> tuple[float, np.ndarray]:
        values, grads = acquisition.value_and_grad(flat.reshape(k, d))
        return -(float(values.sum()) - origin) / unit, -grads.reshape(-1) / unit

    with _blas_limit(acquisition):
        origin = float(acquisition(x0).sum())
        result = minimize(
            negative_sum,
            x0.reshape(-1),
            jac=True,
            method="L-BFGS-B",
            bounds=per_start.reshape(k * d, 2),
            options={"maxiter": max_iters},
        )
        optima = np.clip(result.x.reshape(k, d), per_start[:, :, 0], per_start[:, :, 1])
        return best_of(acquisition, optima, x0)


def start_boxes(
    starts: np.ndarray, bounds: np.ndarray | None, fixed: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """The starts (k, d) clipped to bounds (d, 2; [0,1]^d by default) and each start's box
    (k, d, 2), in which the coordinates of the mask ``fixed`` (d,) are pinned at the start's
    value: the set-up of every multi-start local maximiser (``maximize``)."""
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    k, d = starts.shape
    if k < 1:
        raise ValueError(f"starts must have at least one row, got starts.shape={starts.shape}")
    box = np.tile([0.0, 1.0], (d, 1)) if bounds is None else np.asarray(bounds, dtype=float)
    if box.shape != (d, 2) or not np.all(box[:, 0] <= box[:, 1]):
        raise ValueError(f"bounds must have shape ({d}, 2) with low <= high, got bounds={bounds!r}")
    x0 = np.clip(starts, box[:, 0], box[:, 1])
    per_start = np.repeat(box[None, :, :], k, axis=0)  # (k, d, 2)
    if fixed is not None:
        mask = np.asarray(fixed, dtype=bool).reshape(-1)
        if mask.shape != (d,):
            raise ValueError(f"fixed must have shape ({d},), got fixed={fixed!r}")
        per_start[:, mask, 0] = x0[:, mask]
        per_start[:, mask, 1] = x0[:, mask]
    return x0, per_start


def best_of(
    acquisition: Acquisition, optima: np.ndarray, starts: np.ndarray
) -> tuple[np.ndarray, float]:
    """The row of optima (k, d) or starts (k, d) with the largest acquisition value, and that
    value (a local search that ends worse than its start keeps the start)."""
    candidates = np.vstack([optima, starts])
    values = acquisition(candidates)
    best = int(np.argmax(values))
    return candidates[best].copy(), float(values[best])


Ask = Callable[[np.ndarray], Any]
"""x (d,) -> the answer of a batched evaluation for x (``batched_calls``)."""


def batched_calls(
    tasks: Sequence[Callable[[Ask], None]], evaluate: Callable[[np.ndarray], Sequence[Any]]
) -> None:
    """Run each task in its own greenlet, their evaluations batched.

    A task calls ask(x) for every point it needs; ask suspends it until every task still
    running has asked (or ended), then ``evaluate`` answers all the points in one call on their
    rows X (m, d), returning m answers in order, and each task resumes with its own. Sequential
    solvers from several starts (scipy's SLSQP, one start each) thus cost one vectorised
    evaluation per step of the slowest instead of one per start and step.
    """

    def ask(x: np.ndarray) -> Any:
        parent = greenlet.getcurrent().parent
        assert parent is not None
        return parent.switch(np.array(x, dtype=float))

    running = [greenlet(lambda task=task: task(ask)) for task in tasks]
    pending: list[tuple[greenlet, np.ndarray]] = []
    for let in running:
        x = let.switch()
        if not let.dead:
            pending.append((let, x))
    while pending:
        answers = evaluate(np.stack([x for _, x in pending]))
        resumed: list[tuple[greenlet, np.ndarray]] = []
        for (let, _), answer in zip(pending, answers, strict=True):
            x = let.switch(answer)
            if not let.dead:
                resumed.append((let, x))
        pending = resumed


class Maximizer(Protocol):
    """A multi-start local maximiser called as ``maximize`` is: (acquisition, starts (k, d),
    max_iters=, fixed=) -> (x (d,), value)."""

    def __call__(
        self,
        acquisition: Any,
        starts: np.ndarray,
        /,
        *,
        max_iters: int,
        fixed: np.ndarray | None,
    ) -> tuple[np.ndarray, float]: ...


def prescreen(acquisition: Acquisition, candidates: np.ndarray) -> np.ndarray:
    """The acquisition's values (m,) at candidates (m, d), ``PRESCREEN_ROWS`` rows at a time.

    The same values as one call on every row (each row's value is its own), in about half the
    time at 100 training rows and 2,000 candidates (``benchmarks/prescreen_speed.py``).
    """
    m = candidates.shape[0]
    if m <= PRESCREEN_ROWS:
        return np.asarray(acquisition(candidates))
    return np.concatenate(
        [acquisition(candidates[i : i + PRESCREEN_ROWS]) for i in range(0, m, PRESCREEN_ROWS)]
    )


def optimize_acquisition(
    acquisition: Acquisition,
    *,
    dim: int,
    rng: np.random.Generator,
    n_starts: int = 10,
    n_candidates: int = 2000,
    extra_candidates: np.ndarray | None = None,
    max_iters: int = 100,
    fixed: np.ndarray | None = None,
    maximizer: Maximizer | None = None,
) -> tuple[np.ndarray, float]:
    """argmax of the acquisition on [0,1]^dim: random pre-screen, then multi-start L-BFGS-B.

    The n_starts best of n_candidates uniform points (plus extra_candidates (p, dim), e.g. the
    observed x) start maximize() (or ``maximizer``, called as maximize is); coordinates in the
    mask ``fixed`` (dim,) keep their random (or observed) value. Returns x (dim,) and its value.
    """
    if n_starts < 1:
        raise ValueError(f"n_starts must be >= 1, got n_starts={n_starts!r}")
    if n_candidates < 0:
        raise ValueError(f"n_candidates must be >= 0, got n_candidates={n_candidates!r}")
    pool = [rng.random((n_candidates, dim))]
    if extra_candidates is not None and len(extra_candidates) > 0:
        pool.append(np.clip(np.asarray(extra_candidates, dtype=float).reshape(-1, dim), 0, 1))
    candidates = np.vstack(pool)
    if candidates.shape[0] == 0:
        candidates = rng.random((1, dim))
    with _blas_limit(acquisition):
        values = prescreen(acquisition, candidates)
    n_best = min(n_starts, candidates.shape[0])
    top = np.argpartition(-values, n_best - 1)[:n_best]
    local = maximize if maximizer is None else maximizer
    return local(acquisition, candidates[top], max_iters=max_iters, fixed=fixed)


def flat_dimensions(
    gp: FidelityGP, lengthscale: float | None, faint_component: float = 0.0
) -> np.ndarray | None:
    """Mask (d,) of the x coordinates whose fitted length scales are all >= ``lengthscale``.

    The x length scale and, with ``fidelity_component``, the component's, unless the
    component's variance is below ``faint_component`` of the prior variance at z_max
    (s1^2 < faint_component (s^2 + s1^2)): such a component changes nearly nothing, and its
    length scales are not fitted to anything (``CMFBOSampler(faint_component=)``). In such a
    coordinate the acquisition is nearly flat and a quasi-Newton step runs to a bound of the
    box; kept at a random value instead, queries spread along it, so that data can show whether
    it matters after all (at high fidelity, say). None where no coordinate is flat or
    ``lengthscale`` is None.
    """
    if lengthscale is None:
        return None
    if not lengthscale > 0:
        raise ValueError(f"lengthscale must be > 0 or None, got lengthscale={lengthscale!r}")
    if not 0.0 <= faint_component < 1.0:
        raise ValueError(
            f"faint_component must be in [0, 1), got faint_component={faint_component!r}"
        )
    hp = gp.hyperparameters
    lengthscales = hp.shortest_lengthscales_x
    faint = hp.component_variance < faint_component * (hp.variance + hp.component_variance)
    if hp.has_component and faint:
        lengthscales = np.asarray(hp.lengthscales_x, dtype=float)
    mask = lengthscales >= lengthscale
    return mask if mask.any() else None
