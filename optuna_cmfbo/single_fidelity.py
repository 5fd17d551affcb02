"""Run any single-fidelity Optuna sampler on a multi-fidelity objective, at z_max.

The paper compares CMFBO with samplers that know nothing of fidelities (GP-UCB; here also
Optuna's own ``GPSampler`` and ``TPESampler``, what a user has already). Such a sampler must
evaluate the original task only. :class:`FixedFidelitySampler` wraps it: the fidelity parameter
the objective suggests is always answered with its ``high`` (z_max, the original task), and is
removed from the relative search space the wrapped sampler sees, so the wrapped sampler models
the other parameters exactly as it would on a single-fidelity objective. The objective stays
the same for every sampler of a comparison, and every trial keeps its ``z`` parameter (at its
upper bound), which :func:`optuna_cmfbo.analysis.best_trial` counts as full fidelity.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import optuna
from optuna.distributions import BaseDistribution, FloatDistribution, IntDistribution
from optuna.samplers import BaseSampler
from optuna.trial import FrozenTrial, TrialState

__all__ = ["FixedFidelitySampler"]


class FixedFidelitySampler(BaseSampler):
    """``sampler`` with the fidelity parameter fixed at its upper bound (z_max).

    Args:
        sampler: the single-fidelity sampler to wrap (e.g. ``optuna.samplers.GPSampler()``).
        fidelity_param: name of the fidelity parameter the objective suggests.

    The fidelity distribution must be a float or int range; its ``high`` is returned whatever
    the range (a log or stepped range included: ``high`` is always a member).
    """

    def __init__(self, sampler: BaseSampler, *, fidelity_param: str = "z") -> None:
        if not isinstance(sampler, BaseSampler):
            raise ValueError(f"sampler must be an Optuna BaseSampler, got sampler={sampler!r}")
        if not isinstance(fidelity_param, str) or not fidelity_param:
            raise ValueError(
                f"fidelity_param must be a non-empty string, got fidelity_param={fidelity_param!r}"
            )
        self._sampler = sampler
        self._fidelity_param = fidelity_param

    @property
    def sampler(self) -> BaseSampler:
        """The wrapped sampler."""
        return self._sampler

    @property
    def fidelity_param(self) -> str:
        """Name of the fixed fidelity parameter."""
        return self._fidelity_param

    def infer_relative_search_space(
        self, study: optuna.Study, trial: FrozenTrial
    ) -> dict[str, BaseDistribution]:
        """The wrapped sampler's relative search space without the fidelity parameter."""
        space = self._sampler.infer_relative_search_space(study, trial)
        return {k: v for k, v in space.items() if k != self._fidelity_param}

    def sample_relative(
        self, study: optuna.Study, trial: FrozenTrial, search_space: dict[str, BaseDistribution]
    ) -> dict[str, Any]:
        """The wrapped sampler's relative sample, over the space without the fidelity."""
        space = {k: v for k, v in search_space.items() if k != self._fidelity_param}
        return self._sampler.sample_relative(study, trial, space)

    def sample_independent(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        param_name: str,
        param_distribution: BaseDistribution,
    ) -> Any:
        """The fidelity parameter's upper bound; any other parameter from the wrapped sampler.

        Raises:
            ValueError: if the fidelity distribution is not a float or int range.
        """
        if param_name != self._fidelity_param:
            return self._sampler.sample_independent(study, trial, param_name, param_distribution)
        if not isinstance(param_distribution, (FloatDistribution, IntDistribution)):
            raise ValueError(
                f"the fidelity parameter {param_name!r} must be a float or int range, got "
                f"{param_distribution!r}"
            )
        return param_distribution.high

    def before_trial(self, study: optuna.Study, trial: FrozenTrial) -> None:
        """Forwarded to the wrapped sampler."""
        self._sampler.before_trial(study, trial)

    def after_trial(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        state: TrialState,
        values: Sequence[float] | None,
    ) -> None:
        """Forwarded to the wrapped sampler."""
        self._sampler.after_trial(study, trial, state, values)

    def reseed_rng(self) -> None:
        """Reseed the wrapped sampler."""
        self._sampler.reseed_rng()
