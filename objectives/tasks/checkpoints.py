"""Where a trial's policy checkpoint goes, and the warm-start hand-off with the sampler.

Layout: one folder per study next to the storage,

* ``sqlite:///path/cmfbo.db``           -> ``path/cmfbo_checkpoints/<study>/trial_<n>.pt``
* a journal file ``path/log.jsonl``     -> ``path/log_checkpoints/<study>/trial_<n>.pt``
* an explicit ``checkpoint_dir``        -> ``checkpoint_dir/<study>/trial_<n>.pt``
* any other storage (in-memory, a database server) -> a per-process temporary folder (with a
  warning when the study has no artifact store either).

This folder is the training worker's local copy: the ``checkpoint`` user attribute is its
absolute path, which ``cmfbo render`` and ``PPOTrainer.load`` open directly on that machine.
With an artifact store (:mod:`objectives.tasks.artifacts`, the default next to a SQLite file),
:func:`run_trial` also uploads the checkpoint and its metadata there, and a warm start on any
machine downloads the source trial's checkpoint into ``<folder>/<study>/warm_starts/``.

Warm starts (policy transfer, paper 3.4): the sampler writes ``warm_start_trial`` and
``warm_start_checkpoint`` while the objective runs its first ``suggest`` call
(docs/attributes.md). :func:`warm_start_source` reads them after ``suggest_float("z", ...)``
(and fetches the source's checkpoint from the artifact store); the objective loads the file and
calls :func:`record_warm_start`, which writes ``warm_started_from``. A named checkpoint that is
missing (no file, not in the store) or corrupt (its SHA-256 differs from the one recorded at
upload) is skipped with a warning and the trial trains from scratch (and records no
``warm_started_from``). Studies written before the artifact store (a ``checkpoint`` path and no
``checkpoint_artifact``) warm-start from the path as before.
"""

from __future__ import annotations

import json
import logging
import os
import re
import tempfile
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import optuna

from objectives.tasks import artifacts
from optuna_cmfbo import attributes
from optuna_cmfbo.storage import sqlite_path, storage_file

if TYPE_CHECKING:
    from objectives.tasks.artifacts import ArtifactStore

__all__ = [
    "WarmStartSource",
    "checkpoint_path",
    "is_temporary_copy",
    "metadata_path",
    "read_curriculum_state",
    "read_metadata",
    "read_ppo_config",
    "record_checkpoint",
    "record_warm_start",
    "storage_checkpoint_root",
    "warm_start_source",
    "write_metadata",
]

_logger = logging.getLogger(__name__)
_temp_root: Path | None = None


@dataclass(frozen=True)
class WarmStartSource:
    """The finished trial the sampler named as a warm-start source, and its checkpoint."""

    trial_number: int
    checkpoint: Path


def storage_checkpoint_root(storage_url: str) -> Path | None:
    """``<db folder>/<db stem>_checkpoints`` for a SQLite URL; ``None`` for other URLs."""
    db = sqlite_path(storage_url)
    return None if db is None else db.parent / f"{db.stem}_checkpoints"


def _default_root(study: optuna.Study, *, warn: bool = True) -> Path:
    global _temp_root
    path = storage_file(study)  # the SQLite database or the journal log
    if path is not None:
        return path.parent / f"{path.stem}_checkpoints"
    if _temp_root is None:
        _temp_root = Path(tempfile.mkdtemp(prefix="cmfbo-checkpoints-"))
        if warn:
            warnings.warn(
                f"the study's storage has no file next to which to keep checkpoints; writing them "
                f"to the temporary folder {_temp_root} (pass checkpoint_dir to keep them)",
                stacklevel=3,
            )
    return _temp_root


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name) or "study"


def checkpoint_path(
    trial: optuna.Trial,
    checkpoint_dir: str | os.PathLike[str] | None = None,
    *,
    warn: bool = True,
) -> Path:
    """Absolute path where ``trial`` saves its checkpoint; the parent folder is created.

    ``warn=False``: no warning when the checkpoint goes to a temporary folder (the caller
    uploads it to an artifact store).
    """
    root = Path(checkpoint_dir).resolve() if checkpoint_dir is not None else None
    if root is None:
        root = _default_root(trial.study, warn=warn)
    folder = root / _safe_name(trial.study.study_name)
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"trial_{trial.number}.pt"


def record_checkpoint(trial: optuna.Trial, path: str | os.PathLike[str]) -> None:
    """Write the ``checkpoint`` user attribute (the sampler's warm-start candidates)."""
    trial.set_user_attr(attributes.CHECKPOINT, str(Path(path).resolve()))


