"""Tests for objectives.tasks.trial: one Optuna trial's seed, attributes and ends."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import optuna
import pytest
from optuna.trial import TrialState

from objectives.tasks.training import TrainResult
from objectives.tasks.trial import STOP_REASON, run_trial
from optuna_cmfbo import attributes

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _fake_train(stop_reason: str = "patience", fail: bool = False) -> Any:
    def train(*, seed: int, checkpoint: Path, warm_start: Any, callback: Any) -> TrainResult:
        for iteration in (1, 2):
            callback(
                SimpleNamespace(samples=10 * iteration, iteration=iteration, mean_step_reward=0.5)
            )
        if fail:
            raise RuntimeError("worker died")
        return TrainResult(
            value=float(seed),
            history=[],
            train_samples=20,
            eval_steps=3,
            stop_reason=stop_reason,
            checkpoint=checkpoint,
        )

    return train


def _study(tmp_path: Path) -> optuna.Study:
    return optuna.create_study(direction="maximize", storage=f"sqlite:///{tmp_path / 's.db'}")


def test_attributes_seed_and_reports(tmp_path: Path) -> None:
    study = _study(tmp_path)
    objective = lambda t: run_trial(  # noqa: E731
        t, _fake_train(), fidelity_mode="curriculum", checkpoint_dir=None, seed=2
    )
    study.optimize(objective, n_trials=2)
    second = study.trials[1]
    assert second.value == 2 * 1_000_000 + 1000 * 1  # the per-trial seed
    assert second.user_attrs[attributes.COST] == 23.0  # training plus evaluation steps
    assert second.user_attrs[attributes.FIDELITY_MODE] == "curriculum"
    assert second.user_attrs[STOP_REASON] == "patience"
    assert Path(second.user_attrs[attributes.CHECKPOINT]).name == "trial_1.pt"
    assert second.intermediate_values == {10: 0.5, 20: 0.5}  # steps in training samples


def test_failed_training_keeps_the_samples_it_spent(tmp_path: Path) -> None:
    study = _study(tmp_path)
    objective = lambda t: run_trial(  # noqa: E731
        t, _fake_train(fail=True), fidelity_mode="iterations", checkpoint_dir=tmp_path, seed=0
    )
    study.optimize(objective, n_trials=1, catch=(RuntimeError,))
    (trial,) = study.trials
    assert trial.state == TrialState.FAIL and trial.user_attrs[attributes.COST] == 20.0


def test_a_run_stopped_by_the_callback_is_pruned(tmp_path: Path) -> None:
    study = _study(tmp_path)
    trial = study.ask()
    with pytest.raises(optuna.TrialPruned):
        run_trial(
            trial, _fake_train("stopped"), fidelity_mode="curriculum", checkpoint_dir=None, seed=0
        )
    assert study.trials[0].user_attrs[STOP_REASON] == "stopped"
