"""Reading a finished CMFBO study: the answer at full difficulty and the sensitivity report.

* :func:`best_trial`: the answer of paper Algorithm 2 is the best value observed at z_max (the
  original task), never a low-fidelity value, whatever ``study.best_trial`` says.
* :func:`predicted_best_trial`: when no trial has run at z_max yet, the evaluated x whose
  GP posterior mean at z_max is highest (the candidate a confirmation trial re-runs at z_max).
* :func:`fitted_lengthscales` / :func:`sensitivity_report`: the paper reads hyperparameter
  sensitivity off the GP's fitted ARD length scales (SPEC section 2, "Sensitivity"): a short
  length scale means f changes quickly along that parameter, i.e. the parameter matters.

Length scales are in the units of the samplers' unit-cube encoding
(:mod:`optuna_cmfbo.search_space`): a fraction of the parameter's range, on the log scale for log
distributions, so they compare across parameters of different units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import optuna
from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution
from optuna.study import StudyDirection
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo._gp_sampler import _gp_dim, _gp_X, collect_observations, relative_search_space
from optuna_cmfbo.core.gp import FidelityGP
from optuna_cmfbo.fidelity import FULL_FIDELITY_TOLERANCE, at_full_fidelity
from optuna_cmfbo.search_space import SearchSpace

__all__ = [
    "LENGTHSCALE_BOUNDS",
    "LengthScaleFit",
    "best_trial",
    "fitted_lengthscales",
    "full_fidelity_trials",
    "lengthscale_fits",
    "predicted_best_trial",
    "sensitivity_report",
]

#: Range within which :func:`fitted_lengthscales` fits every length scale (unit-cube units).
LENGTHSCALE_BOUNDS = (0.05, 20.0)
# A fitted value within this factor of a bound sits at it (GPy's bounded transform only
# approaches a bound, e.g. 19.98 for 20).
_AT_BOUND_FACTOR = 1.02


def full_fidelity_trials(
    study: optuna.Study, *, fidelity_param: str = "z", tolerance: float = FULL_FIDELITY_TOLERANCE
) -> list[FrozenTrial]:
    """COMPLETE trials with a finite value at z_max (the fidelity parameter at its ``high``).

    A trial without the fidelity parameter counts as full fidelity (single-fidelity studies).
    ``tolerance`` is relative to ``max(1, |high|)``.
    """
    if tolerance < 0:
        raise ValueError(f"tolerance must be >= 0, got tolerance={tolerance!r}")
    return [
        t
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if t.value is not None
        and math.isfinite(t.value)
        and at_full_fidelity(t, fidelity_param, tolerance)
    ]


def best_trial(
    study: optuna.Study, *, fidelity_param: str = "z", tolerance: float = FULL_FIDELITY_TOLERANCE
) -> FrozenTrial:
    """The best COMPLETE trial at full difficulty z_max (paper Algorithm 2's answer).

    Raises:
        ValueError: for a multi-objective study, or when no COMPLETE trial has run at z_max yet.
    """
    if len(study.directions) > 1:
        raise ValueError(
            f"best_trial needs a single-objective study, got "
            f"directions={[d.name for d in study.directions]}"
        )
    trials = full_fidelity_trials(study, fidelity_param=fidelity_param, tolerance=tolerance)
    if not trials:
        n_complete = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
        raise ValueError(
            f"no COMPLETE trial at full difficulty (fidelity parameter {fidelity_param!r} at its "
            f"upper bound) in study {study.study_name!r} yet ({n_complete} COMPLETE trials at "
            f"lower fidelities): run the study longer, or pass fidelity_param if the fidelity "
            f"has another name"
        )
    values = np.array([t.value for t in trials], dtype=float)
    index = int(
        np.argmax(values) if study.direction == StudyDirection.MAXIMIZE else np.argmin(values)
    )
    return trials[index]


def predicted_best_trial(
    study: optuna.Study, *, fidelity_param: str = "z", seed: int | None = 0, num_restarts: int = 2
) -> tuple[FrozenTrial, float]:
    """The evaluated trial whose x the GP predicts best at z_max, and that prediction.

    The paper's answer is the best configuration at the target task (z_max). When a budget ends
    before any trial ran there, the best value observed at the highest z reached is a poor
    guide (values at different z are not comparable, and a lone high-z trial wins by being
    alone); the model that guided the search has a prediction at z_max for every evaluated x.
    This fits the samplers' GP (as :func:`fitted_lengthscales` does) on the COMPLETE trials with
    finite values and returns the one maximising the posterior mean mu(x_i, z_max) (minimising,
    for ``direction="minimize"``), with mu in objective units. Several trials of one x give the
    first of them. A study without the fidelity parameter gets the GP's smoothed best x.

    Raises:
        ValueError: for a multi-objective study, or with fewer than 2 usable observations
            (then there is nothing to model: use the only trial, if any).
    """
    if len(study.directions) > 1:
        raise ValueError(
            f"predicted_best_trial needs a single-objective study, got "
            f"directions={[d.name for d in study.directions]}"
        )
    space_dists = relative_search_space(study, fidelity_param)
    space = SearchSpace(space_dists, fidelity_param=fidelity_param)
    obs = collect_observations(study, space, list(space_dists))
    if len(obs) < 2:
        raise ValueError(
            f"predicted_best_trial needs at least 2 COMPLETE trials with finite values, got "
            f"{len(obs)} in study {study.study_name!r}"
        )
    gp = FidelityGP(
        _gp_dim(space), has_fidelity=space.has_fidelity, seed=seed, num_restarts=num_restarts
    )
    X = _gp_X(space, obs.X)
    gp.fit(X, obs.z, obs.y)
    mean, _ = gp.predict(X, 1.0 if space.has_fidelity else None)
    index = int(np.argmax(mean))  # y is sign-adjusted: larger is better
    sign = -1.0 if study.direction == StudyDirection.MINIMIZE else 1.0
    return obs.trials[index], float(sign * mean[index])


@dataclass(frozen=True)
class LengthScaleFit:
    """One fitted length scale and the range it was fitted in.

    A length scale at a bound of its range (``at_bound`` is not None) is not determined by the
    data: at the upper bound f looks flat along the parameter with the trials so far (too few, or
    the parameter does not matter), at the lower bound f varies faster than the trials resolve.
    Either way it is no sensitivity finding.
    """

    name: str
    lengthscale: float
    lower: float
    upper: float

    @property
    def at_bound(self) -> str | None:
        """``"upper"`` or ``"lower"`` when the fit ended at that bound of its range, else None."""
        if self.lengthscale >= self.upper / _AT_BOUND_FACTOR:
            return "upper"
        if self.lengthscale <= self.lower * _AT_BOUND_FACTOR:
            return "lower"
        return None

    @property
    def reading(self) -> str:
        """What the value says, in words: a sensitivity, or that the data do not determine it."""
        bound = self.at_bound
        if bound == "upper":
            return (
                f"not determined by the data: at the fit's upper bound {self.upper:g} "
                f"(no variation along it seen yet)"
            )
        if bound == "lower":
            return (
                f"not determined by the data: at the fit's lower bound {self.lower:g} "
                f"(varies faster than the trials resolve)"
            )
        return "fitted"


def lengthscale_fits(
    study: optuna.Study, *, fidelity_param: str = "z", seed: int | None = 0, num_restarts: int = 2
) -> list[LengthScaleFit]:
    """Fit the CMFBO GP on the study's observations; one :class:`LengthScaleFit` per parameter.

    The GP is the samplers' (product SE kernel, paper eq. 7) on the relative search space of the
    study, fitted by maximum likelihood with ``num_restarts`` extra random restarts, every length
    scale within :data:`LENGTHSCALE_BOUNDS`. The list is sorted from the shortest length scale
    (most sensitive parameter) to the longest; the fidelity parameter, if any, is included with
    its l_z. A categorical parameter (one-hot columns) reports the shortest length scale of its
    columns. Single-valued parameters have no length scale and are left out.

    Raises:
        ValueError: if fewer than 2 usable observations exist.
    """
    space_dists = relative_search_space(study, fidelity_param)
    space = SearchSpace(space_dists, fidelity_param=fidelity_param)
    obs = collect_observations(study, space, list(space_dists))
    if len(obs) < 2:
        raise ValueError(
            f"fitted_lengthscales needs at least 2 COMPLETE trials with finite values, got "
            f"{len(obs)} in study {study.study_name!r}"
        )
    lower, upper = LENGTHSCALE_BOUNDS
    gp = FidelityGP(
        _gp_dim(space),
        has_fidelity=space.has_fidelity,
        seed=seed,
        num_restarts=num_restarts,
        lengthscale_bounds=LENGTHSCALE_BOUNDS,
        priors=False,  # maximum likelihood: an undetermined length scale runs to a bound
    )
    gp.fit(_gp_X(space, obs.X), obs.z, obs.y)
    hp = gp.hyperparameters
    fits: list[LengthScaleFit] = []
    for block in space.blocks:
        if block.width == 0:
            continue
        columns = hp.lengthscales_x[block.start : block.start + block.width]
        fits.append(LengthScaleFit(block.name, float(np.min(columns)), lower, upper))
    if space.has_fidelity:
        assert space.fidelity_param is not None
        fits.append(LengthScaleFit(space.fidelity_param, float(hp.lengthscale_z), lower, upper))
    return sorted(fits, key=lambda fit: fit.lengthscale)


def fitted_lengthscales(
    study: optuna.Study, *, fidelity_param: str = "z", seed: int | None = 0, num_restarts: int = 2
) -> dict[str, float]:
    """Fit the CMFBO GP on the study's observations; parameter -> fitted length scale.

    The values of :func:`lengthscale_fits`, shortest (most sensitive parameter) first. A value
    at a bound of :data:`LENGTHSCALE_BOUNDS` is not determined by the data (see
    :class:`LengthScaleFit`).

    Raises:
        ValueError: if fewer than 2 usable observations exist.
    """
    fits = lengthscale_fits(
        study, fidelity_param=fidelity_param, seed=seed, num_restarts=num_restarts
    )
    return {fit.name: fit.lengthscale for fit in fits}


def sensitivity_report(
    study: optuna.Study, *, fidelity_param: str = "z", seed: int | None = 0
) -> str:
    """A plain-text table of :func:`lengthscale_fits`, most sensitive parameter first.

    A length scale at a bound of its fit range is marked "not determined by the data".
    """
    fits = lengthscale_fits(study, fidelity_param=fidelity_param, seed=seed)
    space = relative_search_space(study, fidelity_param)
    width = max(len("parameter"), *(len(fit.name) for fit in fits))
    lines = [
        f"{'parameter':<{width}}  length scale  encoding    reading",
        f"{'-' * width}  ------------  ----------  -------",
    ]
    for fit in fits:
        dist = space[fit.name]
        if fit.name == fidelity_param:
            encoding = "fidelity z"
        elif isinstance(dist, CategoricalDistribution):
            encoding = "one-hot"
        elif isinstance(dist, (FloatDistribution, IntDistribution)) and dist.log:
            encoding = "log"
        else:
            encoding = "linear"
        lines.append(f"{fit.name:<{width}}  {fit.lengthscale:12.4g}  {encoding:<10}  {fit.reading}")
    n_undetermined = sum(fit.at_bound is not None for fit in fits)
    if n_undetermined:
        lines.append(
            f"{n_undetermined} of {len(fits)} length scales sit at a bound of the fit range "
            f"[{LENGTHSCALE_BOUNDS[0]:g}, {LENGTHSCALE_BOUNDS[1]:g}]: the trials so far do not "
            f"determine them; only the others read as sensitivities (short = sensitive)."
        )
    return "\n".join(lines)