def warm_start_source(
    trial: optuna.Trial,
    artifact_store: ArtifactStore | None = None,
    checkpoint_dir: str | os.PathLike[str] | None = None,
) -> WarmStartSource | None:
    """The warm-start source the sampler named for ``trial``, if any and if its file is sound.

    Call it after ``trial.suggest_float("z", ...)``: the sampler writes the attributes then.
    With ``artifact_store``, a source that uploaded its checkpoint is used from its local path
    when that file has the recorded SHA-256 (same machine), and otherwise downloaded into
    ``<checkpoint folder>/<study>/warm_starts/trial_<n>.pt``. A source without an artifact (an
    old study, or no store) is used from its path. Missing or corrupt: a warning, ``None``.
    """
    attrs = trial.user_attrs
    number = attrs.get(attributes.WARM_START_TRIAL)
    path = attrs.get(attributes.WARM_START_CHECKPOINT)
    if number is None or (path is None and artifact_store is None):
        return None
    number = int(number)
    source_attrs = _user_attrs_of(trial.study, number)
    expected = source_attrs.get(artifacts.CHECKPOINT_SHA256)
    local = Path(path) if isinstance(path, str) and Path(path).is_file() else None
    if local is not None and (
        not isinstance(expected, str) or artifacts.sha256_of(local) == expected
    ):
        _logger.debug("trial %d warm-starts from trial %d (%s)", trial.number, number, path)
        return WarmStartSource(trial_number=number, checkpoint=local)
    if artifact_store is not None and artifacts.CHECKPOINT_ARTIFACT in source_attrs:
        folder = checkpoint_path(trial, checkpoint_dir, warn=False).parent / "warm_starts"
        fetched = artifacts.fetch_checkpoint(
            source_attrs, artifact_store, folder / f"trial_{number}.pt", source_number=number
        )
        if fetched is not None:
            _logger.debug("trial %d warm-starts from trial %d (artifact)", trial.number, number)
            return WarmStartSource(trial_number=number, checkpoint=fetched)
        warnings.warn(
            f"warm-start checkpoint of trial {number} is missing from the artifact store or "
            "corrupt; training from scratch",
            stacklevel=2,
        )
        return None
    if isinstance(path, str) and Path(path).is_file():
        warnings.warn(
            f"warm-start checkpoint {path!r} of trial {number} is corrupt (its SHA-256 differs "
            "from the one recorded); training from scratch",
            stacklevel=2,
        )
    else:
        warnings.warn(
            f"warm-start checkpoint {path!r} of trial {number} not found; training from scratch",
            stacklevel=2,
        )
    return None


def _user_attrs_of(study: optuna.Study, number: int) -> dict[str, Any]:
    for other in study.get_trials(deepcopy=False):
        if other.number == number:
            return dict(other.user_attrs)
    return {}


def record_warm_start(trial: optuna.Trial, source: WarmStartSource) -> None:
    """Write ``warm_started_from``: the trial whose checkpoint was actually loaded."""
    trial.set_user_attr(attributes.WARM_STARTED_FROM, source.trial_number)


def metadata_path(checkpoint: str | os.PathLike[str]) -> Path:
    """The JSON file beside a checkpoint that says how to rebuild its environment."""
    return Path(checkpoint).with_suffix(".json")


def write_metadata(checkpoint: str | os.PathLike[str], metadata: Mapping[str, Any]) -> Path:
    """Write ``metadata`` (JSON-serialisable) beside ``checkpoint``; returns its path.

    The objectives record which objective, skill or morphology, difficulty z and preset the
    checkpoint was trained for, so ``cmfbo render CHECKPOINT`` can rebuild the environment.
    """
    path = metadata_path(checkpoint)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(dict(metadata), indent=2, sort_keys=True) + "\n")
    return path


def read_metadata(checkpoint: str | os.PathLike[str]) -> dict[str, Any]:
    """The metadata written by :func:`write_metadata`; ``ValueError`` when there is none."""
    path = metadata_path(checkpoint)
    if not path.is_file():
        raise ValueError(
            f"no metadata file {str(path)!r} beside checkpoint={str(checkpoint)!r}: it was not "
            "written by a cmfbo objective or command"
        )
    data = json.loads(path.read_text())
    if not isinstance(data, dict):
        raise ValueError(f"metadata file {str(path)!r} must hold a JSON object")
    return data


def read_curriculum_state(checkpoint: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The curriculum state saved in a ``PPOTrainer`` checkpoint (None if it has none)."""
    import torch

    ckpt = torch.load(os.fspath(checkpoint), weights_only=True)
    state = ckpt.get("curriculum") if isinstance(ckpt, dict) else None
    return dict(state) if isinstance(state, dict) else None


def read_ppo_config(checkpoint: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``PPOConfig`` fields saved in a ``PPOTrainer`` checkpoint."""
    import torch

    ckpt = torch.load(os.fspath(checkpoint), weights_only=True)
    if not isinstance(ckpt, dict) or not isinstance(ckpt.get("config"), dict):
        raise ValueError(f"checkpoint={os.fspath(checkpoint)!r} is not a PPOTrainer checkpoint")
    return dict(ckpt["config"])


def is_temporary_copy(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` lies in this process's temporary checkpoint folder."""
    return _temp_root is not None and Path(path).resolve().is_relative_to(_temp_root.resolve())
