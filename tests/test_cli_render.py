"""Tests for cmfbo_cli.render: ``cmfbo render`` refuses bad arguments in one line.

Rendering a real checkpoint is tested with ``cmfbo train`` in tests/test_cli_train.py.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from cmfbo_cli.main import main


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["none.pt", "--out", "x.png"], ["checkpoint", "'none.pt'", "no such file"]),
        (["policy.pt", "--out", "x.png"], ["checkpoint", "policy.json", "no metadata"]),
        (["policy.pt", "--out", "x.jpg"], ["--out", "'x.jpg'", ".png or .gif"]),
        (["policy.pt", "--out", "none/x.gif"], ["--out", "'none/x.gif'", "no folder"]),
        (["policy.pt", "--out", "x.png", "--steps", "0"], ["--steps", "'0'", ">= 1"]),
        (["policy.pt", "--out", "x.png", "--seed", "-2"], ["--seed", "'-2'", ">= 0"]),
    ],
)
def test_bad_arguments_end_in_one_line_and_create_nothing(
    argv: list[str],
    expected: list[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    refuses: Callable[..., None],
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "policy.pt").write_bytes(b"not a checkpoint")
    refuses(["render", *argv], *expected, where=tmp_path, start="cmfbo render: error: argument ")


def test_an_artifact_checkpoint_needs_the_storage_and_a_store(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    cases = [
        (["artifact:abc", "--out", "x.png"], "argument --storage: needed"),
        (
            ["artifact:abc", "--out", "x.png", "--storage", "postgresql+psycopg2://u@h/db"],
            "argument --artifact-store: needed",
        ),
        (
            ["artifact:abc", "--out", "x.png", "--storage", f"sqlite:///{tmp_path / 'c.db'}"],
            "no trial of the storage uploaded the checkpoint artifact:abc",
        ),
        (["artifact:", "--out", "x.png"], "expected artifact:<id>"),
    ]
    for argv, expected in cases:
        assert main(["render", *argv]) == 2
        captured = capsys.readouterr()
        assert captured.err.count("\n") == 1 and expected in captured.err, captured.err


def test_render_downloads_a_checkpoint_kept_only_in_the_artifact_store(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import optuna

    from objectives.tasks import artifacts, checkpoints

    out = tmp_path / "walk"
    argv = ["train", "deepmimic", "--config", "walk-optimum", "--samples", "64"]
    assert main([*argv, "--preset", "smoke", "--z", "0.2", "--out", str(out)]) == 0
    url = f"sqlite:///{tmp_path / 'cmfbo.db'}"
    store = artifacts.artifact_store_for(url, None)  # the default next to the database
    assert store is not None
    study = optuna.create_study(storage=url, study_name="walk")
    trial = study.ask()
    policy = out / "policy.pt"
    artifact_id = artifacts.upload_checkpoint(
        trial, store, policy, checkpoints.metadata_path(policy)
    )
    study.tell(trial, 1.0)
    policy.unlink()
    checkpoints.metadata_path(policy).unlink()  # as a worker's removed temporary copy
    capsys.readouterr()
    picture = tmp_path / "w.png"
    argv = ["render", f"artifact:{artifact_id}", "--storage", url, "--out", str(picture)]
    assert main([*argv, "--steps", "10"]) == 0, capsys.readouterr().err
    assert picture.read_bytes()[:4] == b"\x89PNG"
    assert f"wrote {picture}" in capsys.readouterr().out
