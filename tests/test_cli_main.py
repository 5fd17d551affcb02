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


def test_unknown_subcommand_exits_with_usage_error() -> None:
    with pytest.raises(SystemExit) as info:
        main(["no-such-command"])
    assert info.value.code == 2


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
