"""Tests for cmfbo_cli.render: ``cmfbo render`` refuses bad arguments in one line.

Rendering a real checkpoint is tested with ``cmfbo train`` in tests/test_cli_train.py.
"""

from __future__ import annotations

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
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "policy.pt").write_bytes(b"not a checkpoint")
    assert main(["render", *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith("cmfbo render: error: argument ")
    for text in expected:
        assert text in captured.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.pt"]
