"""A study's artifact store (``optuna.artifacts``): checkpoints shared by workers on any machine.

Which store (:func:`artifact_store_for`):

* ``--artifact-store DIR``                -> ``FileSystemArtifactStore(DIR)`` (a shared file
  system when workers run on several machines);
* ``--artifact-store s3://bucket/prefix`` -> ``Boto3ArtifactStore(bucket)`` with every artifact
  id under ``prefix/`` (boto3 from the optional extra ``s3``; credentials, region and endpoint
  come from boto3's usual environment variables and files, e.g. ``AWS_ENDPOINT_URL`` for MinIO);
* nothing, with ``sqlite:///path/cmfbo.db`` -> ``path/cmfbo_artifacts/`` (also for a journal
  file ``path/log.jsonl`` -> ``path/log_artifacts/``): ``optuna-dashboard sqlite:///path/cmfbo.db
  --artifact-dir path/cmfbo_artifacts`` lists each trial's files;
* nothing, with a database server -> ``None``: checkpoints then stay on the machine that
  trained them (a warning says so), so warm starts work only between workers of one machine.

A trial's checkpoint (and the JSON metadata beside it) is uploaded with
``optuna.artifacts.upload_artifact`` once training has saved it; the trial records
``checkpoint_artifact`` (the artifact id), ``checkpoint_metadata_artifact`` and
``checkpoint_sha256`` (user attributes, docs/attributes.md). A warm start downloads the source
trial's checkpoint into the local checkpoint folder (:func:`fetch_checkpoint`) and checks its
SHA-256; a checkpoint missing from the store or with another digest is logged and the trial
trains from scratch. A ``checkpoint`` attribute ``artifact:<id>`` (a checkpoint whose local copy
was removed after the upload) is downloaded with :func:`download_checkpoint_artifact`, e.g. by
``cmfbo render artifact:<id> --storage URL``.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
from pathlib import Path
from typing import Any, BinaryIO, Protocol

import optuna
from optuna.artifacts import FileSystemArtifactStore, download_artifact, upload_artifact
from optuna.artifacts.exceptions import ArtifactNotFound

__all__ = [
    "ARTIFACT_PREFIX",
    "ArtifactStore",
    "CHECKPOINT_ARTIFACT",
    "CHECKPOINT_METADATA_ARTIFACT",
    "CHECKPOINT_SHA256",
    "PrefixedArtifactStore",
    "artifact_store_for",
    "default_artifact_dir",
    "download_checkpoint_artifact",
    "fetch_checkpoint",
    "parse_s3_url",
    "sha256_of",
    "upload_checkpoint",
]

_logger = logging.getLogger(__name__)

#: Prefix of a ``checkpoint`` user attribute that names an artifact rather than a local path.
ARTIFACT_PREFIX = "artifact:"
#: User attribute: artifact id of the trial's checkpoint in the study's artifact store.
CHECKPOINT_ARTIFACT = "checkpoint_artifact"
#: User attribute: artifact id of the JSON metadata beside the checkpoint (if written).
CHECKPOINT_METADATA_ARTIFACT = "checkpoint_metadata_artifact"
#: User attribute: SHA-256 (hex) of the uploaded checkpoint, checked after every download.
CHECKPOINT_SHA256 = "checkpoint_sha256"


class ArtifactStore(Protocol):
    """What ``optuna.artifacts`` stores provide (Optuna's own protocol is private)."""

    def open_reader(self, artifact_id: str) -> BinaryIO: ...

    def write(self, artifact_id: str, content_body: BinaryIO) -> None: ...

    def remove(self, artifact_id: str) -> None: ...


class PrefixedArtifactStore:
    """An artifact store that keeps every artifact id of ``inner`` under ``prefix/``.

    Used for ``s3://bucket/prefix``: Optuna's ``Boto3ArtifactStore`` writes to the bucket root.
    """

    def __init__(self, inner: ArtifactStore, prefix: str) -> None:
        self.inner = inner
        self.prefix = prefix.strip("/")

    def _key(self, artifact_id: str) -> str:
        return f"{self.prefix}/{artifact_id}" if self.prefix else artifact_id

    def open_reader(self, artifact_id: str) -> BinaryIO:
        return self.inner.open_reader(self._key(artifact_id))

    def write(self, artifact_id: str, content_body: BinaryIO) -> None:
        self.inner.write(self._key(artifact_id), content_body)

    def remove(self, artifact_id: str) -> None:
        self.inner.remove(self._key(artifact_id))


def parse_s3_url(url: str) -> tuple[str, str]:
    """``s3://bucket/some/prefix`` -> ``("bucket", "some/prefix")``; ``ValueError`` if malformed."""
    match = re.fullmatch(r"s3://([a-z0-9][a-z0-9.\-]{1,61}[a-z0-9])(?:/(.*))?", url)
    if match is None:
        raise ValueError(
            f"artifact_store must look like s3://bucket[/prefix] with a valid bucket name, "
            f"got artifact_store={url!r}"
        )
    return match.group(1), (match.group(2) or "").strip("/")


def default_artifact_dir(storage_url: str | None) -> Path | None:
    """``<db folder>/<db stem>_artifacts`` for a SQLite URL or a journal file path, else None."""
    if storage_url is None:
        return None
    match = re.fullmatch(r"sqlite:///(.+)", storage_url)
    if match is not None:
        db = match.group(1).split("?", 1)[0]
        if db in ("", ":memory:"):
            return None
        path = Path(db).resolve()
    elif "://" not in storage_url and storage_url.endswith((".log", ".jsonl", ".journal")):
        path = Path(storage_url).resolve()
    else:
        return None
    return path.parent / f"{path.stem}_artifacts"


def artifact_store_for(storage_url: str | None, artifact_store: str | None) -> ArtifactStore | None:
    """The artifact store of a study on ``storage_url``: see the module docstring.

    Args:
        storage_url: the study's storage URL (``None``: unknown, e.g. in-memory).
        artifact_store: ``None`` (the default next to a SQLite or journal file), a folder, or
            ``s3://bucket[/prefix]``.

    Returns:
        The store, or ``None`` when none was given and the storage has no file to sit beside.

    Raises:
        ValueError: a malformed ``s3://`` URL, an empty ``artifact_store``, or boto3 missing.
    """
    if artifact_store is not None:
        if not artifact_store.strip():
            raise ValueError(f"artifact_store must not be empty, got {artifact_store!r}")
        if artifact_store.startswith("s3://"):
            bucket, prefix = parse_s3_url(artifact_store)
            try:
                import boto3  # noqa: F401
            except ImportError:
                raise ValueError(
                    f"artifact_store={artifact_store!r} needs boto3: pip install "
                    "'optuna-cmfbo[s3]' (or pip install boto3)"
                ) from None
            from optuna.artifacts import Boto3ArtifactStore

            store: ArtifactStore = Boto3ArtifactStore(bucket)
            return PrefixedArtifactStore(store, prefix) if prefix else store
        if "://" in artifact_store:
            raise ValueError(
                "artifact_store must be a folder or s3://bucket[/prefix], got "
                f"artifact_store={artifact_store!r}"
            )
        folder = Path(artifact_store).expanduser().resolve()
    else:
        default = default_artifact_dir(storage_url)
        if default is None:
            return None
        folder = default
    folder.mkdir(parents=True, exist_ok=True)
    return FileSystemArtifactStore(folder)


def sha256_of(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def upload_checkpoint(
    trial: optuna.Trial,
    store: ArtifactStore,
    checkpoint: str | os.PathLike[str],
    metadata: str | os.PathLike[str] | None = None,
) -> str:
    """Upload ``checkpoint`` (and its metadata JSON, if it exists) as artifacts of ``trial``.

    Writes ``checkpoint_artifact``, ``checkpoint_sha256`` and, with metadata,
    ``checkpoint_metadata_artifact``; returns the checkpoint's artifact id.
    """
    digest = sha256_of(checkpoint)
    artifact_id = upload_artifact(
        artifact_store=store,
        file_path=os.fspath(checkpoint),
        study_or_trial=trial,
        mimetype="application/octet-stream",
    )
    trial.set_user_attr(CHECKPOINT_ARTIFACT, artifact_id)
    trial.set_user_attr(CHECKPOINT_SHA256, digest)
    if metadata is not None and Path(metadata).is_file():
        meta_id = upload_artifact(
            artifact_store=store,
            file_path=os.fspath(metadata),
            study_or_trial=trial,
            mimetype="application/json",
        )
        trial.set_user_attr(CHECKPOINT_METADATA_ARTIFACT, meta_id)
    _logger.debug("trial %d: checkpoint uploaded as artifact %s", trial.number, artifact_id)
    return artifact_id


def fetch_checkpoint(
    source_attrs: dict[str, Any],
    store: ArtifactStore,
    destination: str | os.PathLike[str],
    *,
    source_number: int | None = None,
) -> Path | None:
    """Download a trial's checkpoint to ``destination`` and check its SHA-256.

    ``source_attrs`` are the source trial's user attributes. The metadata JSON, when the trial
    uploaded one, goes beside it (``destination`` with suffix ``.json``). A destination that
    already holds the right bytes is not downloaded again.

    Returns:
        ``destination`` as a Path, or ``None`` when the trial uploaded no checkpoint, the store
        has none under its id, or the downloaded bytes do not match ``checkpoint_sha256``
        (each logged as a warning; the caller then trains from scratch).
    """
    artifact_id = source_attrs.get(CHECKPOINT_ARTIFACT)
    what = "a trial" if source_number is None else f"trial {source_number}"
    if not isinstance(artifact_id, str):
        return None
    expected = source_attrs.get(CHECKPOINT_SHA256)
    dest = Path(destination)
    dest.parent.mkdir(parents=True, exist_ok=True)
    if dest.is_file() and isinstance(expected, str) and sha256_of(dest) == expected:
        return dest
    partial = dest.with_name(f".{dest.name}.{os.getpid()}.part")
    partial.unlink(missing_ok=True)
    try:
        download_artifact(
            artifact_store=store, file_path=os.fspath(partial), artifact_id=artifact_id
        )
    except ArtifactNotFound:
        _logger.warning(
            "the checkpoint of %s (artifact %s) is missing from the artifact store",
            what,
            artifact_id,
        )
        partial.unlink(missing_ok=True)
        return None
    if isinstance(expected, str) and sha256_of(partial) != expected:
        _logger.warning(
            "the checkpoint of %s (artifact %s) is corrupt: its SHA-256 differs from the one "
            "recorded at upload",
            what,
            artifact_id,
        )
        partial.unlink(missing_ok=True)
        return None
    os.replace(partial, dest)
    meta_id = source_attrs.get(CHECKPOINT_METADATA_ARTIFACT)
    if isinstance(meta_id, str):
        meta_dest = dest.with_suffix(".json")
        try:
            download_artifact(
                artifact_store=store, file_path=os.fspath(partial), artifact_id=meta_id
            )
            os.replace(partial, meta_dest)
        except ArtifactNotFound:
            _logger.warning("the checkpoint metadata of %s is missing from the store", what)
            partial.unlink(missing_ok=True)
    return dest


def download_checkpoint_artifact(
    checkpoint: str,
    storage: str | optuna.storages.BaseStorage,
    store: ArtifactStore,
    folder: str | os.PathLike[str],
    *,
    study_name: str | None = None,
) -> Path:
    """Download the checkpoint named by a ``checkpoint`` attribute ``artifact:<id>``.

    The trial that uploaded it is looked up in ``study_name`` (default: every study of
    ``storage``), for its metadata artifact and digest; the checkpoint goes to
    ``folder/trial_<n>.pt`` with its metadata beside it (:func:`fetch_checkpoint`).

    Raises:
        ValueError: ``checkpoint`` is not ``artifact:<id>``, no trial of the storage uploaded
            it, or the store has no such artifact or other bytes than were uploaded.
    """
    if not checkpoint.startswith(ARTIFACT_PREFIX) or len(checkpoint) == len(ARTIFACT_PREFIX):
        raise ValueError(f"checkpoint must be 'artifact:<id>', got checkpoint={checkpoint!r}")
    artifact_id = checkpoint[len(ARTIFACT_PREFIX) :]
    names = (
        [study_name]
        if study_name is not None
        else [s.study_name for s in optuna.get_all_study_summaries(storage, False)]
    )
    for name in names:
        try:
            study = optuna.load_study(study_name=name, storage=storage)
        except KeyError:
            raise ValueError(f"study_name={name!r} is not in the storage") from None
        for trial in study.get_trials(deepcopy=False):
            if trial.user_attrs.get(CHECKPOINT_ARTIFACT) != artifact_id:
                continue
            dest = Path(folder) / f"trial_{trial.number}.pt"
            fetched = fetch_checkpoint(trial.user_attrs, store, dest, source_number=trial.number)
            if fetched is None:
                raise ValueError(
                    f"the checkpoint {checkpoint} of trial {trial.number} of study {name!r} is "
                    "missing from the artifact store or corrupt"
                )
            return fetched
    where = "the storage" if study_name is None else f"study {study_name!r}"
    raise ValueError(f"no trial of {where} uploaded the checkpoint {checkpoint}")
