"""Tests for optuna_cmfbo.callbacks: the cost budget of paper Algorithm 2."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import optuna
import pytest

from optuna_cmfbo.callbacks import CostBudget, MissingCostError, total_cost, trial_cost

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _costly_objective(cost: float) -> Callable[[optuna.Trial], float]:
    def objective(trial: optuna.Trial) -> float:
        x = trial.suggest_float("x", 0.0, 1.0)
        trial.set_user_attr("cost", cost)
        return x

    return objective


def test_stops_once_the_summed_cost_reaches_the_budget() -> None:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    study.optimize(_costly_objective(30.0), n_trials=50, callbacks=[CostBudget(100.0)])
    # 3 trials spend 90 < 100, the 4th reaches 120 >= 100 and stops the study.
    assert len(study.trials) == 4
    assert total_cost(study) == pytest.approx(120.0)


def test_pruned_and_failed_trials_spend_budget_too() -> None:
    study = optuna.create_study()

    def objective(trial: optuna.Trial) -> float:
        trial.set_user_attr("cost", 10.0)
        if trial.number == 0:
            raise optuna.TrialPruned()
        if trial.number == 1:
            raise RuntimeError("training diverged")
        return 1.0

    study.optimize(objective, n_trials=10, catch=(RuntimeError,), callbacks=[CostBudget(30.0)])
    states = [t.state for t in study.trials]
    assert states == [
        optuna.trial.TrialState.PRUNED,
        optuna.trial.TrialState.FAIL,
        optuna.trial.TrialState.COMPLETE,
    ]
    assert total_cost(study) == pytest.approx(30.0)


def test_missing_cost_raises_a_clear_error_and_keeps_the_trial() -> None:
    study = optuna.create_study()
    with pytest.raises(MissingCostError, match="trial 0 .*'cost'"):
        study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=5, callbacks=[CostBudget(1)])
    assert len(study.trials) == 1
    assert study.trials[0].state == optuna.trial.TrialState.COMPLETE  # nothing lost


def test_missing_cost_can_be_a_warning() -> None:
    study = optuna.create_study()
    budget = CostBudget(1.0, on_missing="warn")
    with pytest.warns(UserWarning, match="no 'cost'"):
        study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=3, callbacks=[budget])
    assert len(study.trials) == 3  # counted as zero, so the budget never stops it


def test_failed_trial_without_cost_counts_zero_with_a_log(caplog: pytest.LogCaptureFixture) -> None:
    study = optuna.create_study()

    def objective(trial: optuna.Trial) -> float:
        raise RuntimeError("crashed before knowing the cost")

    with caplog.at_level(logging.WARNING, logger="optuna_cmfbo.callbacks"):
        study.optimize(objective, n_trials=2, catch=(RuntimeError,), callbacks=[CostBudget(1.0)])
    assert len(study.trials) == 2
    assert "failed without a 'cost'" in caplog.text


def test_budget_is_shared_through_the_storage_and_survives_a_restart(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'budget.db'}"
    study = optuna.create_study(storage=storage, study_name="s")
    study.optimize(_costly_objective(40.0), n_trials=2)  # 80 spent without a budget
    resumed = optuna.load_study(storage=storage, study_name="s")
    budget = CostBudget(100.0)
    assert budget.remaining(resumed) == pytest.approx(20.0)
    assert not budget.exhausted(resumed)
    resumed.optimize(_costly_objective(40.0), n_trials=10, callbacks=[budget])
    assert len(resumed.trials) == 3
    assert budget.exhausted(resumed)
    assert budget.remaining(resumed) == 0.0


def test_progress_bar_runs_and_closes() -> None:
    study = optuna.create_study()
    budget = CostBudget(25.0, show_progress_bar=True)
    study.optimize(_costly_objective(10.0), n_trials=10, callbacks=[budget])
    assert len(study.trials) == 3
    assert budget._bar is None  # closed when the budget was reached


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "lots"])
def test_bad_max_cost(bad: object) -> None:
    with pytest.raises(ValueError, match="max_cost"):
        CostBudget(bad)  # type: ignore[arg-type]


def test_bad_on_missing() -> None:
    with pytest.raises(ValueError, match="on_missing"):
        CostBudget(1.0, on_missing="ignore")  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [-5.0, float("nan"), "ten"])
def test_bad_cost_value_is_an_error(bad: object) -> None:
    trial = optuna.trial.create_trial(value=1.0, user_attrs={"cost": bad})
    with pytest.raises(ValueError, match="cost"):
        trial_cost(trial)


def test_trial_cost_reads_numbers() -> None:
    assert trial_cost(optuna.trial.create_trial(value=1.0, user_attrs={"cost": 7})) == 7.0
    assert trial_cost(optuna.trial.create_trial(value=1.0)) is None
