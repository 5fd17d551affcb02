"""Tests for objectives.tasks.training: the one training run, on a toy task of its own."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from objectives.rl.config import PPOConfig
from objectives.rl.trainer import PPOTrainer
from objectives.tasks import checkpoints
from objectives.tasks.presets import StopRule, morphology_preset
from objectives.tasks.training import TrainingTask, rollout_workers, train_policy

CONFIG = PPOConfig(
    samples_per_iteration=16,
    num_envs=2,
    num_workers=0,
    minibatch_size=8,
    policy_updates=1,
    hidden_sizes=(8,),
    seed=3,
)
BATCH = CONFIG.steps_per_env * CONFIG.num_envs
PRESET = dataclasses.replace(morphology_preset("smoke"), max_samples=3 * BATCH)


class Walk(gym.Env):
    """1-D walk of 5 steps; reward 1 - x^2; ``set_curriculum(drift=...)`` at the next reset."""

    def __init__(self, seed: int, z: float) -> None:
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.z, self.x, self.t, self.drift = z, 0.0, 0, 0.0

    def set_curriculum(self, drift: float) -> None:
        self.drift = drift

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.x, self.t = float(self.np_random.uniform(-0.5, 0.5)), 0
        return np.array([self.x], dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.x += 0.3 * float(action[0]) + self.drift
        self.t += 1
        return np.array([self.x], dtype=np.float32), 1.0 - self.x**2, False, self.t >= 5, {}


class Levels:
    """A curriculum schedule that counts its updates."""

    def __init__(self, z: float) -> None:
        self.z, self.level = z, 0

    def env_params(self) -> dict[str, float]:
        return {"drift": 0.01 * self.level}

    def update(self, stats: Any) -> None:
        self.level += 1

    def state_dict(self) -> dict[str, Any]:
        return {"z": self.z, "level": self.level}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.z, self.level = state["z"], state["level"]


def _task(calls: dict[str, list[Any]], patience: int = 100) -> TrainingTask:
    def env_fn(train_z: float) -> Any:
        calls["env_z"].append(train_z)
        return functools.partial(Walk, z=train_z)

    def curriculum(train_z: float) -> Levels:
        calls["curriculum_z"].append(train_z)
        return Levels(train_z)

    def resume(schedule: Levels, state: dict[str, Any] | None) -> None:
        calls["resumed"].append(state)
        schedule.level = int(state["level"]) if state else 0

    def evaluate(trainer: PPOTrainer, eval_z: float) -> tuple[float, int]:
        calls["eval_z"].append(eval_z)
        return 0.25 + eval_z, 7

    return TrainingTask(
        name="toy",
        preset=PRESET,
        config=CONFIG,
        env_fn=env_fn,
        curriculum=curriculum,
        resume=resume,
        stop_rule=lambda schedule: StopRule(
            patience=patience, threshold=None, value=lambda stats: 0.0
        ),
        evaluate=evaluate,
        episode_steps=lambda eval_z: 5,
        metadata={"colour": "green"},
    )


def _calls() -> dict[str, list[Any]]:
    return {"env_z": [], "curriculum_z": [], "eval_z": [], "resumed": []}


def test_curriculum_mode_trains_and_evaluates_at_z_to_the_preset_cap(tmp_path: Path) -> None:
    calls = _calls()
    path = tmp_path / "p.pt"
    result = train_policy(_task(calls), z=0.4, checkpoint=path, early_stop=False)
    assert calls["env_z"] == calls["curriculum_z"] == calls["eval_z"] == [0.4]
    assert result.train_samples == PRESET.max_samples and len(result.history) == 3
    assert result.value == pytest.approx(0.65) and result.cost == result.train_samples + 7
    assert result.stop_reason == "max_samples" and result.checkpoint == path
    assert result.curriculum_state == {"z": 0.4, "level": 3}
    assert not result.warm_started and calls["resumed"] == []
    metadata = checkpoints.read_metadata(path)
    assert set(metadata) == {
        "objective",
        "colour",
        "z",
        "eval_z",
        "fidelity_mode",
        "preset",
        "episode_steps",
        "samples",
    }
    assert metadata["objective"] == "toy" and metadata["colour"] == "green"
    assert metadata["samples"] == result.train_samples and metadata["preset"] == "smoke"


def test_iteration_mode_trains_at_full_difficulty_for_n_z_iterations() -> None:
    calls = _calls()
    result = train_policy(_task(calls), z=1.0, fidelity_mode="iterations", early_stop=False)
    assert calls["env_z"] == calls["curriculum_z"] == calls["eval_z"] == [1.0]
    assert len(result.history) == PRESET.iterations(1.0) and PRESET.iterations(1.0) != 3
    assert result.train_samples == PRESET.iterations(1.0) * BATCH


def test_warm_start_resumes_the_curriculum_only_when_asked(tmp_path: Path) -> None:
    source = tmp_path / "source.pt"
    train_policy(_task(_calls()), z=0.5, checkpoint=source, early_stop=False, max_samples=BATCH)
    calls = _calls()
    warm = train_policy(_task(calls), z=0.5, warm_start=source, max_samples=BATCH)
    assert warm.warm_started and calls["resumed"] == [{"z": 0.5, "level": 1}]
    assert warm.curriculum_state["level"] == 2  # resumed at 1, one more iteration
    calls = _calls()
    cold = train_policy(
        _task(calls), z=0.5, warm_start=source, transfer_curriculum=False, max_samples=BATCH
    )
    assert cold.warm_started and calls["resumed"] == [] and cold.curriculum_state["level"] == 1


def test_callback_and_stop_rule_end_training() -> None:
    stopped = train_policy(_task(_calls()), z=0.0, callback=lambda stats: stats.iteration >= 2)
    assert stopped.stop_reason == "stopped" and len(stopped.history) == 2
    patient = train_policy(_task(_calls(), patience=1), z=0.0)
    assert patient.stop_reason == "patience" and len(patient.history) == 2  # no improvement


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"z": 1.5}, "z must be in"),
        ({"z": 0.5, "fidelity_mode": "epochs"}, "fidelity_mode"),
        ({"z": 0.5, "max_samples": 0}, "max_samples"),
    ],
)
def test_bad_arguments_raise_value_error(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        train_policy(_task(_calls()), **kwargs)


def test_rollout_workers_default_divides_the_cores_and_is_logged(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from objectives.rl import config

    monkeypatch.setattr(config, "available_cores", lambda: 8)
    study = morphology_preset("study")  # 4 envs, at most 4 processes
    assert rollout_workers(study, 3) == 3  # given: used as it is
    with caplog.at_level("INFO", logger="objectives.tasks.training"):
        assert rollout_workers(study, None) == 4
    assert "rollout workers: 4 (8 cores available, 1 study worker(s)" in caplog.text
    assert rollout_workers(study, None, study_workers=2) == 4
    assert rollout_workers(study, None, study_workers=3) == 2
    assert rollout_workers(study, None, study_workers=8) == 1
    assert rollout_workers(morphology_preset("smoke"), None) == 0  # smoke keeps envs in-process
