"""Optuna objective for DeepMimic hyperparameter tuning (paper section 4.2, SPEC 4.2).

``make_deepmimic_objective(skill="walk", ...)`` returns ``objective(trial) -> float``. Per trial it

1. reads the difficulty ``z = trial.suggest_float("z", 0.0, 1.0)`` (the sampler decides it and
   names a warm-start source while doing so, docs/attributes.md), then the seven PPO
   hyperparameters of paper Table 1 (:data:`objectives.tasks.configs.DEEPMIMIC_SEARCH_SPACE`):
   ``minibatch_size`` (int, [32, 1024]), ``policy_updates`` (int, [1, 10]), ``actor_lr`` (log,
   [2.5e-6, 2.5e-4]), ``critic_lr`` (log, [1e-4, 1e-2]), ``weight_decay`` (log, [5e-4, 5e-2]),
   ``clip`` ([0.02, 0.2]) and ``max_grad_norm`` ([1, 100]);
2. trains PPO on :class:`objectives.envs.deepmimic.env.DeepMimicEnv` for ``skill`` (gamma = lambda =
   0.95, DeepMimic's ``Discount`` and ``TDLambda``; initial action noise 0.05, its
   ``Noise``; samples per iteration, environments and
   network sizes from the preset) with the adaptive episode-length curriculum up to
   T(z) = 30 + 570 z steps
   (:class:`~objectives.envs.deepmimic.env.EpisodeLengthCurriculum`), starting from the named
   trial's checkpoint when there is one (policy transfer, paper 3.4);
3. returns f(x, z) = (sum_{t <= T(z)} r_t / T(z)) * exp(-N_sample / C) (paper eq. of 4.2.2): the
   deterministic policy's imitation reward summed over at most T(z) steps of an evaluation
   episode (a fall ends it, the missing steps count 0), averaged over the preset's evaluation
   episodes, times the sample-efficiency factor with N_sample the training samples of this trial
   and C the preset's (paper: 1e7 walk, 2e7 backflip).

N_sample counts this trial's own training samples, so a warm-started trial is credited with the
samples the transfer saved, as the paper's cost accounting does (the source's samples were paid,
and counted in the budget, by the source trial).

Fidelity modes: ``"curriculum"`` (default) as above; ``"iterations"`` (the BOCA baseline, SPEC
section 3): the full-difficulty training (curriculum up to T(1) = 600) for at most N(z) = a + b z
iterations (paper: 500 + 6500 z walk, 500 + 11500 z backflip; scaled by the preset), f evaluated
at z = 1.

Training ends (SPEC 4.2, :class:`objectives.tasks.presets.StopRule`) when the normalised return (the
mean return of the episodes ended in an iteration divided by the episode length limit, as in f;
a fall forfeits the remaining steps) reaches the preset's per-skill threshold once the episode
length has reached its target, or has not improved for ``patience`` iterations at one episode
length, or at the sample cap, or, with ``prune=True``, when the study's pruner prunes the trial.
User attributes:
as the morphology objective (``cost``, ``checkpoint``, ``warm_started_from``, ``fidelity_mode``,
``stop_reason``).
"""

from __future__ import annotations

