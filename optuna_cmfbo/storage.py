"""Where a study's storage keeps its data on disk, for files kept next to it (e.g. checkpoints).

Optuna has no public accessor for a study's storage; :mod:`optuna_cmfbo._optuna_private` reads
it, and this module is the public face objectives use.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

from optuna_cmfbo import _optuna_private

if TYPE_CHECKING:
    import optuna

__all__ = ["sqlite_path", "storage_file"]


def sqlite_path(url: str) -> Path | None:
    """The absolute database file of a ``sqlite:///path`` URL; None for other or in-memory URLs."""
    match = re.fullmatch(r"sqlite:///(.+)", url)
    if match is None or match.group(1) in ("", ":memory:"):
        return None
    return Path(match.group(1).split("?", 1)[0]).resolve()


def storage_file(study: optuna.Study) -> Path | None:
    """The file the study's data lives in: its SQLite database or journal log (absolute).

    None for an in-memory study, a database server (PostgreSQL, MySQL) or a storage this function
    does not know.
    """
    url = _optuna_private.storage_url(study)
    database = sqlite_path(url) if url is not None else None
    if database is not None:
        return database
    journal = _optuna_private.journal_path(study)
    return None if journal is None else Path(journal).resolve()
