"""No two workers evaluate the same point: compare with the proposals settled before yours.

Two workers that fit the same GP at the same moment propose the same point, each before the
other's proposal is visible. The rule that prevents it (used by ``FidelityGPSampler``): a trial
marks itself as sampling (:func:`mark_sampling`) before it fits; after the acquisition
optimisation it compares its proposal with the settled proposals of the other RUNNING trials
(saved, or the trial has set a parameter) and, if one lies within ``tol`` (max-norm in the unit
cube of (x, z)), conditions on it and proposes again. Before comparing it waits, at most
``timeout`` seconds, for the lower-numbered trials that are sampling at that moment to settle.
Higher numbers are never waited for (they wait for this one and then see its proposal), so
nobody waits in a cycle, and of two equal proposals computed at the same time the
higher-numbered one moves. A trial that was asked but has not started sampling (ask-and-tell,
a startup trial) is not waited for.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import optuna
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo import _optuna_private
from optuna_cmfbo.search_space import SearchSpace

__all__ = ["SAMPLING_KEY", "close_proposals", "mark_sampling", "settled_proposals"]


#: System attribute: the trial's sampler has started computing a proposal.
SAMPLING_KEY = "cmfbo:sampling"


def mark_sampling(study: optuna.Study, trial: FrozenTrial) -> None:
    """Tell other workers that ``trial`` is computing a proposal (see the module docstring)."""
    _optuna_private.set_trial_system_attr(study, trial, SAMPLING_KEY, True)


def settled_proposals(
    study: optuna.Study,
    trial: FrozenTrial,
    load: Callable[[FrozenTrial], dict[str, Any]],
    is_saved: Callable[[FrozenTrial], bool],
    *,
    timeout: float,
    poll: float = 0.05,
) -> tuple[list[dict[str, Any]], float]:
    """The known parameters of the other RUNNING trials whose proposal is settled.

    Waits first (at most ``timeout`` s) for the lower-numbered trials still sampling.
    ``load`` reads a trial's parameters (saved proposal and set parameters), ``is_saved``
    whether it has saved a proposal. Returns them and the seconds spent waiting.
    """

    def settled(t: FrozenTrial) -> bool:
        return bool(t.params) or "fixed_params" in t.system_attrs or is_saved(t)

    start = time.monotonic()
    while True:
        running = _optuna_private.uncached_trials(study, states=(TrialState.RUNNING,))
        others = [t for t in running if t.number != trial.number]
        busy = [
            t
            for t in others
            if t.number < trial.number and SAMPLING_KEY in t.system_attrs and not settled(t)
        ]
        waited = time.monotonic() - start
        if not busy or waited >= timeout:
            return [load(t) for t in others if settled(t)], waited
        time.sleep(poll)


def close_proposals(
    space: SearchSpace,
    names: Sequence[str],
    params: dict[str, Any],
    others: Sequence[dict[str, Any]],
    tol: float,
) -> list[dict[str, Any]]:
    """Those of ``others`` (complete parameter sets) within ``tol`` of ``params``."""
    complete = [o for o in others if all(n in o for n in names)]
    if not complete:
        return []
    X, z = space.encode([params, *complete])
    points = X if z is None else np.column_stack([X, z])
    distance = (
        np.max(np.abs(points[1:] - points[0]), axis=1)
        if points.shape[1]
        else np.zeros(len(complete))
    )
    return [o for o, d in zip(complete, distance, strict=True) if d <= tol]
