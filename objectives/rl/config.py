"""PPO settings: what the trainer of :mod:`objectives.rl.trainer` is told (SPEC 4; paper 4).

Defaults are the paper's morphology settings (SPEC 4.1); the objectives build theirs from a preset
(:mod:`objectives.tasks.presets`). Notations as in :mod:`objectives.rl.trainer`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = ["PPOConfig", "auto_num_workers", "available_cores"]


def available_cores() -> int:
    """Cores this process may run on (``os.sched_getaffinity``; ``os.cpu_count`` elsewhere)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def auto_num_workers(
    num_envs: int, *, study_workers: int = 1, cap: int | None = None, cores: int | None = None
) -> int:
    """The rollout worker count to use by default: one process stepping environments per core.

    ``max(1, cores // study_workers)``, the cores this trial may use when ``study_workers``
    trials run at once on the machine (``cmfbo optimize --workers``), at most ``num_envs`` (a
    process needs an environment) and at most ``cap`` (a preset's ``num_workers``; 0 keeps 0,
    every environment in the trainer's process). ``cores`` defaults to ``available_cores()``.
    1 means every environment in the trainer's process, like 0.
    """
    for name, value in (("num_envs", num_envs), ("study_workers", study_workers)):
        if int(value) != value or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {name}={value!r}")
    if cap is not None and (int(cap) != cap or cap < 0):
        raise ValueError(f"cap must be None or an integer >= 0, got cap={cap!r}")
    if cap == 0:
        return 0
    have = available_cores() if cores is None else int(cores)
    if have < 1:
        raise ValueError(f"cores must be >= 1, got cores={cores!r}")
    k = min(max(1, have // int(study_workers)), int(num_envs))
    return k if cap is None else min(k, int(cap))


@dataclass
class PPOConfig:
    """PPO settings. Defaults are the paper's morphology settings (SPEC 4.1)."""

    actor_lr: float = 3e-4
    """Adam learning rate of the actor (policy mean network and log std)."""
    critic_lr: float = 3e-4
    """Adam learning rate of the critic (value network)."""
    weight_decay: float = 0.0
    """L2 weight decay (Adam's coupled ``weight_decay``) on both networks' weights and biases; the
    log std is not decayed."""
    clip: float = 0.2
    """PPO clip rate eps of the surrogate objective."""
    max_grad_norm: float = 0.5
    """Gradient norm clipping threshold, applied to actor and critic separately."""
    minibatch_size: int = 256
    """Samples per gradient step (the paper's "batch size"); the last minibatch of an epoch may be
    smaller."""
    policy_updates: int = 10
    """Epochs over the iteration's samples (the paper's "policy updates per iteration")."""
    samples_per_iteration: int = 4096
    """Environment steps per iteration; rounded up to a multiple of ``num_envs``."""
    num_envs: int = 10
    """Parallel environments N."""
    num_workers: int = 2
    """Processes stepping the environments, the trainer's own included: k >= 2 steps one group
    in this process and k - 1 groups in spawned workers; 0 and 1 step all of them in this
    process. Results do not depend on it."""
    gamma: float = 0.95
    """Discount factor."""
    lam: float = 0.95
    """lambda of GAE(lambda) and TD(lambda)."""
    hidden_sizes: tuple[int, ...] = (128, 128, 128)
    """Hidden layer widths of actor and critic (tanh activations)."""
    mirror_weight: float = 0.0
    """Weight w of the mirror-symmetry loss; used when > 0 and the environment has a ``mirror``."""
    init_log_std: float = -1.0
    """Initial log standard deviation of the Gaussian policy (state independent, learned)."""
    seed: int = 0
    """Seeds network initialisation, the trainer's random generator and environment ``i`` with
    ``seed + i``."""
    ent_coef: float = 0.0
    """Entropy bonus coefficient (0: none, as in the paper)."""
    normalize_advantages: bool = True
    """Standardise advantages within each minibatch."""
    obs_clip: float = 10.0
    """Normalised observations are clipped to [-obs_clip, obs_clip]."""
    torch_threads: int | None = 1
    """torch threads for the trainer's computations (set during each iteration and restored
    afterwards; None leaves torch's setting). One thread is the default: the networks are small,
    the workers need the cores during rollouts, and with other jobs on the machine two OpenMP
    threads made the update 10-20 times slower here (SPEC 4.3 machine). It also makes results
    independent of the machine's core count."""

    critic_thread: bool = False
    """Run the critic's minibatch steps in a second thread while the actor's run (they share no
    parameter or random draw, so the result is the same bit for bit). Off by default: measured
    here it saved 0-11 % of the update's wall time at 30-40 % more CPU (docs/ppo.md)."""

    def __post_init__(self) -> None:
        self.hidden_sizes = tuple(int(h) for h in self.hidden_sizes)
        positive = ("actor_lr", "critic_lr", "clip", "max_grad_norm", "obs_clip")
        for name in positive:
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"{name} must be > 0, got {name}={value!r}")
        for name in ("weight_decay", "mirror_weight", "ent_coef"):
            value = getattr(self, name)
            if not value >= 0:
                raise ValueError(f"{name} must be >= 0, got {name}={value!r}")
        for name in ("minibatch_size", "policy_updates", "samples_per_iteration", "num_envs"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {name}={value!r}")
        for name in ("num_workers", "seed"):
            value = getattr(self, name)
            if int(value) != value or value < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {name}={value!r}")
        if self.torch_threads is not None and (
            int(self.torch_threads) != self.torch_threads or self.torch_threads < 1
        ):
            raise ValueError(
                f"torch_threads must be None or an integer >= 1, got "
                f"torch_threads={self.torch_threads!r}"
            )
        for name in ("gamma", "lam"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {name}={value!r}")
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise ValueError(
                f"hidden_sizes must be non-empty positive widths, got "
                f"hidden_sizes={self.hidden_sizes!r}"
            )

    @property
    def steps_per_env(self) -> int:
        """T = ceil(samples_per_iteration / num_envs)."""
        return -(-self.samples_per_iteration // self.num_envs)
