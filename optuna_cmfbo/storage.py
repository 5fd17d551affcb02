"""Storages for studies shared by many workers: heartbeat, one retry of a dead worker's trial,
and reconnecting to a database server that went away.

:func:`open_storage` turns a storage URL into what ``optuna.create_study(storage=...)`` takes:

* ``sqlite:///...``, ``postgresql+psycopg2://...`` (or ``postgresql://``), ``mysql+...://``: a
  :class:`RetryingRDBStorage` with Optuna's heartbeat (``heartbeat_interval``, ``grace_period``)
  and ``RetryHeartbeatStaleTrialCallback(max_retry)`` (``RetryFailedTrialCallback`` before
  Optuna 4.9): a RUNNING trial whose worker has not beaten for ``grace_period`` seconds (a
  machine that died, a worker killed with SIGKILL) is set to FAIL by the next worker that starts
  a trial, and enqueued once more with the same parameters and attributes. A missing database
  driver is a ``ValueError`` that says what to install.
* anything else (a journal file path, ...) is returned unchanged.

:class:`RetryingRDBStorage` retries a storage call that failed because the database server could
not be reached (SQLAlchemy ``OperationalError`` / ``InterfaceError``: a server restart, a network
cut): it waits 1, 2, 4, ... (at most 10) seconds between tries and gives up after
``retry_timeout`` seconds (default 300) with :class:`StorageUnavailableError`. Connections are
checked before use (``pool_pre_ping``), so after a server restart the first call reconnects.
Errors of another kind (bad data, a finished trial) are raised at once. Workers that start
together on an empty database race to create Optuna's tables; the loser tries again. Right after
an outage, the stale-trial check waits until the workers' heartbeats have caught up
(:meth:`RetryingRDBStorage._get_stale_trial_ids`), so a trial that ran through the outage is not
failed as if its worker had died.

:func:`sqlite_path` and :func:`storage_file` say where a study's data lives on disk, for files
kept next to it (e.g. checkpoints).
"""

from __future__ import annotations

import functools
import inspect
import logging
import re
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import optuna
from optuna.storages import RDBStorage, RetryFailedTrialCallback

from optuna_cmfbo import _optuna_private

__all__ = [
    "MAX_RETRY_WAIT",
    "sqlite_path",
    "storage_file",
    "RDB_SCHEMES",
    "RetryingRDBStorage",
    "StorageUnavailableError",
    "connection_error_reason",
    "is_rdb_url",
    "open_storage",
    "retry_callback",
]

_logger = logging.getLogger(__name__)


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


RDB_SCHEMES = ("sqlite", "postgresql", "postgres", "mysql", "mariadb", "oracle", "mssql")
"""URL schemes (before any ``+driver``) that :func:`open_storage` opens as an RDB storage."""

# Drivers SQLAlchemy loads for a URL without "+driver", and what to install for each.
_DRIVER_HINTS = {
    "postgresql": ("psycopg2", "pip install 'optuna-cmfbo[postgres]' (psycopg2-binary)"),
    "postgres": ("psycopg2", "pip install 'optuna-cmfbo[postgres]' (psycopg2-binary)"),
    "psycopg2": ("psycopg2", "pip install 'optuna-cmfbo[postgres]' (psycopg2-binary)"),
    "psycopg": ("psycopg", "pip install 'psycopg[binary]'"),
    "mysql": ("MySQLdb", "pip install mysqlclient (or use mysql+pymysql:// with pymysql)"),
    "pymysql": ("pymysql", "pip install pymysql"),
}

_RETRIED = (
    "create_new_study",
    "delete_study",
    "set_study_user_attr",
    "set_study_system_attr",
    "get_study_id_from_name",
    "get_study_name_from_id",
    "get_study_directions",
    "get_study_user_attrs",
    "get_study_system_attrs",
    "get_all_studies",
    "create_new_trial",
    "set_trial_param",
    "get_trial_id_from_study_id_trial_number",
    "get_trial_number_from_id",
    "get_trial_param",
    "set_trial_state_values",
    "set_trial_intermediate_value",
    "set_trial_user_attr",
    "set_trial_system_attr",
    "get_trial",
    "get_all_trials",
    "get_n_trials",
    "get_best_trial",
    # NOTE: Optuna's _CachedStorage calls these private methods of its backend directly.
    "_create_new_trial",
    "_get_best_trial_id",
    "_get_trials",
    "_set_trial_param",
)

