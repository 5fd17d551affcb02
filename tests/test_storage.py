"""Tests for optuna_cmfbo.storage: opening storages, driver messages, retrying a lost server."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import optuna
import pytest
import sqlalchemy.exc
from optuna.storages.journal import JournalFileBackend

from optuna_cmfbo import storage as st
from optuna_cmfbo.storage import sqlite_path, storage_file


def test_non_rdb_urls_pass_through_and_rdb_urls_get_heartbeat_and_retry(tmp_path: Path) -> None:
    assert st.open_storage(str(tmp_path / "log.jsonl")) == str(tmp_path / "log.jsonl")
    assert st.is_rdb_url("postgresql+psycopg2://u@h/db") and not st.is_rdb_url("s3://b/x")
    storage = st.open_storage(
        f"sqlite:///{tmp_path / 'a.db'}", heartbeat_interval=2, grace_period=5
    )
    assert isinstance(storage, st.RetryingRDBStorage)
    assert storage.get_heartbeat_interval() == 2
    callback = storage.get_heartbeat_stale_trial_callback()
    assert callback is not None and type(callback).__name__.startswith("Retry")
    assert callback._max_retry == 1  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="heartbeat_interval"):
        st.open_storage("sqlite:///x.db", heartbeat_interval=0)
    with pytest.raises(ValueError, match="max_retry"):
        st.open_storage("sqlite:///x.db", max_retry=-1)


def test_a_missing_driver_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real_import = builtins.__import__

    def no_psycopg2(name: str, *args: object, **kwargs: object) -> object:
        if name == "psycopg2":
            raise ImportError("No module named 'psycopg2'")
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", no_psycopg2)
    for url in ("postgresql://u@localhost/db", "postgresql+psycopg2://u:secret@localhost/db"):
        with pytest.raises(ValueError, match=r"optuna-cmfbo\[postgres\]") as info:
            st.open_storage(url)
        assert "secret" not in str(info.value)


def _flaky(times: int) -> tuple[list[int], Callable[[optuna.storages.RDBStorage], object]]:
    calls = [0]
    original = optuna.storages.RDBStorage.get_all_studies

    def flaky(self: optuna.storages.RDBStorage) -> object:
        calls[0] += 1
        if calls[0] <= times:
            error = sqlalchemy.exc.OperationalError("SELECT", {}, Exception("server closed"))
            raise optuna.exceptions.StorageInternalError("commit failed") from error
        return original(self)

    return calls, flaky


def test_calls_are_retried_while_the_server_is_unreachable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    storage = st.RetryingRDBStorage(f"sqlite:///{tmp_path / 'a.db'}", retry_timeout=30)
    monkeypatch.setattr(st.time, "sleep", lambda s: None)
    calls, flaky = _flaky(2)
    monkeypatch.setattr(
        st.RetryingRDBStorage,
        "get_all_studies",
        st._retrying(flaky),
    )
    assert storage.get_all_studies() == []
    assert calls[0] == 3


def test_retrying_gives_up_after_the_timeout_and_other_errors_are_not_retried(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    storage = st.RetryingRDBStorage(f"sqlite:///{tmp_path / 'a.db'}", retry_timeout=0.2)
    calls, flaky = _flaky(10**6)
    monkeypatch.setattr(
        st.RetryingRDBStorage,
        "get_all_studies",
        st._retrying(flaky),
    )
    with pytest.raises(st.StorageUnavailableError, match="retry_timeout"):
        storage.get_all_studies()
    assert calls[0] >= 1
    study = optuna.create_study(storage=storage)
    trial = study.ask()
    study.tell(trial, 1.0)
    with pytest.raises(RuntimeError):  # a finished trial: raised at once, not retried
        storage.set_trial_user_attr(trial._trial_id, "k", 1)


def _create_studies_together(url: str, study_names: list[str]) -> None:
    """One process per name, started together, each opening ``url`` with ``open_storage`` and
    creating (or loading) its study; every one must succeed."""
    import subprocess
    import sys

    code = (
        "import sys; from optuna_cmfbo.storage import open_storage; "
        "import optuna; s = open_storage(sys.argv[1]); "
        "optuna.create_study(storage=s, study_name=sys.argv[2], load_if_exists=True)"
    )
    root = Path(__file__).resolve().parents[1]
    processes = [
        subprocess.Popen([sys.executable, "-c", code, url, name], cwd=root, stderr=subprocess.PIPE)
        for name in study_names
    ]
    errors = [p.communicate(timeout=120)[1].decode() for p in processes]
    n = len(study_names)
    assert [p.returncode for p in processes] == [0] * n, "\n".join(errors)


def test_workers_starting_together_on_an_empty_postgres_database_all_connect(
    postgres_url: str,
) -> None:
    _create_studies_together(postgres_url, ["race"] * 6)


def test_processes_creating_one_new_sqlite_database_together_all_connect(
    tmp_path: Path,
) -> None:
    # Two `cmfbo compare` lanes started together once failed with "UNIQUE constraint failed:
    # alembic_version.version_num" (both wrote the schema version of the new file).
    for attempt in range(3):
        url = f"sqlite:///{tmp_path / f'race{attempt}.db'}"
        _create_studies_together(url, [f"s{i}" for i in range(4)])
        names = {s.study_name for s in optuna.get_all_study_summaries(url)}
        assert names == {"s0", "s1", "s2", "s3"}


def test_a_schema_row_written_twice_counts_as_a_creation_race() -> None:
    error = sqlalchemy.exc.IntegrityError(
        "INSERT INTO alembic_version", {}, Exception("UNIQUE constraint failed: x")
    )
    assert st._creation_race(error)
    assert not st._creation_race(
        sqlalchemy.exc.IntegrityError("INSERT", {}, Exception("NOT NULL constraint failed"))
    )


def test_sqlite_path_parses_urls(tmp_path: Path) -> None:
    assert sqlite_path(f"sqlite:///{tmp_path}/x/c.db?timeout=5") == (tmp_path / "x" / "c.db")
    assert sqlite_path("sqlite:///:memory:") is None
    assert sqlite_path("postgresql://host/db") is None


def test_storage_file_of_sqlite_journal_and_memory(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    assert storage_file(optuna.create_study(storage=f"sqlite:///{db}")) == db.resolve()
    log = tmp_path / "log.jsonl"
    backend = JournalFileBackend(str(log))
    journal = optuna.create_study(storage=optuna.storages.JournalStorage(backend))
    assert storage_file(journal) == log.resolve()
    assert storage_file(optuna.create_study()) is None


def _stale_running_trial(tmp_path: Path) -> tuple[st.RetryingRDBStorage, optuna.Study]:
    """A study with one RUNNING trial whose last heartbeat is older than the grace period."""
    import datetime

    storage = st.open_storage(
        f"sqlite:///{tmp_path / 'h.db'}", heartbeat_interval=1, grace_period=1
    )
    assert isinstance(storage, st.RetryingRDBStorage)
    study = optuna.create_study(storage=storage)
    trial = study.ask()
    storage.record_heartbeat(trial._trial_id)
    engine = sqlalchemy.create_engine(f"sqlite:///{tmp_path / 'h.db'}")
    old = datetime.datetime.now() - datetime.timedelta(seconds=60)
    with engine.begin() as connection:  # the heartbeat of a minute ago, written as the DB does
        connection.execute(
            sqlalchemy.text("UPDATE trial_heartbeats SET heartbeat = :t"), {"t": old}
        )
    return storage, study


def test_after_an_outage_no_trial_is_stale_until_the_heartbeats_caught_up(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    storage, study = _stale_running_trial(tmp_path)
    study_id = study._study_id
    assert storage.outage_ended_at is None
    assert len(storage._get_stale_trial_ids(study_id)) == 1  # no outage seen: stale
    calls, flaky = _flaky(2)
    monkeypatch.setattr(st.time, "sleep", lambda s: None)
    monkeypatch.setattr(
        st.RetryingRDBStorage,
        "get_all_studies",
        st._retrying(flaky),
    )
    storage.get_all_studies()  # two failed tries, then the server is back
    assert calls[0] == 3 and storage.outage_ended_at is not None
    assert storage._get_stale_trial_ids(study_id) == []  # its worker may still be retrying
    optuna.storages.fail_stale_trials(study)
    assert study.trials[0].state == optuna.trial.TrialState.RUNNING
    hold = 1 + st.MAX_RETRY_WAIT
    storage.outage_ended_at -= hold + 0.1  # the heartbeats had their time
    assert len(storage._get_stale_trial_ids(study_id)) == 1
    optuna.storages.fail_stale_trials(study)
    assert study.trials[0].state == optuna.trial.TrialState.FAIL


def test_a_call_that_never_failed_marks_no_outage(tmp_path: Path) -> None:
    storage = st.RetryingRDBStorage(f"sqlite:///{tmp_path / 'a.db'}", retry_timeout=30)
    storage.get_all_studies()
    optuna.create_study(storage=storage).ask()
    assert storage.outage_ended_at is None
