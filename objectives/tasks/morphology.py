"""Optuna objective for morphology optimisation (paper section 4.1, SPEC 4.1).

``make_morphology_objective(...)`` returns ``objective(trial) -> float``. Per trial it

1. reads the difficulty ``z = trial.suggest_float("z", 0.0, 1.0)`` (the sampler decides it, and
   writes its warm-start choice while doing so, docs/attributes.md), then the 12 morphology
   numbers ``<link>_length`` in [0.3, 2] and ``<link>_radius`` in [0.5, 1.5] for the torso, waist,
   pelvis, thigh, knee (shin) and foot (paper Table "Morphology hyperparameters");
2. trains a PPO policy (actor and critic 3 x 128 tanh, gamma = lambda = 0.95, learning rates 3e-4,
   minibatch 256, the mirror-symmetry loss of Yu et al. 2018 with weight ``mirror_weight``;
   samples per iteration and environments from the preset) on
   :class:`objectives.envs.morphology.env.MorphologyHumanoidEnv`, starting from the checkpoint of
   the trial the sampler named (policy transfer, paper 3.4) when it named one;
3. evaluates f(x, z) = sum_t r_t / T over a T-step episode (paper 4.1.2, T = 500 at the paper's
   scale) with the deterministic policy, and returns it.

Fidelity modes (``fidelity_mode``; recorded in the ``fidelity_mode`` user attribute):

* ``"curriculum"`` (CMFBO, default): the hand-of-God assistance anneals from kp(0) = 200 to
  kp(z) = 200 - 200 z (:class:`~objectives.envs.morphology.env.AssistCurriculum`, Yu et al. 2018
  section 4.2.2); f is evaluated at kp(z).
* ``"iterations"`` (the BOCA baseline, SPEC 3): the full-difficulty training (curriculum to
  kp(1) = 0) for at most N(z) = a + b z iterations (paper: 500 + 1500 z; the preset scales a and
  b); f is evaluated at z = 1.

Training ends (SPEC 4.2, :class:`objectives.tasks.presets.StopRule`) when the normalised return
(mean return of the episodes ended in an iteration divided by T, the quantity f is made of) stops
improving for ``patience`` iterations at one assistance level, or reaches the preset's
``threshold`` at the target level (the morphology presets have none: the paper defines none), or
at the sample cap (the preset's ``max_samples``; N(z) iterations in the iteration mode), or, with
``prune=True``, when the study's pruner prunes the trial (the normalised return is reported at
every iteration in any case, for optuna-dashboard).

User attributes written: ``cost`` (training samples plus evaluation steps; also written if
training raises), ``checkpoint``, ``warm_started_from`` (when a checkpoint was loaded),
``fidelity_mode``, and ``stop_reason``. A warm-started trial also starts its assistance schedule
at the level the source reached (but not below kp(z)), since the transferred policy already
copes with it (``transfer_curriculum=False`` restarts at kp(0)).

Notations: x is the (12,) morphology in the order of
:data:`objectives.envs.morphology.env.MORPHOLOGY_NAMES`.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from objectives.tasks.presets import (
    FIDELITY_MODES,
    MorphologyPreset,
    StopRule,
    check_fidelity_mode,
    morphology_preset,
)
from objectives.tasks.training import (
    TrainingTask,
    TrainResult,
    check_difficulty,
    ppo_config,
    train_policy,
)
from objectives.tasks.trial import run_trial

if TYPE_CHECKING:
    import optuna

    from objectives.envs.morphology.assistance import AssistCurriculum
    from objectives.rl.config import PPOConfig
    from objectives.rl.trainer import IterationStats, PPOTrainer
    from objectives.tasks.artifacts import ArtifactStore

__all__ = [
    "env_fn_from_metadata",
    "FIDELITY_MODES",
    "TrainResult",
    "make_morphology_objective",
    "morphology_ppo_config",
    "morphology_task",
    "train_morphology",
]

_logger = logging.getLogger(__name__)

#: Weight of the mirror-symmetry loss (Yu et al. 2018 use w = 4).
DEFAULT_MIRROR_WEIGHT = 4.0


def resolve_preset(preset: str | MorphologyPreset) -> MorphologyPreset:
    return preset if isinstance(preset, MorphologyPreset) else morphology_preset(preset)


def morphology_ppo_config(
    preset: str | MorphologyPreset,
    *,
    seed: int = 0,
    mirror_weight: float = DEFAULT_MIRROR_WEIGHT,
    num_workers: int | None = None,
) -> PPOConfig:
    """The PPO settings of SPEC 4.1 with the preset's budgets."""
    p = resolve_preset(preset)
    return ppo_config(
        p,
        seed=seed,
        num_workers=num_workers,
        actor_lr=3e-4,
        critic_lr=3e-4,
        minibatch_size=p.minibatch_size,
        policy_updates=p.policy_updates,
        mirror_weight=mirror_weight,
    )


