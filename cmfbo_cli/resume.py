"""Resuming a study: which trials a stopped run left RUNNING, and what the command says about it.

A run killed mid-trial (``kill -9``, a crash, a lost machine) leaves its trial RUNNING in the
storage. ``cmfbo optimize`` finds such trials two ways, and never touches a trial that a live
worker is running (several workers may share one study):

1. **Its worker is gone.** Each trial records which process runs it (the ``worker`` user
   attribute, :func:`this_worker`: host, pid, and, on Linux, the boot and the pid namespace).
   At start-up, a RUNNING trial whose worker is visible from here (same boot, same pid
   namespace) and whose process no longer exists, or is a younger process that reused the pid,
   is marked FAIL at once, with the ``fail_reason`` user attribute saying it was interrupted.
   This is the usual case: the run was stopped and the same command is run again on the same
   machine.
2. **Its worker stopped beating.** For a worker this process cannot see (another machine or
   container), Optuna's heartbeat decides: the storage is opened with ``heartbeat_interval``
   and ``grace_period``, and ``optuna.storages.fail_stale_trials`` (run at start-up, and by
   Optuna before each new trial) marks FAIL a RUNNING trial whose worker has not beaten for the
   grace period. The storage's ``heartbeat_stale_trial_callback`` prints a line for each.

:func:`describe` writes the one-line summary printed at start-up: ``resuming study '...': 3
finished trials kept (2 complete, 1 failed), 1 trial of a stopped run marked FAIL``.
"""

from __future__ import annotations

import datetime
import os
import socket
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from optuna_cmfbo import attributes

if TYPE_CHECKING:
    import optuna
    from optuna.trial import FrozenTrial

__all__ = [
    "FAIL_REASON",
    "WORKER",
    "Resumed",
    "describe",
    "fail_and_retry_trials_of",
    "fail_trials_of_stopped_runs",
    "this_worker",
    "worker_is_gone",
]

#: User attribute: the process that runs the trial (:func:`this_worker`).
WORKER = "worker"
#: User attribute: why a FAIL trial failed, written before it is marked FAIL
#: (``optuna_cmfbo.attributes.FAIL_REASON``; the GP samplers' log message quotes it).
FAIL_REASON = attributes.FAIL_REASON


def _read(path: str) -> str | None:
    try:
        return Path(path).read_text().strip()
    except OSError:
        return None


def _pid_namespace() -> str | None:
    try:
        return os.readlink("/proc/self/ns/pid")
    except OSError:
        return None


def _process_start(pid: int) -> float | None:
    """Start time of process ``pid`` (seconds since the epoch), on Linux; None if unknown."""
    stat = _read(f"/proc/{pid}/stat")
    boot = _read("/proc/stat")
    if stat is None or boot is None:
        return None
    try:
        ticks = int(stat.rsplit(")", 1)[1].split()[19])  # field 22, after "pid (comm)"
        btime = next(int(line.split()[1]) for line in boot.splitlines() if line.startswith("btime"))
        return btime + ticks / os.sysconf("SC_CLK_TCK")
    except (IndexError, ValueError, StopIteration, OSError):
        return None


def this_worker() -> dict[str, Any]:
    """The ``worker`` attribute of a trial run by this process."""
    worker: dict[str, Any] = {"host": socket.gethostname(), "pid": os.getpid()}
    boot_id = _read("/proc/sys/kernel/random/boot_id")
    namespace = _pid_namespace()
    if boot_id is not None and namespace is not None:
        worker |= {"boot_id": boot_id, "pid_namespace": namespace}
    return worker


def _pid_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    except OSError:
        return True  # cannot tell: assume alive
    return True


def worker_is_gone(worker: Any, started: datetime.datetime | None) -> bool:
    """Whether the process named by a ``worker`` attribute has certainly stopped.

    True only when this process can see that process's pids (same boot and pid namespace) and
    the pid is free, or holds a process started after the trial (a reused pid). Anything else
    (another machine or container, no /proc, a malformed attribute) is False: the heartbeat
    decides.
    """
    if not isinstance(worker, Mapping):
        return False
    here = this_worker()
    if "boot_id" not in here or worker.get("boot_id") != here["boot_id"]:
        return False
    if worker.get("pid_namespace") != here["pid_namespace"]:
        return False
    pid = worker.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    if pid == here["pid"]:
        return True  # this process has not started the trial: it is a stopped run's
    if not _pid_exists(pid):
        return True
    start = _process_start(pid)
    if start is None or started is None:
        return False
    return datetime.datetime.fromtimestamp(start) > started + datetime.timedelta(seconds=2)


@dataclass
class Resumed:
    """What a resumed study held at start-up."""

    finished: dict[str, int] = field(default_factory=dict)
    """Finished trials by state name (COMPLETE, PRUNED, FAIL), before this start-up's marking."""
    marked_fail: list[int] = field(default_factory=list)
    """Trials of stopped runs marked FAIL now (their worker is gone, or stopped beating)."""
    running_elsewhere: list[int] = field(default_factory=list)
    """RUNNING trials left alone: a live worker, or one whose heartbeat is not yet stale."""
    waiting: int = 0
    """Enqueued trials not started yet (a confirmation trial, say)."""


