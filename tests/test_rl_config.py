"""Tests for objectives/rl/config.py: PPOConfig rejects bad values and rounds the batch."""

from __future__ import annotations

from typing import Any

import pytest

from objectives.rl.config import PPOConfig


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
