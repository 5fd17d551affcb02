"""Tests for objectives.tasks.artifacts and the warm start through an artifact store."""

from __future__ import annotations

import logging
from pathlib import Path

import optuna
import pytest
from optuna.artifacts import FileSystemArtifactStore

from objectives.tasks import artifacts, checkpoints
from objectives.tasks.training import TrainResult
from objectives.tasks.trial import run_trial
from optuna_cmfbo import attributes


def test_artifact_store_for_folders_sqlite_default_and_servers(tmp_path: Path) -> None:
    store = artifacts.artifact_store_for("postgresql://h/db", str(tmp_path / "a"))
    assert isinstance(store, FileSystemArtifactStore) and (tmp_path / "a").is_dir()
    default = artifacts.artifact_store_for(f"sqlite:///{tmp_path}/x/walk.db?timeout=5", None)
    assert isinstance(default, FileSystemArtifactStore)
    assert (tmp_path / "x" / "walk_artifacts").is_dir()
    assert artifacts.default_artifact_dir(str(tmp_path / "log.jsonl")) == tmp_path / "log_artifacts"
    assert artifacts.artifact_store_for("postgresql+psycopg2://u@h/db", None) is None
    assert artifacts.artifact_store_for("sqlite:///:memory:", None) is None
    assert artifacts.artifact_store_for(None, None) is None
    with pytest.raises(ValueError, match="artifact_store"):
        artifacts.artifact_store_for(None, "gs://bucket/x")
    with pytest.raises(ValueError, match="artifact_store"):
        artifacts.artifact_store_for(None, " ")


def test_s3_urls_are_parsed_and_malformed_ones_refused() -> None:
    assert artifacts.parse_s3_url("s3://my-bucket/runs/walk/") == ("my-bucket", "runs/walk")
    assert artifacts.parse_s3_url("s3://my-bucket") == ("my-bucket", "")
    for bad in ("s3://", "s3://A_b/x", "s3:/bucket", "s3://b"):
        with pytest.raises(ValueError, match="s3://bucket"):
            artifacts.parse_s3_url(bad)


def test_s3_store_round_trip_under_its_prefix_with_moto(tmp_path: Path) -> None:
    moto = pytest.importorskip("moto", reason="moto (S3 mock) is not installed")
    import boto3

    with moto.mock_aws():
        boto3.client("s3", region_name="us-east-1").create_bucket(Bucket="cmfbo-test")
        store = artifacts.artifact_store_for(None, "s3://cmfbo-test/runs/a")
        assert isinstance(store, artifacts.PrefixedArtifactStore)
        study = optuna.create_study()
        trial = study.ask()
        ckpt = tmp_path / "trial_0.pt"
        ckpt.write_bytes(b"policy")
        artifact_id = artifacts.upload_checkpoint(trial, store, ckpt)
        keys = [
            o["Key"]
            for o in boto3.client("s3", region_name="us-east-1").list_objects_v2(
                Bucket="cmfbo-test"
            )["Contents"]
        ]
        assert keys == [f"runs/a/{artifact_id}"]
        out = artifacts.fetch_checkpoint(trial.user_attrs, store, tmp_path / "dl" / "t.pt")
        assert out is not None and out.read_bytes() == b"policy"


def _study_with_source(tmp_path: Path, store: FileSystemArtifactStore) -> optuna.Study:
    """A study whose trial 0 saved and uploaded a checkpoint (with metadata)."""
    study = optuna.create_study(study_name="s")
    source = study.ask()
    ckpt = tmp_path / "machine_a" / "trial_0.pt"
    ckpt.parent.mkdir()
    ckpt.write_bytes(b"weights-of-trial-0")
    checkpoints.write_metadata(ckpt, {"z": 0.5})
    checkpoints.record_checkpoint(source, ckpt)
    artifacts.upload_checkpoint(source, store, ckpt, checkpoints.metadata_path(ckpt))
    study.tell(source, 1.0)
    return study


def _ask_warm(study: optuna.Study, path: str) -> optuna.Trial:
    trial = study.ask()
    trial.set_user_attr(attributes.WARM_START_TRIAL, 0)
    trial.set_user_attr(attributes.WARM_START_CHECKPOINT, path)
    return trial


def test_warm_start_downloads_the_source_checkpoint_on_another_machine(tmp_path: Path) -> None:
    store = FileSystemArtifactStore(tmp_path / "store")
    (tmp_path / "store").mkdir()
    study = _study_with_source(tmp_path, store)
    local = str(tmp_path / "machine_a" / "trial_0.pt")
    # Same machine: the local file has the recorded digest and is used as it is.
    source = checkpoints.warm_start_source(_ask_warm(study, local), store, tmp_path / "b")
    assert source is not None and str(source.checkpoint) == local
    # Another machine: the path does not exist there, so the checkpoint is downloaded.
    trial = _ask_warm(study, str(tmp_path / "elsewhere" / "trial_0.pt"))
    source = checkpoints.warm_start_source(trial, store, tmp_path / "b")
    assert source is not None and source.trial_number == 0
    assert source.checkpoint == tmp_path / "b" / "s" / "warm_starts" / "trial_0.pt"
    assert source.checkpoint.read_bytes() == b"weights-of-trial-0"
    assert checkpoints.read_metadata(source.checkpoint) == {"z": 0.5}


