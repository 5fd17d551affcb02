"""Train one policy at difficulty z and evaluate it: the training run both objectives share.

:func:`train_policy` is the one training loop of the RL objectives. An objective
(:mod:`objectives.tasks.morphology`, :mod:`objectives.tasks.deepmimic`) passes in what is its own
as a :class:`TrainingTask`: the PPO settings, the environment at the training difficulty, the
curriculum schedule and how a warm start resumes it, the rule that ends training, and f(x, z).
The shared part:

1. the training difficulty, evaluation difficulty and sample cap from ``fidelity_mode``:
   ``"curriculum"`` trains and evaluates at z with the preset's ``max_samples``; ``"iterations"``
   (the BOCA baseline, SPEC 3) trains and evaluates at z = 1 for N(z) iterations;
2. the curriculum schedule at the training difficulty, resumed from the warm-start checkpoint's
   curriculum state when ``transfer_curriculum`` (policy transfer, paper 3.4);
3. PPO training (:class:`objectives.rl.trainer.PPOTrainer`) from the warm-start checkpoint if any,
   ended by the task's stop rule (``early_stop``), the sample cap or ``callback`` returning True;
4. the checkpoint and its JSON metadata when asked, then f(x, z) from the task's evaluation.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from objectives.tasks import checkpoints
from objectives.tasks.presets import check_fidelity_mode

if TYPE_CHECKING:
    import gymnasium as gym

    from objectives.rl.config import PPOConfig
    from objectives.rl.trainer import CurriculumSchedule, IterationStats, PPOTrainer
    from objectives.tasks.presets import StopRule, TrainingBudget

__all__ = ["TrainResult", "TrainingTask", "ppo_config", "rollout_workers", "train_policy"]

_logger = logging.getLogger(__name__)


def rollout_workers(
    preset: TrainingBudget, num_workers: int | None, *, study_workers: int = 1
) -> int:
    """``num_workers`` if given, else the default (``objectives.rl.config.auto_num_workers``).

    The default: the cores available divided by the study's trials running at once on this
    machine (``study_workers``, ``cmfbo optimize --workers``), at most the preset's ``num_envs``
    and its ``num_workers`` (0 stays 0). The choice is logged (INFO).
    """
    from objectives.rl.config import auto_num_workers, available_cores

    if num_workers is not None:
        return num_workers
    cores = available_cores()
    k = auto_num_workers(
        preset.num_envs, study_workers=study_workers, cap=preset.num_workers, cores=cores
    )
    _logger.info(
        "rollout workers: %d (%d cores available, %d study worker(s) on this machine, %d envs, "
        "preset %s allows %d)",
        k,
        cores,
        study_workers,
        preset.num_envs,
        preset.name,
        preset.num_workers,
    )
    return k


def ppo_config(
    preset: TrainingBudget, *, seed: int, num_workers: int | None, **settings: Any
) -> PPOConfig:
    """PPOConfig with what both objectives share and the objective's own ``settings``.

    Shared: the preset's samples per iteration, environments and hidden sizes, the rollout
    workers (:func:`rollout_workers`), gamma = lambda = 0.95 and ``seed``.
    """
    from objectives.rl.config import PPOConfig

    return PPOConfig(
        **settings,
        samples_per_iteration=preset.samples_per_iteration,
        num_envs=preset.num_envs,
        num_workers=rollout_workers(preset, num_workers),
        gamma=0.95,
        lam=0.95,
        hidden_sizes=preset.hidden_sizes,
        seed=seed,
    )


@dataclass
class TrainResult:
    """What one training run of an objective produced."""

    value: float
    """f(x, z) of the trained policy."""
    history: list[Any]
    """Per-iteration ``objectives.rl.trainer.IterationStats`` (the learning curve)."""
    train_samples: int
    """Environment steps of training (N_sample)."""
    eval_steps: int
    """Environment steps of the evaluation episodes."""
    stop_reason: str
    """``"threshold"``, ``"patience"``, ``"max_samples"`` or ``"stopped"`` (by the callback)."""
    checkpoint: Path | None = None
    """Where the trained policy was saved (None if not asked)."""
    warm_started: bool = False
    """Whether training started from a warm-start checkpoint."""
    curriculum_state: dict[str, Any] = field(default_factory=dict)
    """The curriculum's final state (e.g. the assistance level or episode length reached)."""

    @property
    def cost(self) -> int:
        """Simulation samples of this evaluation: training plus evaluation steps."""
        return self.train_samples + self.eval_steps


