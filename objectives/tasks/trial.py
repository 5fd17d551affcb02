"""One Optuna trial of an RL objective: seed, warm start, checkpoint and the attribute hand-off.

:func:`run_trial` is what both objectives' ``objective(trial)`` call after their ``suggest``
calls; it writes the user attributes of docs/attributes.md and :data:`STOP_REASON`.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import optuna

from objectives.tasks import artifacts
from objectives.tasks.checkpoints import (
    checkpoint_path,
    is_temporary_copy,
    metadata_path,
    record_checkpoint,
    record_warm_start,
    warm_start_source,
)
from objectives.tasks.training import TrainResult
from optuna_cmfbo import attributes

if TYPE_CHECKING:
    from objectives.tasks.artifacts import ArtifactStore

__all__ = ["STOP_REASON", "run_trial"]

_logger = logging.getLogger(__name__)

#: User attribute: why training ended ("threshold", "patience", "max_samples", "stopped").
STOP_REASON = "stop_reason"


def run_trial(
    trial: optuna.Trial,
    train: Callable[..., TrainResult],
    *,
    fidelity_mode: str,
    checkpoint_dir: str | os.PathLike[str] | None,
    seed: int,
    prune: bool = False,
    progress: Callable[[optuna.Trial, Any | None], None] | None = None,
    artifact_store: ArtifactStore | None = None,
) -> float:
    """Run one trial's training with the attribute hand-off of docs/attributes.md.

    Call it after ``trial.suggest_*`` (the sampler's warm-start choice is known then).
    ``train(seed=, checkpoint=, warm_start=, callback=)`` trains, saves to ``checkpoint`` and
    evaluates. This function writes ``fidelity_mode``, ``cost`` (also when training raises:
    the samples spent so far), ``checkpoint``, ``warm_started_from`` and ``stop_reason``, and
    reports the normalised return of every iteration (``trial.report(value, step)`` with the
    step in training samples, comparable between trials; optuna-dashboard plots them). With
    ``prune=True`` it also asks the study's pruner after each iteration and raises
    ``optuna.TrialPruned`` (after saving) when told to; it is off by default because Optuna's
    default ``MedianPruner`` compares trials across fidelities (use
    ``optuna_cmfbo.FidelityAwarePruner``). Trial ``n`` trains with seed
    ``seed * 1_000_000 + 1000 * n``. ``progress(trial, stats)``, if given, is called with
    ``stats=None`` when training starts and with each iteration's ``IterationStats`` (what a
    command line shows while the trial runs). With ``artifact_store`` (an ``optuna.artifacts``
    store) the warm-start source is fetched from it, the new checkpoint is uploaded to it
    (docs/cluster.md; an upload that fails is logged, and the trial keeps its value and its local
    copy), and so are the trial's learning curve and gait pictures
    (:func:`objectives.reporting.trial_artifacts.upload_trial_artifacts`).
    """
    trial.set_user_attr(attributes.FIDELITY_MODE, fidelity_mode)
    source = warm_start_source(trial, artifact_store, checkpoint_dir)
    path = checkpoint_path(trial, checkpoint_dir, warn=artifact_store is None)
    samples = 0

    def report(stats: Any) -> bool:
        nonlocal samples
        samples = int(stats.samples)
        # NOTE: the step is the trial's training samples so far, not its iteration count, so
        # that a step means the same amount of training in every trial (a pruner compares
        # trials at the same step; issue 7).
        trial.report(float(stats.mean_step_reward), samples)
        if progress is not None:
            progress(trial, stats)
        return prune and bool(trial.should_prune())

    if progress is not None:
        progress(trial, None)
    try:
        result = train(
            seed=seed * 1_000_000 + 1000 * trial.number,
            checkpoint=path,
            warm_start=None if source is None else source.checkpoint,
            callback=report,
        )
    except BaseException:
        trial.set_user_attr(attributes.COST, float(samples))  # a failed run spent samples too
        raise
    trial.set_user_attr(attributes.COST, float(result.cost))
    if result.checkpoint is not None:
        record_checkpoint(trial, result.checkpoint)
        if artifact_store is not None:
            _upload(trial, artifact_store, Path(result.checkpoint))
    if source is not None and result.warm_started:
        record_warm_start(trial, source)
    trial.set_user_attr(STOP_REASON, result.stop_reason)
    if artifact_store is not None:
        from objectives.reporting.trial_artifacts import upload_trial_artifacts

        upload_trial_artifacts(
            trial,
            artifact_store,
            history=result.history,
            checkpoint=result.checkpoint,
            value=result.value,
            z=float(trial.params.get("z", 1.0)),
        )
    _logger.info(
        "trial %d: value %.4f after %d samples (%s)%s",
        trial.number,
        result.value,
        result.train_samples,
        result.stop_reason,
        "" if source is None else f", warm-started from trial {source.trial_number}",
    )
    if result.stop_reason == "stopped":
        raise optuna.TrialPruned(f"pruned after {result.train_samples} samples")
    return result.value


def _upload(trial: optuna.Trial, store: ArtifactStore, checkpoint: Path) -> None:
    """Upload; a copy in the per-process temporary folder is then removed (the store has it),
    and ``checkpoint`` becomes ``artifact:<id>``."""
    try:
        artifact_id = artifacts.upload_checkpoint(
            trial, store, checkpoint, metadata_path(checkpoint)
        )
    except Exception as exc:  # a store that cannot be reached must not lose the trial's value
        _logger.warning(
            "trial %d: could not upload its checkpoint to the artifact store (%s); other "
            "machines cannot warm-start from it",
            trial.number,
            exc,
        )
        return
    if is_temporary_copy(checkpoint):
        checkpoint.unlink(missing_ok=True)
        metadata_path(checkpoint).unlink(missing_ok=True)
        trial.set_user_attr(attributes.CHECKPOINT, f"{artifacts.ARTIFACT_PREFIX}{artifact_id}")
