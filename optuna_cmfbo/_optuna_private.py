"""Every use of Optuna's private API, in one place, each with the reason no public API serves.

The supported range is ``optuna>=4.5,<6`` (pyproject.toml); CI runs the test suite at its lowest
and newest versions (``.ci/run``), which is what guards these calls. Everywhere else the
package uses Optuna's public API only; tests/test_architecture.py checks that no other module of
``optuna_cmfbo``, ``objectives`` or ``cmfbo_cli`` touches these private names.

Optuna's own samplers (TPE, GP, CMA-ES) make the same calls: a sampler receives the trial being
sampled as a ``FrozenTrial`` and the ``Study``, and the public ``Trial`` API is not available to it.
"""

from __future__ import annotations

from collections.abc import Container
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import optuna
    from optuna.distributions import BaseDistribution
    from optuna.trial import FrozenTrial, TrialState

__all__ = [
    "cached_trials",
    "contains",
    "journal_path",
    "live_trial",
    "set_trial_system_attr",
    "set_trial_user_attr",
    "stale_trial_ids",
    "storage_url",
    "uncached_trials",
]


def cached_trials(
    study: optuna.Study, states: Container[TrialState] | None = None
) -> list[FrozenTrial]:
    """The study's trials (not copied: do not mutate) from the per-trial cache.

    ``Study.get_trials`` reads the storage on every call; ``Study._get_trials(use_cache=True)``
    reads it once per trial of an optimize loop, which matters because a sampler asks for the
    trials at every ``suggest`` call. Optuna's samplers use it for the same reason.
    """
    return study._get_trials(deepcopy=False, states=states, use_cache=True)


def uncached_trials(
    study: optuna.Study, states: Container[TrialState] | None = None
) -> list[FrozenTrial]:
    """The study's trials read from the storage now (not copied: do not mutate).

    ``Study.get_trials(deepcopy=False)`` may serve a trial from the per-trial cache of an
    optimize loop; the duplicate check of ``optuna_cmfbo._proposals`` needs what other workers
    have written since (their proposals, their parameters).
    """
    return study._get_trials(deepcopy=False, states=states, use_cache=False)


def contains(distribution: BaseDistribution, value: Any) -> bool:
    """Whether external ``value`` lies in ``distribution`` (range, step grid or choices).

    ``BaseDistribution._contains`` is the only containment test Optuna has; writing our own per
    distribution type would duplicate its step and log rules (and drift from them).
    """
    return bool(distribution._contains(distribution.to_internal_repr(value)))


def set_trial_user_attr(study: optuna.Study, trial: FrozenTrial, key: str, value: Any) -> None:
    """Write a user attribute of ``trial`` from inside a sampler.

    A sampler holds a ``FrozenTrial``, which has no setter; only the storage, through the
    trial's id, can write to the running trial.
    """
    study._storage.set_trial_user_attr(trial._trial_id, key, value)


def set_trial_system_attr(study: optuna.Study, trial: FrozenTrial, key: str, value: Any) -> None:
    """Write a system attribute of ``trial`` from inside a sampler (as ``set_trial_user_attr``)."""
    study._storage.set_trial_system_attr(trial._trial_id, key, value)


def fail_trial(study: optuna.Study, trial: FrozenTrial) -> None:
    """Mark ``trial`` (RUNNING or WAITING) FAIL without the sampler's ``after_trial``.

    ``study.tell(number, state=FAIL)`` is public but takes RUNNING trials only and calls the
    study's sampler back for a trial this process never sampled; the storage, through the
    trial's id, does neither.
    """
    from optuna.trial import TrialState

    study._storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)


def live_trial(study: optuna.Study, trial: FrozenTrial) -> optuna.Trial:
    """A ``Trial`` handle on ``trial`` (finished or not), for APIs that take one.

    optuna-dashboard's ``save_note``/``get_note`` take an ``optuna.Trial``; building one from a
    ``FrozenTrial`` needs the trial's storage id, which only the private ``_trial_id`` holds.
    """
    import optuna

    return optuna.Trial(study, trial._trial_id)


def _storage(study: optuna.Study) -> Any:
    # A Study keeps its storage in a private attribute; no public accessor exists.
    return getattr(study, "_storage", None)


def storage_url(study: optuna.Study) -> str | None:
    """The URL of the study's RDB storage, or None (in-memory, journal, unknown).

    ``RDBStorage.url`` is public but the study's storage is not (``Study._storage``), and an
    RDB storage sits behind Optuna's ``_CachedStorage`` wrapper (``_backend``).
    """
    storage = _storage(study)
    backend = getattr(storage, "_backend", storage)
    url = getattr(backend, "url", None)
    return url if isinstance(url, str) else None


def journal_path(study: optuna.Study) -> str | None:
    """The log file of the study's ``JournalStorage(JournalFileBackend(path))``, or None.

    Neither the storage's backend nor the backend's path is public (``_backend``,
    ``_file_path``).
    """
    obj = _storage(study)
    for _ in range(3):
        path = getattr(obj, "_file_path", None)
        if isinstance(path, str):
            return path
        obj = getattr(obj, "_backend", None)
    return None


def stale_trial_ids(storage: Any, study_id: int) -> list[int]:
    """The RUNNING trials of ``study_id`` whose heartbeat is older than the grace period,
    as ``RDBStorage`` finds them (``optuna.storages.fail_stale_trials`` fails these).

    NOTE: ``RDBStorage._get_stale_trial_ids`` is the only way to ask; ``RetryingRDBStorage``
    overrides it to hold the check back right after a database outage
    (optuna_cmfbo/storage.py) and calls the original through here.
    """
    from optuna.storages import RDBStorage

    ids: list[int] = RDBStorage._get_stale_trial_ids(storage, study_id)
    return ids
