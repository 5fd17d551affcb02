"""A throw-away PostgreSQL server for the multi-worker tests (not a test module).

:class:`PostgresServer` runs ``initdb`` in a temporary folder (as the ``postgres`` user when the
tests run as root: initdb refuses root), starts the server on a free loopback port with its
unix socket in that folder and durability off (fsync, synchronous commit: a test database),
and hands out one fresh database per test. The binaries are looked up in
``/usr/lib/postgresql/<version>/bin`` (Debian/Ubuntu packages, which .ci/run installs), then on
``PATH``. :func:`unavailable_reason` says why no server can be started (no binaries, no
psycopg2, no unprivileged user), for ``pytest.skip``.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

__all__ = ["PostgresServer", "find_bin_dir", "unavailable_reason"]


def find_bin_dir() -> Path | None:
    """The folder holding ``initdb`` and ``pg_ctl``, the newest version first."""
    candidates = sorted(
        glob.glob("/usr/lib/postgresql/*/bin/initdb"),
        key=lambda p: (
            int(Path(p).parent.parent.name) if Path(p).parent.parent.name.isdigit() else 0
        ),
        reverse=True,
    )
    if candidates:
        return Path(candidates[0]).parent
    found = shutil.which("initdb")
    return Path(found).parent if found and shutil.which("pg_ctl") else None


def _run_as() -> list[str]:
    """Command prefix that runs as the unprivileged ``postgres`` user when we are root."""
    if os.geteuid() != 0:
        return []
    return ["runuser", "-u", "postgres", "--"]


def unavailable_reason() -> str | None:
    """Why a server cannot be started here, or None."""
    try:
        import psycopg2  # noqa: F401
    except ImportError:
        return "psycopg2 is not installed (pip install 'optuna-cmfbo[postgres]')"
    if find_bin_dir() is None:
        return "no PostgreSQL server binaries (apt-get install postgresql-15; .ci/run does)"
    if os.geteuid() == 0:
        import pwd

        try:
            pwd.getpwnam("postgres")
        except KeyError:
            return "running as root and there is no 'postgres' user to run initdb as"
        if shutil.which("runuser") is None:
            return "running as root and runuser is missing"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class PostgresServer:
    """One server in a temporary folder; :meth:`stop` removes everything."""

    def __init__(self) -> None:
        bin_dir = find_bin_dir()
        assert bin_dir is not None, unavailable_reason()
        self.bin = bin_dir
        self.root = Path(tempfile.mkdtemp(prefix="cmfbo-pg-"))
        self.data = self.root / "data"
        self.log = self.root / "server.log"
        self.port = _free_port()
        if os.geteuid() == 0:
            shutil.chown(self.root, "postgres", "postgres")
        os.chmod(self.root, 0o700)
        self._pg(
            "initdb",
            "-D",
            str(self.data),
            "-U",
            "postgres",
            "--auth=trust",
            "-E",
            "UTF8",
            "--no-sync",
        )
        self._databases = 0
        self.start()

    def _pg(self, tool: str, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [*_run_as(), str(self.bin / tool), *args],
            check=check,
            capture_output=True,
            text=True,
            cwd=self.root,
        )

    def start(self) -> None:
        options = (
            f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 -c fsync=off "
            "-c synchronous_commit=off -c full_page_writes=off -c max_connections=200"
        )
        self._pg("pg_ctl", "-D", str(self.data), "-o", options, "-l", str(self.log), "-w", "start")

    def stop_server(self) -> None:
        """Stop the server (closing every connection), keeping its data for :meth:`start`."""
        self._pg("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop")

    def restart(self, pause: float = 0.0) -> None:
        """Stop the server (closing every connection), wait ``pause`` seconds, start it."""
        self.stop_server()
        time.sleep(pause)
        self.start()

    def stop(self) -> None:
        self._pg("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop", check=False)
        shutil.rmtree(self.root, ignore_errors=True)

    def new_database(self) -> str:
        """Create an empty database; its SQLAlchemy URL."""
        import psycopg2

        self._databases += 1
        name = f"test_{self._databases}"
        conn = psycopg2.connect(
            host="127.0.0.1", port=self.port, user="postgres", dbname="postgres"
        )
        conn.autocommit = True
        with conn.cursor() as cur:
            cur.execute(f"CREATE DATABASE {name}")
        conn.close()
        return f"postgresql+psycopg2://postgres@127.0.0.1:{self.port}/{name}"
