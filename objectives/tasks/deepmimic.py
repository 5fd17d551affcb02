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
from pathlib import Path
from typing import TYPE_CHECKING, Any

from objectives.tasks import checkpoints, configs
from objectives.tasks.checkpoints import TrainResult
from objectives.tasks.presets import (
    DeepMimicPreset,
    StopRule,
    check_fidelity_mode,
    deepmimic_preset,
)

if TYPE_CHECKING:
    import optuna

    from objectives.envs.deepmimic.env import DeepMimicEnv, EpisodeLengthCurriculum
    from objectives.rl.ppo import IterationStats, PPOConfig

__all__ = [
    "deepmimic_ppo_config",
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
    from objectives.rl.ppo import PPOConfig

    values = configs.get_config("default") | configs.validate_params(params)
    return PPOConfig(
        **values,
        samples_per_iteration=preset.samples_per_iteration,
        num_envs=preset.num_envs,
        num_workers=preset.num_workers if num_workers is None else num_workers,
        gamma=0.95,
        lam=0.95,
        hidden_sizes=preset.hidden_sizes,
        init_log_std=INIT_LOG_STD,
        seed=seed,
    )


def _resume_length(curriculum: EpisodeLengthCurriculum, source: dict[str, Any] | None) -> None:
    """Start the schedule at the source's episode length, never above T(z)."""
    if not source or "steps" not in source:
        return
    curriculum.steps = min(max(curriculum.steps, int(source["steps"])), curriculum.max_steps)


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
    defaults). ``max_samples`` overrides the preset's cap; ``checkpoint`` is where to save the
    trained policy (with a JSON metadata file); ``warm_start`` a checkpoint to start from;
    ``callback(stats)`` runs after every iteration and stops training by returning True.
    ``early_stop=False`` trains to the sample cap (no threshold or patience stop).
    """
    from objectives.envs.deepmimic.env import (
        DeepMimicEnv,
        EpisodeLengthCurriculum,
        episode_steps,
        make_deepmimic_env,
    )
    from objectives.rl.ppo import PPOTrainer

    check_fidelity_mode(fidelity_mode)
    if not 0.0 <= z <= 1.0:
        raise ValueError(f"z must be in [0, 1], got z={z!r}")
    p = resolve_preset(preset, skill)
    config = deepmimic_ppo_config(params, p, seed=seed, num_workers=num_workers)
    batch = config.steps_per_env * config.num_envs
    if fidelity_mode == "curriculum":
        train_z, eval_z, cap = z, z, p.max_samples
    else:
        train_z, eval_z, cap = 1.0, 1.0, p.iterations(z) * batch
    if max_samples is not None:
        if max_samples < 1:
            raise ValueError(f"max_samples must be >= 1, got max_samples={max_samples!r}")
        cap = max_samples
    curriculum = EpisodeLengthCurriculum(train_z)
    if warm_start is not None and transfer_curriculum:
        _resume_length(curriculum, checkpoints.read_curriculum_state(warm_start))
    env_fn = functools.partial(make_deepmimic_env, skill=skill, z=train_z)
    # The episode length limit the iteration ran with (the curriculum updates before callbacks).
    limit = curriculum.steps
    stop = StopRule(
        patience=p.patience,
        threshold=p.threshold,
        stage=lambda: limit,
        at_target=lambda: limit >= curriculum.max_steps,
        value=lambda stats: stats.mean_return / limit,
    )
    stopped = False

    def on_iteration(stats: IterationStats) -> bool:
        nonlocal stopped, limit
        if callback is not None and callback(stats):
            stopped = True
            return True
        done = early_stop and stop(stats)
        limit = curriculum.steps
        return done

    horizon = episode_steps(eval_z)
    with PPOTrainer(env_fn, config, curriculum) as trainer:
        if warm_start is not None:
            trainer.warm_start(warm_start)
        history = trainer.train(cap, callback=on_iteration)
        train_samples = trainer.samples
        if checkpoint is not None:
            Path(checkpoint).parent.mkdir(parents=True, exist_ok=True)
            trainer.save(checkpoint)
            checkpoints.write_metadata(
                checkpoint,
                {
                    "objective": "deepmimic",
                    "skill": skill,
                    "params": {k: getattr(config, k) for k in configs.HYPERPARAMETERS},
                    "z": float(z),
                    "eval_z": eval_z,
                    "fidelity_mode": fidelity_mode,
                    "preset": p.name,
                    "episode_steps": horizon,
                    "samples": train_samples,
                },
            )
        env = DeepMimicEnv(skill=skill, z=eval_z, max_episode_steps=horizon)
        try:
            episodes = trainer.evaluate_episodes(
                env, p.eval_episodes, deterministic=True, seed=seed, max_steps=horizon
            )
        finally:
            env.close()
    normalised = sum(e.episode_return for e in episodes) / (len(episodes) * horizon)
    value = normalised * math.exp(-train_samples / p.c)
    reason = "stopped" if stopped else (stop.reason or "max_samples")
    return TrainResult(
        value=float(value),
        history=history,
        train_samples=train_samples,
        eval_steps=sum(e.length for e in episodes),
        stop_reason=reason,
        checkpoint=None if checkpoint is None else Path(checkpoint),
        warm_started=warm_start is not None,
        curriculum_state=curriculum.state_dict(),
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
) -> Callable[[optuna.Trial], float]:
    """An Optuna objective (maximise) for DeepMimic ``skill``; see the module docstring.

    Trial ``n`` trains with seed ``seed * 1_000_000 + 1000 * n``; checkpoints go next to the
    storage (:func:`objectives.tasks.checkpoints.checkpoint_path`) or under ``checkpoint_dir``.
    """
    p = resolve_preset(preset, skill)
    check_fidelity_mode(fidelity_mode)

    def objective(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0)
        params = suggest_hyperparameters(trial)
        return checkpoints.run_trial(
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
