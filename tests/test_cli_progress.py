"""Tests for cmfbo_cli.progress: the trial lines and the one bar of ``cmfbo optimize``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import optuna
import pytest
from optuna.distributions import FloatDistribution
from optuna.trial import TrialState, create_trial

from cmfbo_cli.progress import StudyProgress, format_samples, sample_cap_of, trial_line
from objectives.tasks.presets import morphology_preset


def _trial(state: TrialState = TrialState.COMPLETE, **attrs: Any) -> optuna.trial.FrozenTrial:
    trial = create_trial(
        state=state,
        value=0.0712 if state == TrialState.COMPLETE else None,
        params={"z": 0.42},
        distributions={"z": FloatDistribution(0.0, 1.0)},
        user_attrs=attrs,
    )
    trial.number = 3
    return trial


def test_format_samples() -> None:
    assert [format_samples(n) for n in (148, 61440, 9e5, 1.2e6)] == ["148", "61.4k", "900k", "1.2M"]


def test_trial_line_says_z_value_samples_stop_reason_and_warm_start() -> None:
    line = trial_line(_trial(cost=48200.0, stop_reason="patience", warm_started_from=1))
    assert line == (
        "trial 3 at z = 0.420: value 0.0712, 48.2k samples (stop: patience), "
        "warm-started from trial 1"
    )
    assert trial_line(_trial(cost=100.0, stop_reason="max_samples")).endswith(
        "(stop: max_samples), trained from scratch"
    )
    assert "source trial 2 named, not loaded" in trial_line(_trial(warm_start_trial=2))
    failed = trial_line(_trial(TrialState.FAIL, cost=512.0, fail_reason="raised RuntimeError: x"))
    assert failed == "trial 3 at z = 0.420: FAILED, raised RuntimeError: x, 512 samples"


@dataclass
class _Stats:
    samples: int


def test_the_bar_says_what_runs_and_counts_the_running_trials_samples(
    capsys: pytest.CaptureFixture[str], tmp_path: Any
) -> None:
    preset = morphology_preset("study")
    shown = StudyProgress(
        preset.n_total, spent=1e5, sample_cap=sample_cap_of(preset, "curriculum"), workers=2
    )
    shown.start()
    assert "starting: loading PyTorch" in capsys.readouterr().err
    study = optuna.create_study()
    trial = study.ask({"z": FloatDistribution(0.0, 1.0)})
    trial.suggest_float("z", 0.0, 1.0)
    z = trial.params["z"]
    shown.trial_event(trial, None)
    assert f"trial 0 at z = {z:.3f}: starting the environments (1 worker process)" in (
        capsys.readouterr().err
    )
    shown.trial_event(trial, _Stats(samples=12288))
    err = capsys.readouterr().err
    cap = format_samples(preset.max_samples)
    assert f"trial 0 at z = {z:.3f}: 12.3k/{cap} samples" in err
    assert "112k/900k samples" in err  # the finished trials' 100k plus the running trial's
    shown.write("a line above the bar")
    assert "a line above the bar" in capsys.readouterr().out
    shown.close()


def test_a_resumed_studys_spent_samples_show_before_any_trial_event(
    capsys: pytest.CaptureFixture[str],
) -> None:
    shown = StudyProgress(900_000, workers=1)
    shown.start()  # the bar opens before the storage is read: nothing spent known yet
    capsys.readouterr()
    shown.spent = 900_231.0  # the resumed study has spent its budget
    shown.show_spent()
    assert "900k/900k samples" in capsys.readouterr().err
    shown.close()


def test_iteration_fidelity_caps_at_n_of_z_iterations() -> None:
    preset = morphology_preset("study")
    cap = sample_cap_of(preset, "iterations")
    assert cap(0.0) == preset.iterations(0.0) * preset.samples_per_iteration
    assert cap(1.0) > cap(0.0)


def test_without_a_bar_trial_lines_still_print(capsys: pytest.CaptureFixture[str]) -> None:
    quiet = StudyProgress(100.0, enabled=False)
    quiet.start()
    quiet.status("ignored")
    study = optuna.create_study()
    study.add_trial(_trial(cost=10.0, stop_reason="patience"))
    quiet.trial_finished(study, study.trials[0])
    captured = capsys.readouterr()
    assert captured.err == ""
    assert captured.out.startswith("trial 0 at z = 0.420: value 0.0712, 10 samples")
    assert quiet.spent == 10.0
