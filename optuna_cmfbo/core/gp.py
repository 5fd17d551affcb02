"""Gaussian-process surrogate on (x, z) with the product SE kernel of CMFBO (paper eq. 7).

Hyperparameters (ARD length scales on x, one length scale on z, signal variance, noise) are
fitted by maximum marginal likelihood with GPy, warm-started from the previous fit so that a
refit after one new observation is a few L-BFGS iterations. The posterior itself (the GP
equations of paper section 3.1) is computed here in numpy from the Cholesky factor of
K + noise I, vectorised over many query points, with analytic gradients with respect to x for
the acquisition optimiser.

Outputs are standardised for fitting, y_s = (y - mean(y)) / std(y); hyperparameters `variance`
and `noise` are in those standardised units; predictions are returned in objective units.

Notations:
    n: number of training rows; m: number of query points; d: dimension of x; p: pending points.
    X (n, d) training x in [0,1]^d; z (n,) training fidelities in [0,1]; y (n,) objective values.
    Xq (m, d) query x; zq (m,) query fidelities (a float broadcasts).
    L (n, n) lower Cholesky factor of K + noise I; alpha (n,) = (K + noise I)^-1 y_s.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import GPy
import numpy as np
from scipy.linalg import get_lapack_funcs, solve_triangular
from scipy.optimize import minimize

from optuna_cmfbo.core.kernel import (
    fidelity_kernel,
    fidelity_x_kernel,
    kernel_correlation,
    kumaraswamy_unwarp,
    kumaraswamy_warp,
    lengthscale_factor,
    scaled_sqdist,
    sqdist_of_scaled,
)
from optuna_cmfbo.core.likelihood import (
    Layout,
    amplitude_weight,
    component_phi,
    fidelity_pairs,
    negative_log_likelihood,
)

_logger = logging.getLogger(__name__)

# Smallest posterior variance (standardised units) used to take a square root.
_MIN_VARIANCE = 1e-12
# L-BFGS-B stopping factors (scipy's factr: relative tolerance factr * 2.2e-16 on the
# marginal likelihood). A warm start only needs to follow the optimum as one point is added:
# the loose tolerance halves its iterations and changes the log-likelihood by ~1e-3.
_COLD_FACTR = 1e7
_WARM_FACTR = 1e10

# Bounds of the fidelity-dependent parts (``fidelity_lengthscales``, ``fidelity_noise``): the
# slope a of r(z) = 1 + a (1 - z) (l_x at z_min is l_x0 (1 + a)) and the coefficient c of the
# noise variance eta + c (1 - z)^2 (standardised units).
_SLOPE_BOUNDS = (-0.5, 10.0)
_NOISE_SLOPE_BOUNDS = (0.0, 10.0)
# Observations below which ``fidelity_noise`` keeps c = 0 (a noise that does not depend on z).
_NOISE_SLOPE_MIN_POINTS = 20
# Bounds of the Kumaraswamy concentrations a_w, b_w of the warping of z (``fidelity_warp``).
_WARP_BOUNDS = (0.2, 5.0)
# The z-weighted component (``fidelity_component``): its variance s1^2 starts at
# _COMPONENT_VARIANCE_START and may fall to _COMPONENT_VARIANCE_MIN (nothing but the product
# kernel, near enough); the power p of its weight z^p lies in _COMPONENT_POWER_BOUNDS.
_COMPONENT_VARIANCE_START = 0.05
_COMPONENT_VARIANCE_MIN = 1e-3
_COMPONENT_POWER_BOUNDS = (0.25, 4.0)
# The slope b of the amplitude g(z) = exp(-b (1 - z)) of the product term
# (``fidelity_amplitude``): g(z_min) between 1 and exp(-3) = 0.05.
_AMPLITUDE_BOUNDS = (0.0, 3.0)

_blas_controller: Any = None  # threadpoolctl.ThreadpoolController, created on first use

# ``keep_on_heap``: the largest block size already let onto the heap, and the n x n (or
# n x PRESCREEN_ROWS) arrays that ``fit`` asks room for (about as many as one likelihood
# evaluation holds at once).
_heap_bytes = 0
HEAP_ARRAYS = 8
# The rows of one evaluation of the acquisition's pre-screen (``core.acquisition.prescreen``):
# the (n, rows) arrays of a GP with n training rows then fit a core's cache (256 KB at
# n = 128), where 2,000 rows at once make each elementwise pass go through memory. Defined
# here because ``fit`` makes room on the heap for arrays of that many columns too.
PRESCREEN_ROWS = 256


def keep_on_heap(nbytes: int) -> None:
    """Let the C allocator serve blocks of up to ``nbytes`` (at most 32 MiB) from its heap.

    NOTE: glibc's malloc maps each block above its threshold (128 KiB at start) with mmap and
    unmaps it when freed, and gives the top of its heap back to the system once more than twice
    that is free there, so the n x n NumPy temporaries of a likelihood evaluation (about ten of
    them) page-fault anew at every evaluation once n > 128: at 200 and 400 rows, 7 + z, one
    evaluation took about twice as long (``benchmarks/likelihood_speed.py``). Freeing a mapped
    block raises both thresholds to its size and twice that (glibc's dynamic threshold, up to 32
    MiB); this allocates and frees one such block, once per larger size. Its pages are never
    touched; with another allocator it is one allocation and nothing else.
    """
    global _heap_bytes
    nbytes = min(int(nbytes), 32 * 1024 * 1024)
    if nbytes <= _heap_bytes:
        return
    block = np.empty(nbytes // 8)
    del block
    _heap_bytes = nbytes


def limit_blas_threads(n_threads: int | None) -> contextlib.AbstractContextManager[Any]:
    """Context limiting BLAS (OpenBLAS/MKL) to n_threads while it is open; None: no limit.

    NOTE: the matrices here are small (n <= a few hundred), where BLAS threads buy nothing,
    but on a shared machine a multi-threaded BLAS that waits for busy cores made a GP refit
    ten times slower (measured with benchmarks/core_speed.py under load 2-4 on 2 cores).
    Needs threadpoolctl; without it this does nothing.
    """
    global _blas_controller
    if n_threads is None:
        return contextlib.nullcontext()
    if _blas_controller is None:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:
            _blas_controller = False
        else:
            _blas_controller = ThreadpoolController()
    if _blas_controller is False:
        return contextlib.nullcontext()
    return _blas_controller.limit(limits=n_threads, user_api="blas")


# Priors of the MAP fit (``FidelityGP(priors=True)``), the functional forms and constants of
# Optuna's GPSampler (optuna/_gp/prior.py), written on the parameters GPy optimises:
#   length scale l (theta = 1/l^2):  log p = -(0.1 / theta + 0.1 theta) = -0.1 (l^2 + 1/l^2)
#   signal variance s^2:             Gamma(2, 1),    log p = log s^2 - s^2
#   noise variance eta^2:            Gamma(1.1, 30), log p = 0.1 log eta^2 - 30 eta^2
# (constants dropped). No Jacobian of GPy's bounded transforms is added: the density is that of
# the parameter itself, as in Optuna.
_LENGTHSCALE_PRIOR_RATE = 0.1
_VARIANCE_PRIOR = (2.0, 1.0)  # Gamma (concentration, rate)
_NOISE_PRIOR = (1.1, 30.0)


def _gamma_log_prior(x: np.ndarray, shape: float, rate: float) -> tuple[float, np.ndarray]:
    return float(np.sum((shape - 1.0) * np.log(x) - rate * x)), (shape - 1.0) / x - rate


def _lengthscale_log_prior(ls: np.ndarray) -> tuple[float, np.ndarray]:
    r = _LENGTHSCALE_PRIOR_RATE
    return float(-r * np.sum(ls**2 + ls**-2)), -r * (2.0 * ls - 2.0 * ls**-3)


class _MAPRegression(GPy.models.GPRegression):
    """GPy's GPRegression whose objective adds the log priors above (MAP instead of ML).

    ``prior_slices`` says which entries of the flat parameter array (kx.variance, kx.lengthscale
    (d), [kz.variance, kz.lengthscale,] noise) are length scales with a prior; the variance and
    the noise always have theirs.
    """

    prior_slices: tuple[int, np.ndarray, int]  # variance index, length-scale indices, noise index

    def log_prior(self) -> float:
        return self._prior_value_and_grad()[0]

    def _log_prior_gradients(self) -> np.ndarray:
        return self._prior_value_and_grad()[1]

    def _prior_value_and_grad(self) -> tuple[float, np.ndarray]:
        x = np.asarray(self.param_array, dtype=float)
        i_var, i_ls, i_noise = self.prior_slices
        grad = np.zeros_like(x)
        total = 0.0
        value, g = _gamma_log_prior(x[i_var : i_var + 1], *_VARIANCE_PRIOR)
        total += value
        grad[i_var] = g[0]
        value, g = _lengthscale_log_prior(x[i_ls])
        total += value
        grad[i_ls] = g
        value, g = _gamma_log_prior(x[i_noise : i_noise + 1], *_NOISE_PRIOR)
        total += value
        grad[i_noise] = g[0]
        return total, grad


@dataclass(frozen=True)
class GPHyperparameters:
    """Kernel and noise hyperparameters of a FidelityGP.

    lengthscales_x: (d,) ARD length scales on x (inputs scaled to [0,1]).
    lengthscale_z: length scale on z; inf when the GP has no fidelity dimension.
    variance: signal variance s^2, in standardised output units.
    noise: observation-noise variance, in standardised output units (at z_max when
        noise_slope > 0).
    lengthscale_slope: a of the x length scales l_x(z) = lengthscales_x (1 + a (1 - z))
        (``FidelityGP(fidelity_lengthscales=True)``); 0: the same l_x at every fidelity.
    noise_slope: c of the noise variance noise + c (1 - z)^2 (``fidelity_noise=True``);
        0: homoscedastic.
    warp_a, warp_b: the fidelity kernel is on w(z) = 1 - (1 - z^warp_a)^warp_b (a Kumaraswamy
        CDF, ``fidelity_warp=True``); 1, 1: on z itself.
    component_lengthscales, component_variance, component_power: the z-weighted component
        s1^2 k_SE(x, x'; l1) z^p z'^p added to the product kernel (``fidelity_component=True``):
        l1 (d,) its own ARD length scales, s1^2 its variance at z_max, p the power of its weight;
        None, 0, 1: no component.
    amplitude_slope: b of the product term's amplitude g(z) = exp(-b (1 - z)) at fidelity z
        (``FidelityGP(fidelity_amplitude=True)``): its variance there is s^2 g(z)^2; 0: the
        same amplitude at every fidelity.
    """

    lengthscales_x: np.ndarray
    lengthscale_z: float
    variance: float
    noise: float
    lengthscale_slope: float = 0.0
    noise_slope: float = 0.0
    warp_a: float = 1.0
    warp_b: float = 1.0
    component_lengthscales: np.ndarray | None = None
    component_variance: float = 0.0
    component_power: float = 1.0
    amplitude_slope: float = 0.0

    @property
    def has_component(self) -> bool:
        """Whether the kernel has the z-weighted component (l1 set and s1^2 > 0)."""
        return self.component_lengthscales is not None and self.component_variance > 0

    @property
    def shortest_lengthscales_x(self) -> np.ndarray:
        """(d,) the shorter of each x length scale and the component's (l_x without it)."""
        ls = np.asarray(self.lengthscales_x, dtype=float)
        if self.has_component:
            ls = np.minimum(ls, np.asarray(self.component_lengthscales, dtype=float))
        return ls


def check_component_lengthscale_max(value: float | None, lower: float = 0.05) -> None:
    """Raise ValueError unless ``value`` is None or a number above ``lower`` (the x length
    scales' lower bound)."""
    if value is not None and not (
        isinstance(value, (int, float)) and not isinstance(value, bool) and lower < value
    ):
        raise ValueError(
            "component_lengthscale_max must be None or a number above the lower length-scale "
            f"bound {lower!r}, got component_lengthscale_max={value!r}"
        )


def check_component_options(
    fidelity_component: bool, fidelity_lengthscales: bool, fidelity_warp: bool
) -> None:
    """Raise ValueError if ``fidelity_component`` is combined with an option it excludes."""
    if fidelity_component and (fidelity_lengthscales or fidelity_warp):
        raise ValueError(
            "fidelity_component cannot be combined with fidelity_lengthscales or "
            f"fidelity_warp, got fidelity_lengthscales={fidelity_lengthscales!r}, "
            f"fidelity_warp={fidelity_warp!r}"
        )


@dataclass(frozen=True)
class _Posterior:
    """Quantities of the posterior that depend only on the training data and hyperparameters."""

    X: np.ndarray  # (n, d)
    z: np.ndarray | None  # (n,)
    X_scaled: np.ndarray  # (n, d) X / lengthscales_x
    sq_norms: np.ndarray  # (n,) squared row norms of X_scaled
    y_s: np.ndarray  # (n,) standardised targets (pending points at their believed mean)
    L: np.ndarray  # (n, n)
    alpha: np.ndarray  # (n,)
    r: np.ndarray | None = None  # (n,) length-scale factors r(z) when lengthscale_slope != 0
    w: np.ndarray | None = None  # (n,) the fidelities as the kernel sees them (warp_fidelity(z))
    X_scaled1: np.ndarray | None = None  # (n, d) X / component_lengthscales (with a component)
    sq_norms1: np.ndarray | None = None  # (n,) squared row norms of X_scaled1
    phi: np.ndarray | None = None  # (n,) the component's weights z^p of the training rows
    g: np.ndarray | None = None  # (n,) the amplitudes g(z) of the training rows (slope b != 0)
    # query fidelity (one float for every query) -> its fidelity-kernel column (n, 1) and, with
    # a component, its weight column phi(z_train) phi(z) (n, 1): an acquisition's local search
    # asks for the same one or two fidelities at every step (``FidelityGP._cross_fidelity``)
    columns: dict[float, tuple[np.ndarray, np.ndarray | None]] = field(default_factory=dict)


class FidelityGP:
    """GP on (x, z), product SE kernel with ARD on x and one length scale on z (paper eq. 7).

    Hyperparameters fitted with GPy (max marginal likelihood); y standardised for fitting;
    predictions returned in objective units. Posterior computed in numpy (Cholesky) so that
    prediction is vectorised and gradients analytic.

    Args:
        dim_x: dimension d of x.
        has_fidelity: False for a single-fidelity GP (SE kernel on x; z arguments ignored).
        seed: seed of the RNG drawing random restarts of the hyperparameter fit.
        warm_start: start each fit from the previous hyperparameters.
        max_iters: L-BFGS iterations of a cold fit (the first one, or every one without warm
            start).
        num_restarts: extra random restarts of a cold fit; the best likelihood is kept.
        min_noise: lower bound of the noise variance (standardised units).
        warm_max_iters: L-BFGS iterations of a warm-started fit.
        cold_refit_every: every this many fits, a warm fit is also compared with a fit from the
            default start and the better likelihood kept, so that a warm start cannot stay in a
            poor local optimum forever; 0 disables it.
        lengthscale_bounds: bounds of every length scale (x and z), in scaled input units.
        lengthscale_z_bounds: bounds of l_z alone; None = lengthscale_bounds.
        variance_bounds: bounds of the signal variance (standardised units).
        max_noise: upper bound of the noise variance (standardised units).
        blas_threads: BLAS threads while fitting and optimising acquisitions on this GP
            (see limit_blas_threads); None leaves the BLAS threading as it is.
        priors: fit by maximum a posteriori with the priors of Optuna's GPSampler on the x
            length scales, the signal variance and the noise (module constants above) instead
            of maximum likelihood. False: plain maximum likelihood (the paper's rule).
        lengthscale_z_prior: with ``priors``, put the length-scale prior on l_z too.
        fidelity_lengthscales: x length scales that depend on z, l_x(z) = l_x0 (1 + a (1 - z))
            with a fitted (a Gibbs kernel in x; ``core.likelihood``), z_max = 1.
        fidelity_noise: a noise variance that depends on z, eta + c (1 - z)^2, c fitted.
        fidelity_warp: the fidelity kernel on a warped z, w(z) = 1 - (1 - z^a)^b (the
            Kumaraswamy CDF, as BoTorch's ``Warp`` input transform), a and b fitted in
            [0.2, 5]; ``warp_fidelity`` / ``unwarp_fidelity`` map z to w and back.
        numpy_fit: fit the product kernel of eq. 7 (a GP with a fidelity and none of the three
            options above) by ``core.likelihood`` too, instead of GPy: the same model and
            likelihood, a cheaper evaluation (0.6 ms against about 4 ms for n = 100, d = 7).
            With any of the three options the hyperparameters are fitted by
            ``core.likelihood`` (scipy L-BFGS-B, analytic gradient) instead of GPy; all False:
            GPy, the kernel of eq. 7.
        z_trend: a prior mean linear in z, a + b z, instead of the constant mean of the data:
            the least-squares line of y on z (the level of the returns observed at each
            fidelity), fitted before the hyperparameters, which see the residuals;
            ``z_trend_slope`` is b. Predictions add the trend back.
        fidelity_component: add to the product kernel a component that only fidelities near
            z_max show, s1^2 k_SE(x, x'; l1) z^p z'^p, with its own ARD length scales l1, its
            variance s1^2 and the power p fitted (``core.likelihood``): a parameter that matters
            only near z_max gets a short l1 while the low-z data set l_x long. Not with
            ``fidelity_lengthscales`` or ``fidelity_warp``.
        fidelity_amplitude: the product term's amplitude depends on z, s^2 g(z) g(z') k_x k_z
            with g(z) = exp(-b (1 - z)), b fitted in [0, 3] (``core.likelihood``): low
            fidelities whose values are compressed (an easy task most settings solve) are the
            same function at a smaller scale, so that their small differences predict large
            ones at z_max, instead of a short l_z that decorrelates them.
        component_lengthscale_max: the upper bound of the component's length scales l1 (None:
            the x length scales' upper bound). Without it the fit may make the component
            constant in x (l1 at 20), an offset at z_max that any z_max trial pins down; with a
            bound the disagreement of z_max with the low fidelities measured at some x leaves
            the component uncertain at an x that z_max has not seen.

    NOTE (z_trend): with the constant mean, a point that no observation explains at z_max
    is predicted at the mean of all data, most of them cheap low-z evaluations whose returns
    are higher (on `curriculum` a median of 0.93 at z = 0 in one run, where random search's
    best of 40 points at z_max is 0.49), so
    unexplored corners look good at z_max to UCB and EI alike. With the trend they are
    predicted at the level of z_max.
    The line is the ordinary least squares on (z, y), not the generalised one under the
    fitted kernel (universal kriging): the generalised one explains part of the low z_max
    returns by where z_max was queried and predicts unexplored z_max points higher; on
    `curriculum` it reached 5 % regret at a median cost of 29.3 (9/10 seeds) against 21.7
    (10/10) for this rule, later on 8 of the 10 seeds (docs/race.md, "Ten-seed races of issue 6").

    NOTE (priors): by maximum likelihood on 10-40 observations of 6-d Hartmann, most x length
    scales sat at the upper bound 20 and one or two at the lower bound 0.05 (a model that
    ignores four columns and is a needle in the others), and 40% of GP-UCB's queries had a
    coordinate on the boundary of the cube; the run was no better than random search
    (docs/race.md, "GP-UCB at z_max").
    """

    def __init__(
        self,
        dim_x: int,
        *,
        has_fidelity: bool = True,
        seed: int | None = None,
        warm_start: bool = True,
        max_iters: int = 200,
        num_restarts: int = 0,
        min_noise: float = 1e-6,
        warm_max_iters: int = 50,
        cold_refit_every: int = 25,
        lengthscale_bounds: tuple[float, float] = (0.05, 20.0),
        lengthscale_z_bounds: tuple[float, float] | None = None,
        variance_bounds: tuple[float, float] = (0.05, 20.0),
        max_noise: float = 1.0,
        blas_threads: int | None = 1,
        priors: bool = True,
        lengthscale_z_prior: bool = True,
        fidelity_lengthscales: bool = False,
        fidelity_noise: bool = False,
        fidelity_warp: bool = False,
        numpy_fit: bool = False,
        z_trend: bool = False,
        fidelity_component: bool = False,
        fidelity_amplitude: bool = False,
        component_lengthscale_max: float | None = None,
    ) -> None:
        if dim_x < 1:
            raise ValueError(f"dim_x must be >= 1, got dim_x={dim_x!r}")
        if max_iters < 1:
            raise ValueError(f"max_iters must be >= 1, got max_iters={max_iters!r}")
        if warm_max_iters < 1:
            raise ValueError(f"warm_max_iters must be >= 1, got warm_max_iters={warm_max_iters!r}")
        if num_restarts < 0:
            raise ValueError(f"num_restarts must be >= 0, got num_restarts={num_restarts!r}")
        if cold_refit_every < 0:
            raise ValueError(
                f"cold_refit_every must be >= 0, got cold_refit_every={cold_refit_every!r}"
            )
        if not 0 < min_noise < max_noise:
            raise ValueError(
                f"need 0 < min_noise < max_noise, got min_noise={min_noise!r}, "
                f"max_noise={max_noise!r}"
            )
        if lengthscale_z_bounds is None:
            lengthscale_z_bounds = lengthscale_bounds
        for name, (lo, hi) in (
            ("lengthscale_bounds", lengthscale_bounds),
            ("lengthscale_z_bounds", lengthscale_z_bounds),
            ("variance_bounds", variance_bounds),
        ):
            if not 0 < lo < hi:
                raise ValueError(f"{name} must satisfy 0 < low < high, got {name}={(lo, hi)!r}")
        if blas_threads is not None and blas_threads < 1:
            raise ValueError(
                f"blas_threads must be >= 1 or None, got blas_threads={blas_threads!r}"
            )
        check_component_options(fidelity_component, fidelity_lengthscales, fidelity_warp)
        check_component_lengthscale_max(component_lengthscale_max, lengthscale_bounds[0])
        self._component_ls_bounds = (
            float(lengthscale_bounds[0]),
            float(lengthscale_bounds[1])
            if component_lengthscale_max is None
            else min(float(lengthscale_bounds[1]), float(component_lengthscale_max)),
        )
        self._blas_threads = blas_threads
        self._priors = bool(priors)
        self._lengthscale_z_prior = bool(lengthscale_z_prior)
        self._dim_x = int(dim_x)
        self._has_fidelity = bool(has_fidelity)
        self._fidelity_lengthscales = bool(fidelity_lengthscales) and self._has_fidelity
        self._fidelity_noise = bool(fidelity_noise) and self._has_fidelity
        self._fidelity_warp = bool(fidelity_warp) and self._has_fidelity
        self._numpy_fit = bool(numpy_fit) and self._has_fidelity
        self._z_trend = bool(z_trend) and self._has_fidelity
        self._fidelity_component = bool(fidelity_component) and self._has_fidelity
        self._fidelity_amplitude = bool(fidelity_amplitude) and self._has_fidelity
        self._trend_slope = 0.0
        self._layout = Layout(
            self._dim_x,
            self._fidelity_lengthscales,
            self._fidelity_noise,
            self._priors,
            self._lengthscale_z_prior,
            self._fidelity_warp,
            self._fidelity_component,
            self._fidelity_amplitude,
        )
        self._rng = np.random.default_rng(seed)
        self._warm_start = bool(warm_start)
        self._max_iters = int(max_iters)
        self._warm_max_iters = int(warm_max_iters)
        self._num_restarts = int(num_restarts)
        self._cold_refit_every = int(cold_refit_every)
        self._min_noise = float(min_noise)
        self._max_noise = float(max_noise)
        self._ls_bounds = (float(lengthscale_bounds[0]), float(lengthscale_bounds[1]))
        self._lz_bounds = (float(lengthscale_z_bounds[0]), float(lengthscale_z_bounds[1]))
        self._var_bounds = (float(variance_bounds[0]), float(variance_bounds[1]))

        self._hp = self._default_hyperparameters()
        self._hp_fitted = False  # True once a fit or set_hyperparameters gave self._hp
        self._model: GPy.models.GPRegression | None = None
        self._n_fits = 0
        self._post: _Posterior | None = None
        self._y_mean = 0.0
        self._y_scale = 1.0
        self._y_range = 0.0
        self._n_obs = 0
        self._n_pending = 0

    # ------------------------------------------------------------------ properties
    @property
    def dim_x(self) -> int:
        """Dimension d of x."""
        return self._dim_x

    @property
    def has_fidelity(self) -> bool:
        """Whether the kernel has a fidelity factor."""
        return self._has_fidelity

    @property
    def hyperparameters(self) -> GPHyperparameters:
        """The current hyperparameters (fitted, set, or the default start before any fit)."""
        return self._hp

    @property
    def n_observations(self) -> int:
        """Number of observations given to the last fit() (pending points not counted)."""
        return self._n_obs

    @property
    def n_pending(self) -> int:
        """Number of pending points conditioned on by with_pending()."""
        return self._n_pending

    @property
    def y_range(self) -> float:
        """max(y) - min(y) of the training data, objective units (0 before a fit)."""
        return self._y_range

    @property
    def y_mean(self) -> float:
        """Mean used to standardise y (objective units)."""
        return self._y_mean

    @property
    def z_trend_slope(self) -> float:
        """b of the prior mean y_mean + b z (``z_trend``); 0 without it."""
        return self._trend_slope

    @property
    def y_scale(self) -> float:
        """Standard deviation used to standardise y (objective units)."""
        return self._y_scale

    @property
    def X_train(self) -> np.ndarray:
        """(n, d) x of the rows the posterior is conditioned on (pending included)."""
        return self._require_posterior().X.copy()

    @property
    def z_train(self) -> np.ndarray | None:
        """(n,) z of the rows the posterior is conditioned on; None without fidelity."""
        z = self._require_posterior().z
        return None if z is None else z.copy()

    @property
    def y_train(self) -> np.ndarray:
        """(n,) targets of the rows the posterior is conditioned on, in objective units (a
        pending point at its believed mean): the observed values of the last fit()."""
        post = self._require_posterior()
        return post.y_s * self._y_scale + self._mean_at(post.z, post.y_s.size)

    def blas_limit(self) -> contextlib.AbstractContextManager[Any]:
        """Context applying this GP's blas_threads limit (used around hot loops)."""
        return limit_blas_threads(self._blas_threads)

    # ------------------------------------------------------------------ fitting
    def set_hyperparameters(self, hyperparameters: GPHyperparameters) -> None:
        """Use fixed hyperparameters: the next fit(..., optimize=False) uses them as they are,
        the next fit() starts from them. Recomputes the posterior if there is training data."""
        self._hp = self._validated(hyperparameters)
        self._hp_fitted = True
        if self._post is not None:
            self._post = self._make_posterior(self._post.X, self._post.z, self._post.y_s)

    def fit(
        self, X: np.ndarray, z: np.ndarray | None, y: np.ndarray, *, optimize: bool = True
    ) -> None:
        """Condition on the data (X (n,d), z (n,), y (n,)) after refitting the hyperparameters.

        With optimize=False the current hyperparameters are kept (see set_hyperparameters).
        The refit is warm-started from the previous hyperparameters when warm_start is True.
        """
        X, z, y = self._check_data(X, z, y)
        n = y.size
        self._y_mean = float(np.mean(y))
        self._trend_slope = 0.0
        if self._z_trend and z is not None and np.ptp(z) > 0:
            # prior mean a + b z by least squares: the level of the returns changes with z
            b, a = np.polyfit(z, y, 1)
            self._y_mean, self._trend_slope = float(a), float(b)
        residual = y - self._mean_at(z, n)
        scale = float(np.std(residual))
        self._y_scale = scale if np.isfinite(scale) and scale > 0 else 1.0
        self._y_range = float(np.max(y) - np.min(y))
        y_s = residual / self._y_scale
        keep_on_heap(HEAP_ARRAYS * n * max(n, PRESCREEN_ROWS) * 8)
        with self.blas_limit():
            if optimize and n >= 2:
                self._optimize_hyperparameters(X, z, y_s)
            self._post = self._make_posterior(X, z, y_s)
        self._n_obs = n
        self._n_pending = 0

    def _optimize_hyperparameters(
        self, X: np.ndarray, z: np.ndarray | None, y_s: np.ndarray
    ) -> None:
        if z is not None and (
            self._fidelity_lengthscales
            or self._fidelity_noise
            or self._fidelity_warp
            or self._numpy_fit
            or self._fidelity_component
            or self._fidelity_amplitude
        ):
            self._optimize_numpy(X, z, y_s)
            return
        inputs = X if z is None else np.column_stack([X, z])
        Y = y_s[:, None]
        cold, starts = self._fit_starts()
        if self._model is None:
            self._model = self._build_model(inputs, Y)
        iters = self._max_iters if cold else self._warm_max_iters
        best: tuple[float, GPHyperparameters] | None = None
        for i, start in enumerate(starts):
            self._push_to_model(start, inputs if i == 0 else None, Y if i == 0 else None)
            warm_run = not cold and i == 0
            log_lik = self._run_optimizer(
                iters if warm_run or cold else self._max_iters,
                _WARM_FACTR if warm_run else _COLD_FACTR,
            )
            if log_lik is not None and (best is None or log_lik > best[0]):
                best = (log_lik, self._pull_from_model())
        self._keep_best(best, stacklevel=4)  # the caller of fit()

    def _optimize_numpy(self, X: np.ndarray, z: np.ndarray, y_s: np.ndarray) -> None:
        """The fit of the fidelity-dependent model (``core.likelihood``), same starts as GPy's."""
        cold, starts = self._fit_starts()
        lay = self._layout
        log = np.log
        bounds = [(log(self._ls_bounds[0]), log(self._ls_bounds[1]))] * self._dim_x
        bounds += [
            (log(self._lz_bounds[0]), log(self._lz_bounds[1])),
            (log(self._var_bounds[0]), log(self._var_bounds[1])),
            (log(self._min_noise), log(self._max_noise)),
        ]
        if lay.slope:
            bounds.append(_SLOPE_BOUNDS)
        if lay.noise_slope:
            # NOTE: with few points a noise that grows towards z_min explains every low-fidelity
            # difference as noise (OptunaHub example, 6-12 points: l_z fitted at 0.05 then 20,
            # the answer at z_max 0.17 instead of 0.93); c stays 0 until enough points.
            few = X.shape[0] < _NOISE_SLOPE_MIN_POINTS
            bounds.append((0.0, 0.0) if few else _NOISE_SLOPE_BOUNDS)
        if lay.warp:
            bounds += [(log(_WARP_BOUNDS[0]), log(_WARP_BOUNDS[1]))] * 2
        if lay.component:
            c_lo, c_hi = self._component_ls_bounds
            bounds += [(log(c_lo), log(c_hi))] * self._dim_x
            bounds += [
                (log(_COMPONENT_VARIANCE_MIN), log(self._var_bounds[1])),
                (log(_COMPONENT_POWER_BOUNDS[0]), log(_COMPONENT_POWER_BOUNDS[1])),
            ]
        if lay.amplitude:
            bounds.append(_AMPLITUDE_BOUNDS)
        lo = np.array([b[0] for b in bounds])
        hi = np.array([b[1] for b in bounds])
        span = hi - lo
        best: tuple[float, GPHyperparameters] | None = None
        pairs = None if lay.warp else fidelity_pairs(z)
        for i, start in enumerate(starts):
            warm_run = not cold and i == 0
            theta0 = lay.pack(
                start.lengthscales_x,
                start.lengthscale_z,
                start.variance,
                start.noise,
                start.lengthscale_slope,
                start.noise_slope,
                start.warp_a,
                start.warp_b,
                self._component_of(start),
                start.amplitude_slope,
            )
            theta0 = np.clip(theta0, lo + 1e-4 * span, hi - 1e-4 * span)
            if lay.slope:  # 0 (the product kernel) stays exactly 0: not a bound
                theta0[self._dim_x + 3] = start.lengthscale_slope
            if lay.amplitude:  # the same for b = 0 (one amplitude)
                theta0[lay.amplitude_index] = start.amplitude_slope
            factr = _WARM_FACTR if warm_run else _COLD_FACTR
            options = {
                "maxiter": self._warm_max_iters if warm_run else self._max_iters,
                "ftol": factr * np.finfo(float).eps,
            }
            # NOTE: from a cold start the fidelity-dependent parameters free at once led to a
            # worse optimum than the product kernel's own (log-likelihood 33.0 against 39.6 on
            # 80 points of `curriculum`): a cold start first fits the product kernel (a = c = 0),
            # then frees them.
            pinned = _pinned(bounds, lay)
            if lay.component:  # the first stage keeps the component at its start
                ci = lay.component_index
                for j in range(ci, lay.size):
                    pinned[j] = (float(theta0[j]), float(theta0[j]))
            stages = [bounds] if warm_run or pinned == bounds else [pinned, bounds]
            try:
                with np.errstate(all="ignore"):
                    for stage in stages:
                        res = minimize(
                            negative_log_likelihood,
                            theta0,
                            args=(X, z, y_s, lay, pairs),
                            jac=True,
                            method="L-BFGS-B",
                            bounds=stage,
                            options=options,
                        )
                        theta0 = np.clip(res.x, lo, hi)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError) as err:
                _logger.debug("GP likelihood optimisation failed: %s", err)
                continue
            log_lik = -float(res.fun)
            if not np.isfinite(log_lik) or res.fun >= 1e24:
                continue
            l0, lz, s2, eta, a, c = lay.unpack(res.x)
            wa, wb = lay.unpack_warp(res.x)
            l1, s1, p = lay.unpack_component(res.x)
            hp = GPHyperparameters(
                l0,
                lz,
                s2,
                eta,
                a,
                c if lay.noise_slope else 0.0,
                wa,
                wb,
                l1,
                s1,
                p,
                lay.unpack_amplitude(res.x),
            )
            if best is None or log_lik > best[0]:
                best = (log_lik, hp)
        # NOTE: as before the helper, this names fit() itself, not its caller (one frame
        # deeper than the GPy fit, through _optimize_hyperparameters).
        self._keep_best(best, stacklevel=4)

    def _fit_starts(self) -> tuple[bool, list[GPHyperparameters]]:
        """Count a fit and return whether it is cold, and the hyperparameters to start from.

        Cold: the previous (or default) hyperparameters and num_restarts random ones. Warm: the
        previous ones, and every cold_refit_every fits the default start too.
        """
        cold = not (self._warm_start and self._hp_fitted)
        self._n_fits += 1
        starts: list[GPHyperparameters] = []
        if cold:
            starts.append(self._hp if self._hp_fitted else self._default_hyperparameters())
            starts.extend(self._random_hyperparameters() for _ in range(self._num_restarts))
        else:
            starts.append(self._hp)
            if self._cold_refit_every and self._n_fits % self._cold_refit_every == 0:
                starts.append(self._default_hyperparameters())
        return cold, starts

    def _keep_best(self, best: tuple[float, GPHyperparameters] | None, *, stacklevel: int) -> None:
        """Adopt the best (log-likelihood, hyperparameters) of a fit; warn if every start failed.

        stacklevel: that of the warning, counted from this method.
        """
        if best is None:
            warnings.warn(
                "GP hyperparameter fit failed; keeping the previous hyperparameters",
                RuntimeWarning,
                stacklevel=stacklevel,
            )
            return
        self._hp = best[1]
        self._hp_fitted = True
        _logger.debug("fitted GP hyperparameters %s (log-lik %.4g)", self._hp, best[0])

    def _build_model(self, inputs: np.ndarray, Y: np.ndarray) -> GPy.models.GPRegression:
        d = self._dim_x
        kx = GPy.kern.RBF(d, ARD=True, active_dims=list(range(d)), name="kx")
        kx.lengthscale.constrain_bounded(*self._ls_bounds, warning=False)
        kx.variance.constrain_bounded(*self._var_bounds, warning=False)
        kernel: GPy.kern.Kern = kx
        if self._has_fidelity:
            kz = GPy.kern.RBF(1, active_dims=[d], name="kz")
            kz.lengthscale.constrain_bounded(*self._lz_bounds, warning=False)
            kz.variance.fix(1.0, warning=False)  # the signal variance lives on kx only
            kernel = kx * kz
        model: GPy.models.GPRegression
        if self._priors:
            model = _MAPRegression(inputs, Y, kernel)
            ls_index = list(range(1, d + 1))
            if self._has_fidelity and self._lengthscale_z_prior:
                ls_index.append(d + 2)
            n_params = d + (4 if self._has_fidelity else 2)
            model.prior_slices = (0, np.array(ls_index), n_params - 1)
        else:
            model = GPy.models.GPRegression(inputs, Y, kernel)
        model.likelihood.variance.constrain_bounded(self._min_noise, self._max_noise, warning=False)
        return model

    def _kernel_parts(self) -> tuple[GPy.kern.Kern, GPy.kern.Kern | None]:
        assert self._model is not None
        kern = self._model.kern
        if self._has_fidelity:
            return kern.kx, kern.kz
        return kern, None

    def _push_to_model(
        self, hp: GPHyperparameters, inputs: np.ndarray | None, Y: np.ndarray | None
    ) -> None:
        """Write data and hyperparameters (clipped strictly inside their bounds) into GPy."""
        assert self._model is not None
        if inputs is not None and Y is not None:
            self._model.set_XY(inputs, Y)
        # NOTE: GPy's flat parameter order is kx.variance, kx.lengthscale (d), [kz.variance,
        # kz.lengthscale,] noise. Setting all at once (model[:] = ...) is one model update;
        # single-parameter assignments inside update_model(False) are silently lost.
        values = [
            _inside(np.array([hp.variance]), self._var_bounds),
            _inside(hp.lengthscales_x, self._ls_bounds),
        ]
        if self._has_fidelity:
            values += [np.ones(1), _inside(np.array([hp.lengthscale_z]), self._lz_bounds)]
        values.append(_inside(np.array([hp.noise]), (self._min_noise, self._max_noise)))
        flat = np.concatenate(values)
        if not np.array_equal(flat, self._model.param_array):  # a warm start usually matches
            self._model[:] = flat

    def _pull_from_model(self) -> GPHyperparameters:
        assert self._model is not None
        kx, kz = self._kernel_parts()
        return GPHyperparameters(
            lengthscales_x=np.array(kx.lengthscale.values, dtype=float).reshape(-1),
            lengthscale_z=float(kz.lengthscale.values[0]) if kz is not None else np.inf,
            variance=float(kx.variance.values[0]),
            noise=float(self._model.likelihood.variance.values[0]),
        )

    def _run_optimizer(self, iters: int, factr: float) -> float | None:
        """Run GPy's L-BFGS-B from the model's current state.

        Returns the log-likelihood plus the log prior (with ``priors``; the log-likelihood
        alone otherwise), None on failure.
        """
        assert self._model is not None
        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore", RuntimeWarning)
                self._model.optimize(
                    optimizer="lbfgsb", max_iters=iters, messages=False, bfgs_factor=factr
                )
            log_lik = -float(self._model.objective_function())
        except (np.linalg.LinAlgError, ValueError, FloatingPointError) as err:
            _logger.debug("GPy optimisation failed: %s", err)
            return None
        return log_lik if np.isfinite(log_lik) else None

    def _default_hyperparameters(self) -> GPHyperparameters:
        return GPHyperparameters(
            lengthscales_x=np.full(self._dim_x, 0.5),
            lengthscale_z=0.5 if self._has_fidelity else np.inf,
            variance=1.0,
            noise=0.1,
            lengthscale_slope=0.0,
            noise_slope=0.01 if self._fidelity_noise else 0.0,
            warp_a=1.0,
            warp_b=1.0,
            component_lengthscales=np.full(self._dim_x, 0.5) if self._fidelity_component else None,
            component_variance=_COMPONENT_VARIANCE_START if self._fidelity_component else 0.0,
            component_power=1.0,
            amplitude_slope=0.0,
        )

    def _component_of(self, hp: GPHyperparameters) -> tuple[np.ndarray, float, float] | None:
        """(l1, s1^2, p) of hp for Layout.pack (the default's where hp has no component)."""
        if not self._fidelity_component:
            return None
        if not hp.has_component:
            hp = self._default_hyperparameters()
        assert hp.component_lengthscales is not None
        return hp.component_lengthscales, hp.component_variance, hp.component_power

    def _random_hyperparameters(self) -> GPHyperparameters:
        def log_uniform(lo: float, hi: float, size: int | None = None) -> np.ndarray:
            return np.exp(self._rng.uniform(np.log(lo), np.log(hi), size=size))

        return GPHyperparameters(
            lengthscales_x=log_uniform(0.1, 2.0, self._dim_x),
            lengthscale_z=float(log_uniform(0.1, 2.0)) if self._has_fidelity else np.inf,
            variance=float(log_uniform(0.3, 3.0)),
            noise=float(log_uniform(max(self._min_noise, 1e-4), min(self._max_noise, 0.3))),
            lengthscale_slope=float(self._rng.uniform(0.0, 2.0))
            if self._fidelity_lengthscales
            else 0.0,
            noise_slope=float(log_uniform(1e-4, 0.3)) if self._fidelity_noise else 0.0,
            warp_a=float(log_uniform(0.5, 2.0)) if self._fidelity_warp else 1.0,
            warp_b=float(log_uniform(0.5, 2.0)) if self._fidelity_warp else 1.0,
            component_lengthscales=log_uniform(0.1, 2.0, self._dim_x)
            if self._fidelity_component
            else None,
            component_variance=float(log_uniform(0.01, 1.0)) if self._fidelity_component else 0.0,
            component_power=float(log_uniform(0.5, 2.0)) if self._fidelity_component else 1.0,
            amplitude_slope=float(self._rng.uniform(0.0, 2.0)) if self._fidelity_amplitude else 0.0,
        )

    def _validated(self, hp: GPHyperparameters) -> GPHyperparameters:
        ls_x = np.asarray(hp.lengthscales_x, dtype=float).reshape(-1)
        if ls_x.shape != (self._dim_x,) or not np.all(ls_x > 0):
            raise ValueError(
                f"lengthscales_x must be {self._dim_x} positive values, got "
                f"lengthscales_x={hp.lengthscales_x!r}"
            )
        ls_z = float(hp.lengthscale_z) if self._has_fidelity else np.inf
        if self._has_fidelity and not (np.isfinite(ls_z) and ls_z > 0):
            raise ValueError(f"lengthscale_z must be > 0, got lengthscale_z={hp.lengthscale_z!r}")
        if not hp.variance > 0:
            raise ValueError(f"variance must be > 0, got variance={hp.variance!r}")
        if not hp.noise > 0:
            raise ValueError(f"noise must be > 0, got noise={hp.noise!r}")
        slope = float(hp.lengthscale_slope) if self._has_fidelity else 0.0
        if not (np.isfinite(slope) and slope > -1.0):
            raise ValueError(
                f"lengthscale_slope must be > -1, got lengthscale_slope={hp.lengthscale_slope!r}"
            )
        noise_slope = float(hp.noise_slope) if self._has_fidelity else 0.0
        if not (np.isfinite(noise_slope) and noise_slope >= 0):
            raise ValueError(f"noise_slope must be >= 0, got noise_slope={hp.noise_slope!r}")
        warp = (float(hp.warp_a), float(hp.warp_b)) if self._has_fidelity else (1.0, 1.0)
        if not all(np.isfinite(v) and v > 0 for v in warp):
            raise ValueError(
                f"warp_a and warp_b must be > 0, got warp_a={hp.warp_a!r}, warp_b={hp.warp_b!r}"
            )
        l1: np.ndarray | None = None
        s1, power = 0.0, 1.0
        if self._has_fidelity and hp.component_variance != 0.0:
            if not (np.isfinite(hp.component_variance) and hp.component_variance > 0):
                raise ValueError(
                    "component_variance must be >= 0, got "
                    f"component_variance={hp.component_variance!r}"
                )
            l1 = np.asarray(hp.component_lengthscales, dtype=float).reshape(-1)
            if l1.shape != (self._dim_x,) or not np.all(l1 > 0):
                raise ValueError(
                    f"component_lengthscales must be {self._dim_x} positive values with "
                    f"component_variance > 0, got component_lengthscales="
                    f"{hp.component_lengthscales!r}"
                )
            if not (np.isfinite(hp.component_power) and hp.component_power > 0):
                raise ValueError(
                    f"component_power must be > 0, got component_power={hp.component_power!r}"
                )
            l1, s1, power = l1.copy(), float(hp.component_variance), float(hp.component_power)
        amplitude = float(hp.amplitude_slope) if self._has_fidelity else 0.0
        if not (np.isfinite(amplitude) and amplitude >= 0):
            raise ValueError(
                f"amplitude_slope must be >= 0, got amplitude_slope={hp.amplitude_slope!r}"
            )
        return GPHyperparameters(
            ls_x.copy(),
            ls_z,
            float(hp.variance),
            float(hp.noise),
            slope,
            noise_slope,
            *warp,
            l1,
            s1,
            power,
            amplitude,
        )

    def _check_data(
        self, X: np.ndarray, z: np.ndarray | None, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float).reshape(-1)
        if X.ndim != 2 or X.shape[1] != self._dim_x:
            raise ValueError(f"X must have shape (n, {self._dim_x}), got X.shape={X.shape}")
        if y.size < 1 or y.size != X.shape[0]:
            raise ValueError(
                f"y must have shape ({X.shape[0]},) with n >= 1, got y.shape={y.shape}"
            )
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
            raise ValueError("X and y must be finite, got non-finite values")
        z_arr = self._check_z(z, X.shape[0], "z")
        return X, z_arr, y

    def _check_z(self, z: np.ndarray | float | None, m: int, name: str) -> np.ndarray | None:
        if not self._has_fidelity:
            return None
        if z is None:
            raise ValueError(f"{name} is required by a GP with a fidelity, got {name}=None")
        if isinstance(z, float):  # the common case, one fidelity for every query
            if not math.isfinite(z):
                raise ValueError(f"{name} must be a finite float or shape ({m},), got {name}={z!r}")
            return np.full(m, z)
        z_arr = np.asarray(z, dtype=float).reshape(-1)
        if z_arr.size == 1:
            z_arr = np.full(m, float(z_arr[0]))
        if z_arr.shape != (m,) or not np.all(np.isfinite(z_arr)):
            raise ValueError(f"{name} must be a finite float or shape ({m},), got {name}={z!r}")
        return z_arr

    # ------------------------------------------------------------------ posterior
    def _make_posterior(self, X: np.ndarray, z: np.ndarray | None, y_s: np.ndarray) -> _Posterior:
        hp = self._hp
        X_scaled = X / hp.lengthscales_x
        sq_norms = (X_scaled**2).sum(1)
        D = scaled_sqdist(X, X, hp.lengthscales_x)
        r = None
        if z is not None and hp.lengthscale_slope != 0.0:
            r = lengthscale_factor(z, hp.lengthscale_slope)
            K = hp.variance * fidelity_x_kernel(D, r, r, self._dim_x)[0]
        else:
            K = hp.variance * np.exp(-0.5 * D)
        g = None
        if z is not None:
            wz = self.warp_fidelity(z)
            K *= fidelity_kernel(wz, wz, hp.lengthscale_z)
            if hp.amplitude_slope != 0.0:
                g = amplitude_weight(z, hp.amplitude_slope)
                K *= np.outer(g, g)
        K1 = self._component(X, z, X, z)
        if K1 is not None:
            K += K1
        K[np.diag_indices_from(K)] += self._noise_at(z, X.shape[0])
        L = _robust_cholesky(K)
        alpha = solve_triangular(L.T, solve_triangular(L, y_s, lower=True), lower=False)
        z_copy = None if z is None else z.copy()
        w = X_scaled1 = sq_norms1 = phi = None
        if z is not None:
            w = self.warp_fidelity(z).copy()
            if hp.has_component:
                assert hp.component_lengthscales is not None
                X_scaled1 = X / np.asarray(hp.component_lengthscales, dtype=float).reshape(-1)
                sq_norms1 = (X_scaled1**2).sum(1)
                phi = component_phi(z, hp.component_power)
        return _Posterior(
            X.copy(),
            z_copy,
            X_scaled,
            sq_norms,
            y_s.copy(),
            L,
            alpha,
            r,
            w,
            X_scaled1,
            sq_norms1,
            phi,
            g,
        )

    def _component(
        self,
        X1: np.ndarray,
        z1: np.ndarray | None,
        X2: np.ndarray,
        z2: np.ndarray | None,
        scaled_kx1: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """The z-weighted component s1^2 k_SE(x, x'; l1) z1^p z2^p, (n, m); None without it.

        ``scaled_kx1``: s1^2 k_SE(X1, X2; l1) if already computed (``_component_x``), e.g. for
        the same points at another z2.
        """
        hp = self._hp
        if z1 is None or z2 is None:
            return None
        if scaled_kx1 is None:
            scaled_kx1 = self._component_x(X1, X2)
            if scaled_kx1 is None:
                return None
        phi1 = component_phi(z1, hp.component_power)
        phi2 = component_phi(z2, hp.component_power)
        return scaled_kx1 * np.outer(phi1, phi2)

    def _component_x(self, X1: np.ndarray, X2: np.ndarray) -> np.ndarray | None:
        """s1^2 k_SE(X1, X2; l1), the component's x part (n, m); None without a component."""
        hp = self._hp
        l1 = hp.component_lengthscales
        if l1 is None or not hp.has_component:
            return None
        return hp.component_variance * np.exp(-0.5 * scaled_sqdist(X1, X2, l1))

    def _amplitude(self, z: np.ndarray | float) -> np.ndarray:
        """g(z) (m,), the product term's amplitude at z (ones unless ``fidelity_amplitude``)."""
        return amplitude_weight(z, self._hp.amplitude_slope)

    def _prior_variance(self, z: np.ndarray | None, m: int) -> np.ndarray:
        """Prior variance k(p, p) (standardised units) at m points of fidelities z, (m,)."""
        hp = self._hp
        if z is None:
            return np.full(m, hp.variance)
        main = np.full(m, hp.variance)
        if hp.amplitude_slope != 0.0:
            main = main * self._amplitude(np.broadcast_to(z, (m,))) ** 2
        if not hp.has_component:
            return main
        return main + hp.component_variance * component_phi(z, hp.component_power) ** 2

    def _mean_at(self, z: np.ndarray | None, m: int) -> np.ndarray:
        """Prior mean (objective units) at m points of fidelities z: y_mean + slope z."""
        if z is None or self._trend_slope == 0.0:
            return np.full(m, self._y_mean)
        return self._y_mean + self._trend_slope * np.broadcast_to(z, (m,))

    def _prior_at(self, z: float) -> float:
        """``_prior_variance`` of queries all at fidelity z (a float): one number, the value
        of each entry there."""
        at = np.array([float(z)]) if self._has_fidelity else None
        return float(self._prior_variance(at, 1)[0])

    def prior_std(self, z: float) -> float:
        """The prior std of f at fidelity z (objective units), sqrt(k(p, p)) * y_scale: how
        much the fitted kernel lets f(x, z) vary before any data."""
        return float(np.sqrt(self._prior_at(z)) * self._y_scale)

    def prior_mean(self, z: float) -> float:
        """The prior mean at fidelity z (objective units): y_mean, plus the trend's slope z."""
        return float(self._mean_at(np.array([float(z)]), 1)[0])

    def _noise_at(self, z: np.ndarray | None, n: int) -> np.ndarray:
        """Noise variance (standardised units) of n observations at z: noise + c (1 - z)^2."""
        hp = self._hp
        if z is None or hp.noise_slope == 0.0:
            return np.full(n, hp.noise)
        return hp.noise + hp.noise_slope * (1.0 - z) ** 2

    def warp_fidelity(self, z: np.ndarray | float) -> np.ndarray:
        """w(z) (m,), the fidelity as the kernel sees it: z itself unless ``fidelity_warp``."""
        hp = self._hp
        if hp.warp_a == 1.0 and hp.warp_b == 1.0:
            return np.asarray(z, dtype=float).reshape(-1)
        return kumaraswamy_warp(z, hp.warp_a, hp.warp_b)

    def unwarp_fidelity(self, w: np.ndarray | float) -> np.ndarray:
        """The z (m,) whose warped value is w (the inverse of ``warp_fidelity``)."""
        hp = self._hp
        if hp.warp_a == 1.0 and hp.warp_b == 1.0:
            return np.asarray(w, dtype=float).reshape(-1)
        return kumaraswamy_unwarp(w, hp.warp_a, hp.warp_b)

    def noise_std(self, z: float) -> float:
        """Fitted observation-noise std at fidelity z, objective units."""
        hp = self._hp
        u = 1.0 - float(z) if self._has_fidelity else 0.0
        return float(np.sqrt(hp.noise + hp.noise_slope * u * u) * self._y_scale)

    def _require_posterior(self) -> _Posterior:
        if self._post is None:
            raise RuntimeError("the GP has no data: call fit() first")
        return self._post

    def _cross_sqdist(self, Xq: np.ndarray) -> np.ndarray:
        """|(x_i - xq_j)/l|^2, shape (n, m)."""
        post = self._require_posterior()
        Xq_s = Xq / self._hp.lengthscales_x
        return sqdist_of_scaled(post.X_scaled, post.sq_norms, Xq_s, (Xq_s**2).sum(1))

    def _cross_component_x(self, Xq: np.ndarray) -> np.ndarray | None:
        """s1^2 k_SE(X_train, Xq; l1), the component's x part (n, m); None without it.

        ``_component_x(post.X, Xq)``, the same values, from the training rows scaled once per
        posterior; the arrays written in place.
        """
        post = self._require_posterior()
        hp = self._hp
        if post.X_scaled1 is None or post.sq_norms1 is None or not hp.has_component:
            return None
        assert hp.component_lengthscales is not None
        Bs = Xq / np.asarray(hp.component_lengthscales, dtype=float).reshape(-1)
        sq = sqdist_of_scaled(post.X_scaled1, post.sq_norms1, Bs, (Bs**2).sum(1))
        sq *= -0.5
        np.exp(sq, out=sq)
        sq *= hp.component_variance
        return sq

    def _cross_fidelity(self, zq: np.ndarray, one: float | None = None) -> np.ndarray:
        """The fidelity kernel between the training rows and the queries at zq: (n, m), or a
        column (n, 1) that broadcasts where every query has the same fidelity (the same values
        as ``fidelity_kernel``, without repeating the column). one: that fidelity, if known."""
        post = self._require_posterior()
        assert post.w is not None
        lz = self._hp.lengthscale_z
        if one is not None and not np.isinf(lz):
            return self._columns_at(one)[0]
        wq = self.warp_fidelity(zq)
        if wq.size > 1 and not np.isinf(lz) and np.all(wq == wq[0]):
            column = np.exp(-0.5 * ((post.w - wq[0]) / lz) ** 2)
            if post.g is not None:  # the same operations as ``_columns_at``'s
                column = column[:, None] * (post.g * self._amplitude(zq[0])[0])[:, None]
                return column
            return column[:, None]
        k = fidelity_kernel(post.w, wq, lz)
        if post.g is not None:
            k = k * np.outer(post.g, self._amplitude(zq))
        return k

    def _cross_phi(self, zq: np.ndarray, one: float | None = None) -> np.ndarray:
        """np.outer(phi(z_train), phi(zq)) (n, m) of the component, or the column (n, 1) that
        broadcasts to it where every query has the same fidelity (one, if known)."""
        post = self._require_posterior()
        assert post.phi is not None
        if one is not None:
            column = self._columns_at(one)[1]
            assert column is not None
            return column
        phi_q = component_phi(zq, self._hp.component_power)
        if phi_q.size > 1 and np.all(phi_q == phi_q[0]):
            return (post.phi * phi_q[0])[:, None]
        return np.outer(post.phi, phi_q)

    def _columns_at(self, one: float) -> tuple[np.ndarray, np.ndarray | None]:
        """The fidelity-kernel column exp(-0.5 ((w_i - w(one)) / l_z)^2) (n, 1) and, with a
        component, phi(z_i) phi(one) (n, 1), of queries all at fidelity ``one``; computed once
        per posterior (callers must not write into them)."""
        post = self._require_posterior()
        cached = post.columns.get(one)
        if cached is not None:
            return cached
        assert post.w is not None
        hp = self._hp
        w_one = self.warp_fidelity(one)[0]
        fidelity = np.exp(-0.5 * ((post.w - w_one) / hp.lengthscale_z) ** 2)[:, None]
        if post.g is not None:  # the amplitudes g(z_i) g(one)
            fidelity *= (post.g * self._amplitude(one)[0])[:, None]
        weight = None
        if post.phi is not None:
            weight = (post.phi * component_phi(one, hp.component_power)[0])[:, None]
        fidelity.flags.writeable = False
        if weight is not None:
            weight.flags.writeable = False
        post.columns[one] = (fidelity, weight)
        return fidelity, weight

    def _cross_kx(self, Xq: np.ndarray) -> np.ndarray:
        """exp(-0.5 |(x_i - xq_j)/l|^2), shape (n, m)."""
        return np.exp(-0.5 * self._cross_sqdist(Xq))

    def _cross_k(
        self, D: np.ndarray, zq: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """k(train, (xq, zq)) (n, m) from the cross distances D, and the gradient factor 2 / R
        of the fidelity-dependent x length scales (None when they do not depend on z)."""
        post = self._require_posterior()
        hp = self._hp
        if post.z is None or zq is None:
            return hp.variance * np.exp(-0.5 * D), None
        kz = fidelity_kernel(self.warp_fidelity(post.z), self.warp_fidelity(zq), hp.lengthscale_z)
        if post.g is not None:
            kz = kz * np.outer(post.g, self._amplitude(zq))
        if post.r is None:
            return hp.variance * np.exp(-0.5 * D) * kz, None
        rq = lengthscale_factor(zq, hp.lengthscale_slope)
        kx, factor = fidelity_x_kernel(D, post.r, rq, self._dim_x)
        return hp.variance * kx * kz, factor

    def _check_query(self, Xq: np.ndarray) -> np.ndarray:
        Xq = np.asarray(Xq, dtype=float)
        if Xq.ndim == 1:
            Xq = Xq[None, :]
        if Xq.ndim != 2 or Xq.shape[1] != self._dim_x:
            raise ValueError(f"X must have shape (m, {self._dim_x}), got X.shape={Xq.shape}")
        if not np.isfinite(Xq).all():
            raise ValueError(f"X must be finite, got X={Xq!r}")
        return Xq

    def mean_and_std(
        self,
        Xq: np.ndarray,
        z_mean: np.ndarray | float | None,
        z_std: np.ndarray | float | None,
        *,
        with_grad: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Posterior mean at (x, z_mean) and std at (x, z_std), sharing the x kernel.

        This is what the acquisition of paper eq. 8 needs (mean at z_t, std at z_max).
        Returns mean (m,), std (m,) in objective units and, with with_grad, their gradients
        with respect to x, dmean_dX (m, d) and dstd_dX (m, d); else None for both.
        """
        means, std, dmeans, dstd = self.means_and_std(Xq, (z_mean,), z_std, with_grad=with_grad)
        return means[0], std, None if dmeans is None else dmeans[0], dstd

    def means_and_std(
        self,
        Xq: np.ndarray,
        z_means: Sequence[np.ndarray | float | None],
        z_std: np.ndarray | float | None,
        *,
        with_grad: bool = False,
    ) -> tuple[list[np.ndarray], np.ndarray, list[np.ndarray] | None, np.ndarray | None]:
        """Posterior means at (x, z) for each z of ``z_means`` and the std at (x, z_std).

        One evaluation shares the cross distances and the triangular solves of the std among
        several acquisitions at the same x (``mean_and_std`` is the case of one mean). Returns
        the means (each (m,)), the std (m,) and, with with_grad, their gradients with respect
        to x (each (m, d)); else None for both.
        """
        Xq = self._check_query(Xq)
        m = Xq.shape[0]
        post = self._require_posterior()
        hp = self._hp
        zs = self._check_z(z_std, m, "z_std")
        zms = [self._check_z(z, m, "z_mean") for z in z_means]
        with_z = post.z is not None and zs is not None and all(z is not None for z in zms)
        D = self._cross_sqdist(Xq)
        kx = None
        if post.r is None or not with_z:  # variance * exp(-0.5 D), in place of D's array
            kx = np.multiply(D, -0.5)
            np.exp(kx, out=kx)
            kx *= hp.variance
        # the component's x part, shared by every z of the query
        kx1 = self._cross_component_x(Xq) if with_z else None

        def cross(
            zq: np.ndarray | None, one: float | None
        ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
            """k(train, (xq, zq)) without the component, the length-scale factor, the component
            (one: the fidelity of every query, where it is one float)."""
            if post.r is not None and with_z:
                k, factor = self._cross_k(D, zq)
            else:
                assert kx is not None
                factor = None
                k = kx if not with_z or zq is None else kx * self._cross_fidelity(zq, one)
            c = None
            if kx1 is not None and zq is not None:
                c = kx1 * self._cross_phi(zq, one)
            return k, factor, c

        one_std = z_std if isinstance(z_std, float) else None
        k_std, f_std, c_std = cross(zs, one_std)
        parts = []
        for z_in, zm in zip(z_means, zms, strict=True):
            one = z_in if isinstance(z_in, float) else None
            same = one == one_std if one is not None and one_std is not None else _same_z(zm, zs)
            parts.append((k_std, f_std, c_std) if same else cross(zm, one))
        k_std_all = k_std if c_std is None else k_std + c_std
        v = _solve_lower(post.L, k_std_all)  # (n, m)
        # one fidelity for every query: its prior variance, a number (the same values)
        prior_var = self._prior_variance(zs, m) if one_std is None else self._prior_at(one_std)
        var_s = np.maximum(prior_var - np.einsum("ij,ij->j", v, v), _MIN_VARIANCE)
        std_s = np.sqrt(var_s)
        std = self._y_scale * std_s
        means = []
        for z_in, zm, (k, _, c) in zip(z_means, zms, parts, strict=True):
            k_all = k_std_all if k is k_std and c is c_std else k if c is None else k + c
            one = z_in if isinstance(z_in, float) else None
            prior_mean = self._mean_at(zm, m) if one is None else self.prior_mean(one)
            means.append(prior_mean + self._y_scale * (k_all.T @ post.alpha))
        if not with_grad:
            return means, std, None, None
        inv_l2 = 1.0 / hp.lengthscales_x**2
        inv_l1 = None
        if hp.component_lengthscales is not None:
            inv_l1 = 1.0 / hp.component_lengthscales**2
        # d k_i / d x = -k_i (x - X_i) / l^2, contracted with weights w_i (no (n, m, d) tensor);
        # with z-dependent x length scales each k_i carries the factor 2 / (r_i^2 + r_q^2).
        dmeans = []
        for k, factor, c in parts:
            w_mean = post.alpha[:, None] * k
            if factor is not None:
                w_mean = w_mean * factor
            dmean_s = -(Xq * w_mean.sum(0)[:, None] - w_mean.T @ post.X) * inv_l2
            if c is not None:
                # the component's kernel has its own length scales l1 (its prior variance
                # s1^2 phi(z)^2 does not depend on x)
                assert inv_l1 is not None
                w1 = post.alpha[:, None] * c
                dmean_s = dmean_s - (Xq * w1.sum(0)[:, None] - w1.T @ post.X) * inv_l1
            dmeans.append(self._y_scale * dmean_s)
        u = _solve_lower_transposed(post.L, v)  # (K + noise I)^-1 k_std
        w_std = u * k_std
        if f_std is not None:
            w_std = w_std * f_std
        dvar_s = 2.0 * (Xq * w_std.sum(0)[:, None] - w_std.T @ post.X) * inv_l2
        if c_std is not None:
            assert inv_l1 is not None
            w1 = u * c_std
            dvar_s = dvar_s + 2.0 * (Xq * w1.sum(0)[:, None] - w1.T @ post.X) * inv_l1
        dstd_s = dvar_s / (2.0 * std_s[:, None])
        return means, std, dmeans, self._y_scale * dstd_s

    def predict(self, X: np.ndarray, z: np.ndarray | float | None) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean (m,) and std (m,) of the latent f (noise-free), objective units."""
        mean, std, _, _ = self.mean_and_std(X, z, z)
        return mean, std

    def predict_with_grad(
        self, X: np.ndarray, z: np.ndarray | float | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """predict() plus dmean_dX (m, d) and dstd_dX (m, d)."""
        mean, std, dmean, dstd = self.mean_and_std(X, z, z, with_grad=True)
        assert dmean is not None and dstd is not None
        return mean, std, dmean, dstd

    def posterior_covariance(
        self,
        X: np.ndarray,
        z1: np.ndarray | float | None,
        z2: np.ndarray | float | None,
    ) -> np.ndarray:
        """Posterior covariance of the latent f at (x_j, z1_j) and (x_j, z2_j), (m,), in
        objective units squared (pending points included; cov(p, p) is the variance).

        With it, the variance that one noisy observation at p would remove at a target q is
        cov(p, q)^2 / (var(p) + noise(p)) (``core.progressive``, ``skip_levels``).
        """
        Xq = self._check_query(X)
        m = Xq.shape[0]
        post = self._require_posterior()
        hp = self._hp
        za = self._check_z(z1, m, "z1")
        zb = self._check_z(z2, m, "z2")
        D = self._cross_sqdist(Xq)
        ka, _ = self._cross_k(D, za)
        kb, _ = self._cross_k(D, zb)
        kx1 = self._component_x(post.X, Xq) if post.z is not None else None
        ca = self._component(post.X, post.z, Xq, za, kx1)
        if ca is not None:
            ka = ka + ca
            cb = self._component(post.X, post.z, Xq, zb, kx1)
            assert cb is not None
            kb = kb + cb
        prior = np.full(m, hp.variance)
        if post.z is not None and za is not None and zb is not None:
            dw = self.warp_fidelity(za) - self.warp_fidelity(zb)
            prior = prior * np.exp(-0.5 * (dw / hp.lengthscale_z) ** 2)
            if hp.amplitude_slope != 0.0:
                prior = prior * self._amplitude(za) * self._amplitude(zb)
            if post.r is not None:
                ra = lengthscale_factor(za, hp.lengthscale_slope)
                rb = lengthscale_factor(zb, hp.lengthscale_slope)
                prior = prior * (2.0 * ra * rb / (ra**2 + rb**2)) ** (0.5 * self._dim_x)
            if ca is not None:
                p = hp.component_power
                prior = prior + hp.component_variance * (
                    component_phi(za, p) * component_phi(zb, p)
                )
        va = solve_triangular(post.L, ka, lower=True)
        vb = solve_triangular(post.L, kb, lower=True)
        cov_s = prior - np.einsum("ij,ij->j", va, vb)
        return self._y_scale**2 * cov_s

    def correlation(
        self,
        X1: np.ndarray,
        z1: np.ndarray | float | None,
        X2: np.ndarray,
        z2: np.ndarray | float | None,
    ) -> np.ndarray:
        """Normalised kernel k(p, p') / s^2 with the fitted length scales, shape (n1, n2)."""
        X1 = self._check_query(X1)
        X2 = self._check_query(X2)
        za = self._check_z(z1, X1.shape[0], "z1")
        zb = self._check_z(z2, X2.shape[0], "z2")
        hp = self._hp
        if za is None or zb is None:
            return kernel_correlation(X1, za, X2, zb, hp.lengthscales_x, hp.lengthscale_z)
        wa, wb = self.warp_fidelity(za), self.warp_fidelity(zb)
        c = self._component(X1, za, X2, zb)
        if c is not None:  # k(p, p') / sqrt(k(p, p) k(p', p')): k(p, p) depends on z
            k = hp.variance * kernel_correlation(
                X1, wa, X2, wb, hp.lengthscales_x, hp.lengthscale_z
            )
            if hp.amplitude_slope != 0.0:
                k = k * np.outer(self._amplitude(za), self._amplitude(zb))
            norm = np.sqrt(
                np.outer(self._prior_variance(za, za.size), self._prior_variance(zb, zb.size))
            )
            return (k + c) / norm
        if hp.lengthscale_slope == 0.0:
            return kernel_correlation(X1, wa, X2, wb, hp.lengthscales_x, hp.lengthscale_z)
        D = scaled_sqdist(X1, X2, hp.lengthscales_x)
        r1 = lengthscale_factor(za, hp.lengthscale_slope)
        r2 = lengthscale_factor(zb, hp.lengthscale_slope)
        kx = fidelity_x_kernel(D, r1, r2, self._dim_x)[0]
        return kx * fidelity_kernel(wa, wb, hp.lengthscale_z)

    def with_pending(self, X_pend: np.ndarray, z_pend: np.ndarray | float | None) -> FidelityGP:
        """Kriging believer: a copy conditioned on pending points at their posterior mean.

        Hyperparameters and the y standardisation are unchanged, so the mean is unchanged and
        the std shrinks around the pending points: another worker then proposes elsewhere.
        """
        post = self._require_posterior()
        X_pend = self._check_query(X_pend)
        p = X_pend.shape[0]
        z_p = self._check_z(z_pend, p, "z_pend")
        new = copy.copy(self)
        new._model = None  # the copy never refits into this GP's GPy model
        if p == 0:
            return new
        mean, _ = self.predict(X_pend, z_p)
        y_s = np.concatenate([post.y_s, (mean - self._mean_at(z_p, p)) / self._y_scale])
        X = np.vstack([post.X, X_pend])
        z = None if post.z is None or z_p is None else np.concatenate([post.z, z_p])
        new._post = new._make_posterior(X, z, y_s)
        new._n_pending = self._n_pending + p
        return new

    def leave_one_out(self, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Leave-one-out predictive mean and variance of training rows (objective units).

        For each row i (all rows when ``rows`` is None), the prediction of y_i by the GP
        conditioned on every other row with the same hyperparameters and standardisation:
        mean y_i - [K^-1 y]_i / [K^-1]_ii, variance 1 / [K^-1]_ii (of the observation, noise
        included), from the Cholesky factor of the fit in closed form (Rasmussen and Williams
        2006, eq. 5.12). Pending points count as rows at their believed mean.
        """
        post = self._require_posterior()
        n = post.L.shape[0]
        index = np.arange(n) if rows is None else np.asarray(rows, dtype=int).reshape(-1)
        if index.size and (index.min() < 0 or index.max() >= n):
            raise ValueError(f"rows must index the {n} training rows, got rows={rows!r}")
        inverse_factor = solve_triangular(post.L, np.eye(n), lower=True)
        diagonal = np.sum(inverse_factor**2, axis=0)[index]  # [K^-1]_ii
        mean_s = post.y_s[index] - post.alpha[index] / diagonal
        mean = mean_s * self._y_scale + self._mean_at(
            None if post.z is None else post.z[index], index.size
        )
        return mean, self._y_scale**2 / diagonal

    def log_marginal_likelihood(self) -> float:
        """log p(y_s | X, z, hyperparameters) of the current posterior (standardised units)."""
        post = self._require_posterior()
        n = post.y_s.size
        log_det_half = np.log(np.diag(post.L)).sum()
        return float(-0.5 * post.y_s @ post.alpha - log_det_half - 0.5 * n * np.log(2 * np.pi))


def _pinned(bounds: list[tuple[float, float]], layout: Layout) -> list[tuple[float, float]]:
    """``bounds`` with the fidelity-dependent entries pinned at 0 (the product kernel)."""
    pinned = list(bounds)
    i = layout.dim + 3
    if layout.slope:
        pinned[i] = (0.0, 0.0)
        i += 1
    if layout.noise_slope:
        pinned[i] = (0.0, 0.0)
        i += 1
    if layout.warp:  # log a_w = log b_w = 0: no warping
        pinned[i] = pinned[i + 1] = (0.0, 0.0)
    if layout.amplitude:  # b = 0: one amplitude
        pinned[layout.amplitude_index] = (0.0, 0.0)
    return pinned


def _inside(values: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    """Clip values inside (low, high), a margin of 1e-4 of the span from either bound.

    NOTE: GPy optimises bounded parameters through a logistic transform whose gradient vanishes
    at the bounds: a warm start left exactly at a bound (e.g. the signal variance after a fit on
    constant data) would never leave it. The margin keeps the gradient alive.
    """
    lo, hi = bounds
    span = hi - lo
    return np.clip(np.asarray(values, dtype=float), lo + 1e-4 * span, hi - 1e-4 * span)


def _same_z(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Whether two query fidelities (None without a fidelity) are the same."""
    if a is None or b is None:
        return a is None and b is None
    return bool(np.array_equal(a, b))


_TRTRS = get_lapack_funcs("trtrs", (np.zeros((1, 1)),))


def _solve_lower(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """L^-1 B for a lower-triangular L: ``solve_triangular(L, B, lower=True)``, the same LAPACK
    call (so the same values) without its input checks, which were a tenth of an acquisition
    evaluation on a few points (the posterior's L is finite; NaN queries are refused before)."""
    return _lower_trtrs(L, B, transposed=False)


def _solve_lower_transposed(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """L^-T B for a lower-triangular L: ``solve_triangular(L.T, B, lower=False)`` without its
    input checks (see ``_solve_lower``)."""
    return _lower_trtrs(L, B, transposed=True)


def _lower_trtrs(L: np.ndarray, B: np.ndarray, transposed: bool) -> np.ndarray:
    """L^-T B if transposed else L^-1 B, by LAPACK trtrs on L's C-ordered memory (L.T in
    Fortran order); scipy's checked solve where L is not C-contiguous."""
    if not L.flags.c_contiguous:
        if transposed:
            return np.asarray(solve_triangular(L.T, B, lower=False))
        return np.asarray(solve_triangular(L, B, lower=True))
    x, info = _TRTRS(L.T, B, overwrite_b=False, lower=False, trans=not transposed, unitdiag=False)
    if info != 0:
        raise np.linalg.LinAlgError(f"triangular solve failed (info {info})")
    return np.asarray(x)


def _robust_cholesky(K: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of K, adding growing jitter to the diagonal if K is not PD."""
    jitter = 0.0
    scale = float(np.mean(np.diag(K))) if K.size else 1.0
    for _ in range(6):
        try:
            return np.linalg.cholesky(K + jitter * np.eye(K.shape[0]))
        except np.linalg.LinAlgError:
            jitter = scale * 1e-10 if jitter == 0.0 else jitter * 100.0
    raise np.linalg.LinAlgError("kernel matrix is not positive definite even with jitter")
