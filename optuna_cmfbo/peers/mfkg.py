"""BoTorch's multi-fidelity knowledge gradient (MFKG) as an Optuna sampler, a peer for the race.

The model is BoTorch's ``SingleTaskMultiFidelityGP`` with the fidelity as a data fidelity
(``data_fidelities=[z column]``), fitted by ``fit_gpytorch_mll`` at every trial on the finished
trials (x and z scaled to [0, 1], values standardised). The acquisition is
``qMultiFidelityKnowledgeGradient`` (q = 1) with ``InverseCostWeightedUtility`` over a cost model
and ``project_to_target_fidelity`` onto z_max, its current value the maximum of the posterior mean
at z_max, as in BoTorch's continuous multi-fidelity tutorial. That acquisition values the
information an evaluation gives about the z_max optimum and never the evaluation itself, so it
rarely queries z_max; the tutorial ends by evaluating the recommendation (the posterior-mean
argmax at z_max) at z_max. Here every ``recommend_every``-th model-based trial (default 5) is that
recommendation, evaluated at z_max, so that the answer at z_max is observed during the study.

Cost model: with ``fidelity_cost`` (the cost of one evaluation as a function of z, in z's own
units), a quartic polynomial in the scaled z fitted to it on 101 points (exact for the affine and
quadratic costs of the race's functions, and differentiable, which the acquisition optimiser
needs); without it, a quadratic fitted by least squares to the finished trials' ``cost`` user
attribute; with fewer than 3 such trials, BoTorch's ``AffineFidelityCostModel`` (fixed cost 1,
weight 1 on z).

Defaults sized for a 2-core machine: 8 fantasies, 2 restarts from 32 raw samples, 30 L-BFGS-B
iterations of the one-shot KG problem (BoTorch's tutorial: 128 fantasies, 10 restarts, 512 raw
samples, 200 iterations). Each iteration is a batch of fantasy-model evaluations whose cost is
mostly torch's per-call overhead (0.2 s each on the loaded 2-core machine), so the time of a trial
is about proportional to the iterations: 4 restarts, 64 raw samples and 100 iterations took 19 s
per MFKG trial where these defaults took 8 s (n = 5-10 trials, 2-D, load average 12; docs/race.md
has the race's figures). The GP fit starts from the previous trial's hyperparameters. The first
``n_startup_trials`` trials (default 5) are uniform random in x and z.

Search space: the intersection of the finished trials' spaces; float parameters (log ones on a log
scale) enter the model; every other parameter is sampled uniformly at random (RandomSampler), as
are all of them during the startup trials. Single-objective studies only.

Notations: n finished trials, d model inputs (the float parameters), the fidelity last, column d.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import optuna
from optuna.distributions import BaseDistribution, FloatDistribution
from optuna.samplers import BaseSampler, RandomSampler
from optuna.search_space import IntersectionSearchSpace
from optuna.study import StudyDirection
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo.attributes import COST

if TYPE_CHECKING:
    import torch

__all__ = ["MFKGSampler"]

_logger = logging.getLogger(__name__)


def _require_botorch() -> None:
    try:
        import botorch  # noqa: F401
    except ImportError as exc:
        raise ImportError(
            'MFKGSampler needs BoTorch: pip install "optuna-cmfbo[peers]" (or botorch)'
        ) from exc


class MFKGSampler(BaseSampler):
    """BoTorch's multi-fidelity knowledge gradient over one continuous fidelity parameter.

    Args:
        fidelity: name of the fidelity parameter, a ``FloatDistribution``; its ``high`` is z_max.
        fidelity_cost: cost of one evaluation at fidelity z (an array of z in the parameter's own
            units -> costs, > 0), or None to learn it from the ``cost`` user attribute.
        n_startup_trials: random trials (x and z uniform) before the model is used.
        recommend_every: every k-th model-based trial evaluates the posterior-mean argmax at
            z_max instead of the MFKG candidate (k >= 1; 1: every trial is a recommendation).
        num_fantasies, num_restarts, raw_samples, maxiter: MFKG and its optimiser's sizes.
        fit_maxiter: L-BFGS-B iterations of each GP fit, which starts from the previous trial's
            hyperparameters (the first from BoTorch's defaults).
        seed: seed of the random trials and of torch's generator (reseeded per trial).
    """

    def __init__(
        self,
        *,
        fidelity: str = "z",
        fidelity_cost: Callable[[np.ndarray], np.ndarray] | None = None,
        n_startup_trials: int = 5,
        recommend_every: int = 5,
        num_fantasies: int = 8,
        num_restarts: int = 2,
        raw_samples: int = 32,
        maxiter: int = 30,
        fit_maxiter: int = 100,
        seed: int | None = None,
    ) -> None:
        _require_botorch()
        for name, value, low in (
            ("n_startup_trials", n_startup_trials, 1),
            ("recommend_every", recommend_every, 1),
            ("num_fantasies", num_fantasies, 1),
            ("num_restarts", num_restarts, 1),
            ("raw_samples", raw_samples, 1),
            ("maxiter", maxiter, 1),
            ("fit_maxiter", fit_maxiter, 1),
        ):
            if not (isinstance(value, int) and value >= low):
                raise ValueError(f"{name} must be an int >= {low}, got {name}={value!r}")
        self._fidelity = fidelity
        self._fidelity_cost = fidelity_cost
        self._n_startup = n_startup_trials
        self._recommend_every = recommend_every
        self._num_fantasies = num_fantasies
        self._num_restarts = num_restarts
        self._raw_samples = raw_samples
        self._maxiter = maxiter
        self._seed = seed
        self._fit_maxiter = fit_maxiter
        self._warm: dict[str, torch.Tensor] | None = None
        self._random = RandomSampler(seed=seed)
        self._space = IntersectionSearchSpace()

    def reseed_rng(self) -> None:
        self._random.reseed_rng()

    # -- Optuna's sampler interface ---------------------------------------------------------

    def infer_relative_search_space(
        self, study: optuna.Study, trial: FrozenTrial
    ) -> dict[str, BaseDistribution]:
        space = self._space.calculate(study)
        fid = space.get(self._fidelity)
        if not isinstance(fid, FloatDistribution) or fid.log or fid.step is not None:
            return {}
        return {
            name: dist
            for name, dist in space.items()
            if isinstance(dist, FloatDistribution) and dist.step is None and dist.low < dist.high
        }

    def sample_relative(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        search_space: dict[str, BaseDistribution],
    ) -> dict[str, Any]:
        if not search_space:
            return {}
        if len(study.directions) > 1:
            raise ValueError("MFKGSampler supports single-objective studies only")
        trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        trials = [t for t in trials if all(n in t.params for n in search_space)]
        if len(trials) < self._n_startup:
            return {}
        names = [n for n in sorted(search_space) if n != self._fidelity] + [self._fidelity]
        dists: list[FloatDistribution] = []
        for n in names:
            dist = search_space[n]
            if not isinstance(dist, FloatDistribution):
                raise ValueError(f"MFKGSampler models float parameters only, got {n}={dist!r}")
            dists.append(dist)
        pairs = list(zip(names, dists, strict=True))
        X = np.array([[_to_unit(t.params[n], dist) for n, dist in pairs] for t in trials])
        y = np.array([float(t.value) for t in trials])  # type: ignore[arg-type]
        if study.direction == StudyDirection.MINIMIZE:
            y = -y
        costs = [
            (_to_unit(t.params[self._fidelity], dists[-1]), float(t.user_attrs[COST]))
            for t in trials
            if COST in t.user_attrs
        ]
        recommend = (len(trials) - self._n_startup) % self._recommend_every == (
            self._recommend_every - 1
        )
        seed = None if self._seed is None else self._seed * 100_003 + trial.number
        unit = self._propose(X, y, costs, dists[-1], recommend=recommend, seed=seed)
        step = "recommendation" if recommend else "MFKG"
        _logger.debug("trial %d: %s z = %.4g", trial.number, step, unit[-1])
        params = {n: _from_unit(u, d) for n, u, d in zip(names, unit, dists, strict=True)}
        if recommend:
            params[self._fidelity] = dists[-1].high
        return params

    def sample_independent(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        param_name: str,
        param_distribution: BaseDistribution,
    ) -> Any:
        return self._random.sample_independent(study, trial, param_name, param_distribution)

    # -- BoTorch ----------------------------------------------------------------------------

    def _propose(
        self,
        X: np.ndarray,
        y: np.ndarray,
        costs: Sequence[tuple[float, float]],
        fidelity: FloatDistribution,
        *,
        recommend: bool,
        seed: int | None,
    ) -> np.ndarray:
        """The next point in the unit cube, (d + 1,): MFKG's candidate or the recommendation."""
        import torch
        from botorch.acquisition import PosteriorMean, qMultiFidelityKnowledgeGradient
        from botorch.acquisition.cost_aware import InverseCostWeightedUtility
        from botorch.acquisition.utils import project_to_target_fidelity
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskMultiFidelityGP
        from botorch.models.transforms.outcome import Standardize
        from botorch.optim import optimize_acqf
        from gpytorch.mlls import ExactMarginalLogLikelihood
        from linear_operator.utils.errors import NotPSDError

        dtype = torch.double
        d = X.shape[1] - 1
        with torch.random.fork_rng(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BoTorch's input-scaling and optimiser warnings
            if seed is not None:
                torch.manual_seed(seed)
            train_X = torch.tensor(X, dtype=dtype)
            train_Y = torch.tensor(y, dtype=dtype).unsqueeze(-1)
            model = SingleTaskMultiFidelityGP(
                train_X, train_Y, data_fidelities=[d], outcome_transform=Standardize(m=1)
            )
            if self._warm is not None:  # start from the previous trial's hyperparameters
                with torch.no_grad():
                    for name, param in model.named_parameters():
                        previous = self._warm.get(name)
                        if previous is not None and previous.shape == param.shape:
                            param.copy_(previous)
            try:
                fit_gpytorch_mll(
                    ExactMarginalLogLikelihood(model.likelihood, model),
                    optimizer_kwargs={"options": {"maxiter": self._fit_maxiter}},
                )
            except Exception as exc:  # keep the hyperparameters it started from
                _logger.warning("MFKG: GP fit failed (%s); using the initial hyperparameters", exc)
            self._warm = {n: p.detach().clone() for n, p in model.named_parameters()}
            bounds = torch.stack([torch.zeros(d + 1, dtype=dtype), torch.ones(d + 1, dtype=dtype)])
            options: dict[str, bool | float | int | str] = {"maxiter": self._maxiter}
            best_x, best_mean = optimize_acqf(
                PosteriorMean(model),
                bounds=bounds,
                q=1,
                num_restarts=self._num_restarts,
                raw_samples=self._raw_samples,
                fixed_features={d: 1.0},
                options=options,
            )
            if recommend:
                return best_x.detach().numpy().reshape(-1)
            try:
                kg = qMultiFidelityKnowledgeGradient(
                    model=model,
                    num_fantasies=self._num_fantasies,
                    current_value=None if best_mean is None else best_mean.detach(),
                    cost_aware_utility=InverseCostWeightedUtility(
                        cost_model=self._cost_model(costs, fidelity, d)
                    ),
                    project=lambda Z: project_to_target_fidelity(Z, {d: 1.0}, d + 1),
                )
                candidate, _ = optimize_acqf(
                    kg,
                    bounds=bounds,
                    q=1,
                    num_restarts=self._num_restarts,
                    raw_samples=self._raw_samples,
                    options=options,
                )
            except (NotPSDError, RuntimeError, ValueError) as exc:
                # NOTE: on `curriculum` 4 of 10 race runs ended in a NotPSDError of a fantasy
                # model's Cholesky (jitter up to 1e-3) after 90-130 trials; the study then
                # stopped. The recommendation at z_max keeps it going.
                _logger.warning(
                    "MFKG: the knowledge-gradient step failed (%s: %s); querying the "
                    "recommendation at z_max instead",
                    type(exc).__name__,
                    exc,
                )
                return best_x.detach().numpy().reshape(-1)
            return candidate.detach().numpy().reshape(-1).clip(0.0, 1.0)

    def _cost_model(
        self, costs: Sequence[tuple[float, float]], fidelity: FloatDistribution, d: int
    ) -> Any:
        """A differentiable deterministic cost model of the scaled fidelity (column d)."""
        import torch
        from botorch.models.cost import AffineFidelityCostModel
        from botorch.models.deterministic import GenericDeterministicModel

        if self._fidelity_cost is not None:
            u = np.linspace(0.0, 1.0, 101)
            target = np.asarray(self._fidelity_cost(np.array([_from_unit(v, fidelity) for v in u])))
            coef = np.polyfit(u, target.astype(float).reshape(-1), 4)
        elif len(costs) >= 3:
            u_obs, c_obs = np.array(costs).T
            coef = np.polyfit(u_obs, c_obs, 2)
        else:
            return AffineFidelityCostModel(fidelity_weights={d: 1.0}, fixed_cost=1.0)
        floor = 1e-3 * float(np.max(np.polyval(coef, np.linspace(0.0, 1.0, 11))))
        powers = torch.tensor(coef[::-1].copy(), dtype=torch.double)  # increasing degree

        def cost(Xt: torch.Tensor) -> torch.Tensor:
            z = Xt[..., d : d + 1]
            value = sum(c * z**k for k, c in enumerate(powers))
            return torch.as_tensor(value).clamp_min(max(floor, 1e-9))

        return GenericDeterministicModel(cost, num_outputs=1)


def _to_unit(value: float, dist: FloatDistribution) -> float:
    if dist.log:
        return (math.log(value) - math.log(dist.low)) / (math.log(dist.high) - math.log(dist.low))
    return (value - dist.low) / (dist.high - dist.low)


def _from_unit(u: float, dist: FloatDistribution) -> float:
    u = min(max(float(u), 0.0), 1.0)
    if dist.log:
        value = math.exp(math.log(dist.low) + u * (math.log(dist.high) - math.log(dist.low)))
    else:
        value = dist.low + u * (dist.high - dist.low)
    return min(max(value, dist.low), dist.high)
