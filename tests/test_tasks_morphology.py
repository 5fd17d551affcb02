"""Tests for objectives.tasks.morphology: smoke studies, warm starts, fidelity modes."""

from __future__ import annotations

import json
from pathlib import Path

import optuna
import pytest
from optuna.pruners import BasePruner
from optuna.trial import FrozenTrial, TrialState

from objectives.envs.morphology.assistance import AssistCurriculum, kp_of_z
from objectives.envs.morphology.geometry import MORPHOLOGY_BOUNDS, MORPHOLOGY_NAMES
from objectives.tasks import checkpoints
from objectives.tasks.morphology import _resume_assist, make_morphology_objective, train_morphology
from objectives.tasks.presets import morphology_preset
from objectives.tasks.trial import STOP_REASON
from optuna_cmfbo import attributes

optuna.logging.set_verbosity(optuna.logging.WARNING)


class _AlwaysPrune(BasePruner):
    def prune(self, study: optuna.Study, trial: FrozenTrial) -> bool:
        return True


def _warm_start_attrs(study: optuna.Study, number: int) -> dict[str, object]:
    source = study.trials[number]
    return {
        attributes.WARM_START_TRIAL: number,
        attributes.WARM_START_CHECKPOINT: source.user_attrs[attributes.CHECKPOINT],
    }


def test_smoke_study_sets_cost_saves_checkpoints_and_warm_starts(tmp_path: Path) -> None:
    study = optuna.create_study(
        direction="maximize",
        storage=f"sqlite:///{tmp_path / 'm.db'}",
        study_name="morph",
        sampler=optuna.samplers.RandomSampler(seed=0),
    )
    objective = make_morphology_objective("smoke", seed=1)
    study.optimize(objective, n_trials=2)
    # The third trial is told (as CMFBOSampler does) to start from trial 0's checkpoint.
    study.enqueue_trial({"z": 0.5}, user_attrs=_warm_start_attrs(study, 0))
    study.optimize(objective, n_trials=1)

    trials = study.get_trials(states=(TrialState.COMPLETE,))
    assert len(trials) == 3
    for trial in trials:
        assert set(trial.params) == {"z", *MORPHOLOGY_NAMES}
        for name in MORPHOLOGY_NAMES:
            low, high = MORPHOLOGY_BOUNDS[name]
            assert low <= trial.params[name] <= high
        assert trial.user_attrs[attributes.COST] >= morphology_preset("smoke").samples_per_iteration
        assert trial.user_attrs[attributes.FIDELITY_MODE] == "curriculum"
        path = Path(trial.user_attrs[attributes.CHECKPOINT])
        assert path == tmp_path / "m_checkpoints" / "morph" / f"trial_{trial.number}.pt"
        assert path.is_file()
        meta = checkpoints.read_metadata(path)
        assert meta["objective"] == "morphology" and meta["z"] == trial.params["z"]
        assert (
            trial.value is not None and -1.0 <= trial.value <= 1.0
        )  # per-step reward of REWARD_SCALE-scaled ALLSTEPS terms
    assert attributes.WARM_STARTED_FROM not in trials[0].user_attrs
    assert trials[2].user_attrs[attributes.WARM_STARTED_FROM] == 0


def test_warm_start_loads_the_source_and_resumes_its_assistance_level(tmp_path: Path) -> None:
    preset = morphology_preset("smoke")
    source = train_morphology([1.0] * 12, z=1.0, preset=preset, checkpoint=tmp_path / "a.pt")
    assert checkpoints.read_curriculum_state(tmp_path / "a.pt") == source.curriculum_state
    warm = train_morphology(
        [1.2] * 12, z=1.0, preset=preset, max_samples=64, warm_start=tmp_path / "a.pt"
    )
    assert warm.warm_started and not source.warm_started
    # The schedule starts at the source's level, but never below kp(z).
    curriculum = AssistCurriculum(1.0)
    _resume_assist(curriculum, {"kp": 50.0, "level": 3})
    assert (curriculum.kp, curriculum.level) == (50.0, 3)
    curriculum = AssistCurriculum(0.9)
    _resume_assist(curriculum, {"kp": 5.0, "level": 9})
    assert curriculum.kp == pytest.approx(kp_of_z(0.9))


def test_iteration_fidelity_trains_at_most_n_z_iterations_and_evaluates_at_z_max(
    tmp_path: Path,
) -> None:
    preset = morphology_preset("smoke")
    result = train_morphology(
        [1.0] * 12,
        z=0.0,
        preset=preset,
        fidelity_mode="iterations",
        checkpoint=tmp_path / "it.pt",
    )
    assert len(result.history) <= preset.iterations(0.0)
    assert result.train_samples <= preset.iterations(0.0) * preset.samples_per_iteration
    meta = json.loads((tmp_path / "it.json").read_text())
    assert meta["eval_z"] == 1.0 and meta["fidelity_mode"] == "iterations"


def test_pruned_trial_keeps_its_cost_and_checkpoint(tmp_path: Path) -> None:
    study = optuna.create_study(direction="maximize", pruner=_AlwaysPrune())
    study.optimize(
        make_morphology_objective("smoke", checkpoint_dir=tmp_path, prune=True), n_trials=1
    )
    trial = study.trials[0]
    assert trial.state == TrialState.PRUNED
    assert trial.user_attrs[attributes.COST] > 0
    assert trial.user_attrs[STOP_REASON] == "stopped"
    assert Path(trial.user_attrs[attributes.CHECKPOINT]).is_file()
    # Without prune=True the pruner is not consulted (Optuna's default MedianPruner would compare
    # trials across fidelities); intermediate values are still reported.
    study.optimize(make_morphology_objective("smoke", checkpoint_dir=tmp_path), n_trials=1)
    assert study.trials[1].state == TrialState.COMPLETE
    assert study.trials[1].intermediate_values
    # The steps are training samples (comparable between trials): the smoke preset's 2
    # iterations of 64 samples report at 64 and 128; the cost adds the evaluation steps.
    steps = sorted(study.trials[1].intermediate_values)
    assert steps == [64, 128]
    cost = study.trials[1].user_attrs[attributes.COST]
    assert steps[-1] < cost <= steps[-1] + preset_eval_steps("smoke")


def preset_eval_steps(name: str) -> int:
    from objectives.tasks.presets import morphology_preset

    p = morphology_preset(name)
    return p.eval_episodes * p.episode_steps


def test_bad_arguments_raise_value_error() -> None:
    with pytest.raises(ValueError, match="fidelity_mode='epochs'"):
        make_morphology_objective("smoke", fidelity_mode="epochs")
    with pytest.raises(ValueError, match="preset='large'"):
        make_morphology_objective("large")
    with pytest.raises(ValueError, match="z=2"):
        train_morphology([1.0] * 12, z=2, preset="smoke")
    with pytest.raises(ValueError):
        train_morphology([5.0] * 12, preset="smoke")
