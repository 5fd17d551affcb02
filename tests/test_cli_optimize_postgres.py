"""``cmfbo optimize --workers N`` on a real PostgreSQL server (tests/postgres.py starts one).

Synthetic objective (objectives.tasks.synthetic) with short sleeps: 4 workers without duplicate
proposals inside the budget, warm starts across workers through the artifact store, a worker
killed with SIGKILL, and the server restarted under running workers.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import pytest
from optuna.trial import FrozenTrial, TrialState

from cmfbo_cli import optimize as commands
from cmfbo_cli import resume
from cmfbo_cli.main import main
from objectives.tasks import artifacts
from optuna_cmfbo import attributes
from optuna_cmfbo.storage import open_storage
from tests.postgres import PostgresServer

ROOT = Path(__file__).resolve().parents[1]
STUDY = "synthetic-curriculum"
MAX_COST = 1000.0  # one synthetic evaluation at z = 1


def _vector(trial: FrozenTrial) -> np.ndarray:
    return np.array([trial.params[k] for k in sorted(trial.params)], dtype=float)


def _worker(trial: FrozenTrial) -> tuple[str, int]:
    """(host, pid) of the process that ran ``trial`` (the ``worker`` user attribute)."""
    worker = trial.user_attrs["worker"]
    return worker["host"], worker["pid"]


def _no_duplicates(trials: list[FrozenTrial]) -> None:
    """No two trials within 1e-3 (parameter units), except a retry and the trial it repeats."""
    for a, b in itertools.combinations(trials, 2):
        if "failed_trial" in b.system_attrs and b.system_attrs["failed_trial"] == a.number:
            continue  # a retry (RetryFailedTrialCallback) repeats its failed trial on purpose
        gap = float(np.max(np.abs(_vector(a) - _vector(b))))
        assert gap > 1e-3, (
            f"trials {a.number} and {b.number} have the same parameters: "
            + "; ".join(_describe(t) for t in (a, b))
        )


def _describe(trial: FrozenTrial) -> str:
    """What a failure of ``_no_duplicates`` needs to tell where a repeat came from."""
    return (
        f"trial {trial.number} {trial.state.name} params={trial.params} "
        f"system_attrs={trial.system_attrs} worker={trial.user_attrs.get('worker')} "
        f"phase={trial.user_attrs.get(attributes.PHASE)}"
    )


def _in_budget_cost(trials: list[FrozenTrial]) -> float:
    return sum(
        float(t.user_attrs.get(attributes.COST, 0.0))
        for t in trials
        if commands.CONFIRMATION not in t.user_attrs
    )


def _cli(url: str, *extra: str) -> subprocess.Popen[str]:
    argv = [sys.executable, "-m", "cmfbo_cli", "optimize", "synthetic", "--storage", url]
    return subprocess.Popen(
        [*argv, "--no-progress", *extra],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


def _wait_for(predicate: Any, timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        result = predicate()
        if result:
            return result
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_four_workers_share_the_budget_without_duplicates_and_warm_start_across_workers(
    postgres_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    budget = 3000.0
    store = tmp_path / "store"
    argv = ["optimize", "synthetic", "--storage", postgres_url, "--no-progress"]
    extra = ["--budget", str(budget), "--artifact-store", str(store), "--sleep-per-cost", "1"]
    extra.append("--no-confirm-within-budget")  # the search to the budget: what is checked here
    assert main([*argv, *extra, "--workers", "4"]) == 0
    assert capsys.readouterr().out.count(": pid ") == 4
    trials = optuna.load_study(study_name=STUDY, storage=postgres_url).trials
    assert {t.state for t in trials} == {TrialState.COMPLETE}
    _no_duplicates(trials)
    # The budget holds across the workers: over by at most one running trial per worker.
    assert budget <= _in_budget_cost(trials) <= budget + 4 * MAX_COST
    assert sum(commands.CONFIRMATION in t.user_attrs for t in trials) <= 1
    by_number = {t.number: t for t in trials}
    workers = {t.number: _worker(t) for t in trials}
    in_budget = {workers[t.number] for t in trials if commands.CONFIRMATION not in t.user_attrs}
    assert len(in_budget) == 4
    # Warm starts across workers: the source's checkpoint came from the artifact store (the
    # training worker's temporary copy was removed after the upload).
    across = [
        t
        for t in trials
        if attributes.WARM_STARTED_FROM in t.user_attrs
        and workers[t.user_attrs[attributes.WARM_STARTED_FROM]] != workers[t.number]
    ]
    assert across, "no trial warm-started from another worker's checkpoint"
    for t in across:
        source = by_number[t.user_attrs[attributes.WARM_STARTED_FROM]]
        assert source.user_attrs[attributes.CHECKPOINT].startswith(artifacts.ARTIFACT_PREFIX)
        assert (store / source.user_attrs[artifacts.CHECKPOINT_ARTIFACT]).is_file()


def test_a_worker_killed_mid_trial_is_failed_and_retried_once_and_the_others_go_on(
    postgres_url: str,
) -> None:
    process = _cli(
        postgres_url,
        *("--workers", "3", "--budget", "6000", "--sleep-per-cost", "4"),
        *("--heartbeat-interval", "1", "--grace-period", "3", "--no-confirm"),
    )
    assert process.stdout is not None
    pids = []
    for line in process.stdout:
        if ": pid " in line:
            pids.append(int(line.rsplit(" ", 1)[1]))
        if len(pids) == 3:
            break
    victim = pids[1]

    def victim_trial() -> FrozenTrial | None:
        try:
            study = optuna.load_study(study_name=STUDY, storage=postgres_url)
        except KeyError:
            return None
        finished = study.get_trials(states=(TrialState.COMPLETE,))
        if not finished:
            return None
        names = set(finished[0].params)
        for t in study.get_trials(states=(TrialState.RUNNING,)):
            # mid-trial: every parameter stored (the objective is training), at a fidelity whose
            # evaluation sleeps >= 0.7 s. NOTE: with only z stored, a kill between two
            # suggestions left the retry to sample the missing x (seen once in CI).
            if t.user_attrs.get("worker", {}).get("pid") == victim and set(t.params) == names:
                return t if t.params["z"] > 0.3 else None
        return None

    killed = _wait_for(victim_trial, 240, "a running trial of the victim at z > 0.3")
    os.kill(victim, signal.SIGKILL)
    killed_at = time.time()
    out, _ = process.communicate(timeout=300)
    assert process.returncode == 0, out
    assert f"pid {victim}) was killed by signal 9; its trial {killed.number} is failed" in out
    trials = optuna.load_study(study_name=STUDY, storage=postgres_url).trials
    assert trials[killed.number].state == TrialState.FAIL
    retries = [t for t in trials if t.system_attrs.get("failed_trial") == killed.number]
    assert len(retries) == 1  # retried once
    # (killed was read while the objective was still setting its parameters: compare with the
    # parameters stored by the time it was killed)
    assert retries[0].state == TrialState.COMPLETE
    assert retries[0].params == trials[killed.number].params and "z" in retries[0].params
    assert not any(t.state == TrialState.RUNNING for t in trials)
    assert [t.number for t in trials if t.state == TrialState.FAIL] == [killed.number]
    # The other workers carried on after the kill.
    later = [
        t for t in trials if t.datetime_complete and t.datetime_complete.timestamp() > killed_at
    ]
    assert len({_worker(t) for t in later}) >= 2
    _no_duplicates(trials)


def test_workers_ride_out_a_server_restart_and_lose_no_trial(
    postgres_server: PostgresServer, postgres_url: str
) -> None:
    process = _cli(
        postgres_url,
        *("--workers", "2", "--budget", "4000", "--sleep-per-cost", "2"),
        *("--heartbeat-interval", "1", "--grace-period", "20", "--no-confirm"),
    )

    def complete() -> list[FrozenTrial]:
        try:
            study = optuna.load_study(study_name=STUDY, storage=postgres_url)
        except KeyError:
            return []
        done = study.get_trials(states=(TrialState.COMPLETE,))
        return done if len(done) >= 6 else []

    before = _wait_for(complete, 240, "6 complete trials")
    postgres_server.restart(pause=3.0)
    out, _ = process.communicate(timeout=300)
    assert process.returncode == 0, out
    assert "retrying" in out  # the workers noticed the server was gone
    trials = optuna.load_study(study_name=STUDY, storage=postgres_url).trials
    for t in before:
        assert trials[t.number].state == TrialState.COMPLETE
        assert trials[t.number].value == t.value
    assert len([t for t in trials if t.state == TrialState.COMPLETE]) > len(before)
    assert not any(t.state == TrialState.RUNNING for t in trials)
    for t in trials:
        if t.state == TrialState.FAIL:  # a trial cut by the restart is retried
            assert any(r.system_attrs.get("failed_trial") == t.number for r in trials)
    assert _in_budget_cost(trials) >= 4000


def test_a_server_away_longer_than_the_retry_timeout_stops_with_one_clear_line(
    postgres_server: PostgresServer, postgres_url: str
) -> None:
    argv = ["--budget", "1500", "--sleep-per-cost", "2", "--no-confirm"]
    argv += ["--heartbeat-interval", "1", "--grace-period", "3", "--db-retry-timeout", "4"]
    process = _cli(postgres_url, *argv)
    storage = open_storage(postgres_url, heartbeat_interval=None, grace_period=None)

    def complete() -> list[FrozenTrial]:
        try:
            study = optuna.load_study(study_name=STUDY, storage=storage)
        except KeyError:
            return []
        done = study.get_trials(states=(TrialState.COMPLETE,))
        return done if len(done) >= 3 else []

    before = _wait_for(complete, 240, "3 complete trials")
    postgres_server.stop_server()
    stopped = time.monotonic()
    try:
        out, _ = process.communicate(timeout=120)
        away = time.monotonic() - stopped
    finally:
        postgres_server.start()
    assert process.returncode == 3, out
    assert "Traceback" not in out
    last = out.strip().splitlines()[-1]
    assert last.startswith("cmfbo optimize: the database of the study could not be reached for 4 s")
    assert "Connection refused" in last and last.endswith("rerun the same command to resume")
    assert away < 60  # it gave up after the timeout (plus the heartbeat's last try)
    # No finished trial lost, and the same command resumes the study, failing the trial the
    # stopped run left RUNNING (as after any stopped run; retried only if another worker's
    # heartbeat check failed it first).
    trials = optuna.load_study(study_name=STUDY, storage=storage).trials
    for t in before:
        assert trials[t.number].state == TrialState.COMPLETE
        assert trials[t.number].value == t.value
    cut = [t.number for t in trials if t.state == TrialState.RUNNING]
    resumed = _cli(postgres_url, *argv)
    out, _ = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, out
    trials = optuna.load_study(study_name=STUDY, storage=storage).trials
    assert not any(t.state == TrialState.RUNNING for t in trials)
    for number in cut:
        assert trials[number].state == TrialState.FAIL
        retried = any(r.system_attrs.get("failed_trial") == number for r in trials)
        reason = str(trials[number].user_attrs.get(resume.FAIL_REASON, ""))
        assert retried or reason.startswith("interrupted: its run"), reason
    assert _in_budget_cost(trials) >= 1500


def test_two_machines_run_one_confirmation_trial(postgres_url: str) -> None:
    # A budget that ends below z = 1: both commands want the confirmation at z = 1.
    processes = [
        _cli(postgres_url, "--budget", "600", "--sleep-per-cost", "1", "--seed", str(k))
        for k in range(2)
    ]
    outs = [p.communicate(timeout=300)[0] for p in processes]
    assert [p.returncode for p in processes] == [0, 0], outs
    trials = optuna.load_study(study_name=STUDY, storage=postgres_url).trials
    assert not any(t.state == TrialState.RUNNING for t in trials)
    confirmations = [t for t in trials if commands.CONFIRMATION in t.user_attrs]
    ran = [t for t in confirmations if t.state == TrialState.COMPLETE]
    if any(t.params.get("z") == 1.0 for t in trials if commands.CONFIRMATION not in t.user_attrs):
        # A trial reached z = 1 within the budget: a confirmation runs only if the GP's pick
        # was tried below z = 1 alone, and then still only one of the two commands runs it.
        assert len(ran) <= 1, [(t.number, t.state) for t in confirmations]
    else:
        assert len(ran) == 1, [(t.number, t.state) for t in confirmations]
    for t in confirmations:
        if t.state != TrialState.COMPLETE:
            assert t.state == TrialState.FAIL and t.user_attrs.get("cmfbo_withdrawn") is True
