"""The paper's baselines (section 4, SPEC section 3) as Optuna samplers over the same surrogate.

* :class:`GPUCBSampler`: single-fidelity GP-UCB (Srinivas et al. 2010): every query at z_max,
  x = argmax mu(x, z_max) + sqrt(beta_t) sigma(x, z_max), beta_t = 0.2 d log(2t).
* :class:`BOCASampler`: BOCA (Kandasamy et al. 2017): x_t by UCB at z_max, then the cheapest
  fidelity z with cost lambda(z) < lambda(z_max) whose posterior std at x_t exceeds
  gamma(z) = c * sqrt(kappa0) * xi(z) * (lambda(z) / lambda(z_max))^q, otherwise z_max.
  The cost model lambda is learned from the ``cost`` user attribute of finished trials; the
  coefficient c is adapted, as in the authors' code (dragonfly), so that 25-50% of recent
  queries land on z_max, replaying the study's own history so that it agrees across workers and
  after a resume.

Both share the Optuna glue of :mod:`optuna_cmfbo._gp_sampler` with :class:`CMFBOSampler` (the
same GP, observation handling, pending points and trial attributes), so comparisons isolate the
choice of (x, z).
"""

from __future__ import annotations

import logging
import math

import numpy as np
import optuna
from optuna.trial import TrialState

from optuna_cmfbo import attributes as attrs
from optuna_cmfbo._gp_sampler import (
    FidelityGPSampler,
    Observations,
    Proposal,
    checked_flat_lengthscale,
    projection,
    ucb_at_z_max,
)
from optuna_cmfbo.callbacks import trial_cost
from optuna_cmfbo.core.boca import CostModel, ThresholdAdapter, boca_fidelity
from optuna_cmfbo.core.gp import FidelityGP
from optuna_cmfbo.fidelity import is_z_max, normalized_fidelity
from optuna_cmfbo.search_space import SearchSpace

__all__ = ["BOCASampler", "GPUCBSampler"]

_logger = logging.getLogger(__name__)

# GPUCBSampler's default flat_lengthscale (see its NOTE).
FLAT_LENGTHSCALE = 1.5


class GPUCBSampler(FidelityGPSampler):
    """Single-fidelity GP-UCB: every query, the startup ones included, at z_max.

    The fidelity parameter, if the objective asks for one, is always set to its ``high``; the GP
    is the same product-kernel GP as CMFBO's (with all z equal it reduces to an SE kernel on x).

    Args:
        fidelity_param: name of the fidelity parameter.
        n_startup_trials: random trials (at z_max) before the GP is used (default 5).
        transfer: also name a warm-start source (``warm_start_*`` attributes) for every query;
            off by default, as in the paper's baseline.
        seed: seed of the sampler's RNG.
        n_starts: L-BFGS-B starts of the acquisition search (see CMFBOSampler).
        n_candidates: random points scored to pick those starts (see CMFBOSampler).
        pruned_trials: what the GP does with PRUNED trials (see CMFBOSampler).
        flat_lengthscale: x coordinates whose fitted length scales are at least this keep a
            random value in the acquisition search instead of running to a bound of the box
            (``core.acquisition.flat_dimensions``); None: every coordinate is optimised.

    NOTE (flat_lengthscale): ``FLAT_LENGTHSCALE`` below. GP-UCB's GP is fitted with priors
    (its length scales stay below about 4), so its flat coordinates are those longer than 1.5,
    not CMFBO's 10: on hartmann6 every GP-UCB proposal had a coordinate on a bound, and the
    final regret (10 seeds, 40 evaluations) fell from 0.534 to 0.241 with them kept random
    (docs/race.md, "Sixth session of issue 6").
    """

    _phase_name = "gp-ucb"
    _startup_z = 1.0

    def __init__(
        self,
        *,
        fidelity_param: str = "z",
        n_startup_trials: int = 5,
        transfer: bool = False,
        seed: int | None = None,
        n_starts: int = 10,
        n_candidates: int = 2000,
        pruned_trials: str = "last_value",
        flat_lengthscale: float | None = FLAT_LENGTHSCALE,
    ) -> None:
        super().__init__(
            fidelity_param=fidelity_param,
            n_startup_trials=n_startup_trials,
            transfer=transfer,
            seed=seed,
            n_starts=n_starts,
            n_candidates=n_candidates,
            pruned_trials=pruned_trials,
        )
        self._flat_lengthscale = checked_flat_lengthscale(flat_lengthscale)

    def _propose(
        self,
        study: optuna.Study,
        gp: FidelityGP,
        space: SearchSpace,
        obs: Observations,
        t: int,
        rng: np.random.Generator,
    ) -> Proposal:
        return ucb_at_z_max(
            gp,
            t,
            self._n_starts,
            self._n_candidates,
            rng,
            projection(space),
            flat_lengthscale=self._flat_lengthscale,
        )


