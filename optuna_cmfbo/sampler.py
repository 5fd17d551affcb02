"""CMFBOSampler: Curriculum-based Multi-Fidelity Bayesian Optimization as an Optuna sampler.

The sampler of SPEC section 2 / paper section 3: a GP on (x, z) with the product SE kernel
(paper eq. 7), refit on every new observation, and the progressive acquisition of paper
Algorithm 1 with the UCB variant of eq. 8. The objective declares the fidelity with
``trial.suggest_float("z", low, high)``; the sampler decides its value from the first trial on
(the startup trials at ``low``, then Algorithm 1) and names, for a query above z_min, the trial
to warm-start from (policy transfer, paper 3.4). Everything Optuna-specific is in
:mod:`optuna_cmfbo._gp_sampler`; the numerics in :mod:`optuna_cmfbo.core`. Usage and every
argument: docs/sampler.md.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import optuna
from optuna.trial import TrialState

from optuna_cmfbo._gp_sampler import (
    FidelityGPSampler,
    Observations,
    Proposal,
    _gp_X,
    checked_flat_lengthscale,
    projection,
    ucb_at_z_max,
)
from optuna_cmfbo.baselines import FLAT_LENGTHSCALE
from optuna_cmfbo.callbacks import trial_cost
from optuna_cmfbo.core.acquisition import LogEI, flat_dimensions, optimize_acquisition, ucb_beta
from optuna_cmfbo.core.boca import CostModel
from optuna_cmfbo.core.gp import (
    FidelityGP,
    check_component_lengthscale_max,
    check_component_options,
)
from optuna_cmfbo.core.progressive import epsilon_in_objective_units, progressive_acquisition
from optuna_cmfbo.fidelity import FULL_FIDELITY_TOLERANCE, is_z_max, normalized_fidelity
from optuna_cmfbo.search_space import SearchSpace

__all__ = ["CMFBOSampler"]


def _cost_model(study: optuna.Study, fidelity_param: str) -> CostModel:
    """lambda(z), log-linear, fitted on the finished trials with a ``cost`` > 0 (as BOCA's)."""
    z_list: list[float] = []
    costs: list[float] = []
    finished = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
    for trial in study.get_trials(deepcopy=False, states=finished):
        z = normalized_fidelity(trial, fidelity_param)
        try:
            cost = trial_cost(trial)
        except ValueError:
            continue
        if z is not None and cost is not None and cost > 0:
            z_list.append(z)
            costs.append(cost)
    model = CostModel()
    model.fit(np.array(z_list), np.array(costs))
    return model


# NOTE: a warm-started fit can stay in a degenerate "all noise" optimum (noise variance 0.96,
# a flat mean) for 20 trials on the misleading function, until the periodic cold refit; with
# the noise floor on epsilon every point then looks known. Comparing with a cold fit every 3rd
# fit (the better likelihood is kept) gets out within 3 trials; the baselines keep 25.
_COLD_REFIT_EVERY = 3


def _finite(name: str, value: object, minimum: float | None = None) -> float:
    """value as a float; ValueError naming the argument unless it is a finite int or float and,
    with ``minimum``, at least that."""
    ok = isinstance(value, (int, float)) and math.isfinite(value)
    if ok and minimum is not None:
        ok = float(value) >= minimum  # type: ignore[arg-type]
    if not ok:
        bound = "" if minimum is None else f" >= {minimum:g}"
        raise ValueError(f"{name} must be a finite number{bound}, got {name}={value!r}")
    return float(value)  # type: ignore[arg-type]


def _boolean(name: str, value: object) -> bool:
    """value itself; ValueError naming the argument unless it is True or False."""
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be True or False, got {name}={value!r}")
    return value


def _z_max_query(gp: FidelityGP, x: np.ndarray, flag: str) -> Proposal:
    """A proposal of x at z_max outside Algorithm 1, marked ``flag`` in its trace: sigma and
    the posterior mean (as its acquisition) at (x, z_max)."""
    mean, std = gp.predict(x[None, :], 1.0)
    sigma = float(std[0])
    return Proposal(
        x=x,
        z=1.0,
        z_path=[1.0],
        sigma=sigma,
        acquisition=float(mean[0]),
        trace={flag: True, "sigma_path": [sigma], "redundant": False},
    )


class CMFBOSampler(FidelityGPSampler):
    """Curriculum-based multi-fidelity BO (paper Algorithms 1 and 2) for Optuna studies.

    Each trial after the startup phase: fit the GP on the COMPLETE trials, condition it on the
    RUNNING trials of other workers (pending points), then

    * z <- z_min; x <- argmax_x a(x; z) by multi-start L-BFGS-B, with
      a(x; z) = mu(x, z) + sqrt(beta_t) sigma(x, z_max), beta_t = 0.2 d log(2t) (paper eq. 8);
    * while z < z_max and sigma(x, z) < epsilon: z <- min(z + alpha, z_max) and x <- argmax
      a(x; z) by L-BFGS-B from the previous x (paper Algorithm 1).

    A study without the fidelity parameter runs as single-fidelity GP-UCB (every query at z_max).

    Args:
        fidelity_param: name of the parameter the objective suggests as its fidelity (any float
            or int range; ``low`` is z_min, ``high`` is z_max, the original task).
        epsilon: std threshold of Algorithm 1 in the paper's units, where objectives are
            normalised returns in [0, 1] (paper: 0.02). The sampler compares sigma with
            ``max(epsilon * (max(y) - min(y)), noise_std)`` over the observations, so objectives
            of any scale behave as a [0, 1] objective would, and a point already observed at
            z_t counts as known even on a noisy objective (see ``scaled_epsilon``).
        alpha: step of z in normalised units (z_max - z_min = 1); ``None`` uses the fitted length
            scale l_z (the paper's choice), re-read at every trial.
        n_startup_trials: random trials at z_min before the GP is used (default 5).
        transfer: write ``warm_start_trial`` / ``warm_start_checkpoint`` for queries above z_min
            (paper 3.4); ``False`` is the paper's "w/o transfer" ablation.
        seed: seed of the sampler's RNG (random startup, L-BFGS starts, GP restarts).
        n_starts: L-BFGS-B starts of the search at z_min (and of single-fidelity GP-UCB).
        n_candidates: random points scored to pick those starts.
        local_radius: half-width of the box around the previous x to which each raised step's
            L-BFGS-B is bounded; ``None`` = half the fitted length scale of each x column.
        avoid_redundant: replace a z_max query whose answer the GP knows (sigma below
            ``redundant_epsilon``) by the global UCB argmax at z_max, or by a new climb at the
            most uncertain x (``progressive_acquisition(redundant_fallback=True)``).
        max_lengthscale_z: optional upper bound of the fitted l_z (None: the GP's default).
        pruned_trials: ``"last_value"`` (default) observes each PRUNED trial at its z with its
            last reported value; ``"exclude"`` leaves it out of the GP, which makes the sampler
            repeat a pruned query (docs/compare.md, "The pruner").
        min_gain: in the paper's units (a fraction of the observed range of y, as
            ``epsilon``): with ``avoid_redundant``, a z_max query whose UCB does not beat the
            incumbent (the best posterior mean at an observed z_max point) by this much is
            redundant as well, and once no x can (the model has converged) the trial climbs at
            the UCB argmax from z_min and is evaluated at the first fidelity the GP does not
            know there, instead of a full evaluation; ``None`` disables the rule. See
            ``progressive_acquisition(min_gain=)``.
        cheap_fallback: with ``avoid_redundant``, when the UCB argmax at z_max is known too,
            query the most uncertain x of z_max at the cheapest fidelity below z_max the GP does
            not know there, instead of a climb from z_min by alpha (which may jump to z_max).
        known_surface: with ``avoid_redundant``, when the UCB argmax at z_max is known and even
            the most uncertain x of z_max has sigma below epsilon (the model knows the z_max
            surface), query that x at the cheapest fidelity the GP does not know there instead
            of the climb that ends at z_max (``progressive_acquisition(known_surface=)``). On by
            default since the seventh session of issue 6: it leaves the cost to a 5 % regret
            unchanged on the race functions and, once the optimum is known, stops the full
            evaluations at points whose answer the model knows (docs/sampler.md, "When the
            sampler has converged").
        known_surface_prior: with ``known_surface``, the z_max surface counts as known only
            where its widest posterior std is also below this share of the prior std at z_max
            (``progressive_acquisition(known_surface_prior=)``): with noise, a fit whose signal
            variance sits at its lower bound had a prior std at z_max below the noise floor of
            epsilon, so the surface counted as known before any data (docs/race.md,
            "Nineteenth session of issue 6"). Opt-in while measured; None (default): no such
            test.
        explore_correlation: weight the exploration term of eq. 8 at a level z < z_max by the
            fitted correlation of z with z_max (``progressive_acquisition(
            explore_correlation=)``): a cheap level explores only as much of the z_max
            uncertainty as it can carry. On by default since the eighth session of issue 6
            (docs/race.md, "Eighth session of issue 6"); ``False`` is eq. 8 as written.
        confirm: before Algorithm 1, evaluate at z_max the observed x whose lower bound
            mu(x, z_max) - sigma(x, z_max) is the largest, when that bound beats the best
            z_max point's mean by epsilon and the model is not sure of x there
            (``progressive_acquisition(confirm=)``). Opt-in: mixed over the race functions
            (docs/race.md, "Ninth session of issue 6").
        z_max_model: with ``avoid_redundant``, a redundant z_max query takes its x from
            GP-UCB on the z_max trials alone (``True`` or ``"ucb"``: ``GPUCBSampler``'s model
            and acquisition; ``"logei"``: log EI over that GP's best mean at a z_max trial; at
            least 2 z_max trials) where this GP is not sure of that x at z_max either
            (``progressive_acquisition(z_max_fallback=)``). Other values raise ``ValueError``.
            Opt-in: no help on `misleading` or `partial` (docs/race.md, "Ninth session" and
            "Eleventh session of issue 6").
        priors: fit the GP by maximum a posteriori with the priors of Optuna's GPSampler
            (``FidelityGP(priors=True)``, the baselines' default) instead of maximum likelihood.
        fidelity_lengthscales: x length scales that depend on z, l_x(z) = l_x0 (1 + a (1 - z))
            with a fitted (``FidelityGP(fidelity_lengthscales=True)``).
        fidelity_noise: a noise variance that depends on z, eta + c (1 - z)^2 with c fitted
            (``FidelityGP(fidelity_noise=True)``); the noise floor of epsilon is then the
            fitted noise std at each fidelity Algorithm 1 looks at. On by default since the
            seventh session of issue 6: low fidelities noisier than z_max (RL returns of easy
            tasks) are read as noise, not signal (docs/race.md, "Seventh session of issue 6").
        z_max_acquisition: ``"logei"`` (default since the thirteenth session of issue 6) or
            ``"ucb"`` (paper eq. 8): a step at z_max chooses its x by log EI at z_max over the
            incumbent, Optuna GPSampler's acquisition, instead of the UCB
            (``progressive_acquisition(z_max_acquisition=)``; docs/race.md, "Thirteenth
            session of issue 6").
        ei_threshold: the level log EI improves on: ``"mean"``, the best posterior mean at a
            z_max trial; ``"observed"``, the best value observed at z_max, as Optuna
            GPSampler's threshold (the same without noise; above the mean with noise).
            Opt-in while measured (docs/race.md, "Twenty-first session of issue 6").
        global_z_max_step: a step of Algorithm 1 that raises z to z_max also searches the
            whole box at z_max and takes that x where its acquisition is higher than the
            local step's (``progressive_acquisition(global_z_max_step=)``). Opt-in while
            measured (docs/race.md, "Twenty-first session of issue 6"). Non-booleans raise
            ``ValueError``.
        known_start: a multiple of the fitted noise std at z_max: when the z_min argmax where
            Algorithm 1's climb would start has a posterior std at z_max below it (its z_max
            value known to within the noise, as a decoy of the low fidelities is after a few
            z_max evaluations), the query is ``known_start_step``'s instead
            (``progressive_acquisition(known_start=)``). None: off. Opt-in while measured
            (docs/race.md, "Twenty-second session of issue 6").
        known_start_step: ``"z_max"``, the global argmax at z_max (log EI, as GPSampler's
            step), or ``"climb"``, Algorithm 1's climb from z_min at that argmax's x.
        augmented_ei: the z_max step's log EI becomes augmented EI's, EI times 1 - noise /
            sqrt(sigma^2 + noise^2) with the fitted noise std at z_max (Huang et al. 2006;
            ``progressive_acquisition(augmented_ei=)``): no z_max evaluation for the noise's
            sake where the latent std is already small against it. Opt-in while measured
            (docs/race.md, "Twenty-second session of issue 6").
        z_max_every: every this many trials (iteration t divisible by it), the query is
            Optuna GPSampler's kind of step instead of Algorithm 1's: log EI at z_max over the
            whole box on a GP of the z_max trials alone (``z_max_model``'s model), evaluated at
            z_max, once two z_max trials exist: a share of the budget spent at z_max where the
            z_max data, not the low fidelities, point (docs/race.md, "Twenty-second session of
            issue 6"). None: off. Other values than an int >= 2 raise ``ValueError``.
        jump_cost: a fraction of a full evaluation's cost: when Algorithm 1 stops at a z < z_max
            that costs at least this much (the cost model of ``BOCASampler``, log-linear in z,
            fitted on the trials' ``cost``), the query goes to z_max instead
            (``progressive_acquisition(jump_cost=)``); None: off. At 0.7 over 30 seeds:
            ``curriculum`` 15.2 against the default's 17.4, ``partial`` 21 of 30 seeds
            against 24 (docs/race.md, "Seventeenth session of issue 6"), so opt-in.
        jump_keeps_x: with ``jump_cost``, the jump evaluates the stop's own x at z_max instead
            of a z_max step from it (``progressive_acquisition(jump_keeps_x=)``). Opt-in:
            ``partial`` 11 of 20 seeds against the default's 15 (docs/race.md, "Seventeenth
            session of issue 6").
        climb_keeps_x: a climb of Algorithm 1 that reaches z_max evaluates its last lower
            level's x there instead of a z_max step from it
            (``progressive_acquisition(climb_keeps_x=)``). Opt-in (docs/race.md, "Twentieth
            session of issue 6").
        anchor_z_max_step: a climb's z_max step may not lower the posterior mean at its last
            lower level by more than that level's threshold
            (``progressive_acquisition(anchor_z_max_step=)``). Opt-in (docs/race.md,
            "Twentieth session of issue 6").
        z_max_startup: after the start-up trials at z_min, the first proposals go to random x at
            z_max until this many trials were observed there (GPSampler's random start-up, at
            the fidelity that counts); 0: none. Opt-in (docs/race.md, "Twentieth session of
            issue 6").
        numpy_fit: fit the GP's hyperparameters with ``core.likelihood`` (numpy, scipy's
            L-BFGS-B, analytic gradient) instead of GPy: the same product kernel and likelihood,
            a cheaper fit (``FidelityGP(numpy_fit=True)``): a trial at 100 / 7 + z in 0.05 s
            instead of 0.17 s, but under noise 0.05 `misleading` reached the target on 4/10
            seeds instead of 9/10 (docs/race.md, "Sixth session of issue 6"), so not the default.
        z_trend: a GP prior mean linear in z (``FidelityGP(z_trend=True)``), so that x no
            observation explains at z_max is predicted at the level of the z_max returns, not
            at the mean of every return (mostly the higher ones of easy tasks). On by default
            since the sixth session of issue 6 (False: the constant mean of the paper).
        redundant_noise_floor: the std below which a z_max query counts as known (the
            fallback of ``avoid_redundant``) is at least this fraction of the GP's fitted noise
            std (default 0.5 since the ninth session of issue 6, 0.3 since the sixth); 0: a
            tenth of the range-scaled epsilon only (``redundant_epsilon``).
        beta_scale: beta_t of the UCB is ``beta_scale`` times the paper's 0.2 d log(2t) (1:
            the paper's).
        refocus: when Algorithm 1 stops at an intermediate level at an x whose UCB at z_max
            is below the best posterior mean at z_max of the observed x, query the global UCB
            argmax at z_max instead, at the first fidelity of a climb from z_min that the GP
            does not know there (``progressive_acquisition(refocus=)``).
        fidelity_warp: the fidelity kernel on a warped z, w(z) = 1 - (1 - z^a)^b with a, b
            fitted (``FidelityGP(fidelity_warp=True)``, a Kumaraswamy CDF as BoTorch's
            ``Warp``); with ``alpha=None`` Algorithm 1's steps of l_z are taken in w, so they
            are short in z where f changes fast with z and long where it does not.
        fidelity_component: add to the GP's product kernel a component that only fidelities
            near z_max show, s1^2 k_SE(x, x'; l1) z^p z'^p with its own ARD length scales
            (``FidelityGP(fidelity_component=True)``), for parameters that matter only on hard
            tasks; not with ``fidelity_lengthscales`` or ``fidelity_warp``. None (default):
            on, unless one of those two is asked for (on by default since the thirteenth
            session of issue 6, with ``z_max_acquisition="logei"``); ``False``: the twelfth
            session's sampler with ``z_max_acquisition="ucb"``.
        fidelity_amplitude: the GP's product term carries an amplitude that depends on z,
            exp(-b (1 - z)) with b fitted in [0, 3] (``FidelityGP(fidelity_amplitude=True)``):
            low fidelities whose returns are compressed (easy tasks that most settings solve)
            are modelled as the same function at a smaller scale, so that their small
            differences predict large ones at z_max. Default False (opt-in; docs/race.md,
            "Twentieth session of issue 6").
        component_lengthscale_max: an upper bound on the z-weighted component's length scales
            (``FidelityGP(component_lengthscale_max=)``), so that a disagreement of z_max with
            the low fidelities stays local in x instead of a z_max offset that the first z_max
            trials pin down; None (default): the x length scales' bound, 20.
        flat_lengthscale: x coordinates whose fitted length scales are all at least this
            (scaled units; the fit's upper bound is 20) keep a random value in the acquisition's
            multi-start search instead of running to a bound of the box
            (``progressive_acquisition(flat_lengthscale=)``); default 10 (since the sixth
            session of issue 6); None: all are optimised, as before.
        faint_component: with ``flat_lengthscale``, a z-weighted component
            (``fidelity_component``) whose variance is below this share of the prior variance
            at z_max does not keep a coordinate from counting as flat (a component that
            carries nearly nothing has length scales fitted to nothing; on `partial` such
            length scales kept x_2, x_3 from the flat rule, and the climbs sent them to the
            box's corners). Default 0.01 (since the nineteenth session of issue 6, with
            ``spread_flat=True``: `partial` reached the target on 29 of 30 seeds against 18,
            and no function lost seeds; docs/race.md, "Nineteenth session of issue 6"); 0: the
            component always counts, the eighteenth session's sampler.
        spread_flat: with ``flat_lengthscale``, the query's flat coordinates take the
            space-filling value farthest from the trials that inform its fidelity instead of
            a start's value (``progressive_acquisition(spread_flat=)``). Default True (since
            the nineteenth session of issue 6, with ``faint_component=0.01``); False: a
            start's value, the eighteenth session's sampler.
        promising_start: ``"observed"`` (default since the tenth session of issue 6): once a
            trial reached z_max, Algorithm 1 starts (its z_min step) where UCB(x, z_max)
            reaches the best posterior mean at z_max of any observed x; ``"incumbent"``: of the
            z_max trials only; None: eq. 8 as written, the ninth session's sampler
            (``progressive_acquisition(promising_start=)``; docs/race.md, "Tenth session of
            issue 6").
        promising_smoothing: with ``promising_start``, the shortfall of UCB(x, z_max) below
            the best mean enters the z_min step's penalty as a softplus of this width (a
            fraction of the GP's y scale) instead of max(shortfall, 0), whose kink made the
            multi-start L-BFGS-B take several times the evaluations
            (``progressive_acquisition(promising_smoothing=)``). Default 0: the kink itself.
            ``promising_smoothing=0.02, promising_offset=2.2`` takes half the kink's
            acquisition calls (a trial at 100 / 7 + z in 0.105-0.108 s instead of
            0.157-0.178 s, GPSampler's 0.109-0.120 s) and was level with the kink on paired
            screens (ahead on 6 of 9 rows, 33 of 40 noisy runs against 32), but it made a
            far z_max query after the optimum with ``min_gain`` (one seed of six) and spends
            a little more at z_max after convergence; 0.05 with offset 0 lost noisy seeds (25
            of 40; docs/race.md, "Fourteenth and fifteenth sessions of issue 6").
        promising_offset: the softplus's bend moved to a shortfall of this many widths
            (``progressive_acquisition(promising_offset=)``): the penalty where UCB(x, z_max)
            reaches the best mean is 10 tau log(1 + e^-offset) instead of 10 tau log 2, and
            at 2.2 the penalty's slope there is 1, so the step's optimum stays near the
            kink's edge instead of moving inside the promising region.
        promising_method: ``"penalty"`` (default): the z_min step maximises the penalised
            acquisition by multi-start L-BFGS-B; ``"constraint"``: from each start by SLSQP
            on max a(x) s.t. UCB(x, z_max) >= best, the problem the kinked penalty stands
            for, without its zigzag (``progressive_acquisition(promising_method=)``; needs
            ``promising_smoothing=0``). A third of the kink's GP evaluations (a trial at
            100 / 7 + z 0.088-0.137 s against 0.149-0.162 s), but 64 of 90 noisy runs
            reached the target against the kink's 70 (docs/race.md, "Sixteenth session of
            issue 6"), so it is an option.
        z_max_step_model: when Algorithm 1 ends at z_max (not a redundant, confirmed or
            ``z_max_model`` query), take the x of that query from log EI on a GP of the z_max
            trials alone (``z_max_model``'s model, at least 2 of them) instead of the
            multi-fidelity GP: the z_max search of GPSampler, the fidelity choice of CMFBO.
            Opt-in: on seeds 10-19 no gain on noisy ``misleading`` (20.8, 9/10 against
            20.8, 10/10), losses on ``curriculum`` (22.8 against 18.4) and noisy
            ``biased-noisy`` (3/10 against 8/10) (docs/race.md, "Sixteenth session of
            issue 6").
        snap_to_z_max: a raised step of Algorithm 1 that lands less than half a step below
            z_max goes to z_max (``progressive_acquisition(snap_to_z_max=)``): a stop that
            close to z_max costs nearly a full evaluation and cannot be the answer. Opt-in:
            ``partial`` 5 of 10 seeds against 9 (docs/race.md, "Seventeenth session of
            issue 6").
        skip_levels: ``None`` (Algorithm 1), ``"z_max"`` or ``"any"``: when Algorithm 1
            stops at an intermediate level z_min < z < z_max, query instead the level (z_max,
            or any level of its grid above z) whose observation removes the most posterior
            variance at (x, z_max) per unit of cost (the cost model of ``jump_cost``), if it
            beats the stop's; ``"promising"``: as ``"z_max"`` where the UCB at (x, z_max)
            reaches the best posterior mean at z_max of the observed x
            (``progressive_acquisition(skip_levels=)``).

    Raises:
        ValueError: ``epsilon <= 0``, ``alpha <= 0``, ``local_radius <= 0``,
            ``max_lengthscale_z <= 0.05``, ``min_gain < 0``, ``skip_levels`` not None,
            ``"z_max"``, ``"any"`` or ``"promising"``, ``beta_scale <= 0``, or a bad value of a
            base argument.
    """

    _phase_name = "cmfbo"
    _startup_z = 0.0

    def __init__(
        self,
        *,
        fidelity_param: str = "z",
        epsilon: float = 0.02,
        alpha: float | None = None,
        n_startup_trials: int = 5,
        transfer: bool = True,
        seed: int | None = None,
        n_starts: int = 10,
        n_candidates: int = 2000,
        local_radius: float | None = None,
        avoid_redundant: bool = True,
        max_lengthscale_z: float | None = None,
        pruned_trials: str = "last_value",
        min_gain: float | None = None,
        priors: bool = False,
        cheap_fallback: bool = False,
        known_surface: bool = True,
        known_surface_prior: float | None = None,
        explore_correlation: bool = True,
        confirm: bool = False,
        z_max_model: bool | str = False,
        fidelity_lengthscales: bool = False,
        fidelity_noise: bool = True,
        z_max_acquisition: str = "logei",
        ei_threshold: str = "mean",
        global_z_max_step: bool = False,
        known_start: float | None = None,
        known_start_step: str = "z_max",
        augmented_ei: bool = False,
        z_max_every: int | None = None,
        jump_cost: float | None = None,
        jump_keeps_x: bool = False,
        climb_keeps_x: bool = False,
        anchor_z_max_step: bool = False,
        z_max_startup: int = 0,
        skip_levels: str | None = None,
        fidelity_warp: bool = False,
        refocus: bool = False,
        beta_scale: float = 1.0,
        numpy_fit: bool = False,
        z_trend: bool = True,
        redundant_noise_floor: float = 0.5,
        fidelity_component: bool | None = None,
        fidelity_amplitude: bool = False,
        component_lengthscale_max: float | None = None,
        flat_lengthscale: float | None = 10.0,
        faint_component: float = 0.01,
        spread_flat: bool = True,
        promising_start: str | None = "observed",
        promising_smoothing: float = 0.0,
        promising_offset: float = 0.0,
        promising_method: str = "penalty",
        z_max_step_model: bool = False,
        snap_to_z_max: bool = False,
    ) -> None:
        if not (isinstance(epsilon, (int, float)) and math.isfinite(epsilon) and epsilon > 0):
            raise ValueError(f"epsilon must be a finite number > 0, got epsilon={epsilon!r}")
        if alpha is not None and not (
            isinstance(alpha, (int, float)) and math.isfinite(alpha) and alpha > 0
        ):
            raise ValueError(f"alpha must be None or a finite number > 0, got alpha={alpha!r}")
        super().__init__(
            fidelity_param=fidelity_param,
            n_startup_trials=n_startup_trials,
            transfer=transfer,
            seed=seed,
            n_starts=n_starts,
            n_candidates=n_candidates,
            pruned_trials=pruned_trials,
        )
        if local_radius is not None and not (
            isinstance(local_radius, (int, float)) and local_radius > 0
        ):
            raise ValueError(
                f"local_radius must be None or a number > 0, got local_radius={local_radius!r}"
            )
        self._epsilon = float(epsilon)
        self._alpha = None if alpha is None else float(alpha)
        self._local_radius = None if local_radius is None else float(local_radius)
        self._avoid_redundant = bool(avoid_redundant)
        if min_gain is not None and not (
            isinstance(min_gain, (int, float)) and math.isfinite(min_gain) and min_gain >= 0
        ):
            raise ValueError(
                f"min_gain must be None or a finite number >= 0, got min_gain={min_gain!r}"
            )
        self._min_gain = None if min_gain is None else float(min_gain)
        self._cheap_fallback = bool(cheap_fallback)
        self._known_surface = bool(known_surface)
        if known_surface_prior is not None and not (
            isinstance(known_surface_prior, (int, float))
            and not isinstance(known_surface_prior, bool)
            and 0.0 < known_surface_prior <= 1.0
        ):
            raise ValueError(
                "known_surface_prior must be None or a number in (0, 1], got "
                f"known_surface_prior={known_surface_prior!r}"
            )
        self._known_surface_prior = (
            None if known_surface_prior is None else float(known_surface_prior)
        )
        self._explore_correlation = bool(explore_correlation)
        self._confirm = bool(confirm)
        if z_max_model not in (False, True, "ucb", "logei"):
            raise ValueError(
                "z_max_model must be False, True, 'ucb' or 'logei', got "
                f"z_max_model={z_max_model!r}"
            )
        self._z_max_model: str | None = (
            None if z_max_model is False else "ucb" if z_max_model is True else str(z_max_model)
        )
        self._spread_flat = bool(spread_flat)
        if promising_start not in (None, "incumbent", "observed"):
            raise ValueError(
                "promising_start must be None, 'incumbent' or 'observed', got "
                f"promising_start={promising_start!r}"
            )
        self._promising_start = promising_start
        self._promising_smoothing = _finite("promising_smoothing", promising_smoothing, 0.0)
        self._promising_offset = _finite("promising_offset", promising_offset)
        if promising_method not in ("penalty", "constraint"):
            raise ValueError(
                "promising_method must be 'penalty' or 'constraint', got "
                f"promising_method={promising_method!r}"
            )
        if promising_method == "constraint" and self._promising_smoothing != 0:
            raise ValueError(
                "promising_method='constraint' takes no smoothing, got "
                f"promising_smoothing={promising_smoothing!r}"
            )
        self._promising_method = promising_method
        self._z_max_step_model = _boolean("z_max_step_model", z_max_step_model)
        self._snap_to_z_max = _boolean("snap_to_z_max", snap_to_z_max)
        self._gp_options["cold_refit_every"] = _COLD_REFIT_EVERY
        self._gp_options["priors"] = bool(priors)
        self._gp_options["fidelity_lengthscales"] = bool(fidelity_lengthscales)
        self._gp_options["fidelity_noise"] = bool(fidelity_noise)
        self._gp_options["fidelity_warp"] = bool(fidelity_warp)
        self._gp_options["numpy_fit"] = bool(numpy_fit)
        self._gp_options["z_trend"] = bool(z_trend)
        if fidelity_component is None:  # the default: on, unless an option it excludes is asked
            fidelity_component = not (fidelity_lengthscales or fidelity_warp)
        check_component_options(fidelity_component, fidelity_lengthscales, fidelity_warp)
        self._gp_options["fidelity_component"] = bool(fidelity_component)
        self._gp_options["fidelity_amplitude"] = bool(fidelity_amplitude)
        check_component_lengthscale_max(component_lengthscale_max)
        self._gp_options["component_lengthscale_max"] = component_lengthscale_max
        if z_max_acquisition not in ("ucb", "logei"):
            raise ValueError(
                "z_max_acquisition must be 'ucb' or 'logei', got "
                f"z_max_acquisition={z_max_acquisition!r}"
            )
        self._z_max_acquisition = z_max_acquisition
        if ei_threshold not in ("mean", "observed"):
            raise ValueError(
                f"ei_threshold must be 'mean' or 'observed', got ei_threshold={ei_threshold!r}"
            )
        self._ei_threshold = ei_threshold
        self._global_z_max_step = _boolean("global_z_max_step", global_z_max_step)
        self._known_start = (
            None if known_start is None else _finite("known_start", known_start, 0.0)
        )
        if known_start_step not in ("z_max", "climb"):
            raise ValueError(
                "known_start_step must be 'z_max' or 'climb', got "
                f"known_start_step={known_start_step!r}"
            )
        self._known_start_step = known_start_step
        self._augmented_ei = _boolean("augmented_ei", augmented_ei)
        if z_max_every is not None and not (
            isinstance(z_max_every, int) and not isinstance(z_max_every, bool) and z_max_every >= 2
        ):
            raise ValueError(
                f"z_max_every must be None or an int >= 2, got z_max_every={z_max_every!r}"
            )
        self._z_max_every = z_max_every
        if jump_cost is not None and not (
            isinstance(jump_cost, (int, float)) and 0 < jump_cost <= 1
        ):
            raise ValueError(f"jump_cost must be None or in (0, 1], got jump_cost={jump_cost!r}")
        self._jump_cost = None if jump_cost is None else float(jump_cost)
        self._jump_keeps_x = _boolean("jump_keeps_x", jump_keeps_x)
        self._climb_keeps_x = _boolean("climb_keeps_x", climb_keeps_x)
        self._anchor_z_max_step = _boolean("anchor_z_max_step", anchor_z_max_step)
        if not (isinstance(z_max_startup, int) and not isinstance(z_max_startup, bool)) or (
            z_max_startup < 0
        ):
            raise ValueError(
                f"z_max_startup must be an int >= 0, got z_max_startup={z_max_startup!r}"
            )
        self._z_max_startup = int(z_max_startup)
        if skip_levels not in (None, "z_max", "any", "promising"):
            raise ValueError(
                "skip_levels must be None, 'z_max', 'any' or 'promising', got "
                f"skip_levels={skip_levels!r}"
            )
        self._skip_levels = skip_levels
        self._refocus = bool(refocus)
        self._flat_lengthscale = checked_flat_lengthscale(flat_lengthscale)
        if not (
            isinstance(faint_component, (int, float))
            and not isinstance(faint_component, bool)
            and 0.0 <= faint_component < 1.0
        ):
            raise ValueError(
                "faint_component must be a number in [0, 1), got "
                f"faint_component={faint_component!r}"
            )
        self._faint_component = float(faint_component)
        self._redundant_noise_floor = _finite("redundant_noise_floor", redundant_noise_floor, 0.0)
        if not (
            isinstance(beta_scale, (int, float)) and math.isfinite(beta_scale) and beta_scale > 0
        ):
            raise ValueError(
                f"beta_scale must be a finite number > 0, got beta_scale={beta_scale!r}"
            )
        self._beta_scale = float(beta_scale)
        if max_lengthscale_z is not None:
            if not (isinstance(max_lengthscale_z, (int, float)) and max_lengthscale_z > 0.05):
                raise ValueError(
                    "max_lengthscale_z must be None or a number > 0.05, got "
                    f"max_lengthscale_z={max_lengthscale_z!r}"
                )
            self._gp_options["lengthscale_z_bounds"] = (0.05, float(max_lengthscale_z))

    def scaled_epsilon(self, gp: FidelityGP) -> float:
        """epsilon in objective units: ``max(epsilon * y_range, noise_std)``.

        NOTE: the paper's 0.02 is for returns normalised to [0, 1] (SPEC section 2); scaling by
        the observed max(y) - min(y) makes the rule unit-free (``epsilon`` itself while all
        values are equal: the range then says nothing about the scale). The floor at the GP's
        fitted noise std (sqrt(noise) * y_scale) is this sampler's addition: the latent std at
        a point observed k times only falls like noise_std / sqrt(k), so below the noise level
        Algorithm 1 would re-evaluate the same point at z_min until averaging got it under
        epsilon (19 repeats in a row seen on a noise-free 2-d Curriculum function whose misfit
        the GP absorbs as noise). With the floor, one observation of (x_t, z_t) counts as
        knowing it.
        """
        y_range = gp.y_range
        if y_range > 0 and math.isfinite(y_range):
            epsilon = epsilon_in_objective_units(self._epsilon, y_range)
        else:
            epsilon = self._epsilon
        noise_std = gp.noise_std(1.0)  # sqrt(noise) * y_scale: the noise at z_max
        return max(epsilon, noise_std) if math.isfinite(noise_std) else epsilon

    def redundant_epsilon(self, gp: FidelityGP) -> float:
        """The std below which a z_max query is a re-evaluation: 0.1 * epsilon * y_range, and
        at least ``redundant_noise_floor`` * noise_std.

        NOTE: a tenth of the paper's threshold, without the noise floor of ``scaled_epsilon``.
        With the floored threshold (0.05 on the 3-d curriculum function, whose misfit the GP
        takes for noise) the fallback also fired on the refinements near the best z_max point
        (sigma 0.02-0.03, values 0.83-0.97 there), which is how that narrow optimum is found:
        4/10 runs within regret 0.1 instead of 7/10. The re-evaluations it is meant for had
        sigma 1e-4 (misleading function).

        NOTE (``redundant_noise_floor``): with observation noise the latent std at a point
        observed k times falls like noise_std / sqrt(k), so under noise 0.05 x range the
        tenth of epsilon (0.002 x range) is reached after some 600 repeats: the fallback never
        fired, and on `misleading` CMFBO re-evaluated the decoy's top at z_max to the end of
        the budget (0/10 seeds within 5 %, final regret 0.405). With a floor of 0.3 noise_std
        (one more observation would remove less than 9 % of the variance there) it leaves.
        With 0.3 it still left after some 11 repeats (noisy `misleading`, 13 z_max
        evaluations of the decoy's top in a row; 33.8 cost units to 5 % against GPSampler's
        16); with 0.5 (under 20 % of the variance) after about 4: 22.0 (10 seeds), and
        noisy `biased-noisy` 3/10 -> 5/10 seeds, noisy `curriculum` 5/10 -> 4/10 (docs/race.md,
        "Ninth session of issue 6"). 0.8 reached 16.3 on noisy `misleading` but left the
        refinements near `curriculum`'s and `narrowing`'s optimum too soon (3/10, 1/10).
        """
        y_range = gp.y_range
        if y_range > 0 and math.isfinite(y_range):
            known = 0.1 * epsilon_in_objective_units(self._epsilon, y_range)
        else:
            known = 0.1 * self._epsilon
        if self._redundant_noise_floor > 0:
            noise_std = gp.noise_std(1.0)  # sqrt(noise) * y_scale: the noise at z_max
            if math.isfinite(noise_std):
                known = max(known, self._redundant_noise_floor * noise_std)
        return known

    def _known_start_std(self, gp: FidelityGP) -> float | None:
        """``known_start`` in objective units: that multiple of the noise std at z_max."""
        if self._known_start is None:
            return None
        noise_std = gp.noise_std(1.0)
        return self._known_start * noise_std if math.isfinite(noise_std) else None

    def scaled_min_gain(self, gp: FidelityGP) -> float | None:
        """``min_gain`` in objective units: min_gain * (max(y) - min(y)) (None: off)."""
        if self._min_gain is None:
            return None
        y_range = gp.y_range
        if y_range > 0 and math.isfinite(y_range):
            return epsilon_in_objective_units(self._min_gain, y_range)
        return self._min_gain

    def _z_max_fallback(
        self,
        gp: FidelityGP,
        space: SearchSpace,
        obs: Observations,
        rng: np.random.Generator,
        acquisition: str | None = None,
    ) -> Callable[[], np.ndarray | None]:
        """``z_max_model``'s callable: GP-UCB's query (``"logei"``: log EI's over the best
        posterior mean) from a GP on the z_max observations alone (``GPUCBSampler``'s model),
        None with fewer than 2 of them. ``acquisition`` overrides ``z_max_model``'s choice."""
        kind = self._z_max_model if acquisition is None else acquisition

        def propose() -> np.ndarray | None:
            if obs.z is None:
                return None
            top = obs.z >= 1.0 - FULL_FIDELITY_TOLERANCE  # as fidelity.is_z_max, vectorised
            n_top = int(np.count_nonzero(top))
            if n_top < 2:
                return None
            single = FidelityGP(gp.dim_x, has_fidelity=False, seed=self._seed)
            X_top = _gp_X(space, obs.X)[top]
            single.fit(X_top, None, obs.y[top])
            if kind == "logei":
                best = float(np.max(single.predict(X_top, None)[0]))
                x, _ = optimize_acquisition(
                    LogEI(single, None, best),
                    dim=gp.dim_x,
                    rng=rng,
                    n_starts=self._n_starts,
                    n_candidates=self._n_candidates,
                    extra_candidates=X_top,
                    fixed=flat_dimensions(single, FLAT_LENGTHSCALE),
                )
                return np.asarray(projection(space)(x), dtype=float)
            return ucb_at_z_max(
                single,
                n_top + 1,
                self._n_starts,
                self._n_candidates,
                rng,
                projection(space),
                flat_lengthscale=FLAT_LENGTHSCALE,
            ).x

        return propose

    def _propose(
        self,
        study: optuna.Study,
        gp: FidelityGP,
        space: SearchSpace,
        obs: Observations,
        t: int,
        rng: np.random.Generator,
    ) -> Proposal:
        project = projection(space)
        if not space.has_fidelity:
            return ucb_at_z_max(gp, t, self._n_starts, self._n_candidates, rng, project)
        if self._z_max_startup and obs.z is not None:
            n_top = int(np.count_nonzero(obs.z >= 1.0 - FULL_FIDELITY_TOLERANCE))
            if n_top < self._z_max_startup:  # a random x at z_max, as GPSampler's start-up
                x = np.asarray(project(rng.random(gp.dim_x)), dtype=float)
                return _z_max_query(gp, x, "z_max_startup")
        if self._z_max_every is not None and t % self._z_max_every == 0:
            x_top = self._z_max_fallback(gp, space, obs, rng, "logei")()
            if x_top is not None:  # two z_max trials at least
                return _z_max_query(gp, x_top, "z_max_every")
        epsilon = self.scaled_epsilon(gp)
        cost_ratio = None
        if self._jump_cost is not None or self._skip_levels is not None:
            model = _cost_model(study, self._fidelity_param)
            if model.log_slope > 0:  # two costed fidelities at least, dearer at z_max
                full = float(model.predict(1.0))

                def cost_ratio(z: float) -> float:
                    return float(model.predict(z)) / full

        result = progressive_acquisition(
            gp,
            t=t,
            beta=None if self._beta_scale == 1.0 else self._beta_scale * ucb_beta(t, gp.dim_x),
            epsilon=epsilon,
            alpha=self._alpha,
            z_min=0.0,
            z_max=1.0,
            n_starts=self._n_starts,
            n_candidates=self._n_candidates,
            rng=rng,
            project=project,
            local_radius=self._local_radius,
            redundant_fallback=self._avoid_redundant,
            redundant_epsilon=self.redundant_epsilon(gp),
            min_gain=self.scaled_min_gain(gp),
            cheap_fallback=self._cheap_fallback,
            known_surface=self._known_surface,
            known_surface_prior=self._known_surface_prior,
            explore_correlation=self._explore_correlation,
            confirm=self._confirm,
            z_max_fallback=(
                self._z_max_fallback(gp, space, obs, rng) if self._z_max_model is not None else None
            ),
            epsilon_floor=gp.noise_std if self._gp_options["fidelity_noise"] else None,
            z_max_acquisition=self._z_max_acquisition,
            ei_threshold=self._ei_threshold,
            global_z_max_step=self._global_z_max_step,
            known_start=self._known_start_std(gp),
            known_start_step=self._known_start_step,
            augmented_ei=self._augmented_ei,
            cost_ratio=cost_ratio,
            jump_cost=self._jump_cost,
            jump_keeps_x=self._jump_keeps_x,
            climb_keeps_x=self._climb_keeps_x,
            anchor_z_max_step=self._anchor_z_max_step,
            skip_levels=self._skip_levels,
            refocus=self._refocus,
            flat_lengthscale=self._flat_lengthscale,
            faint_component=self._faint_component,
            spread_flat=self._spread_flat,
            promising_start=self._promising_start,
            promising_smoothing=self._promising_smoothing,
            promising_offset=self._promising_offset,
            promising_method=self._promising_method,
            snap_to_z_max=self._snap_to_z_max,
        )
        from_top_model = False
        if (
            self._z_max_step_model
            and is_z_max(result.z)
            and not (result.redundant or result.confirmed or result.from_z_max_fallback)
        ):
            x_top = self._z_max_fallback(gp, space, obs, rng, "logei")()
            if x_top is not None:
                sigma = float(gp.predict(x_top[None, :], result.z)[1][0])
                result = dataclasses.replace(
                    result, x=x_top, sigma=sigma, x_path=[*result.x_path[:-1], x_top]
                )
                from_top_model = True
        sigma_path = [
            float(gp.predict(x[None, :], z)[1][0])
            for x, z in zip(result.x_path, result.z_path, strict=True)
        ]
        trace: dict[str, Any] = {
            "epsilon": float(epsilon),
            "sigma_path": sigma_path,
            "lengthscale_z": float(gp.hyperparameters.lengthscale_z),
            # the fitted observation-noise std (objective units) at z_min and z_max: with
            # fidelity_noise, what the model reads as noise at the easiest task
            "noise_std": [float(gp.noise_std(0.0)), float(gp.noise_std(1.0))],
            "redundant": bool(result.redundant),
            # the shortest fitted length scale of each x coordinate (inputs in [0, 1]) and the
            # coordinates that flat_lengthscale counted as flat: which ones the model ignores
            "lengthscales_x": [float(v) for v in gp.hyperparameters.shortest_lengthscales_x],
        }
        flat = result.flat
        trace["flat"] = [] if flat is None else [int(i) for i in np.flatnonzero(flat)]
        if result.skipped_from is not None:
            trace["skipped_from"] = float(result.skipped_from)
        if result.jumped_from is not None:
            trace["jumped_from"] = float(result.jumped_from)
        if result.refocused_from is not None:
            trace["refocused_from"] = float(result.refocused_from)
        if result.confirmed:
            trace["confirmed"] = True
        if result.known_start:
            trace["known_start"] = True
        if result.from_z_max_fallback:
            trace["z_max_model"] = True
        if from_top_model:
            trace["z_max_step_model"] = True
        return Proposal(
            x=result.x,
            z=float(result.z),
            z_path=[float(v) for v in result.z_path],
            sigma=float(result.sigma),
            acquisition=float(result.acquisition),
            trace=trace,
        )
