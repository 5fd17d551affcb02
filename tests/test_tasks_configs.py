"""Tests for objectives.tasks.configs: named DeepMimic configurations (paper Tables 1 and 3)."""

from __future__ import annotations

import pytest

from objectives.tasks import configs


def test_named_configs_hold_the_paper_tables() -> None:
    default = configs.get_config("default")
    assert default == {
        "minibatch_size": 256,
        "policy_updates": 1,
        "actor_lr": 2.5e-6,
        "critic_lr": 1e-2,
        "weight_decay": 5e-4,
        "clip": 0.2,
        "max_grad_norm": 100.0,
    }
    walk = configs.get_config("walk-optimum")
    assert (walk["minibatch_size"], walk["policy_updates"], walk["max_grad_norm"]) == (
        172,
        8,
        47.36,
    )
    flip = configs.get_config("backflip-optimum")
    assert (flip["minibatch_size"], flip["clip"], flip["actor_lr"]) == (48, 0.02, 4.6e-5)


@pytest.mark.parametrize("name", configs.config_names())
def test_every_config_lies_in_the_search_space(name: str) -> None:
    config = configs.get_config(name)
    assert set(config) == set(configs.HYPERPARAMETERS)
    assert configs.validate_params(config) == config
    assert isinstance(config["minibatch_size"], int) and isinstance(config["policy_updates"], int)


def test_get_config_returns_a_copy() -> None:
    config = configs.get_config("default")
    config["clip"] = 0.1
    assert configs.get_config("default")["clip"] == 0.2


def test_bad_names_and_values_raise_value_error() -> None:
    with pytest.raises(ValueError, match="default"):
        configs.get_config("best")
    with pytest.raises(ValueError, match="clip=0.5"):
        configs.validate_params({"clip": 0.5})
    with pytest.raises(ValueError, match="minibatch_size=3.5"):
        configs.validate_params({"minibatch_size": 3.5})
    with pytest.raises(ValueError, match="learning_rate"):
        configs.validate_params({"learning_rate": 1e-3})
    assert configs.validate_params({"policy_updates": 4.0}) == {"policy_updates": 4}


def test_configs_are_ppo_config_overrides() -> None:
    from objectives.rl.config import PPOConfig

    for name in configs.config_names():
        config = PPOConfig(**configs.get_config(name))
        assert config.minibatch_size == configs.get_config(name)["minibatch_size"]