def fail_trials_of_stopped_runs(
    study: optuna.Study, storage: optuna.storages.BaseStorage
) -> Resumed:
    """Mark FAIL the RUNNING trials whose worker is gone, then the heartbeat-stale ones.

    Returns what the study holds (:class:`Resumed`). ``storage`` is the study's storage
    (public storage methods only: the trial ids come from the study name and trial numbers).
    """
    import optuna
    from optuna.exceptions import UpdateFinishedTrialError
    from optuna.trial import TrialState

    resumed = Resumed()
    trials = study.get_trials(deepcopy=False)
    for trial in trials:
        if trial.state.is_finished():
            resumed.finished[trial.state.name] = resumed.finished.get(trial.state.name, 0) + 1
        elif trial.state == TrialState.WAITING:
            resumed.waiting += 1
    study_id = storage.get_study_id_from_name(study.study_name)
    for trial in trials:
        if trial.state != TrialState.RUNNING:
            continue
        worker = trial.user_attrs.get(WORKER)
        if not isinstance(worker, Mapping) or not worker_is_gone(worker, trial.datetime_start):
            continue
        trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, trial.number)
        where = f"process {worker['pid']} on {worker.get('host', '?')}"
        try:
            storage.set_trial_user_attr(
                trial_id, FAIL_REASON, f"interrupted: its run ({where}) stopped mid-trial"
            )
            if storage.set_trial_state_values(trial_id, state=TrialState.FAIL):
                resumed.marked_fail.append(trial.number)
        except UpdateFinishedTrialError:
            pass  # it finished meanwhile after all
    before = {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))}
    optuna.storages.fail_stale_trials(study)
    after = {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))}
    resumed.marked_fail += sorted(before - after)
    resumed.running_elsewhere = sorted(after)
    return resumed


def fail_and_retry_trials_of(
    study: optuna.Study, storage: optuna.storages.BaseStorage, pid: int, why: str
) -> list[int]:
    """Mark FAIL the RUNNING trials of this machine's process ``pid``, which has stopped, and
    enqueue each once more (Optuna's retry callback, as the heartbeat would after its grace
    period); returns their numbers. ``why`` goes to ``fail_reason``.

    For a worker process started by this one that was killed: its parent knows at once, so
    the retry need not wait for the grace period (by then the others may have spent the budget).
    """
    import copy

    from optuna.exceptions import UpdateFinishedTrialError
    from optuna.trial import TrialState

    from optuna_cmfbo.storage import retry_callback

    retry = retry_callback(max_retry=1)
    here = this_worker()
    study_id = storage.get_study_id_from_name(study.study_name)
    failed = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = trial.user_attrs.get(WORKER)
        if not isinstance(worker, Mapping) or worker.get("pid") != pid:
            continue
        if any(worker.get(k) != here.get(k) for k in ("host", "boot_id", "pid_namespace")):
            continue
        trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, trial.number)
        try:
            storage.set_trial_user_attr(trial_id, FAIL_REASON, why)
            if not storage.set_trial_state_values(trial_id, state=TrialState.FAIL):
                continue
        except UpdateFinishedTrialError:
            continue  # finished meanwhile, or another worker's heartbeat check failed it
        retry(study, copy.deepcopy(storage.get_trial(trial_id)))
        failed.append(trial.number)
    return failed


def _count(n: int, what: str) -> str:
    return f"{n} {what}" + ("" if n == 1 else "s")


def describe(name: str, resumed: Resumed, spent: float, budget: float) -> str:
    """``resuming study 'x': 3 finished trials kept (2 complete, 1 failed), ...``."""
    from cmfbo_cli.progress import format_samples

    total = sum(resumed.finished.values())
    kinds = ", ".join(
        f"{n} {label}"
        for state, label in (("COMPLETE", "complete"), ("PRUNED", "pruned"), ("FAIL", "failed"))
        if (n := resumed.finished.get(state, 0))
    )
    parts = [_count(total, "finished trial") + " kept" + (f" ({kinds})" if kinds else "")]
    if resumed.marked_fail:
        n = len(resumed.marked_fail)
        parts.append(
            _count(n, "trial") + f" of a stopped run marked FAIL ({_numbers(resumed.marked_fail)})"
        )
    if resumed.running_elsewhere:
        n = len(resumed.running_elsewhere)
        numbers = _numbers(resumed.running_elsewhere)
        parts.append(
            _count(n, "trial") + f" still RUNNING in another worker, left alone ({numbers})"
        )
    if resumed.waiting:
        parts.append(_count(resumed.waiting, "queued trial"))
    spent_text = f"{format_samples(spent)} of {format_samples(budget)} samples spent"
    return f"resuming study {name!r}: " + ", ".join(parts) + f"; {spent_text}"


def _numbers(numbers: Sequence[int]) -> str:
    return ", ".join(f"#{n}" for n in numbers)


def stale_trial_line(trial: FrozenTrial, grace_period: int) -> str:
    """The line printed when the heartbeat marks a trial FAIL."""
    return (
        f"trial {trial.number} marked FAIL: its worker sent no heartbeat for {grace_period} s "
        "(a stopped run)"
    )