import functools
import logging
import math
import os
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from objectives.tasks import configs
from objectives.tasks.presets import (
    DeepMimicPreset,
    StopRule,
    check_fidelity_mode,
    deepmimic_preset,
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

    from objectives.envs.deepmimic.curriculum import EpisodeLengthCurriculum
    from objectives.envs.deepmimic.env import DeepMimicEnv
    from objectives.rl.config import PPOConfig
    from objectives.rl.trainer import IterationStats, PPOTrainer
    from objectives.tasks.artifacts import ArtifactStore

__all__ = [
    "EpisodeLengthStopRule",
    "deepmimic_ppo_config",
    "deepmimic_task",
    "env_fn_from_metadata",
    "make_env",
    "make_deepmimic_objective",
    "suggest_hyperparameters",
    "train_deepmimic",
]

_logger = logging.getLogger(__name__)

#: Initial log std of the policy: DeepMimic's exploration noise 0.05 on normalised actions
#: (``ExpParamsBeg.Noise`` in ``ct_agent_humanoid_ppo.txt``). Here it is learned, not fixed.
INIT_LOG_STD = math.log(0.05)


def resolve_preset(preset: str | DeepMimicPreset, skill: str) -> DeepMimicPreset:
    if isinstance(preset, DeepMimicPreset):
        if preset.skill != skill:
            raise ValueError(f"preset is for skill={preset.skill!r}, not skill={skill!r}")
        return preset
    return deepmimic_preset(preset, skill)


def deepmimic_ppo_config(
    params: Mapping[str, Any],
    preset: DeepMimicPreset,
    *,
    seed: int = 0,
    num_workers: int | None = None,
) -> PPOConfig:
    """PPOConfig from (a subset of) the Table 1 hyperparameters and the preset's budgets.

    Hyperparameters not given take the DeepMimic author defaults (``configs.get_config
    ("default")``).
    """
    values = configs.get_config("default") | configs.validate_params(params)
    return ppo_config(
        preset, seed=seed, num_workers=num_workers, **values, init_log_std=INIT_LOG_STD
    )


def _resume_length(curriculum: EpisodeLengthCurriculum, source: dict[str, Any] | None) -> None:
    """Start the schedule at the source's episode length, never above T(z)."""
    if not source or "steps" not in source:
        return
    curriculum.steps = min(max(curriculum.steps, int(source["steps"])), curriculum.max_steps)


class EpisodeLengthStopRule(StopRule):
    """The stop rule judged at the episode length limit each iteration ran with.

    The curriculum updates before the trainer's callbacks, so at callback time its ``steps`` is
    already the next iteration's limit; this rule keeps the one the iteration ran with (the
    normalised return is the mean return divided by it, and the patience counter restarts when
    it changes).
    """

    def __init__(
        self, curriculum: EpisodeLengthCurriculum, *, patience: int, threshold: float | None
    ) -> None:
        self._curriculum = curriculum
        self.limit = curriculum.steps
        super().__init__(
            patience=patience,
            threshold=threshold,
            stage=lambda: self.limit,
            at_target=lambda: self.limit >= curriculum.max_steps,
            value=lambda stats: stats.mean_return / self.limit,
        )

    def __call__(self, stats: Any) -> bool:
        done = super().__call__(stats)
        self.limit = self._curriculum.steps
        return done


def deepmimic_task(
    params: Mapping[str, Any],
    *,
    skill: str = "walk",
    preset: str | DeepMimicPreset = "study",
    seed: int = 0,
    num_workers: int | None = None,
) -> TrainingTask:
    """The DeepMimic parts of a training run (see the module docstring) for ``train_policy``."""
    from objectives.envs.deepmimic.curriculum import EpisodeLengthCurriculum, episode_steps
    from objectives.envs.deepmimic.env import DeepMimicEnv, make_deepmimic_env

    p = resolve_preset(preset, skill)
    config = deepmimic_ppo_config(params, p, seed=seed, num_workers=num_workers)

    def evaluate_policy(trainer: PPOTrainer, eval_z: float) -> tuple[float, int]:
        horizon = episode_steps(eval_z)
        env = DeepMimicEnv(skill=skill, z=eval_z, max_episode_steps=horizon)
        try:
            episodes = trainer.evaluate_episodes(
                env, p.eval_episodes, deterministic=True, seed=seed, max_steps=horizon
            )
        finally:
            env.close()
        normalised = sum(e.episode_return for e in episodes) / (len(episodes) * horizon)
        value = normalised * math.exp(-trainer.samples / p.c)
        return value, sum(e.length for e in episodes)

    return TrainingTask(
        name="deepmimic",
        preset=p,
        config=config,
        env_fn=lambda train_z: functools.partial(make_deepmimic_env, skill=skill, z=train_z),
        curriculum=EpisodeLengthCurriculum,
        resume=_resume_length,
        stop_rule=lambda schedule: EpisodeLengthStopRule(
            schedule, patience=p.patience, threshold=p.threshold
        ),
        evaluate=evaluate_policy,
        episode_steps=episode_steps,
        metadata={
            "skill": skill,
            "params": {k: getattr(config, k) for k in configs.HYPERPARAMETERS},
        },
    )


def train_deepmimic(
    params: Mapping[str, Any],
    *,
    skill: str = "walk",
    z: float = 1.0,
    preset: str | DeepMimicPreset = "study",
    fidelity_mode: str = "curriculum",
    seed: int = 0,
    max_samples: int | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
    warm_start: str | os.PathLike[str] | None = None,
    transfer_curriculum: bool = True,
    early_stop: bool = True,
    callback: Callable[[IterationStats], bool | None] | None = None,
    num_workers: int | None = None,
) -> TrainResult:
    """Train and evaluate one hyperparameter setting at difficulty ``z`` (module docstring).

    ``params`` holds Table 1 hyperparameters (PPOConfig names; missing ones take the author
    defaults). :func:`objectives.tasks.training.train_policy` on :func:`deepmimic_task`; the
    other arguments are theirs.
    """
    check_difficulty(z, fidelity_mode)
    task = deepmimic_task(params, skill=skill, preset=preset, seed=seed, num_workers=num_workers)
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


def suggest_hyperparameters(trial: optuna.Trial) -> dict[str, Any]:
    """The seven Table 1 hyperparameters: integers for the first two, log scale for rates."""
    params: dict[str, Any] = {}
    for name, (low, high, log, is_int) in configs.DEEPMIMIC_SEARCH_SPACE.items():
        if is_int:
            params[name] = trial.suggest_int(name, int(low), int(high), log=log)
        else:
            params[name] = trial.suggest_float(name, low, high, log=log)
    return params


def make_deepmimic_objective(
    skill: str = "walk",
    preset: str | DeepMimicPreset = "study",
    fidelity_mode: str = "curriculum",
    checkpoint_dir: str | os.PathLike[str] | None = None,
    seed: int = 0,
    *,
    num_workers: int | None = None,
    transfer_curriculum: bool = True,
    prune: bool = False,
    progress: Callable[[optuna.Trial, IterationStats | None], None] | None = None,
    artifact_store: ArtifactStore | None = None,
) -> Callable[[optuna.Trial], float]:
    """An Optuna objective (maximise) for DeepMimic ``skill``; see the module docstring.

    Trial ``n`` trains with seed ``seed * 1_000_000 + 1000 * n``; checkpoints go next to the
    storage (:func:`objectives.tasks.checkpoints.checkpoint_path`) or under ``checkpoint_dir``.
    ``progress(trial, stats)`` is called when training starts (``stats=None``) and after each
    iteration (:func:`objectives.tasks.trial.run_trial`). With ``artifact_store`` (an
    ``optuna.artifacts`` store) each trial uploads its learning curve and gait pictures
    (:mod:`objectives.reporting.trial_artifacts`).
    """
    p = resolve_preset(preset, skill)
    check_fidelity_mode(fidelity_mode)

    def objective(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0)
        params = suggest_hyperparameters(trial)
        return run_trial(
            trial,
            lambda **kw: train_deepmimic(
                params,
                skill=skill,
                z=z,
                preset=p,
                fidelity_mode=fidelity_mode,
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


def make_env(seed: int, *, skill: str, z: float, render_mode: str | None = None) -> DeepMimicEnv:
    """Picklable env factory (``functools.partial(make_env, skill=..., z=...)``) with a render
    mode; the episode length is T(z)."""
    from objectives.envs.deepmimic.env import DeepMimicEnv

    env = DeepMimicEnv(skill=skill, z=z, render_mode=render_mode)
    env.reset(seed=seed)
    return env


def env_fn_from_metadata(
    metadata: dict[str, Any], render_mode: str | None = None
) -> Callable[[int], Any]:
    """A picklable ``env_fn(seed)`` for the evaluation environment a checkpoint was trained for
    (its skill at ``eval_z``), from the metadata written beside the checkpoint."""
    return functools.partial(
        make_env, skill=str(metadata["skill"]), z=float(metadata["eval_z"]), render_mode=render_mode
    )