_F = TypeVar("_F", bound=Callable[..., Any])


class StorageUnavailableError(optuna.exceptions.StorageInternalError):
    """The database server could not be reached for ``retry_timeout`` seconds."""


def is_rdb_url(url: str) -> bool:
    """Whether ``url`` names an SQLAlchemy database (``scheme[+driver]://...``)."""
    scheme = url.split("://", 1)[0] if "://" in url else ""
    return scheme.split("+", 1)[0].lower() in RDB_SCHEMES


def _connection_lost(exc: BaseException) -> bool:
    """Whether ``exc`` (or what it wraps) says the server could not be reached."""
    import sqlalchemy.exc

    if isinstance(exc, StorageUnavailableError):  # an inner call already gave up
        return False
    seen: BaseException | None = exc
    for _ in range(4):
        if seen is None:
            return False
        if isinstance(seen, (sqlalchemy.exc.OperationalError, sqlalchemy.exc.InterfaceError)):
            return True
        if isinstance(seen, sqlalchemy.exc.DBAPIError) and seen.connection_invalidated:
            return True
        seen = seen.__cause__ or seen.__context__
    return False


def connection_error_reason(exc: BaseException) -> str:
    """One line saying why the server could not be reached: the driver's own first line
    (``connection to server at "db", port 5432 failed: Connection refused``) when ``exc`` wraps
    a database error, else the first line of ``exc``.

    Optuna wraps the driver's error in a ``StorageInternalError`` whose own text ("invalid data
    in the commit, e.g. exceeding max length") does not describe a lost connection.
    """
    import sqlalchemy.exc

    seen: BaseException | None = exc
    for _ in range(6):
        if seen is None:
            break
        if isinstance(seen, sqlalchemy.exc.DBAPIError) and seen.orig is not None:
            text = str(seen.orig).strip()
            first = text.splitlines()[0].strip() if text else type(seen.orig).__name__
            return f"{type(seen.orig).__name__}: {first}"
        seen = seen.__cause__ or seen.__context__
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0].strip() if text else ''}".rstrip(": ")


_CREATION_RACE_MESSAGES = (
    "already exists",
    "duplicate key",
    "UNIQUE constraint failed",
    "Duplicate entry",
)


def _creation_race(exc: BaseException) -> bool:
    """Whether ``exc`` is another process creating the same tables (or the same schema
    version row) at the same moment."""
    import sqlalchemy.exc

    seen: BaseException | None = exc
    for _ in range(4):
        if seen is None:
            return False
        if isinstance(seen, (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError)):
            text = str(seen)
            # PostgreSQL ("already exists", "duplicate key"), SQLite ("UNIQUE constraint
            # failed: alembic_version.version_num"), MySQL ("Duplicate entry").
            return any(m in text for m in _CREATION_RACE_MESSAGES)
        seen = seen.__cause__ or seen.__context__
    return False


#: The longest wait, in seconds, between two tries of a storage call.
MAX_RETRY_WAIT = 10.0


def _retrying(method: _F) -> _F:
    @functools.wraps(method)
    def call(self: RetryingRDBStorage, *args: Any, **kwargs: Any) -> Any:
        deadline = time.monotonic() + self.retry_timeout
        wait = 1.0
        failed = False
        while True:
            try:
                result = method(self, *args, **kwargs)
            except Exception as exc:
                if not _connection_lost(exc):
                    raise
                failed = True
                left = deadline - time.monotonic()
                reason = connection_error_reason(exc)
                if left <= 0:
                    raise StorageUnavailableError(
                        f"the database of the study could not be reached for "
                        f"{self.retry_timeout:.0f} s (retry_timeout); last error: {reason}"
                    ) from exc
                _logger.warning(
                    "storage call %s failed, the database server is unreachable (%s); "
                    "retrying in %.0f s (giving up in %.0f s)",
                    method.__name__,
                    reason,
                    min(wait, left),
                    left,
                )
                time.sleep(min(wait, left))
                wait = min(2 * wait, MAX_RETRY_WAIT)
            else:
                if failed:
                    self.outage_ended_at = time.monotonic()
                return result

    return call  # type: ignore[return-value]


