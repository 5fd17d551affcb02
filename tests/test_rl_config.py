"""Tests for objectives/rl/config.py: PPOConfig rejects bad values and rounds the batch."""

from __future__ import annotations

from typing import Any

import pytest

from objectives.rl.config import PPOConfig, auto_num_workers, available_cores


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("actor_lr", 0.0),
        ("clip", -0.1),
        ("minibatch_size", 0),
        ("policy_updates", 0),
        ("num_workers", -1),
        ("gamma", 1.5),
        ("weight_decay", -1e-3),
        ("hidden_sizes", ()),
        ("seed", -2),
        ("torch_threads", 0),
    ],
)
def test_config_rejects_bad_values(name: str, value: Any) -> None:
    with pytest.raises(ValueError, match=name):
        PPOConfig(**{name: value})


def test_steps_per_env_rounds_up() -> None:
    assert PPOConfig(samples_per_iteration=4096, num_envs=10).steps_per_env == 410
    assert PPOConfig(samples_per_iteration=4100, num_envs=10).steps_per_env == 410


def test_auto_num_workers_gives_each_trial_its_share_of_the_cores() -> None:
    assert auto_num_workers(10, cores=16) == 10  # at most one process per environment
    assert auto_num_workers(10, study_workers=4, cores=16) == 4
    assert auto_num_workers(10, study_workers=3, cores=16) == 5
    assert auto_num_workers(10, study_workers=32, cores=16) == 1  # always at least the trainer
    assert auto_num_workers(4, cores=16, cap=2) == 2
    assert auto_num_workers(4, cores=16, cap=0) == 0  # a preset that keeps envs in-process
    assert 1 <= auto_num_workers(64) == min(64, available_cores())
    assert available_cores() >= 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2, "study_workers": 0}, "study_workers"),
        ({"num_envs": 2, "cap": -1}, "cap"),
        ({"num_envs": 2, "cores": 0}, "cores"),
    ],
)
def test_auto_num_workers_rejects_bad_values(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        auto_num_workers(**kwargs)
