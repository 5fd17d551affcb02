"""Tests for cmfbo_cli.train: ``cmfbo train`` (and ``cmfbo render`` of what it wrote)."""

from __future__ import annotations

import json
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
    assert "f(x, z=0.2)" in capsys.readouterr().out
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


def test_bad_arguments_end_with_status_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "x")
    assert main(["train", "deepmimic", "--config", "best", "--samples", "64", "--out", out]) == 2
    assert "walk-optimum" in capsys.readouterr().err
    assert (
        main(
            [
                "train",
                "morphology",
                "--params",
                '{"arm_length": 1}',
                "--samples",
                "64",
                "--out",
                out,
            ]
        )
        == 2
    )
    assert main(["render", str(tmp_path / "none.pt"), "--out", out + ".png"]) == 2
