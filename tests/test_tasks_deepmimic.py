"""Tests for objectives.tasks.deepmimic: smoke studies under Optuna, f(x, z), warm starts."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import optuna
import pytest
from optuna.distributions import FloatDistribution, IntDistribution
from optuna.trial import TrialState

from objectives.envs.deepmimic.curriculum import EpisodeLengthCurriculum, episode_steps
from objectives.tasks import checkpoints, configs
from objectives.tasks.deepmimic import (
    EpisodeLengthStopRule,
    _resume_length,
    deepmimic_ppo_config,
    make_deepmimic_objective,
    suggest_hyperparameters,
    train_deepmimic,
)
from objectives.tasks.presets import deepmimic_preset
from optuna_cmfbo import attributes

optuna.logging.set_verbosity(optuna.logging.WARNING)


def test_smoke_study_sets_cost_saves_checkpoints_and_warm_starts(tmp_path: Path) -> None:
    study = optuna.create_study(
        direction="maximize",
        storage=f"sqlite:///{tmp_path / 'd.db'}",
        study_name="walk",
        sampler=optuna.samplers.RandomSampler(seed=0),
    )
    objective = make_deepmimic_objective("walk", "smoke")
    study.optimize(objective, n_trials=1)
    source = study.trials[0]
    study.enqueue_trial(
        {"z": 1.0},
        user_attrs={
            attributes.WARM_START_TRIAL: 0,
            attributes.WARM_START_CHECKPOINT: source.user_attrs[attributes.CHECKPOINT],
        },
    )
    study.optimize(objective, n_trials=1)

    trials = study.get_trials(states=(TrialState.COMPLETE,))
    assert len(trials) == 2
    for trial in trials:
        assert set(trial.params) == {"z", *configs.HYPERPARAMETERS}
        assert configs.validate_params({k: v for k, v in trial.params.items() if k != "z"})
        assert isinstance(trial.params["minibatch_size"], int)
        assert trial.user_attrs[attributes.COST] > deepmimic_preset("smoke").samples_per_iteration
        assert Path(trial.user_attrs[attributes.CHECKPOINT]).is_file()
        assert trial.value is not None and 0.0 <= trial.value <= 1.0
    meta = checkpoints.read_metadata(trials[1].user_attrs[attributes.CHECKPOINT])
    assert meta["skill"] == "walk" and meta["episode_steps"] == episode_steps(1.0)
    assert trials[1].user_attrs[attributes.WARM_STARTED_FROM] == 0
    assert attributes.WARM_STARTED_FROM not in trials[0].user_attrs


def test_search_space_is_log_scaled_for_rates_and_integer_for_counts() -> None:
    study = optuna.create_study(direction="maximize")
    trial = study.ask()
    trial.suggest_float("z", 0.0, 1.0)
    suggest_hyperparameters(trial)
    dists = trial.distributions
    floats = {k: d for k, d in dists.items() if isinstance(d, FloatDistribution)}
    ints = {k: d for k, d in dists.items() if isinstance(d, IntDistribution)}
    assert set(ints) == {"minibatch_size", "policy_updates"}
    assert (ints["minibatch_size"].low, ints["minibatch_size"].high) == (32, 1024)
    assert {k for k, d in floats.items() if d.log} == {"actor_lr", "critic_lr", "weight_decay"}
    assert (floats["actor_lr"].low, floats["actor_lr"].high) == (2.5e-6, 2.5e-4)
    assert (floats["clip"].low, floats["clip"].high) == (0.02, 0.2)


def test_objective_value_is_normalised_return_times_sample_factor(tmp_path: Path) -> None:
    preset = deepmimic_preset("smoke", "walk")
    result = train_deepmimic(
        configs.get_config("walk-optimum"),
        z=0.0,
        preset=preset,
        checkpoint=tmp_path / "w.pt",
    )
    horizon = episode_steps(0.0)
    assert result.eval_steps <= preset.eval_episodes * horizon
    factor = math.exp(-result.train_samples / preset.c)
    # Each reward is in [0, 1] and at most T(z) of them count, so f <= exp(-N / C).
    assert 0.0 < result.value <= factor
    assert result.cost == result.train_samples + result.eval_steps


def test_ppo_config_takes_the_hyperparameters_and_the_preset_budgets() -> None:
    preset = deepmimic_preset("study", "backflip")
    config = deepmimic_ppo_config(configs.get_config("backflip-optimum"), preset, seed=3)
    assert (config.minibatch_size, config.policy_updates, config.clip) == (48, 10, 0.02)
    assert config.samples_per_iteration == preset.samples_per_iteration
    assert config.hidden_sizes == preset.hidden_sizes and config.seed == 3
    partial = deepmimic_ppo_config({"clip": 0.1}, preset)
    assert partial.clip == 0.1 and partial.actor_lr == configs.get_config("default")["actor_lr"]


def test_warm_start_resumes_the_episode_length_but_not_past_t_z() -> None:
    curriculum = EpisodeLengthCurriculum(0.5)
    _resume_length(curriculum, {"z": 1.0, "steps": 600})
    assert curriculum.steps == episode_steps(0.5)
    curriculum = EpisodeLengthCurriculum(1.0)
    _resume_length(curriculum, {"z": 0.2, "steps": 75})
    assert curriculum.steps == 75


def test_stop_rule_judges_each_iteration_at_the_limit_it_ran_with() -> None:
    curriculum = EpisodeLengthCurriculum(1.0)
    curriculum.steps = curriculum.max_steps - 1
    rule = EpisodeLengthStopRule(curriculum, patience=5, threshold=0.5)
    curriculum.steps = curriculum.max_steps  # the curriculum updates before the callback
    # The iteration ran below the target length: no threshold stop, although the return would
    # pass it at the new (target) length.
    assert not rule(SimpleNamespace(mean_return=0.6 * (curriculum.max_steps - 1)))
    assert rule.limit == curriculum.max_steps  # the next iteration runs at the target length
    assert rule(SimpleNamespace(mean_return=0.6 * curriculum.max_steps))
    assert rule.reason == "threshold"


def test_iteration_fidelity_caps_iterations() -> None:
    preset = deepmimic_preset("smoke", "walk")
    result = train_deepmimic({}, z=0.0, preset=preset, fidelity_mode="iterations")
    assert len(result.history) <= preset.iterations(0.0)


def test_bad_arguments_raise_value_error() -> None:
    with pytest.raises(ValueError, match="skill='moonwalk'"):
        make_deepmimic_objective("moonwalk", "smoke")
    with pytest.raises(ValueError, match="fidelity_mode='x'"):
        make_deepmimic_objective("walk", "smoke", fidelity_mode="x")
    with pytest.raises(ValueError, match="skill='walk'"):
        make_deepmimic_objective("walk", deepmimic_preset("smoke", "backflip"))
    with pytest.raises(ValueError, match="clip"):
        train_deepmimic({"clip": 0.9}, preset="smoke")
