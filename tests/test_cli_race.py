"""Tests for cmfbo_cli.race: ``cmfbo race`` refuses bad arguments in one line, before racing.

The race itself (a tiny real one through the command) is tested in tests/test_race.py.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from cmfbo_cli.main import main


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--samplers", "cmfbo,foo"], ["--samplers", "'foo'", "gp-ucb"]),
        (["--samplers", "cmfbo,cmfbo"], ["--samplers", "'cmfbo' repeats"]),
        (["--budget", "-1"], ["--budget", "'-1'", "a number > 0"]),
        (["--seeds", "0"], ["--seeds", "'0'", "a whole number >= 1"]),
        (["--first-seed", "-3"], ["--first-seed", "'-3'", ">= 0"]),
        (["--jobs", "0"], ["--jobs", "'0'", ">= 1"]),
        (["--noise", "-0.1"], ["--noise", "'-0.1'", ">= 0"]),
        (["--function", "rosenbrock"], ["--function", "'rosenbrock'", "'curriculum'"]),
        (["--targets", "0.1,x"], ["--targets", "'x' is not a number"]),
        (["--targets", "-1"], ["--targets", "-1", "> 0"]),
        (["--costs", "50"], ["--costs", "50", "(0, budget = 30]"]),
        (["--storage", "race.db"], ["--storage", "sqlite:///race.db"]),
        (["--out", "notes.txt"], ["--out", "'notes.txt'", "existing file"]),
    ],
)
def test_bad_arguments_end_in_one_line_and_create_nothing(
    extra: list[str],
    expected: list[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    refuses: Callable[..., None],
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("x")
    argv = ["race", "--seeds", "1", "--no-progress", *extra]
    refuses(argv, *expected, where=tmp_path, start="cmfbo race: error: argument ")


def test_the_default_output_folder_is_checked_too(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "race-out").write_text("a file where the race writes its folder")
    assert main(["race", "--seeds", "1", "--no-progress"]) == 2
    assert "argument --out: expected a folder, got 'race-out'" in capsys.readouterr().err
