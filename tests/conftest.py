"""Shared fixtures: a PostgreSQL server for the multi-worker tests (see tests/postgres.py), and
``refuses``, the check that a ``cmfbo`` command refuses its arguments in one line."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.postgres import PostgresServer, unavailable_reason


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[PostgresServer]:
    """One throw-away PostgreSQL server for the session; skipped with the reason if none."""
    reason = unavailable_reason()
    if reason is not None:
        pytest.skip(f"PostgreSQL tests skipped: {reason}")
    server = PostgresServer()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture
def postgres_url(postgres_server: PostgresServer) -> str:
    """A fresh, empty database on the session's server (its SQLAlchemy URL)."""
    return postgres_server.new_database()


@pytest.fixture
def refuses(capsys: pytest.CaptureFixture[str]) -> Callable[..., None]:
    """``refuses(argv, *expected, where=folder, start="")``: ``cmfbo ARGV`` ends with status 2 and
    one line on stderr (nothing on stdout) that starts with ``start`` and contains every
    ``expected``, and creates nothing in ``where``."""

    from cmfbo_cli.main import main  # here: the other tests need not import the command line

    def check(argv: list[str], *expected: str, where: Path, start: str = "") -> None:
        before = sorted(where.rglob("*"))
        assert main(argv) == 2
        captured = capsys.readouterr()
        assert captured.out == ""
        assert captured.err.count("\n") == 1, captured.err
        assert captured.err.startswith(start), captured.err
        for text in expected:
            assert text in captured.err
        assert sorted(where.rglob("*")) == before

    return check
