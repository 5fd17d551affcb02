"""Per-trial files for optuna-dashboard: learning curve and gait pictures, via optuna.artifacts.

After a trial of an RL objective has trained, :func:`upload_trial_artifacts` writes and uploads
to the study's artifact store (``optuna.artifacts.upload_artifact``; optuna-dashboard lists them
on the trial with ``--artifact-dir``, images and GIFs previewed, CSV as a table):

* ``learning_curve.csv``: one row per PPO iteration (samples, returns, fail rate, losses,
  timings; :func:`objectives.reporting.curves.write_curve_csv`);
* ``learning_curve.png``: the training-time reward per step against samples, the quantity the
  trial reports as its intermediate values (the dashboard's "Intermediate Values" chart). It is
  measured during training, at the training curriculum's assistance level, so it sits on another
  scale than the trial's value f(x, z) (an evaluation with the deterministic policy): the title
  says so;
* ``gait.png``: a strip of ``strip_frames`` frames of one deterministic rollout of the trained
  policy (:func:`objectives.reporting.render.render_checkpoint` with a bounded frame count);
* ``gait.gif``: an animated rollout, only for a trial that is the best so far at full difficulty
  (``gif="best"``, the default), at most ``gif_frames`` frames, so its cost stays bounded.

The checkpoint itself is uploaded by the checkpoint hand-off (``objectives.tasks``); this module
only adds the pictures. Every step that fails is logged and skipped: an artifact never fails a
trial.
"""

from __future__ import annotations

import logging
import math
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import optuna
from optuna.trial import TrialState

from optuna_cmfbo import attributes

# An optuna.artifacts store (FileSystemArtifactStore, Boto3ArtifactStore, ...): Optuna keeps the
# protocol class private, so it is typed as Any here.
ArtifactStore = Any

__all__ = ["ARTIFACT_NAMES", "is_best_at_full_difficulty", "upload_trial_artifacts"]

_logger = logging.getLogger(__name__)

#: File names of the artifacts, as the dashboard lists them.
ARTIFACT_NAMES = {
    "curve_csv": "learning_curve.csv",
    "curve_png": "learning_curve.png",
    "strip": "gait.png",
    "gif": "gait.gif",
}
_MIMETYPES = {".csv": "text/csv", ".png": "image/png", ".gif": "image/gif"}


def is_best_at_full_difficulty(trial: optuna.Trial, value: float, z: float) -> bool:
    """Whether ``value`` at ``z`` beats every COMPLETE trial at z = 1 so far (maximisation)."""
    if z < 1.0 - 1e-9:
        return False
    study = trial.study
    for other in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        if other.number == trial.number or other.value is None:
            continue
        other_z = other.user_attrs.get(attributes.Z, other.params.get("z"))
        if isinstance(other_z, (int, float)) and other_z >= 1.0 - 1e-9 and other.value >= value:
            return False
    return True


def _upload(trial: optuna.Trial, store: ArtifactStore, path: Path) -> str:
    from optuna.artifacts import upload_artifact

    return upload_artifact(
        artifact_store=store,
        file_path=str(path),
        study_or_trial=trial,
        mimetype=_MIMETYPES.get(path.suffix),
    )


def _curve_png(history: Sequence[Any], path: Path, trial: optuna.Trial) -> Path:
    from objectives.reporting.curves import plot_curves

    return plot_curves(
        {f"trial {trial.number}": history},
        path,
        y="mean_step_reward",
        title=(
            f"trial {trial.number}: reward per step while training\n"
            "(at the training curriculum's help; not on the scale of the trial's value)"
        ),
    )


def upload_trial_artifacts(
    trial: optuna.Trial,
    store: ArtifactStore,
    *,
    history: Sequence[Any],
    checkpoint: str | Path | None,
    value: float,
    z: float,
    gif: Literal["best", "always", "never"] = "best",
    strip_frames: int = 8,
    gif_frames: int = 48,
) -> dict[str, str]:
    """Write and upload the learning curve and gait pictures of ``trial``; name -> artifact id.

    ``history`` is the trial's per-iteration records, ``checkpoint`` its trained policy (no gait
    pictures without it), ``value`` and ``z`` its result and normalised difficulty (for the
    ``gif="best"`` rule). Failures are logged as warnings and leave the artifact out.

    Raises:
        ValueError: for ``strip_frames`` or ``gif_frames`` < 1 or an unknown ``gif``.
    """
    if strip_frames < 1:
        raise ValueError(f"strip_frames must be >= 1, got strip_frames={strip_frames!r}")
    if gif_frames < 1:
        raise ValueError(f"gif_frames must be >= 1, got gif_frames={gif_frames!r}")
    if gif not in ("best", "always", "never"):
        raise ValueError(f"gif must be 'best', 'always' or 'never', got gif={gif!r}")
    from objectives.reporting.curves import write_curve_csv
    from objectives.reporting.render import render_checkpoint

    want_gif = gif == "always" or (
        gif == "best" and math.isfinite(value) and is_best_at_full_difficulty(trial, value, z)
    )
    steps: list[tuple[str, Any]] = []
    if history:
        steps.append(("curve_csv", lambda p: write_curve_csv(history, p)))
        steps.append(("curve_png", lambda p: _curve_png(history, p, trial)))
    if checkpoint is not None and Path(checkpoint).is_file():
        steps.append(
            ("strip", lambda p: render_checkpoint(checkpoint, p, max_frames=strip_frames)[0])
        )
        if want_gif:
            steps.append(
                ("gif", lambda p: render_checkpoint(checkpoint, p, max_frames=gif_frames)[0])
            )
    ids: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix=f"cmfbo-trial-{trial.number}-") as tmp:
        for key, write in steps:
            start = time.perf_counter()
            try:
                path = write(Path(tmp) / ARTIFACT_NAMES[key])
                ids[key] = _upload(trial, store, Path(path))
            except Exception as exc:  # a picture must never fail the trial
                _logger.warning(
                    "trial %d: could not write the artifact %s: %r",
                    trial.number,
                    ARTIFACT_NAMES[key],
                    exc,
                )
                continue
            _logger.debug(
                "trial %d: %s in %.2f s",
                trial.number,
                ARTIFACT_NAMES[key],
                time.perf_counter() - start,
            )
    return ids