class BOCASampler(FidelityGPSampler):
    """BOCA (Kandasamy et al. 2017) with a cost model learned from the ``cost`` attribute.

    Each trial after the startup phase (random, at z_min):

    1. x_t = argmax mu(x, z_max) + sqrt(beta_t) sigma(x, z_max) (GP-UCB at z_max);
    2. z_t = the cheapest z of a grid of ``n_fidelities`` values in [z_min, z_max] with
       lambda(z) < lambda(z_max) and sigma(x_t, z) > gamma(z), where
       gamma(z) = c * sqrt(kappa0) * xi(z) * (lambda(z)/lambda(z_max))^q and
       xi(z) = sqrt(1 - k_z(z, z_max)^2) (SPEC section 3); z_max if there is none.

    ``sqrt(kappa0)`` is the observed range of y, max(y) - min(y) (as in dragonfly), so the
    threshold is in objective units for any objective scale; c starts at
    ``threshold_coefficient`` and is adapted by ``core.boca.ThresholdAdapter`` (x 1.1 while at
    most 25% of the last 20 queries went to z_max, / 1.1 while at least 50% did). The adapter is
    rebuilt at every trial by replaying the ``cmfbo_z`` of the study's BOCA trials in trial order,
    so every worker, and a resumed study, uses the same c.

    lambda(z) (``core.boca.CostModel``, log-linear, non-decreasing) is fitted on the finished
    trials (COMPLETE, PRUNED, FAIL) that reported a ``cost`` > 0. While fewer than two
    fidelities have a cost the model is flat, so every query goes to z_max (a warning is logged
    once if no trial has reported a cost at all).

    Args:
        fidelity_param: name of the fidelity parameter.
        q: exponent of the cost ratio in gamma (dragonfly: 1/2).
        threshold_coefficient: initial coefficient c (dragonfly: 0.01).
        n_fidelities: size of the grid of candidate fidelities (>= 2).
        n_startup_trials: random trials at z_min before the GP is used (default 5).
        transfer: also name a warm-start source for queries above z_min (off by default).
        seed: seed of the sampler's RNG.
        n_starts: L-BFGS-B starts of the acquisition search (see CMFBOSampler).
        n_candidates: random points scored to pick those starts (see CMFBOSampler).
    """

    _phase_name = "boca"
    _startup_z = 0.0

    def __init__(
        self,
        *,
        fidelity_param: str = "z",
        q: float = 0.5,
        threshold_coefficient: float = 0.01,
        n_fidelities: int = 21,
        n_startup_trials: int = 5,
        transfer: bool = False,
        seed: int | None = None,
        n_starts: int = 10,
        n_candidates: int = 2000,
        pruned_trials: str = "last_value",
    ) -> None:
        if not (math.isfinite(q) and q >= 0):
            raise ValueError(f"q must be a finite number >= 0, got q={q!r}")
        if not (math.isfinite(threshold_coefficient) and threshold_coefficient > 0):
            raise ValueError(
                f"threshold_coefficient must be a finite number > 0, got "
                f"threshold_coefficient={threshold_coefficient!r}"
            )
        if n_fidelities < 2:
            raise ValueError(f"n_fidelities must be >= 2, got n_fidelities={n_fidelities!r}")
        super().__init__(
            fidelity_param=fidelity_param,
            n_startup_trials=n_startup_trials,
            transfer=transfer,
            seed=seed,
            n_starts=n_starts,
            n_candidates=n_candidates,
            pruned_trials=pruned_trials,
        )
        self._q = float(q)
        self._threshold_coefficient = float(threshold_coefficient)
        self._z_grid = np.linspace(0.0, 1.0, int(n_fidelities))
        self._warned_no_cost = False

    def cost_model(self, study: optuna.Study) -> CostModel:
        """lambda(z) fitted on the study's finished trials with a ``cost`` > 0."""
        z_list: list[float] = []
        costs: list[float] = []
        finished = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
        for trial in study.get_trials(deepcopy=False, states=finished):
            z = normalized_fidelity(trial, self._fidelity_param)
            try:
                cost = trial_cost(trial)
            except ValueError as err:
                _logger.warning("BOCA cost model: %s; trial left out", err)
                continue
            if z is not None and cost is not None and cost > 0:
                z_list.append(z)
                costs.append(cost)
        if not costs and not self._warned_no_cost:
            self._warned_no_cost = True
            _logger.warning(
                "BOCASampler learns its cost model from the %r user attribute, which no finished "
                "trial has: every query goes to z_max until costs are reported",
                attrs.COST,
            )
        model = CostModel()
        model.fit(np.array(z_list), np.array(costs))
        return model

    def threshold_adapter(self, study: optuna.Study) -> ThresholdAdapter:
        """The adapter of the coefficient on gamma, replayed from the study's BOCA trials."""
        adapter = ThresholdAdapter(initial=self._threshold_coefficient)
        for trial in study.get_trials(deepcopy=False):
            if (
                trial.user_attrs.get(attrs.PHASE) == self._phase_name
                and attrs.Z in trial.user_attrs
            ):
                adapter.update(is_z_max(float(trial.user_attrs[attrs.Z])))
        return adapter

    def _propose(
        self,
        study: optuna.Study,
        gp: FidelityGP,
        space: SearchSpace,
        obs: Observations,
        t: int,
        rng: np.random.Generator,
    ) -> Proposal:
        at_z_max = ucb_at_z_max(gp, t, self._n_starts, self._n_candidates, rng, projection(space))
        if not space.has_fidelity:
            return at_z_max
        y_range = gp.y_range if gp.y_range > 0 and math.isfinite(gp.y_range) else gp.y_scale
        z = boca_fidelity(
            gp,
            at_z_max.x,
            cost_model=self.cost_model(study),
            z_grid=self._z_grid,
            kappa0=y_range**2,
            q=self._q,
            coefficient=self.threshold_adapter(study).coefficient,
        )
        sigma = float(gp.predict(at_z_max.x[None, :], z)[1][0])
        return Proposal(
            x=at_z_max.x, z=z, z_path=[z], sigma=sigma, acquisition=at_z_max.acquisition
        )
