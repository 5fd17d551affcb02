"""Tests for objectives.reporting.trial_artifacts: a trial's curve and gait pictures."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import optuna
import pytest
from optuna.artifacts import FileSystemArtifactStore, get_all_artifact_meta
from optuna.distributions import FloatDistribution
from optuna.trial import create_trial

from objectives.reporting.trial_artifacts import (
    is_best_at_full_difficulty,
    upload_trial_artifacts,
)

optuna.logging.set_verbosity(optuna.logging.WARNING)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Any]]:
    from objectives.tasks.morphology import train_morphology

    folder = tmp_path_factory.mktemp("trained")
    result = train_morphology([1.0] * 12, z=1.0, preset="smoke", checkpoint=folder / "p.pt")
    return folder / "p.pt", result.history


def _study_with_a_full_difficulty_trial(value: float) -> optuna.Study:
    study = optuna.create_study(direction="maximize")
    study.add_trial(
        create_trial(
            params={"z": 1.0},
            distributions={"z": FloatDistribution(0.0, 1.0)},
            value=value,
            user_attrs={"cmfbo_z": 1.0},
        )
    )
    return study


def _store(folder: Path) -> FileSystemArtifactStore:
    folder.mkdir(parents=True, exist_ok=True)
    return FileSystemArtifactStore(str(folder))


def _names(study: optuna.Study, trial: optuna.Trial) -> dict[str, str]:
    metas = get_all_artifact_meta(trial, storage=study._storage)
    return {m.filename: m.mimetype for m in metas}


def test_a_new_best_at_full_difficulty_gets_curve_strip_and_gif(
    tmp_path: Path, trained: tuple[Path, list[Any]]
) -> None:
    checkpoint, history = trained
    store = _store(tmp_path / "artifacts")
    study = _study_with_a_full_difficulty_trial(0.1)
    trial = study.ask()
    ids = upload_trial_artifacts(
        trial, store, history=history, checkpoint=checkpoint, value=0.5, z=1.0, gif_frames=6
    )
    assert set(ids) == {"curve_csv", "curve_png", "strip", "gif"}
    assert _names(study, trial) == {
        "learning_curve.csv": "text/csv",
        "learning_curve.png": "image/png",
        "gait.png": "image/png",
        "gait.gif": "image/gif",
    }
    with store.open_reader(ids["curve_csv"]) as reader:
        header = reader.read().decode().splitlines()[0]
    assert header.startswith("iteration,samples,mean_return")
    with store.open_reader(ids["gif"]) as reader:
        assert reader.read(6) == b"GIF89a"


def test_a_low_difficulty_trial_or_a_worse_one_gets_no_gif(
    tmp_path: Path, trained: tuple[Path, list[Any]]
) -> None:
    checkpoint, history = trained
    store = _store(tmp_path / "artifacts")
    study = _study_with_a_full_difficulty_trial(0.9)
    low = study.ask()
    ids = upload_trial_artifacts(
        low, store, history=history, checkpoint=checkpoint, value=2.0, z=0.5
    )
    assert set(ids) == {"curve_csv", "curve_png", "strip"}
    worse = study.ask()
    assert not is_best_at_full_difficulty(worse, 0.5, 1.0)
    assert is_best_at_full_difficulty(worse, 0.95, 1.0)


def test_a_missing_checkpoint_leaves_only_the_curve_and_a_failure_is_logged(
    tmp_path: Path, trained: tuple[Path, list[Any]], caplog: pytest.LogCaptureFixture
) -> None:
    _, history = trained
    store = _store(tmp_path / "artifacts")
    study = optuna.create_study()
    trial = study.ask()
    ids = upload_trial_artifacts(
        trial, store, history=history, checkpoint=tmp_path / "gone.pt", value=0.1, z=1.0
    )
    assert set(ids) == {"curve_csv", "curve_png"}
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not a checkpoint")
    with caplog.at_level(logging.WARNING, logger="objectives.reporting.trial_artifacts"):
        ids = upload_trial_artifacts(
            trial, store, history=history, checkpoint=broken, value=0.1, z=0.0
        )
    assert set(ids) == {"curve_csv", "curve_png"}
    assert "could not write the artifact gait.png" in caplog.text


def test_bad_arguments(tmp_path: Path) -> None:
    store = FileSystemArtifactStore(str(tmp_path))
    trial = optuna.create_study().ask()
    for kwargs, match in (
        ({"strip_frames": 0}, "strip_frames=0"),
        ({"gif_frames": 0}, "gif_frames=0"),
        ({"gif": "sometimes"}, "gif='sometimes'"),
    ):
        with pytest.raises(ValueError, match=match):
            upload_trial_artifacts(
                trial, store, history=[], checkpoint=None, value=0.0, z=0.0, **kwargs
            )
