"""No two workers evaluate the same point: each proposal is checked and saved in turn.

Two workers that fit the same GP at the same moment propose the same point, each before the
other's proposal is visible. The rule that prevents it (used by ``FidelityGPSampler``): after the
acquisition optimisation a trial takes its :func:`turn` and, while it holds it, compares its
proposal with the :func:`known_proposals` of the other trials (RUNNING trials that saved a
proposal or set a parameter, WAITING trials with parameters (enqueued, or a retry of a failed
trial), failed trials (whose retry may be about to be added), and every COMPLETE or PRUNED
trial, including those that finished after its GP was fitted); if one lies within ``tol``
(max-norm in the unit cube of (x, z), :func:`close_proposals`) it conditions on it and proposes
again; then it saves its final proposal and gives the turn up. Turns are mutually exclusive, so
of two workers the second to hold it sees the first one's saved proposal.

The turn is Lamport's bakery algorithm on the trials' system attributes (registers that one
worker writes and all read; no storage offers an atomic test-and-set): a trial writes "choosing"
(``-1``) to its ``cmfbo:ticket``, reads the tickets of the other RUNNING trials, writes one more
than the largest, and waits until no other RUNNING trial is choosing or holds a smaller
``(ticket, trial number)``; giving the turn up writes ``0``. A worker that died holding a turn
stops blocking once its trial is no longer RUNNING (Optuna's heartbeat), and nobody waits more
than ``timeout`` seconds in any case (then the check goes ahead without exclusion).
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Collection, Iterator, Sequence
from typing import Any

import numpy as np
import optuna
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo import _optuna_private
from optuna_cmfbo.search_space import SearchSpace

__all__ = ["TICKET_KEY", "close_proposals", "known_proposals", "turn"]

_logger = logging.getLogger(__name__)

#: System attribute: the trial's bakery ticket (-1 choosing, k > 0 waiting or holding, 0 done).
TICKET_KEY = "cmfbo:ticket"
_CHOOSING = -1


def _ticket(trial: FrozenTrial) -> int:
    value = trial.system_attrs.get(TICKET_KEY, 0)
    return int(value) if isinstance(value, (int, float)) else 0


@contextlib.contextmanager
def turn(
    study: optuna.Study, trial: FrozenTrial, *, timeout: float, poll: float = 0.05
) -> Iterator[float]:
    """Hold the study's proposal turn (see the module docstring); yields the seconds waited."""

    def others() -> list[FrozenTrial]:
        running = _optuna_private.uncached_trials(study, states=(TrialState.RUNNING,))
        return [t for t in running if t.number != trial.number]

    _optuna_private.set_trial_system_attr(study, trial, TICKET_KEY, _CHOOSING)
    ticket = 1 + max((k for t in others() if (k := _ticket(t)) > 0), default=0)
    _optuna_private.set_trial_system_attr(study, trial, TICKET_KEY, ticket)
    mine = (ticket, trial.number)
    start = time.monotonic()
    try:
        while True:
            tickets = {t.number: _ticket(t) for t in others()}
            blocking = [
                n for n, k in tickets.items() if k == _CHOOSING or (k > 0 and (k, n) < mine)
            ]
            waited = time.monotonic() - start
            if not blocking:
                break
            if waited >= timeout:
                _logger.warning(
                    "trial %d: trials %s kept the proposal turn for %.0f s; checking the "
                    "proposal without waiting for them",
                    trial.number,
                    blocking,
                    waited,
                )
                break
            time.sleep(poll)
        yield waited
    finally:
        _optuna_private.set_trial_system_attr(study, trial, TICKET_KEY, 0)


def known_proposals(
    study: optuna.Study,
    trial: FrozenTrial,
    load: Callable[[FrozenTrial], dict[str, Any]],
    is_saved: Callable[[FrozenTrial], bool],
    *,
    exclude: Collection[int] = (),
    failed: bool = False,
) -> list[dict[str, Any]]:
    """The parameters of the other trials that are, will be or were evaluated.

    Read from the storage now: RUNNING trials that saved a proposal (``is_saved``), set a
    parameter or were enqueued with fixed parameters; WAITING trials with fixed parameters
    (``enqueue_trial``), parameters (a retry: ``RetryFailedTrialCallback`` adds one with the
    failed trial's parameters) or a saved proposal; COMPLETE and PRUNED trials. FAIL trials
    only with ``failed`` (a failed point is not being evaluated, but a retry of it may be about
    to be added: a proposal should not repeat it). ``load`` reads a trial's parameters (saved
    proposal, fixed and set parameters); trials whose number is in ``exclude`` (e.g. the GP's
    observations) are skipped.

    NOTE: before WAITING trials with parameters counted, a worker proposed the parameters of a
    killed trial whose retry was waiting to be picked up, and evaluated them as a new trial
    (tests/test_cli_optimize_postgres.py, a CI run and 1 of 2 runs under load, docs/cluster.md).
    """
    found = []
    for t in _optuna_private.uncached_trials(study):
        if t.number == trial.number or t.number in exclude:
            continue
        fixed = "fixed_params" in t.system_attrs
        if t.state in (TrialState.RUNNING, TrialState.WAITING):
            known = bool(t.params) or fixed or is_saved(t)
        elif t.state == TrialState.FAIL:
            known = failed and (bool(t.params) or is_saved(t))
        else:
            known = t.state in (TrialState.COMPLETE, TrialState.PRUNED)
        if known:
            found.append(load(t))
    return found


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
