"""Tests for optuna_cmfbo/storage.py: the file a study's data lives in."""

from __future__ import annotations

from pathlib import Path

import optuna

from optuna_cmfbo.storage import sqlite_path, storage_file


def test_sqlite_path_parses_urls(tmp_path: Path) -> None:
    assert sqlite_path(f"sqlite:///{tmp_path}/x/c.db?timeout=5") == (tmp_path / "x" / "c.db")
    assert sqlite_path("sqlite:///:memory:") is None
    assert sqlite_path("postgresql://host/db") is None


def test_storage_file_of_sqlite_journal_and_memory(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    assert storage_file(optuna.create_study(storage=f"sqlite:///{db}")) == db.resolve()
    log = tmp_path / "log.jsonl"
    backend = optuna.storages.journal.JournalFileBackend(str(log))
    journal = optuna.create_study(storage=optuna.storages.JournalStorage(backend))
    assert storage_file(journal) == log.resolve()
    assert storage_file(optuna.create_study()) is None