def test_missing_or_corrupt_artifact_is_logged_and_the_trial_starts_from_scratch(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    (tmp_path / "store").mkdir()
    store = FileSystemArtifactStore(tmp_path / "store")
    study = _study_with_source(tmp_path, store)
    artifact_id = study.trials[0].user_attrs[artifacts.CHECKPOINT_ARTIFACT]
    (tmp_path / "store" / artifact_id).write_bytes(b"truncated")  # corrupt in the store
    (tmp_path / "machine_a" / "trial_0.pt").write_bytes(b"also corrupt")  # and locally
    trial = _ask_warm(study, str(tmp_path / "machine_a" / "trial_0.pt"))
    with caplog.at_level(logging.WARNING), pytest.warns(UserWarning, match="corrupt"):
        assert checkpoints.warm_start_source(trial, store, tmp_path / "b") is None
    assert "is corrupt" in caplog.text
    assert not (tmp_path / "b" / "s" / "warm_starts" / "trial_0.pt").exists()
    (tmp_path / "store" / artifact_id).unlink()  # now missing from the store
    caplog.clear()
    trial = _ask_warm(study, str(tmp_path / "gone" / "trial_0.pt"))
    with caplog.at_level(logging.WARNING), pytest.warns(UserWarning, match="missing"):
        assert checkpoints.warm_start_source(trial, store, tmp_path / "b") is None
    assert "missing from the artifact store" in caplog.text


def test_old_studies_with_path_attributes_still_warm_start(tmp_path: Path) -> None:
    study = optuna.create_study(study_name="old")
    old = study.ask()
    ckpt = tmp_path / "trial_0.pt"
    ckpt.write_bytes(b"old")
    checkpoints.record_checkpoint(old, ckpt)  # no checkpoint_artifact: written before the store
    study.tell(old, 0.5)
    store = FileSystemArtifactStore(tmp_path)
    source = checkpoints.warm_start_source(_ask_warm(study, str(ckpt)), store, tmp_path / "b")
    assert source == checkpoints.WarmStartSource(0, ckpt)
    assert checkpoints.warm_start_source(_ask_warm(study, str(ckpt))) == source


def test_run_trial_uploads_and_warm_starts_through_the_store(tmp_path: Path) -> None:
    (tmp_path / "store").mkdir()
    store = FileSystemArtifactStore(tmp_path / "store")
    study = optuna.create_study(study_name="s")
    seen: list[Path | None] = []

    def train(
        *, seed: int, checkpoint: Path, warm_start: Path | None, callback: object
    ) -> TrainResult:
        seen.append(warm_start)
        checkpoint.write_bytes(f"policy {seed}".encode())
        return TrainResult(1.0, [], 10, 0, "max_samples", checkpoint, warm_start is not None)

    first = study.ask()
    run_trial(
        first,
        train,
        fidelity_mode="m",
        checkpoint_dir=tmp_path / "a",
        seed=0,
        artifact_store=store,
    )
    assert first.user_attrs[artifacts.CHECKPOINT_ARTIFACT] in {
        p.name for p in (tmp_path / "store").iterdir()
    }
    (tmp_path / "a" / "s" / "trial_0.pt").unlink()  # machine a is gone
    second = _ask_warm(study, first.user_attrs[attributes.CHECKPOINT])
    run_trial(
        second,
        train,
        fidelity_mode="m",
        checkpoint_dir=tmp_path / "b",
        seed=0,
        artifact_store=store,
    )
    assert seen[1] is not None and seen[1].read_bytes() == b"policy 0"
    assert second.user_attrs[attributes.WARM_STARTED_FROM] == 0


def test_an_artifact_checkpoint_attribute_is_downloaded_with_its_metadata(tmp_path: Path) -> None:
    (tmp_path / "store").mkdir()
    store = FileSystemArtifactStore(tmp_path / "store")
    url = f"sqlite:///{tmp_path / 'c.db'}"
    study = optuna.create_study(storage=url, study_name="s")
    optuna.create_study(storage=url, study_name="other")  # searched too, holds nothing
    source = study.ask()
    ckpt = tmp_path / "machine_a" / "trial_0.pt"
    ckpt.parent.mkdir()
    ckpt.write_bytes(b"weights-of-trial-0")
    checkpoints.write_metadata(ckpt, {"z": 0.5})
    artifact_id = artifacts.upload_checkpoint(source, store, ckpt, checkpoints.metadata_path(ckpt))
    study.tell(source, 1.0)
    ckpt.unlink()  # the local copy was removed after the upload: only the store has it
    name = f"{artifacts.ARTIFACT_PREFIX}{artifact_id}"

    got = artifacts.download_checkpoint_artifact(name, url, store, tmp_path / "dl")
    assert got == tmp_path / "dl" / "trial_0.pt"
    assert got.read_bytes() == b"weights-of-trial-0"
    assert checkpoints.read_metadata(got) == {"z": 0.5}
    with pytest.raises(ValueError, match="no trial of study 'other' uploaded"):
        artifacts.download_checkpoint_artifact(
            name, url, store, tmp_path / "dl2", study_name="other"
        )
    with pytest.raises(ValueError, match="'artifact:<id>'"):
        artifacts.download_checkpoint_artifact(str(ckpt), url, store, tmp_path / "dl2")
    (tmp_path / "store" / artifact_id).write_bytes(b"truncated")
    with pytest.raises(ValueError, match="missing from the artifact store or corrupt"):
        artifacts.download_checkpoint_artifact(name, url, store, tmp_path / "dl3")