@dataclass(frozen=True)
class TrainingTask:
    """The parts of a training run that belong to one objective.

    Attributes:
        name: the objective's name, written as ``objective`` in the checkpoint metadata.
        preset: its budgets (``max_samples``, ``iterations(z)``, ``name``).
        config: the PPO settings, seed included.
        env_fn: ``env_fn(train_z)`` -> a picklable ``env_fn(seed) -> gym.Env`` for training.
        curriculum: ``curriculum(train_z)`` -> a fresh curriculum schedule.
        resume: ``resume(schedule, state)`` starts ``schedule`` where a warm-start source's
            curriculum ``state`` (None if it has none) left off.
        stop_rule: ``stop_rule(schedule)`` -> the rule that ends training (built after resume).
        evaluate: ``evaluate(trainer, eval_z)`` -> (f(x, z), evaluation steps).
        episode_steps: ``episode_steps(eval_z)`` -> the evaluation horizon (metadata).
        metadata: the objective's own metadata keys (written before the shared ones).
    """

    name: str
    preset: TrainingBudget
    config: PPOConfig
    env_fn: Callable[[float], Callable[[int], gym.Env]]
    curriculum: Callable[[float], CurriculumSchedule]
    resume: Callable[[Any, dict[str, Any] | None], None]
    stop_rule: Callable[[Any], StopRule]
    evaluate: Callable[[PPOTrainer, float], tuple[float, int]]
    episode_steps: Callable[[float], int]
    metadata: Mapping[str, Any] = field(default_factory=dict)


def _fidelity(
    task: TrainingTask, z: float, fidelity_mode: str, max_samples: int | None
) -> tuple[float, float, int]:
    """(training difficulty, evaluation difficulty, sample cap) of ``fidelity_mode``."""
    if fidelity_mode == "curriculum":
        train_z, eval_z, cap = z, z, task.preset.max_samples
    else:
        batch = task.config.steps_per_env * task.config.num_envs
        train_z, eval_z, cap = 1.0, 1.0, task.preset.iterations(z) * batch
    if max_samples is not None:
        if max_samples < 1:
            raise ValueError(f"max_samples must be >= 1, got max_samples={max_samples!r}")
        cap = max_samples
    return train_z, eval_z, cap


def check_difficulty(z: float, fidelity_mode: str) -> None:
    """``ValueError`` unless ``fidelity_mode`` is known and ``z`` lies in [0, 1]."""
    check_fidelity_mode(fidelity_mode)
    if not 0.0 <= z <= 1.0:
        raise ValueError(f"z must be in [0, 1], got z={z!r}")


def train_policy(
    task: TrainingTask,
    *,
    z: float,
    fidelity_mode: str = "curriculum",
    max_samples: int | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
    warm_start: str | os.PathLike[str] | None = None,
    transfer_curriculum: bool = True,
    early_stop: bool = True,
    callback: Callable[[IterationStats], bool | None] | None = None,
) -> TrainResult:
    """Train ``task``'s policy at difficulty ``z`` and evaluate it (see the module docstring).

    ``max_samples`` overrides the preset's cap; ``checkpoint`` is where to save the trained
    policy (with a JSON metadata file beside it); ``warm_start`` a checkpoint to start from;
    ``callback(stats)`` runs after every iteration and stops training by returning True.
    ``early_stop=False`` trains to the sample cap (no threshold or patience stop).
    """
    from objectives.rl.trainer import PPOTrainer

    check_difficulty(z, fidelity_mode)
    train_z, eval_z, cap = _fidelity(task, z, fidelity_mode, max_samples)
    curriculum = task.curriculum(train_z)
    if warm_start is not None and transfer_curriculum:
        task.resume(curriculum, checkpoints.read_curriculum_state(warm_start))
    stop = task.stop_rule(curriculum)
    stopped = False

    def on_iteration(stats: IterationStats) -> bool:
        nonlocal stopped
        if callback is not None and callback(stats):
            stopped = True
            return True
        return early_stop and stop(stats)

    with PPOTrainer(task.env_fn(train_z), task.config, curriculum) as trainer:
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
                    "objective": task.name,
                    **task.metadata,
                    "z": float(z),
                    "eval_z": eval_z,
                    "fidelity_mode": fidelity_mode,
                    "preset": task.preset.name,
                    "episode_steps": task.episode_steps(eval_z),
                    "samples": train_samples,
                },
            )
        value, eval_steps = task.evaluate(trainer, eval_z)
    reason = "stopped" if stopped else (stop.reason or "max_samples")
    return TrainResult(
        value=float(value),
        history=history,
        train_samples=train_samples,
        eval_steps=eval_steps,
        stop_reason=reason,
        checkpoint=None if checkpoint is None else Path(checkpoint),
        warm_started=warm_start is not None,
        curriculum_state=curriculum.state_dict(),
    )