_record_heartbeat = _retrying(RDBStorage.record_heartbeat)
_stale_trial_ids = _retrying(_optuna_private.stale_trial_ids)


class RetryingRDBStorage(RDBStorage):
    """``RDBStorage`` whose calls wait for an unreachable database server (module docstring).

    Args:
        url: SQLAlchemy database URL.
        retry_timeout: seconds a call keeps retrying before ``StorageUnavailableError``; > 0.
        **kwargs: passed to ``RDBStorage`` (``heartbeat_interval``, ``grace_period``,
            ``engine_kwargs`` (``pool_pre_ping=True`` is added), ...).
    """

    def __init__(self, url: str, *, retry_timeout: float = 300.0, **kwargs: Any) -> None:
        if not (isinstance(retry_timeout, (int, float)) and retry_timeout > 0):
            raise ValueError(f"retry_timeout must be > 0, got retry_timeout={retry_timeout!r}")
        self.retry_timeout = float(retry_timeout)
        #: ``time.monotonic()`` when a call of this process last succeeded after the database
        #: could not be reached (None: never).
        self.outage_ended_at: float | None = None
        engine_kwargs = dict(kwargs.pop("engine_kwargs", None) or {})
        engine_kwargs.setdefault("pool_pre_ping", True)
        deadline = time.monotonic() + self.retry_timeout
        wait = 1.0
        while True:  # the server may also be down when a worker starts
            try:
                super().__init__(url, engine_kwargs=engine_kwargs, **kwargs)
                return
            except Exception as exc:
                if _creation_race(exc) and time.monotonic() < deadline:
                    # NOTE: workers starting together on an empty PostgreSQL database race to
                    # create Optuna's tables and types ("CREATE TYPE ... already exists"); the
                    # loser finds them made on the next try.
                    _logger.info("another worker is creating the tables; trying again")
                    time.sleep(0.5)
                    continue
                if not _connection_lost(exc):
                    raise
                reason = connection_error_reason(exc)
                if time.monotonic() + wait > deadline:
                    raise StorageUnavailableError(
                        f"the database of the study could not be reached for "
                        f"{self.retry_timeout:.0f} s (retry_timeout); last error: {reason}"
                    ) from exc
                _logger.warning("cannot reach the database (%s); retrying in %.0f s", reason, wait)
                time.sleep(wait)
                wait = min(2 * wait, MAX_RETRY_WAIT)
                self.outage_ended_at = time.monotonic()  # set for good once connected

    def _get_stale_trial_ids(self, study_id: int) -> list[int]:
        """Optuna's stale-trial check (``fail_stale_trials`` calls it), held back for a while
        after a database outage that this process saw.

        NOTE: during an outage no worker can beat, so every running trial's last heartbeat
        grows old; once the server is back, a worker's heartbeat thread may still be waiting
        out its retry (up to :data:`MAX_RETRY_WAIT` s) or its interval, and the first worker to
        start a trial would fail those live trials as stale (their worker then cannot tell its
        result: "Cannot tell a FAIL trial"). So for ``heartbeat_interval + MAX_RETRY_WAIT``
        seconds after this process's last retried call succeeded, no trial is stale; a trial
        whose worker really died is failed by the next check after that.
        """
        if self.outage_ended_at is not None and self.heartbeat_interval is not None:
            hold = float(self.heartbeat_interval) + MAX_RETRY_WAIT
            since = time.monotonic() - self.outage_ended_at
            if since < hold:
                _logger.info(
                    "not failing stale trials yet: the database was unreachable until %.0f s "
                    "ago and the workers' heartbeats may still be catching up (%.0f s)",
                    since,
                    hold,
                )
                return []
        return _stale_trial_ids(self, study_id)

    def record_heartbeat(self, trial_id: int) -> None:
        """A heartbeat, retried like every call; one that gives up is logged, not raised.

        NOTE: Optuna beats from a thread of its own, where an exception would print a traceback
        and end the heartbeat for good (the trial would later be failed as stale although it
        runs); the thread beats again after the next interval instead, and the worker's own
        storage calls report a database that stays away.
        """
        try:
            _record_heartbeat(self, trial_id)
        except StorageUnavailableError as exc:
            _logger.warning("the heartbeat of a running trial could not be recorded: %s", exc)


