"""Tests for cmfbo_cli.train: ``cmfbo train`` (and ``cmfbo render`` of what it wrote)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from cmfbo_cli.main import main
from objectives.reporting import curves


def test_train_writes_curve_and_checkpoint_and_render_draws_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "walk"
    code = main(
        [
            "train",
            "deepmimic",
            "--config",
            "walk-optimum",
            "--params",
            '{"clip": 0.1}',
            "--samples",
            "128",
            "--preset",
            "smoke",
            "--z",
            "0.2",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    data = curves.read_curve_csv(out / "curve.csv")
    assert data["samples"][-1] >= 128 and len(data["samples"]) == 2  # 64 samples per iteration
    assert (out / "curve.png").read_bytes()[:4] == b"\x89PNG"
    params = json.loads((out / "params.json").read_text())
    assert params["clip"] == 0.1 and params["minibatch_size"] == 172
    printed = capsys.readouterr().out
    assert "f(x, z=0.2)" in printed
    assert "rollout workers: 0 (default: " in printed  # the smoke preset keeps envs in-process
    assert (
        main(["render", str(out / "policy.pt"), "--out", str(tmp_path / "w.png"), "--steps", "10"])
        == 0
    )
    assert (tmp_path / "w.png").is_file()


def test_train_morphology_takes_partial_params(tmp_path: Path) -> None:
    out = tmp_path / "m"
    code = main(
        [
            "train",
            "morphology",
            "--params",
            '{"thigh_length": 1.5}',
            "--samples",
            "64",
            "--preset",
            "smoke",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    params = json.loads((out / "params.json").read_text())
    assert params["thigh_length"] == 1.5 and params["foot_radius"] == 1.0


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["morphology", "--params", "notjson"], ["--params", "'notjson'", "a JSON object"]),
        (["morphology", "--params", "[1]"], ["--params", "a JSON list"]),
        (["morphology", "--params", '{"arm_length": 1}'], ["--params", "'arm_length'"]),
        (["morphology", "--params", '{"thigh_length": 9}'], ["--params", "thigh_length", "9"]),
        (["morphology", "--config", "best"], ["--config", "'best'", "'default'"]),
        (["morphology", "--skill", "walk"], ["--skill", "deepmimic only"]),
        (["morphology", "--z", "2"], ["--z", "'2'", "in [0, 1]"]),
        (["morphology", "--samples", "0"], ["--samples", "'0'", ">= 1"]),
        (["morphology", "--workers", "-1"], ["--workers", "'-1'", ">= 0"]),
        (["morphology", "--seed", "-1"], ["--seed", "'-1'", ">= 0"]),
        (["morphology", "--out", "notes.txt"], ["--out", "'notes.txt'", "existing file"]),
        (["morphology", "--preset", "tiny"], ["--preset", "'tiny'", "'smoke'"]),
        (["deepmimic", "--config", "best"], ["--config", "'best'", "walk-optimum"]),
        (["deepmimic", "--params", '{"actor_lr": 5}'], ["--params", "actor_lr", "5"]),
        (["deepmimic", "--params", '{"lr": 1}'], ["--params", "'lr'"]),
        (["deepmimic", "--skill", "dance"], ["--skill", "'dance'", "'backflip'"]),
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
    (tmp_path / "notes.txt").write_text("x")
    defaults = ["--samples", "64", "--preset", "smoke", "--out", "run"]
    argv = ["train", *argv[:1], *defaults, *argv[1:]]
    refuses(argv, *expected, where=tmp_path, start="cmfbo train: error: argument ")
