"""Tests for cmfbo_cli.optimize: ``cmfbo optimize``, its study names, resume and stale trials."""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import optuna
import pytest
from optuna.trial import TrialState

from cmfbo_cli import optimize as commands
from cmfbo_cli.main import build_parser, main
from optuna_cmfbo import attributes
from optuna_cmfbo.analysis import best_trial


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--storage", "sqlite//bad.db"], ["--storage", "'sqlite//bad.db'", "sqlite:///bad.db"]),
        (["--storage", "bad.db"], ["--storage", "'bad.db'", "sqlite:///bad.db"]),
        (
            ["--storage", "sqlite:///nonexistent_dir/x.db"],
            ["--storage", "'sqlite:///nonexistent_dir/x.db'", "no folder 'nonexistent_dir'"],
        ),
        (["--storage", "sqlite:///notes.txt"], ["--storage", "some other file"]),
        (["--budget", "-5"], ["--budget", "'-5'", "a number > 0"]),
        (["--budget", "inf"], ["--budget", "'inf'", "a number > 0"]),
        (["--preset", "huge"], ["--preset", "'huge'", "'study'"]),
        (["--sampler", "tpe"], ["--sampler", "'tpe'", "'cmfbo'"]),
        (["--fidelity-mode", "steps"], ["--fidelity-mode", "'steps'", "'curriculum'"]),
        (["--skill", "walk"], ["--skill", "deepmimic only"]),
        (["--study-name", " "], ["--study-name", "a non-empty name"]),
        (["--checkpoint-dir", "notes.txt"], ["--checkpoint-dir", "'notes.txt'", "existing file"]),
        (["--seed", "one"], ["--seed", "'one'"]),
        (["--seed", "-1"], ["--seed", "'-1'", ">= 0"]),
    ],
)
def test_bad_arguments_end_in_one_line_and_create_nothing(
    extra: list[str],
    expected: list[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    refuses: Callable[..., None],
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("not a database")
    refuses(["optimize", "morphology", *extra], *expected, where=tmp_path)


def test_a_server_url_without_its_driver_names_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, refuses: Callable[..., None]
) -> None:
    import sqlalchemy.dialects.postgresql.psycopg as psycopg_dialect

    def missing() -> None:
        raise ModuleNotFoundError("No module named 'psycopg'", name="psycopg")

    monkeypatch.setattr(psycopg_dialect.PGDialect_psycopg, "import_dbapi", staticmethod(missing))
    monkeypatch.chdir(tmp_path)
    url = "postgresql://user@localhost/cmfbo"
    refuses(
        ["optimize", "morphology", "--storage", url],
        "--storage",
        repr(url),
        "psycopg[binary]",
        "postgresql+psycopg2://",
        where=tmp_path,
    )


def test_deepmimic_skill_defaults_to_walk() -> None:
    args = build_parser().parse_args(["optimize", "deepmimic"])
    assert args.skill is None
    from cmfbo_cli._common import resolve_skill

    resolve_skill(args)
    assert commands.default_study_name(args) == "deepmimic-walk-study"


def _optimize(tmp_path: Path, *extra: str) -> int:
    storage = f"sqlite:///{tmp_path / 'cmfbo.db'}"
    return main(["optimize", "morphology", "--preset", "smoke", "--storage", storage, *extra])


def test_parser_knows_the_commands_and_derives_study_names() -> None:
    parser = build_parser()
    args = parser.parse_args(
        [
            "optimize",
            "deepmimic",
            "--skill",
            "backflip",
            "--sampler",
            "boca",
            "--fidelity-mode",
            "iterations",
            "--no-transfer",
        ]
    )
    assert (
        commands.default_study_name(args) == "deepmimic-backflip-study-boca-no-transfer-iterations"
    )
    args = parser.parse_args(["optimize", "morphology"])
    assert commands.default_study_name(args) == "morphology-study"
    assert args.storage == "sqlite:///cmfbo.db" and args.sampler == "cmfbo"
    with pytest.raises(SystemExit):
        parser.parse_args(["optimize", "morphology", "--preset", "huge"])


def test_optimize_runs_a_cmfbo_study_and_resumes_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _optimize(tmp_path, "--no-progress", "--budget", "300") == 0
    out = capsys.readouterr().out
    assert "fitted length scales" in out or "sensitivities" in out
    assert "new study 'morphology-smoke'" in out
    assert ", rollout workers per trial: 0" in out  # smoke: environments in the trial's process
    # One line per trial with its z, value, samples, stop reason and warm-start source.
    assert "trial 0 at z = 0.000: value " in out and " samples (stop: " in out
    assert "trained from scratch" in out
    storage = f"sqlite:///{tmp_path / 'cmfbo.db'}"
    study = optuna.load_study(study_name="morphology-smoke", storage=storage)
    first = study.get_trials(states=(TrialState.COMPLETE,))
    assert len(first) >= 2  # a smoke trial costs about 150 samples
    spent = sum(t.user_attrs[attributes.COST] for t in first)
    # 300 samples hold fewer than 8 trials at z = 1 (128 samples each): by default the search
    # runs to the budget, and a confirmation, if needed, beyond it.
    assert "the budget holds fewer than 8 trials at z = 1" in out
    assert spent >= 300
    assert commands.RESERVE_STOP not in study.user_attrs
    for trial in first:
        assert Path(trial.user_attrs[attributes.CHECKPOINT]).parent == (
            tmp_path / "cmfbo_checkpoints" / "morphology-smoke"
        )
        if commands.CONFIRMATION in trial.user_attrs:  # the budget ended below z = 1
            source = trial.user_attrs[commands.CONFIRMATION]
            assert trial.params["z"] == 1.0
            assert trial.user_attrs[attributes.WARM_STARTED_FROM] == source
        else:
            assert trial.user_attrs[attributes.PHASE] in ("startup", "cmfbo")
    # The study always ends with an answer at full difficulty.
    assert best_trial(study).params["z"] == 1.0
    assert "best trial at full difficulty: #" in out
    # The same command with a larger budget continues the same study, to that budget.
    larger = spent + 300
    assert _optimize(tmp_path, "--no-progress", "--budget", str(larger)) == 0
    again = optuna.load_study(study_name="morphology-smoke", storage=storage).trials
    assert len(again) > len(first)
    assert [t.params for t in again[: len(first)]] == [t.params for t in first]
    assert sum(t.user_attrs[attributes.COST] for t in again) >= larger
    assert sum(commands.CONFIRMATION in t.user_attrs for t in again) <= 1
    # Settings that differ from the stored study are refused.
    assert (
        _optimize(
            tmp_path, "--no-progress", "--study-name", "morphology-smoke", "--sampler", "gp-ucb"
        )
        == 2
    )


def test_resume_says_what_it_found_and_fails_a_stopped_runs_trial(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    import subprocess
    import sys

    from cmfbo_cli import resume

    assert _optimize(tmp_path, "--no-progress", "--budget", "100") == 0
    url = f"sqlite:///{tmp_path / 'cmfbo.db'}"
    study = optuna.load_study(study_name="morphology-smoke", storage=url)
    finished = len(study.trials)
    stopped = subprocess.Popen([sys.executable, "-c", "pass"])
    stopped.wait()
    orphan = study.ask()  # the trial of a run killed mid-trial on this machine
    orphan.set_user_attr(resume.WORKER, resume.this_worker() | {"pid": stopped.pid})
    spent = sum(t.user_attrs.get(attributes.COST, 0.0) for t in study.trials)
    capsys.readouterr()
    with caplog.at_level("WARNING", logger="optuna_cmfbo._gp_sampler"):
        assert _optimize(tmp_path, "--no-progress", "--budget", str(spent + 50)) == 0
    out = capsys.readouterr().out
    plural = "" if finished == 1 else "s"
    assert (
        f"resuming study 'morphology-smoke': {finished} finished trial{plural} kept "
        f"({finished} complete), 1 trial of a stopped run marked FAIL (#{orphan.number})"
    ) in out
    trial = optuna.load_study(study_name="morphology-smoke", storage=url).trials[orphan.number]
    assert trial.state == TrialState.FAIL
    assert f"trial {orphan.number} is left out of the GP: interrupted: its run" in caplog.text


@pytest.mark.filterwarnings("ignore:Heartbeat of storage:UserWarning")
def test_optimize_fails_trials_left_running_by_a_dead_worker(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(commands, "HEARTBEAT_INTERVAL", 1)
    monkeypatch.setattr(commands, "GRACE_PERIOD", 1)
    assert _optimize(tmp_path, "--no-progress", "--budget", "100") == 0
    url = f"sqlite:///{tmp_path / 'cmfbo.db'}"
    storage = optuna.storages.RDBStorage(url, heartbeat_interval=1, grace_period=1)
    study = optuna.load_study(study_name="morphology-smoke", storage=storage)
    orphan = study.ask()  # a worker that started a trial, beat once and died
    storage.record_heartbeat(orphan._trial_id)
    time.sleep(2.5)
    spent = sum(t.user_attrs.get(attributes.COST, 0.0) for t in study.trials)
    assert _optimize(tmp_path, "--no-progress", "--budget", str(spent + 50)) == 0
    states = {
        t.number: t.state
        for t in optuna.load_study(study_name="morphology-smoke", storage=url).trials
    }
    assert states[orphan.number] == TrialState.FAIL


def _study_of_points(
    points: list[tuple[float, float]],
) -> tuple[
    optuna.Study,
    Callable[[optuna.Trial], float],
    list[dict[str, float]],
    Callable[[float, float], float],
]:
    """A study of ``(x, z)`` trials of f(x, z) = 1 - 4 (x - 0.7)^2 - 0.5 z, the objective that
    evaluates f and records each (z, x) it is asked, that record, and f."""
    from optuna.distributions import BaseDistribution, FloatDistribution
    from optuna.trial import create_trial

    study = optuna.create_study(direction="maximize")
    dists: dict[str, BaseDistribution] = {
        "z": FloatDistribution(0.0, 1.0),
        "x": FloatDistribution(0.0, 1.0),
    }

    def f(x: float, z: float) -> float:
        return 1.0 - 4.0 * (x - 0.7) ** 2 - 0.5 * z

    for x, z in points:
        study.add_trial(create_trial(params={"z": z, "x": x}, distributions=dists, value=f(x, z)))
    seen: list[dict[str, float]] = []

    def objective(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0)
        x = trial.suggest_float("x", 0.0, 1.0)
        seen.append({"z": z, "x": x})
        return f(x, z)

    return study, objective, seen, f


def test_confirmation_reruns_the_gps_best_candidate_at_z_1() -> None:
    """Budget over before any z = 1 trial: the confirmation is the x the GP predicts best at
    z = 1, not the best value at the highest z reached (a lone, poor x there)."""
    points = [(x, 0.0) for x in (0.0, 0.2, 0.4, 0.6, 0.7, 0.8, 1.0)] + [(0.3, 0.25), (0.1, 0.5)]
    study, objective, seen, _ = _study_of_points(points)

    commands._confirm_at_full_difficulty(study, objective, transfer=False)
    assert len(seen) == 1 and seen[0]["z"] == 1.0
    assert 0.6 <= seen[0]["x"] <= 0.8  # the old rule would have re-run x = 0.1 (z = 0.5)
    confirmation = study.trials[-1]
    source = study.trials[confirmation.user_attrs[commands.CONFIRMATION]]
    assert source.params["x"] == seen[0]["x"]
    commands._confirm_at_full_difficulty(study, objective, transfer=False)
    assert len(seen) == 1  # a trial at z = 1 exists now: nothing more to confirm


@pytest.mark.parametrize(("x_at_z1", "confirmed"), [(0.1, True), (0.7, False)])
def test_a_better_predicted_x_never_tried_at_z_1_is_confirmed_once(
    x_at_z1: float, confirmed: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    """A z = 1 trial exists, but the GP predicts an x tried only below z = 1 better there (the
    morphology comparison's seeds that found their best body at z = 0): that x is confirmed;
    when the z = 1 trial is the predicted best (its x), nothing is."""
    points = [(x, 0.0) for x in (0.0, 0.2, 0.4, 0.6, 0.7, 0.8, 1.0)] + [(0.3, 0.5), (x_at_z1, 1.0)]
    study, objective, seen, f = _study_of_points(points)

    commands._confirm_at_full_difficulty(study, objective, transfer=False)
    out = capsys.readouterr().out
    if not confirmed:
        assert seen == [] and len(study.trials) == len(points)
        return
    assert len(seen) == 1 and seen[0]["z"] == 1.0 and 0.6 <= seen[0]["x"] <= 0.8
    source = study.trials[study.trials[-1].user_attrs[commands.CONFIRMATION]]
    assert source.params["z"] == 0.0 and source.params["x"] == seen[0]["x"]
    assert f"better at full difficulty than the best trial there ({f(0.1, 1.0):.4g})" in out
    commands._confirm_at_full_difficulty(study, objective, transfer=False)
    assert len(seen) == 1  # one confirmation per study


def test_a_second_process_withdraws_its_confirmation_when_a_lower_one_already_runs() -> None:
    """The race CI once hit: process A enqueued confirmation #n and popped it (RUNNING) while
    process B enqueued #n+1. B must withdraw its own and run nothing, not run a second one."""
    from optuna.distributions import BaseDistribution, FloatDistribution
    from optuna.trial import create_trial

    study = optuna.create_study(direction="maximize")
    dists: dict[str, BaseDistribution] = {
        "z": FloatDistribution(0.0, 1.0),
        "x": FloatDistribution(0.0, 1.0),
    }
    for x in (0.1, 0.5, 0.9):
        study.add_trial(create_trial(params={"z": 0.0, "x": x}, distributions=dists, value=x))
    enqueue = study.enqueue_trial

    def enqueue_after_process_a(
        params: dict[str, Any],
        user_attrs: dict[str, Any] | None = None,
        skip_if_exists: bool = False,
    ) -> None:
        # Process A gets in first: its confirmation is enqueued and popped before B's is written.
        enqueue(params, user_attrs={commands.CONFIRMATION: 2, "cmfbo_confirmation_token": "a"})
        study.ask()  # A's trial: now RUNNING
        enqueue(params, user_attrs=user_attrs, skip_if_exists=skip_if_exists)

    study.enqueue_trial = enqueue_after_process_a  # type: ignore[method-assign]
    seen: list[float] = []

    def objective(trial: optuna.Trial) -> float:
        seen.append(trial.suggest_float("z", 0.0, 1.0))
        return trial.suggest_float("x", 0.0, 1.0)

    commands._confirm_at_full_difficulty(
        study, objective, transfer=False, study_storage=study._storage
    )
    assert seen == []  # B ran nothing: A's runs
    a, b = study.trials[3], study.trials[4]
    assert a.state == TrialState.RUNNING and b.state == TrialState.FAIL
    assert b.user_attrs.get("cmfbo_withdrawn") is True
    assert len(study.trials) == 5  # and sampled no new trial either


def test_a_failing_trial_gets_one_line_with_its_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from cmfbo_cli import resume
    from objectives.tasks import morphology

    real = morphology.train_morphology
    calls = []

    def crash_once(*args: object, **kwargs: object) -> object:
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("a rollout worker died")
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(morphology, "train_morphology", crash_once)
    assert _optimize(tmp_path, "--no-progress", "--budget", "100", "--no-confirm") == 0
    captured = capsys.readouterr()
    assert "trial 0 at z = 0.000: FAILED, raised RuntimeError: a rollout worker died" in (
        captured.out
    )
    assert "Traceback" not in captured.err and "Trial 0 failed" not in captured.err
    study = optuna.load_study(
        study_name="morphology-smoke", storage=f"sqlite:///{tmp_path / 'cmfbo.db'}"
    )
    assert study.trials[0].user_attrs[resume.FAIL_REASON] == (
        "raised RuntimeError: a rollout worker died"
    )
    assert study.trials[1].state == TrialState.COMPLETE


def test_a_resumed_study_proposes_what_an_uninterrupted_one_would(tmp_path: Path) -> None:
    """Stopped after a few trials and resumed, the study's trials equal one run to the end."""

    def run(folder: Path, budget: float) -> list[optuna.trial.FrozenTrial]:
        url = f"sqlite:///{folder / 'cmfbo.db'}"
        argv = ["optimize", "morphology", "--preset", "smoke", "--storage", url]
        assert main([*argv, "--no-progress", "--no-confirm", "--budget", str(budget)]) == 0
        return optuna.load_study(study_name="morphology-smoke", storage=url).trials

    for name in ("whole", "resumed"):
        (tmp_path / name).mkdir()
    whole = run(tmp_path / "whole", 700)
    first = run(tmp_path / "resumed", 250)
    resumed = run(tmp_path / "resumed", 700)
    assert 2 <= len(first) < len(whole) and len(whole) >= 4  # startup and GP trials
    assert [t.params for t in resumed] == [t.params for t in whole]
    assert [t.value for t in resumed] == [t.value for t in whole]


def test_report_counts_full_difficulty_with_the_analysis_tolerance(
    capsys: pytest.CaptureFixture[str],
) -> None:
    study = optuna.create_study(direction="maximize")
    z = optuna.distributions.FloatDistribution(0.0, 1.0)
    for value in (1.0, 1.0 - 1e-12, 0.5):  # 1 - 1e-12 is z_max to analysis.best_trial too
        study.add_trial(
            optuna.trial.create_trial(params={"z": value}, distributions={"z": z}, value=value)
        )
    commands._print_report(study)
    out = capsys.readouterr().out
    assert "complete trials at full difficulty (z = 1): 2 of 3" in out
    assert best_trial(study).number == 0


def test_dashboard_command_names_the_storage_and_the_artifact_folder() -> None:
    assert commands.dashboard_command("sqlite:///cmfbo.db", "cmfbo_artifacts") == (
        "optuna-dashboard sqlite:///cmfbo.db --artifact-dir cmfbo_artifacts"
    )
    assert commands.dashboard_command("sqlite:///my runs/a.db", None) == (
        "optuna-dashboard 'sqlite:///my runs/a.db'"
    )


def test_optimize_prints_the_dashboard_command_and_uploads_trial_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("optuna_dashboard")
    from optuna.artifacts import get_all_artifact_meta

    assert _optimize(tmp_path, "--no-progress", "--budget", "300") == 0
    storage = f"sqlite:///{tmp_path / 'cmfbo.db'}"
    artifacts = tmp_path / "cmfbo_artifacts"
    out = capsys.readouterr().out
    line = f"look at it while it runs: optuna-dashboard {storage} --artifact-dir {artifacts}"
    assert line in out.splitlines()
    assert out.index(line) < out.index("trial 0")  # at the start, before the first trial ends
    study = optuna.load_study(study_name="morphology-smoke", storage=storage)
    for trial in study.get_trials(states=(TrialState.COMPLETE,)):
        names = {m.filename for m in get_all_artifact_meta(trial, storage=study._storage)}
        assert {"learning_curve.csv", "learning_curve.png", "gait.png"} <= names
    assert "cmfbo_answer" in study.user_attrs  # the dashboard figures were saved
    assert _optimize(tmp_path, "--no-progress", "--budget", "300") == 0  # budget spent: no trial
    again = capsys.readouterr().out.splitlines()
    assert f"look at it: optuna-dashboard {storage} --artifact-dir {artifacts}" in again
    assert not any("while it runs" in line or line.startswith("trial ") for line in again)


def test_ei_threshold_reaches_the_sampler_is_kept_with_the_study_and_is_checked(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import optuna_cmfbo.sampler as sampler_module

    seen: list[str] = []
    original = sampler_module.progressive_acquisition

    def spy(*args: object, **kwargs: object) -> object:
        seen.append(str(kwargs["ei_threshold"]))
        return original(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(sampler_module, "progressive_acquisition", spy)
    url = f"sqlite:///{tmp_path / 's.db'}"
    argv = ["optimize", "synthetic", "--storage", url, "--no-progress", "--budget", "2000"]
    assert main([*argv, "--ei-threshold", "observed"]) == 0
    assert seen and set(seen) == {"observed"}  # every model-based proposal
    study = optuna.load_study(study_name="synthetic-curriculum", storage=url)
    assert study.user_attrs["ei_threshold"] == "observed"
    capsys.readouterr()
    seen.clear()
    # resumed without it: the study's own threshold, not the synthetic objective's default
    assert main([*argv, "--budget", "8000"]) == 0
    assert seen and set(seen) == {"observed"}
    assert main([*argv, "--budget", "9000", "--ei-threshold", "mean"]) == 2  # another study's
    assert "ei_threshold" in capsys.readouterr().err
    assert main([*argv, "--sampler", "boca", "--ei-threshold", "observed"]) == 2
    assert "--ei-threshold" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("objective", "sampler", "saved", "expected"),
    [
        ("morphology", "cmfbo", None, "observed"),  # a new study of a noisy RL objective
        ("deepmimic", "cmfbo", None, "observed"),
        ("synthetic", "cmfbo", None, "mean"),  # noise-free
        ("morphology", "boca", None, "mean"),  # not CMFBO's option
        ("morphology", "cmfbo", {}, "mean"),  # a study made when "mean" was every default
        ("synthetic", "cmfbo", {"ei_threshold": "observed"}, "observed"),  # the study's own
    ],
)
def test_the_default_ei_threshold_is_the_studys_own_or_the_objectives(
    objective: str, sampler: str, saved: dict[str, str] | None, expected: str
) -> None:
    from types import SimpleNamespace

    from cmfbo_cli.optimize import default_ei_threshold

    args = argparse.Namespace(objective=objective, sampler=sampler)
    study = None if saved is None else SimpleNamespace(user_attrs=saved)
    assert default_ei_threshold(args, study) == expected


@pytest.mark.parametrize(
    ("option", "budget"),
    [
        ("--no-confirm-within-budget", 1500.0),  # 1.5 evaluations at z = 1 (each costs 100-1000)
        ("--confirm-within-budget", 6000.0),  # the default; room kept for the confirmation
    ],
)
def test_workers_share_one_sqlite_study_budget_and_one_confirmation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str, budget: float
) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    argv = ["optimize", "synthetic", "--storage", url, "--no-progress", "--budget", str(budget)]
    argv.append(option)
    assert main([*argv, "--workers", "2", "--sleep-per-cost", "0.5"]) == 0
    out = capsys.readouterr().out
    assert out.count(": pid ") == 2
    study = optuna.load_study(study_name="synthetic-curriculum", storage=url)
    trials = study.trials
    assert {t.state for t in trials} == {TrialState.COMPLETE}
    confirmations = [t for t in trials if commands.CONFIRMATION in t.user_attrs]
    in_budget = [t for t in trials if commands.CONFIRMATION not in t.user_attrs]
    spent = sum(t.user_attrs[attributes.COST] for t in in_budget)
    assert len(confirmations) <= 1
    if commands.reserve_stopped(study, budget):
        # The search stopped with room for the confirmation and for the trial still running
        # in the other worker; two workers finishing at once may each start one more.
        assert option == "--confirm-within-budget" and len(confirmations) == 1
        assert spent + confirmations[0].user_attrs[attributes.COST] <= budget + 1000
    else:
        # The budget holds across workers: over by at most one running trial per worker.
        assert budget <= spent <= budget + 2 * 1000
    assert len({t.user_attrs["worker"]["pid"] for t in in_budget}) == 2
    store = tmp_path / "s_artifacts"
    for t in trials:
        assert (store / t.user_attrs["checkpoint_artifact"]).is_file()
    # Rerunning the finished study starts no workers' trials and no second confirmation.
    assert main([*argv, "--workers", "2"]) == 0
    again = optuna.load_study(study_name="synthetic-curriculum", storage=url).trials
    assert len(again) == len(trials)


def test_by_default_the_answer_at_z_1_is_inside_the_budget_and_the_old_way_is_an_option(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    budget = 8000.0  # 8 evaluations at z = 1, the least that turns the reserve on by default
    argv = ["optimize", "synthetic", "--storage", url, "--no-progress", "--budget", str(budget)]
    assert main(argv) == 0  # --confirm-within-budget is the default at this budget
    out = capsys.readouterr().out
    study = optuna.load_study(study_name="synthetic-curriculum", storage=url)
    assert study.user_attrs[commands.RESERVE_STOP] == budget
    confirmations = [t for t in study.trials if commands.CONFIRMATION in t.user_attrs]
    assert len(confirmations) == 1 and confirmations[0].state == TrialState.COMPLETE
    assert confirmations[0].params["z"] == 1.0
    spent = sum(t.user_attrs[attributes.COST] for t in study.trials)  # the confirmation's too
    assert spent <= budget
    assert "at z = 1, within the budget" in out
    assert "confirmation trials at z = 1 run within the budget" in out
    # A rerun (with or without the option) neither resumes the search nor confirms again.
    n = len(study.trials)
    for option in ([], ["--no-confirm-within-budget"]):
        assert main([*argv, *option]) == 0
        assert len(optuna.load_study(study_name="synthetic-curriculum", storage=url).trials) == n
    # A larger budget resumes the search, to that budget: the study's one confirmation has run,
    # so no room is kept for another.
    larger = ["--budget", str(budget + 4000)]
    assert main([*argv, *larger]) == 0
    again = optuna.load_study(study_name="synthetic-curriculum", storage=url).trials
    assert len(again) > n
    assert sum(t.user_attrs[attributes.COST] for t in again) >= budget + 4000
    assert sum(commands.CONFIRMATION in t.user_attrs for t in again) == 1
    # --no-confirm-within-budget: the search spends the budget, the confirmation comes after it.
    other = [*argv, "--study-name", "old-way", "--no-confirm-within-budget"]
    assert main(other) == 0
    out = capsys.readouterr().out
    study = optuna.load_study(study_name="old-way", storage=url)
    assert commands.RESERVE_STOP not in study.user_attrs
    confirmations = [t for t in study.trials if commands.CONFIRMATION in t.user_attrs]
    searched = sum(t.user_attrs[attributes.COST] for t in study.trials if t not in confirmations)
    assert searched >= budget
    if confirmations:  # the budget ended with no trial at z = 1 answering the GP's pick
        assert "at z = 1, beyond the budget" in out
        assert "confirmation trials at z = 1 run after the budget" in out


def test_the_reserve_is_on_by_default_where_the_budget_holds_8_trials_at_z_1() -> None:
    assert commands.confirm_within_budget(None, 8000.0, 1000.0)
    assert not commands.confirm_within_budget(None, 7999.0, 1000.0)
    assert commands.confirm_within_budget(True, 1500.0, 1000.0)  # asked for: kept
    assert not commands.confirm_within_budget(False, 1e9, 1000.0)
    args = build_parser().parse_args(["optimize", "synthetic"])
    assert args.confirm_within_budget is None


def test_no_confirm_with_confirm_within_budget_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    argv = ["optimize", "synthetic", "--storage", url, "--no-progress", "--no-confirm"]
    assert main([*argv, "--confirm-within-budget"]) == 2
    err = capsys.readouterr().err
    assert "--confirm-within-budget" in err and "--no-confirm" in err
    assert "Traceback" not in err
    assert not (tmp_path / "s.db").exists() or not optuna.get_all_study_summaries(url)


def test_a_reserve_stop_holds_for_its_budget_and_smaller_ones_only() -> None:
    study = optuna.create_study()
    assert not commands.reserve_stopped(study, 300.0)
    study.set_user_attr(commands.RESERVE_STOP, 300.0)
    assert commands.reserve_stopped(study, 300.0) and commands.reserve_stopped(study, 200.0)
    assert not commands.reserve_stopped(study, 300.5)
    study.set_user_attr(commands.RESERVE_STOP, True)  # as written before it held the budget
    assert commands.reserve_stopped(study, 1e9)


@pytest.mark.parametrize(("running", "searched"), [(0, 4), (1, 3)])
def test_the_confirmation_reserve_keeps_room_for_trials_running_elsewhere(
    running: int, searched: int
) -> None:
    """Budget 800, trials of cost 100, a trial's cost reserved for the confirmation and one
    for each trial still running in another worker: 300 spent, the search stops once the
    budget left is below (running + 2) x 100."""
    from optuna.distributions import BaseDistribution, FloatDistribution

    space: dict[str, BaseDistribution] = {
        "x": FloatDistribution(0.0, 1.0),
        "z": FloatDistribution(0.0, 1.0),
    }
    study = optuna.create_study(direction="maximize")
    for x in (0.1, 0.5, 0.9):
        study.add_trial(
            optuna.trial.create_trial(
                params={"x": x, "z": 0.0},
                distributions=space,
                value=x,
                user_attrs={attributes.COST: 100.0},
            )
        )
    for _ in range(running):
        study.ask()  # RUNNING: another worker's trial

    def objective(trial: optuna.trial.Trial) -> float:
        trial.suggest_float("x", 0.0, 1.0)
        trial.suggest_float("z", 0.0, 1.0)
        trial.set_user_attr(attributes.COST, 100.0)
        return 0.5

    for _ in range(10):
        study.enqueue_trial({"x": 0.3, "z": 0.0})
    reserve = commands.ConfirmationReserve(800.0, 100.0)
    study.optimize(objective, n_trials=10, callbacks=[reserve])
    ran = [t for t in study.trials if t.number >= 3 + running and t.state == TrialState.COMPLETE]
    assert len(ran) == searched
    assert study.user_attrs[commands.RESERVE_STOP] == 800.0
    assert reserve.firing_pick(study) is not None
    # Once the study's one confirmation has run (a study resumed with a larger budget), there is
    # nothing to keep room for: the rule no longer fires.
    study.add_trial(
        optuna.trial.create_trial(
            params={"x": 0.9, "z": 1.0},
            distributions=space,
            value=0.9,
            user_attrs={attributes.COST: 100.0, commands.CONFIRMATION: 2},
        )
    )
    assert reserve.firing_pick(study) is None
    with pytest.raises(ValueError, match="budget"):
        commands.ConfirmationReserve(math.inf, 100.0)


def test_a_killed_trials_retry_left_waiting_at_a_spent_budget_runs_once_and_nothing_more(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import subprocess
    import sys

    from cmfbo_cli import resume

    url = f"sqlite:///{tmp_path / 's.db'}"
    argv = ["optimize", "synthetic", "--storage", url, "--no-progress", "--no-confirm"]
    assert main([*argv, "--budget", "1500"]) == 0
    study = optuna.load_study(study_name="synthetic-curriculum", storage=url)
    spent = sum(t.user_attrs[attributes.COST] for t in study.trials)
    # A worker killed mid-trial after the others spent the budget: its trial is failed and
    # retried (WAITING), and nobody is left to pop the retry.
    template = study.trials[-1]
    orphan = study.ask(fixed_distributions=template.distributions)
    stopped = subprocess.Popen([sys.executable, "-c", "pass"])
    stopped.wait()
    orphan.set_user_attr(resume.WORKER, resume.this_worker() | {"pid": stopped.pid})
    storage = study._storage
    assert resume.fail_and_retry_trials_of(study, storage, stopped.pid, "killed") == [orphan.number]
    n_before = len(study.trials)
    capsys.readouterr()
    assert main([*argv, "--budget", str(spent)]) == 0  # the budget is spent
    out = capsys.readouterr().out
    trials = optuna.load_study(study_name="synthetic-curriculum", storage=url).trials
    assert len(trials) == n_before  # the retry ran; no new trial
    retry = trials[-1]
    assert retry.system_attrs["failed_trial"] == orphan.number
    assert retry.state == TrialState.COMPLETE
    assert retry.params == trials[orphan.number].params
    assert f"trial #{retry.number} retries failed trial #{orphan.number}" in out
    assert main([*argv, "--budget", str(spent)]) == 0  # nothing left to run
    assert len(optuna.load_study(study_name="synthetic-curriculum", storage=url).trials) == n_before


def test_leftover_retries_stop_at_a_waiting_trial_that_is_not_a_retry() -> None:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    study.enqueue_trial({"x": 0.5})
    ran = commands.run_leftover_retries(
        study, lambda t: t.suggest_float("x", 0, 1), [], say=lambda _: None
    )
    assert ran == [] and study.trials[0].state == TrialState.WAITING


def test_only_the_first_worker_of_a_command_redraws_the_figures_after_each_trial() -> None:
    pytest.importorskip("optuna_dashboard")
    (first,) = commands._dashboard_figures(0)
    (other,) = commands._dashboard_figures(1)
    assert first.min_interval_s == 0.0
    assert other.min_interval_s == commands.OTHER_WORKERS_FIGURE_INTERVAL_S > 0
    assert other.trial_notes  # every worker still writes its own trials' notes


def test_a_worker_goes_on_when_another_failed_its_trial_as_stale() -> None:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    said: list[str] = []

    def objective(trial: optuna.trial.Trial) -> float:
        x = trial.suggest_float("x", 0.0, 1.0)
        if trial.number == 1:  # another worker's stale-trial check fails it while it runs
            study._storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
        return x

    def stop_at_four(study: optuna.Study, trial: object) -> None:
        if len(study.trials) >= 4:
            study.stop()

    commands.optimize_past_stale_fails(
        study, objective, [stop_at_four], grace_period=120, say=said.append
    )
    states = [t.state for t in study.trials]
    assert states == [
        TrialState.COMPLETE,
        TrialState.FAIL,
        TrialState.COMPLETE,
        TrialState.COMPLETE,
    ]
    assert len(said) == 1 and "120 s" in said[0] and "retry" in said[0]

    def broken(trial: optuna.trial.Trial) -> float:
        raise_value = trial.suggest_float("x", 0.0, 1.0)
        study.tell(trial, raise_value)  # told twice: another ValueError, not swallowed
        return raise_value

    with pytest.raises(ValueError):
        commands.optimize_past_stale_fails(study, broken, [], grace_period=120, say=said.append)


def test_a_storage_outage_is_found_behind_optuna_s_own_error() -> None:
    from optuna_cmfbo.storage import StorageUnavailableError

    outage = StorageUnavailableError("the database of the study could not be reached")
    try:
        try:
            raise outage
        finally:
            raise UnboundLocalError("cannot access local variable 'updated_state'")
    except UnboundLocalError as masked:
        assert commands.storage_outage_of(masked, StorageUnavailableError) is outage
    assert commands.storage_outage_of(ValueError("other"), StorageUnavailableError) is None