def _resume_assist(curriculum: AssistCurriculum, source_state: dict[str, Any] | None) -> None:
    """Start the schedule at the source's assistance level, never below kp(z)."""
    if not source_state or "kp" not in source_state:
        return
    curriculum.kp = max(min(curriculum.kp, float(source_state["kp"])), curriculum.kp_target)
    curriculum.level = int(source_state.get("level", 0))


def morphology_task(
    morphology: Sequence[float] | np.ndarray,
    *,
    preset: str | MorphologyPreset = "study",
    seed: int = 0,
    mirror_weight: float = DEFAULT_MIRROR_WEIGHT,
    num_workers: int | None = None,
) -> TrainingTask:
    """The morphology parts of a training run (see the module docstring) for ``train_policy``."""
    from objectives.envs.morphology.assistance import AssistCurriculum
    from objectives.envs.morphology.env import MorphologyHumanoidEnv, evaluate, make_morphology_env
    from objectives.envs.morphology.geometry import validate_morphology

    p = resolve_preset(preset)
    x = validate_morphology(morphology)
    config = morphology_ppo_config(
        p, seed=seed, mirror_weight=mirror_weight, num_workers=num_workers
    )

    def env_fn(train_z: float) -> Callable[[int], Any]:
        return functools.partial(
            make_morphology_env,
            morphology=tuple(float(v) for v in x),
            z=train_z,
            max_episode_steps=p.episode_steps,
        )

    def curriculum(train_z: float) -> AssistCurriculum:
        return AssistCurriculum(train_z, max_level_iterations=p.assist_max_level_iterations)

    def stop_rule(schedule: AssistCurriculum) -> StopRule:
        return StopRule(
            patience=p.patience,
            threshold=p.threshold,
            stage=lambda: schedule.kp,
            at_target=lambda: schedule.done,
            value=lambda stats: stats.mean_return / p.episode_steps,
        )

    def evaluate_policy(trainer: PPOTrainer, eval_z: float) -> tuple[float, int]:
        eval_env = MorphologyHumanoidEnv(x, z=eval_z, max_episode_steps=p.episode_steps)
        steps = 0

        def act(obs: np.ndarray) -> np.ndarray:
            nonlocal steps
            steps += 1
            return trainer.act(obs, deterministic=True)

        try:
            value = evaluate(
                eval_env, act, eval_z, episodes=p.eval_episodes, steps=p.episode_steps, seed=seed
            )
        finally:
            eval_env.close()
        return value, steps

    return TrainingTask(
        name="morphology",
        preset=p,
        config=config,
        env_fn=env_fn,
        curriculum=curriculum,
        resume=_resume_assist,
        stop_rule=stop_rule,
        evaluate=evaluate_policy,
        episode_steps=lambda eval_z: p.episode_steps,
        metadata={"morphology": [float(v) for v in x]},
    )


