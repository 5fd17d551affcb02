"""Tests for cmfbo_cli.resume: a stopped run's RUNNING trials are found and marked FAIL; a live
worker's trial is left alone."""

from __future__ import annotations

import datetime
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from cmfbo_cli import resume


@pytest.fixture
def live_process() -> Iterator[subprocess.Popen[bytes]]:
    process = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    time.sleep(0.2)
    try:
        yield process
    finally:
        process.kill()
        process.wait()


def _dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def _later() -> datetime.datetime:
    return datetime.datetime.now() + datetime.timedelta(seconds=5)


def test_worker_is_gone_only_when_certain(live_process: subprocess.Popen[bytes]) -> None:
    here = resume.this_worker()
    assert here["pid"] > 0 and here["host"]
    if "boot_id" not in here:
        pytest.skip("no /proc: only the heartbeat can tell")  # not Linux
    now = datetime.datetime.now()
    assert resume.worker_is_gone(here | {"pid": _dead_pid()}, now)
    assert resume.worker_is_gone(here, now)  # this process runs no trial yet
    assert not resume.worker_is_gone(here | {"pid": live_process.pid}, _later())
    # A live process that started after the trial holds a reused pid: the trial's is gone.
    earlier = datetime.datetime.now() - datetime.timedelta(hours=1)
    assert resume.worker_is_gone(here | {"pid": live_process.pid}, earlier)
    # Another machine, container or boot, or no attribute: the heartbeat decides.
    assert not resume.worker_is_gone(here | {"pid": _dead_pid(), "boot_id": "other"}, now)
    assert not resume.worker_is_gone(here | {"pid": _dead_pid(), "pid_namespace": "x"}, now)
    assert not resume.worker_is_gone({"pid": _dead_pid()}, now)
    assert not resume.worker_is_gone(None, now)


def _running(study: optuna.Study, worker: dict[str, object] | None) -> int:
    trial = study.ask()
    if worker is not None:
        trial.set_user_attr(resume.WORKER, worker)
    return trial.number


@pytest.mark.filterwarnings("ignore::optuna.exceptions.ExperimentalWarning")
@pytest.mark.filterwarnings("ignore:Heartbeat of storage:UserWarning")
def test_stopped_runs_trials_are_marked_fail_and_live_ones_kept(
    tmp_path: Path, live_process: subprocess.Popen[bytes]
) -> None:
    here = resume.this_worker()
    if "boot_id" not in here:
        pytest.skip("no /proc: only the heartbeat can tell")  # not Linux
    storage = optuna.storages.RDBStorage(
        f"sqlite:///{tmp_path / 's.db'}", heartbeat_interval=1, grace_period=1
    )
    study = optuna.create_study(storage=storage, study_name="s")
    study.enqueue_trial({})
    study.optimize(lambda t: 1.0, n_trials=1)
    dead = _running(study, here | {"pid": _dead_pid()})
    live = _running(study, here | {"pid": live_process.pid})
    silent = _running(study, None)  # another machine's worker that stopped beating
    study_id = storage.get_study_id_from_name("s")
    trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, silent)
    storage.record_heartbeat(trial_id)
    time.sleep(2.5)
    live_id = storage.get_trial_id_from_study_id_trial_number(study_id, live)
    storage.record_heartbeat(live_id)  # the live worker beats

    resumed = resume.fail_trials_of_stopped_runs(study, storage)

    assert resumed.finished == {"COMPLETE": 1}
    assert sorted(resumed.marked_fail) == [dead, silent]
    assert resumed.running_elsewhere == [live]
    trials = {t.number: t for t in study.get_trials()}
    assert trials[dead].state == TrialState.FAIL
    assert trials[dead].user_attrs[resume.FAIL_REASON].startswith("interrupted: its run")
    assert trials[silent].state == TrialState.FAIL
    assert trials[live].state == TrialState.RUNNING
    line = resume.describe("s", resumed, 150.0, 900.0)
    assert line == (
        "resuming study 's': 1 finished trial kept (1 complete), 2 trials of a stopped run "
        f"marked FAIL (#{dead}, #{silent}), 1 trial still RUNNING in another worker, left alone "
        f"(#{live}); 150 of 900 samples spent"
    )


def test_a_killed_workers_trial_is_failed_and_enqueued_once_more(tmp_path: Path) -> None:
    here = resume.this_worker()
    storage = optuna.storages.RDBStorage(f"sqlite:///{tmp_path / 's.db'}")
    study = optuna.create_study(storage=storage, study_name="s")
    killed = _dead_pid()
    other_machine = {**here, "host": "elsewhere", "pid": killed}
    cut = study.ask({"x": optuna.distributions.FloatDistribution(0, 1)})
    cut.set_user_attr(resume.WORKER, here | {"pid": killed})
    elsewhere = study.ask()
    elsewhere.set_user_attr(resume.WORKER, other_machine)  # same pid on another host

    failed = resume.fail_and_retry_trials_of(study, storage, killed, "killed by signal 9")

    assert failed == [cut.number]
    trials = study.get_trials()
    assert trials[cut.number].state == TrialState.FAIL
    assert trials[cut.number].user_attrs[resume.FAIL_REASON] == "killed by signal 9"
    assert trials[elsewhere.number].state == TrialState.RUNNING  # left to the heartbeat
    retries = [t for t in trials if t.system_attrs.get("failed_trial") == cut.number]
    assert len(retries) == 1 and retries[0].state == TrialState.WAITING
    assert resume.fail_and_retry_trials_of(study, storage, killed, "again") == []
    assert study.ask().params == cut.params  # the retry comes first, with the same parameters
