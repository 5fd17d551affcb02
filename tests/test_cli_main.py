"""The ``cmfbo`` dispatcher: every subcommand is registered and reachable."""

from __future__ import annotations

import subprocess
import sys

import pytest

from cmfbo_cli.main import build_parser, main


def test_every_subcommand_is_registered() -> None:
    parser = build_parser()
    for command in ("race", "optimize", "train", "render"):
        with pytest.raises(SystemExit) as info:
            parser.parse_args([command, "--help"])
        assert info.value.code == 0


def test_unknown_subcommand_ends_in_one_line_with_status_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["no-such-command"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice: 'no-such-command'" in err
    assert "'optimize'" in err
    assert main(["optimize", "--help"]) == 0  # in-process: a status, not SystemExit


def test_module_entry_point_runs() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "cmfbo_cli.main", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0
    assert "optimize" in result.stdout and "race" in result.stdout


def test_building_the_parser_imports_no_heavy_library() -> None:
    """``cmfbo --help`` and ``cmfbo race`` need neither the rl extra nor Optuna to start."""
    code = (
        "import sys; from cmfbo_cli.main import build_parser; build_parser(); "
        "print(sorted({m.split('.')[0] for m in sys.modules} & "
        "{'torch', 'pybullet', 'gymnasium', 'GPy', 'optuna', 'scipy', 'matplotlib'}))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert result.stdout.strip() == "[]"