def train_morphology(
    morphology: Sequence[float] | np.ndarray,
    *,
    z: float = 1.0,
    preset: str | MorphologyPreset = "study",
    fidelity_mode: str = "curriculum",
    seed: int = 0,
    max_samples: int | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
    warm_start: str | os.PathLike[str] | None = None,
    transfer_curriculum: bool = True,
    early_stop: bool = True,
    callback: Callable[[IterationStats], bool | None] | None = None,
    mirror_weight: float = DEFAULT_MIRROR_WEIGHT,
    num_workers: int | None = None,
) -> TrainResult:
    """Train and evaluate one morphology at difficulty ``z`` (see the module docstring).

    :func:`objectives.tasks.training.train_policy` on :func:`morphology_task`; the arguments
    are theirs.
    """
    check_difficulty(z, fidelity_mode)
    task = morphology_task(
        morphology, preset=preset, seed=seed, mirror_weight=mirror_weight, num_workers=num_workers
    )
    return train_policy(
        task,
        z=z,
        fidelity_mode=fidelity_mode,
        max_samples=max_samples,
        checkpoint=checkpoint,
        warm_start=warm_start,
        transfer_curriculum=transfer_curriculum,
        early_stop=early_stop,
        callback=callback,
    )


def suggest_morphology(trial: optuna.Trial) -> np.ndarray:
    """The 12 morphology numbers, suggested in paper-table order with their ranges."""
    from objectives.envs.morphology.geometry import MORPHOLOGY_BOUNDS, MORPHOLOGY_NAMES

    return np.array(
        [trial.suggest_float(name, *MORPHOLOGY_BOUNDS[name]) for name in MORPHOLOGY_NAMES]
    )


def make_morphology_objective(
    preset: str | MorphologyPreset = "study",
    fidelity_mode: str = "curriculum",
    checkpoint_dir: str | os.PathLike[str] | None = None,
    seed: int = 0,
    *,
    mirror_weight: float = DEFAULT_MIRROR_WEIGHT,
    num_workers: int | None = None,
    transfer_curriculum: bool = True,
    prune: bool = False,
    progress: Callable[[optuna.Trial, IterationStats | None], None] | None = None,
    artifact_store: ArtifactStore | None = None,
) -> Callable[[optuna.Trial], float]:
    """An Optuna objective (maximise) for the morphology task; see the module docstring.

    Trial ``n`` trains with seed ``seed * 1_000_000 + 1000 * n`` (environments seed + i), so
    trials are reproducible and independent of the order in which workers run them.
    Checkpoints go to :func:`objectives.tasks.checkpoints.checkpoint_path` (next to the storage,
    or under ``checkpoint_dir``).
    ``progress(trial, stats)`` is called when training starts (``stats=None``) and after each
    iteration (:func:`objectives.tasks.trial.run_trial`). With ``artifact_store`` (an
    ``optuna.artifacts`` store) each trial uploads its learning curve and gait pictures
    (:mod:`objectives.reporting.trial_artifacts`).
    """
    p = resolve_preset(preset)
    check_fidelity_mode(fidelity_mode)

    def objective(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0)
        x = suggest_morphology(trial)
        return run_trial(
            trial,
            lambda **kw: train_morphology(
                x,
                z=z,
                preset=p,
                fidelity_mode=fidelity_mode,
                mirror_weight=mirror_weight,
                num_workers=num_workers,
                transfer_curriculum=transfer_curriculum,
                **kw,
            ),
            fidelity_mode=fidelity_mode,
            checkpoint_dir=checkpoint_dir,
            seed=seed,
            prune=prune,
            progress=progress,
            artifact_store=artifact_store,
        )

    return objective


def env_fn_from_metadata(
    metadata: dict[str, Any], render_mode: str | None = None
) -> Callable[[int], Any]:
    """A picklable ``env_fn(seed)`` for the evaluation environment a checkpoint was trained for
    (its morphology at ``eval_z``), from the metadata written beside the checkpoint."""
    from objectives.envs.morphology.env import make_morphology_env

    return functools.partial(
        make_morphology_env,
        morphology=tuple(float(v) for v in metadata["morphology"]),
        z=float(metadata["eval_z"]),
        max_episode_steps=int(metadata["episode_steps"]),
        render_mode=render_mode,
    )