for _name in _RETRIED:
    if hasattr(RDBStorage, _name):
        setattr(RetryingRDBStorage, _name, _retrying(getattr(RDBStorage, _name)))


def _check_driver(url: str) -> None:
    scheme = url.split("://", 1)[0].lower()
    dialect, _, driver = scheme.partition("+")
    key = driver or dialect
    hint = _DRIVER_HINTS.get(key)
    if hint is None:
        return
    module, install = hint
    try:
        __import__(module)
    except ImportError:
        raise ValueError(
            f"a storage URL {scheme}://... needs the database driver {module!r}, which is not "
            f"installed: {install}"
        ) from None


def retry_callback(max_retry: int | None = 1) -> Callable[[optuna.Study, Any], None]:
    """Optuna's callback that enqueues a failed trial once more with the same parameters
    (``RetryHeartbeatStaleTrialCallback``, ``RetryFailedTrialCallback`` before Optuna 4.9): the
    retry carries the system attribute ``failed_trial``; at most ``max_retry`` retries per trial
    (None: no limit)."""
    retry = getattr(optuna.storages, "RetryHeartbeatStaleTrialCallback", None)
    if retry is None:  # NOTE: Optuna < 4.9
        retry = RetryFailedTrialCallback
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return retry(max_retry=max_retry)


def open_storage(
    url: str,
    *,
    heartbeat_interval: int | None = 30,
    grace_period: int | None = 120,
    max_retry: int | None = 1,
    retry_timeout: float = 300.0,
) -> optuna.storages.BaseStorage | str:
    """The storage for ``url``: see the module docstring.

    Args:
        url: an Optuna storage URL.
        heartbeat_interval: seconds between a running trial's heartbeats (None: no heartbeat,
            so no stale-trial detection).
        grace_period: seconds without a heartbeat after which a RUNNING trial is failed.
        max_retry: how many times a trial failed by the heartbeat is enqueued again (0: never).
        retry_timeout: see :class:`RetryingRDBStorage`.

    Raises:
        ValueError: a missing database driver, or bad heartbeat settings.
    """
    if not is_rdb_url(url):
        return url
    if heartbeat_interval is not None and heartbeat_interval < 1:
        raise ValueError(
            "heartbeat_interval must be None or >= 1, got "
            f"heartbeat_interval={heartbeat_interval!r}"
        )
    if grace_period is not None and grace_period < 1:
        raise ValueError(f"grace_period must be None or >= 1, got grace_period={grace_period!r}")
    if max_retry is not None and max_retry < 0:
        raise ValueError(f"max_retry must be None or >= 0, got max_retry={max_retry!r}")
    _check_driver(url)
    if url.lower().startswith("postgresql://") or url.lower().startswith("postgres://"):
        url = "postgresql+psycopg2://" + url.split("://", 1)[1]
    callback = None
    if heartbeat_interval is not None and max_retry != 0:
        callback = retry_callback(max_retry)
    # NOTE: Optuna 4.9 renamed failed_trial_callback to heartbeat_stale_trial_callback.
    params = inspect.signature(RDBStorage.__init__).parameters
    key = (
        "heartbeat_stale_trial_callback"
        if "heartbeat_stale_trial_callback" in params
        else "failed_trial_callback"
    )
    return RetryingRDBStorage(
        url,
        retry_timeout=retry_timeout,
        heartbeat_interval=heartbeat_interval,
        grace_period=grace_period,
        **{key: callback},
    )
