"""Tests for objectives.tasks.checkpoints: checkpoint paths and the warm-start hand-off."""

from __future__ import annotations

from pathlib import Path

import optuna
import pytest

from objectives.tasks import checkpoints
from optuna_cmfbo import attributes


def test_sqlite_storage_puts_checkpoints_next_to_the_database(tmp_path: Path) -> None:
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 'walk.db'}", study_name="a b")
    trial = study.ask()
    path = checkpoints.checkpoint_path(trial)
    assert path == tmp_path / "walk_checkpoints" / "a_b" / "trial_0.pt"
    assert path.parent.is_dir()


def test_storage_checkpoint_root_parses_sqlite_urls(tmp_path: Path) -> None:
    root = checkpoints.storage_checkpoint_root(f"sqlite:///{tmp_path}/x/cmfbo.db?timeout=5")
    assert root == tmp_path / "x" / "cmfbo_checkpoints"
    assert checkpoints.storage_checkpoint_root("postgresql://host/db") is None
    assert checkpoints.storage_checkpoint_root("sqlite:///:memory:") is None


def test_journal_storage_puts_checkpoints_next_to_the_log(tmp_path: Path) -> None:
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(tmp_path / "log.jsonl")))
    trial = optuna.create_study(storage=storage, study_name="s").ask()
    assert checkpoints.checkpoint_path(trial) == tmp_path / "log_checkpoints" / "s" / "trial_0.pt"


def test_explicit_dir_wins_and_in_memory_storage_warns(tmp_path: Path) -> None:
    study = optuna.create_study(study_name="mem")
    trial = study.ask()
    assert checkpoints.checkpoint_path(trial, tmp_path) == tmp_path / "mem" / "trial_0.pt"
    checkpoints._temp_root = None
    with pytest.warns(UserWarning, match="temporary folder"):
        path = checkpoints.checkpoint_path(trial)
    assert path.parent.is_dir() and path.name == "trial_0.pt"


def test_record_and_read_warm_start(tmp_path: Path) -> None:
    study = optuna.create_study()
    trial = study.ask()
    assert checkpoints.warm_start_source(trial) is None
    source_file = tmp_path / "trial_3.pt"
    source_file.write_bytes(b"x")
    trial.set_user_attr(attributes.WARM_START_TRIAL, 3)
    trial.set_user_attr(attributes.WARM_START_CHECKPOINT, str(source_file))
    source = checkpoints.warm_start_source(trial)
    assert source == checkpoints.WarmStartSource(3, source_file)
    checkpoints.record_warm_start(trial, source)
    checkpoints.record_checkpoint(trial, tmp_path / "trial_0.pt")
    assert trial.user_attrs[attributes.WARM_STARTED_FROM] == 3
    assert trial.user_attrs[attributes.CHECKPOINT] == str(tmp_path / "trial_0.pt")


def test_missing_warm_start_file_warns_and_trains_from_scratch(tmp_path: Path) -> None:
    trial = optuna.create_study().ask()
    trial.set_user_attr(attributes.WARM_START_TRIAL, 1)
    trial.set_user_attr(attributes.WARM_START_CHECKPOINT, str(tmp_path / "gone.pt"))
    with pytest.warns(UserWarning, match="not found"):
        assert checkpoints.warm_start_source(trial) is None


def test_metadata_round_trip_and_missing_metadata(tmp_path: Path) -> None:
    ckpt = tmp_path / "s" / "trial_2.pt"
    meta = {"objective": "deepmimic", "skill": "walk", "z": 0.25}
    assert checkpoints.write_metadata(ckpt, meta) == tmp_path / "s" / "trial_2.json"
    assert checkpoints.read_metadata(ckpt) == meta
    with pytest.raises(ValueError, match="no metadata"):
        checkpoints.read_metadata(tmp_path / "other.pt")
