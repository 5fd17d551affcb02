"""PPO trainer for the PyBullet objectives (SPEC section 4; paper section 4).

Proximal Policy Optimisation (Schulman et al. 2017) with the settings the paper tunes: separate
actor and critic networks (3 x 128 tanh by default) with their own Adam optimizers, learning rates
and weight decay; PPO clip rate, maximum gradient norm, minibatch size and policy updates (epochs)
per iteration; GAE(lambda) advantages and TD(lambda) value targets; running observation
normalisation; and the mirror-symmetry loss of Yu et al. 2018 (SPEC 4.1) for environments that
declare a ``MirrorSpec``. Rollouts come from ``objectives.rl.vec_env.VecEnv.rollout`` (worker
processes, each running a numpy copy of the actor on its own environments,
:mod:`objectives.rl.rollout`). The pieces live beside it: the settings in
:mod:`objectives.rl.config`, the normaliser and networks in :mod:`objectives.rl.networks`, the
losses and GAE in :mod:`objectives.rl.losses`; this file holds the statistics, the curriculum
protocol and the trainer (rollout, update, checkpoints).

Notations
---------
N        number of environments (``PPOConfig.num_envs``)
T        steps per environment per iteration, ``ceil(samples_per_iteration / N)``
B        samples per iteration, ``T * N``
obs_dim  observation size, act_dim action size (1-D Box spaces)
s_t, a_t, r_t  observation, action, reward; V the critic, mu the policy mean

Equations
---------
Policy     pi(a | s) = Normal(mu(norm(s)), diag(exp(2 log_std))), log_std (act_dim,) state
           independent
GAE        delta_t = r_t + gamma V(s_{t+1}) (1 - term_t) - V(s_t)
           A_t = delta_t + gamma lam (1 - end_t) A_{t+1}      (Schulman et al. 2016, eq. 16)
TD(lam)    G_t = A_t + V(s_t) = r_t + gamma (1 - term_t) [(1 - lam) V(s_{t+1}) + lam G'_{t+1}],
           G'_{t+1} = G_{t+1} within an episode and V(s_{t+1}) at its end,
           where end_t = term_t or trunc_t. On truncation s_{t+1} is the final observation of the
           episode, so the value is bootstrapped; on termination (a fall) it is not.
Clip       L_pg = -mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A)), rho = pi(a|s) / pi_old(a|s)
Value      L_v = 0.5 mean((V(s) - G)^2)
Mirror     L_m = w mean_s sum_j (mu(s) - M_a(mu(M_o(s))))_j^2      (SPEC 4.1, Yu et al. 2018)
Actor loss L_pg + L_m - ent_coef H(pi); critic loss L_v; each clipped to max_grad_norm, own Adam.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import logging
import math
import os
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from objectives.rl.config import PPOConfig
from objectives.rl.losses import LOG_2PI, gae_advantages, gaussian_log_prob, mirror_symmetry_loss
from objectives.rl.mirror import MirrorSpec
from objectives.rl.networks import Actor, Critic, ObsNormalizer, linear_layers, mlp_apply
from objectives.rl.rollout import GaussianMlpPolicy, to_env_action
from objectives.rl.vec_env import VecEnv

__all__ = ["CurriculumSchedule", "EpisodeResult", "IterationStats", "PPOTrainer"]

_logger = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "objectives.ppo/1"
EnvFn = Callable[[int], gym.Env]


# ------------------------------------------------------------------------------------------------
# Statistics and the curriculum protocol
# ------------------------------------------------------------------------------------------------


@dataclass
class IterationStats:
    """What one PPO iteration did. NaN where no episode ended during the iteration."""

    iteration: int
    """Iterations completed by this trainer, this one included (1, 2, ...)."""
    samples: int
    """Cumulative environment steps of this trainer."""
    mean_return: float
    """Mean undiscounted return of the episodes that ended this iteration (NaN if none)."""
    mean_step_reward: float
    """Mean reward per environment step this iteration (the normalised return)."""
    fail_rate: float
    """Fraction of ended episodes that terminated (fell); NaN if none ended."""
    episodes: int
    """Episodes that ended this iteration."""
    seconds: float
    """Wall time of the iteration (rollout + update)."""
    rollout_seconds: float = 0.0
    """Wall time collecting samples (environment steps and policy inference)."""
    update_seconds: float = 0.0
    """Wall time of the PPO update."""
    mean_episode_length: float = math.nan
    """Mean length of the episodes that ended this iteration (NaN if none)."""
    pg_loss: float = math.nan
    """Mean clipped surrogate loss over the update's minibatches."""
    v_loss: float = math.nan
    """Mean value loss over the update's minibatches."""
    mirror_loss: float = math.nan
    """Mean mirror-symmetry loss (before the weight); NaN when not used."""
    approx_kl: float = math.nan
    """Mean approximate KL(pi_old || pi), estimator mean((rho - 1) - log rho)."""
    clip_fraction: float = math.nan
    """Fraction of samples whose ratio was clipped."""
    log_std: float = math.nan
    """Mean log standard deviation of the policy after the update."""


@dataclass(frozen=True)
class EpisodeResult:
    """One evaluation episode: undiscounted return, length in steps, ended by a fall."""

    episode_return: float
    length: int
    failed: bool


@runtime_checkable
class CurriculumSchedule(Protocol):
    """Schedule of environment settings over training (hand-of-God gains, episode lengths).

    The trainer calls ``env.set_curriculum(**env_params())`` on every environment at the start and
    after each iteration (taking effect at each environment's next reset), and ``update(stats)``
    after each iteration, before the callback. Its state is part of the checkpoint: the state dict
    must hold Python numbers, strings, lists, tuples, dicts or numpy arrays.
    """

    def env_params(self) -> dict[str, float]: ...

    def update(self, stats: IterationStats) -> None: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


# ------------------------------------------------------------------------------------------------
# Checkpoint helpers: torch.load(weights_only=True) accepts tensors and Python containers only
# ------------------------------------------------------------------------------------------------


def _to_saveable(obj: Any) -> Any:
    """numpy arrays -> tensors, numpy scalars -> Python numbers, recursively."""
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj).copy())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: _to_saveable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_to_saveable(v) for v in obj)
    return obj


def _to_numpy(obj: Any) -> Any:
    """Inverse of ``_to_saveable``: tensors -> numpy arrays, recursively."""
    if isinstance(obj, torch.Tensor):
        return obj.numpy()
    if isinstance(obj, dict):
        return {k: _to_numpy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_to_numpy(v) for v in obj)
    return obj


@contextlib.contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    """Run the body with ``torch.set_num_threads(n)`` (None: unchanged), then restore."""
    previous = torch.get_num_threads()
    if n is None or n == previous:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def _with_torch_threads(n: int, fn: Callable[[], float]) -> float:
    """``fn()`` with ``torch.set_num_threads(n)`` in the calling thread (a new thread may start
    with torch's default count)."""
    torch.set_num_threads(n)
    return fn()


def _env_mirror(vec: VecEnv) -> MirrorSpec | None:
    """The env's ``mirror`` as a ``MirrorSpec`` (any object with its four fields is accepted)."""
    mirror = vec.get_attr("mirror", None)[0]
    if mirror is None or isinstance(mirror, MirrorSpec):
        return mirror
    names = ("obs_perm", "obs_sign", "act_perm", "act_sign")
    if not all(hasattr(mirror, n) for n in names):
        raise ValueError(f"env.mirror must be a MirrorSpec or None, got {mirror!r}")
    return MirrorSpec(*(np.asarray(getattr(mirror, n)) for n in names))


# ------------------------------------------------------------------------------------------------
# The trainer
# ------------------------------------------------------------------------------------------------


@dataclass
class _Rollout:
    """One iteration's samples; leading dims (T, N)."""

    obs: np.ndarray  # (T, N, obs_dim) float32 raw observations
    actions: np.ndarray  # (T, N, act_dim) float32 Gaussian samples (before clipping)
    log_probs: np.ndarray  # (T, N) float64
    advantages: np.ndarray  # (T, N) float64
    returns: np.ndarray  # (T, N) float64 TD(lambda) targets
    rewards: np.ndarray  # (T, N) float64
    episode_returns: list[float]
    episode_lengths: list[int]
    episode_fails: list[bool]


class PPOTrainer:
    """PPO on ``config.num_envs`` environments built by ``env_fn(seed)``.

    Args:
        env_fn: picklable factory ``env_fn(seed) -> gym.Env`` with 1-D Box observation and action
            spaces (actions are produced in [-1, 1] and rescaled to a bounded action space).
        config: the settings.
        curriculum: optional schedule of ``env.set_curriculum`` parameters.

    Attributes:
        samples: cumulative environment steps.
        iteration: completed iterations.
        mirror: the environment's ``MirrorSpec`` (None if it has none).

    Use as a context manager or call ``close`` to stop the worker processes.
    """

    def __init__(
        self, env_fn: EnvFn, config: PPOConfig, curriculum: CurriculumSchedule | None = None
    ) -> None:
        if not isinstance(config, PPOConfig):
            raise ValueError(f"config must be a PPOConfig, got config={config!r}")
        self.config = config
        self.curriculum = curriculum
        self.samples = 0
        self.iteration = 0
        self.vec = VecEnv(env_fn, config.num_envs, num_workers=config.num_workers, seed=config.seed)
        try:
            self._setup()
        except BaseException:
            self.vec.close()
            raise

    def _setup(self) -> None:
        cfg = self.config
        obs_space, act_space = self.vec.observation_space, self.vec.action_space
        if len(obs_space.shape) != 1 or len(act_space.shape) != 1:
            raise ValueError(
                f"observation and action spaces must be 1-D Boxes, got {obs_space!r}, {act_space!r}"
            )
        if not (np.all(np.isfinite(act_space.low)) and np.all(np.isfinite(act_space.high))):
            raise ValueError(f"action_space must be bounded, got {act_space!r}")
        self.obs_dim, self.act_dim = int(obs_space.shape[0]), int(act_space.shape[0])
        self._act_low = act_space.low.astype(np.float64)
        self._act_high = act_space.high.astype(np.float64)
        self._rescale = not (np.all(self._act_low == -1.0) and np.all(self._act_high == 1.0))
        self.mirror = _env_mirror(self.vec)
        if self.mirror is not None and (
            self.mirror.obs_perm.size != self.obs_dim or self.mirror.act_perm.size != self.act_dim
        ):
            raise ValueError(
                f"env.mirror has sizes ({self.mirror.obs_perm.size}, {self.mirror.act_perm.size}),"
                f" the spaces ({self.obs_dim}, {self.act_dim})"
            )

        # Seeding, in one place: torch only initialises the networks (forked, so the global torch
        # RNG is untouched); every random draw of training comes from one numpy generator.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            self.actor = Actor(self.obs_dim, self.act_dim, cfg.hidden_sizes, cfg.init_log_std)
            self.critic = Critic(self.obs_dim, cfg.hidden_sizes)
        self._rng = np.random.default_rng(cfg.seed)
        self._eval_rng = np.random.default_rng([cfg.seed, 1])

        self.actor_optimizer = torch.optim.Adam(
            [
                {"params": self.actor.mean_net.parameters(), "weight_decay": cfg.weight_decay},
                {"params": [self.actor.log_std], "weight_decay": 0.0},
            ],
            lr=cfg.actor_lr,
            fused=True,
        )
        self.critic_optimizer = torch.optim.Adam(
            self.critic.parameters(), lr=cfg.critic_lr, weight_decay=cfg.weight_decay, fused=True
        )
        self.normalizer = ObsNormalizer(self.obs_dim, clip=cfg.obs_clip)
        self._episode_return = np.zeros(cfg.num_envs, dtype=np.float64)
        self._episode_length = np.zeros(cfg.num_envs, dtype=np.int64)
        self._curriculum_params: dict[str, float] | None = None
        self._apply_curriculum()
        self.vec.reset()

    # -- context manager -------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the worker processes (idempotent)."""
        self.vec.close()

    def __enter__(self) -> PPOTrainer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- acting ----------------------------------------------------------------------------------

    def _to_env_action(self, action: np.ndarray) -> np.ndarray:
        """Clip policy actions to [-1, 1] and rescale to the action space bounds."""
        return to_env_action(action, self._act_low, self._act_high, self._rescale)

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Environment action(s) for raw observation(s) (obs_dim,) or (n, obs_dim).

        Normalises inside; ``deterministic`` gives the policy mean, otherwise a sample drawn from
        a generator separate from training's (acting does not change the training run).
        """
        obs = np.asarray(obs, dtype=np.float32)
        with torch.no_grad():
            mean = self.actor(torch.from_numpy(self.normalizer.normalize(obs))).numpy()
        if not deterministic:
            std = np.exp(self.actor.log_std.detach().numpy())
            mean = mean + std * self._eval_rng.standard_normal(mean.shape).astype(np.float32)
        return self._to_env_action(mean)

    def evaluate_episodes(
        self,
        env: gym.Env,
        episodes: int = 1,
        deterministic: bool = True,
        seed: int | None = None,
        max_steps: int | None = None,
    ) -> list[EpisodeResult]:
        """Run ``episodes`` episodes in ``env`` (in this process) with the current policy.

        Episode ``j`` is reset with ``seed + j`` (``seed`` defaults to ``config.seed``). An episode
        stops at termination, truncation or ``max_steps`` steps (None: no limit beyond the env's).
        """
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got episodes={episodes!r}")
        base = self.config.seed if seed is None else int(seed)
        results = []
        for j in range(episodes):
            obs, _info = env.reset(seed=base + j)
            total, length, failed = 0.0, 0, False
            while max_steps is None or length < max_steps:
                obs, reward, terminated, truncated, _info = env.step(
                    self.act(obs, deterministic=deterministic)
                )
                total += float(reward)
                length += 1
                if terminated or truncated:
                    failed = bool(terminated)
                    break
            results.append(EpisodeResult(total, length, failed))
        return results

    def evaluate(
        self, env: gym.Env, episodes: int = 1, deterministic: bool = True, seed: int | None = None
    ) -> list[float]:
        """Undiscounted return of each of ``episodes`` episodes (see ``evaluate_episodes``)."""
        results = self.evaluate_episodes(env, episodes, deterministic=deterministic, seed=seed)
        return [r.episode_return for r in results]

    def mirror_loss(self, obs: np.ndarray) -> float:
        """Unweighted mirror-symmetry loss of the policy on raw observations (B, obs_dim)."""
        if self.mirror is None:
            raise ValueError("mirror_loss needs an environment with a mirror (env.mirror is None)")
        obs = np.asarray(obs, dtype=np.float64)
        with torch.no_grad():
            mean = self.actor(torch.from_numpy(self.normalizer.normalize(obs)))
            mirrored = self.actor(
                torch.from_numpy(self.normalizer.normalize(self.mirror.mirror_obs(obs)))
            )
            return float(mirror_symmetry_loss(mean, mirrored, self.mirror))

    # -- training --------------------------------------------------------------------------------

    def _apply_curriculum(self) -> None:
        if self.curriculum is None:
            return
        params = {k: float(v) for k, v in self.curriculum.env_params().items()}
        if params != self._curriculum_params:
            self.vec.call("set_curriculum", **params)
            self._curriculum_params = params

    def _rollout_policy(self, noise: np.ndarray) -> GaussianMlpPolicy:
        """The current actor as a numpy policy acting with the pre-drawn ``noise`` (T, N, act)."""
        layers = linear_layers(self.actor.mean_net)
        log_std = self.actor.log_std.detach().numpy().astype(np.float64)
        return GaussianMlpPolicy(
            weights_t=tuple(np.ascontiguousarray(w.numpy().T) for w, _b in layers),
            biases=tuple(b.numpy().copy() for _w, b in layers),
            obs_mean32=self.normalizer.mean32,
            obs_inv_std32=self.normalizer.inv_std32,
            obs_clip=self.normalizer.clip,
            std=np.exp(log_std).astype(np.float32),
            noise=noise,
            act_low=self._act_low,
            act_high=self._act_high,
            rescale=self._rescale,
        )

    def _rollout(self) -> _Rollout:
        """Collect T steps of every environment with the current policy (no gradients).

        Every process stepping environments runs the actor on its own environments
        (``VecEnv.rollout`` with a numpy copy of the actor, :mod:`objectives.rl.rollout`); the
        critic then evaluates all observations, the final observations of truncated episodes and
        the last observations in one batch here.
        """
        cfg = self.config
        n, steps = cfg.num_envs, cfg.steps_per_env
        log_std = self.actor.log_std.detach().numpy().astype(np.float64)
        # All the iteration's Gaussian noise at once (same stream as step-by-step draws).
        noise = self._rng.standard_normal((steps, n, self.act_dim), dtype=np.float32)
        ep_returns: list[float] = []
        ep_lengths: list[int] = []
        ep_fails: list[bool] = []
        res = self.vec.rollout(self._rollout_policy(noise), steps)
        obs_buf, act_buf, rew_buf, term_buf = res.obs, res.actions, res.reward, res.terminated
        end_buf = res.terminated | res.truncated
        ended_at = np.zeros(steps + 1, dtype=np.int64)  # episodes ended before step t
        np.add.at(ended_at, res.final_t + 1, 1)
        ended_at = np.cumsum(ended_at)
        for t in range(steps):
            self._episode_return += rew_buf[t]
            self._episode_length += 1
            for i in res.final_env[ended_at[t] : ended_at[t + 1]]:
                ep_returns.append(float(self._episode_return[i]))
                ep_lengths.append(int(self._episode_length[i]))
                ep_fails.append(bool(term_buf[t, i]))
                self._episode_return[i] = 0.0
                self._episode_length[i] = 0
        bootstrap = ~term_buf[res.final_t, res.final_env]  # truncated: V(final obs) is needed
        critic_layers = linear_layers(self.critic.value_net)
        with torch.no_grad():
            # V of s_0..s_{T-1}, of s_T and of the final observations, in one forward pass.
            all_obs = np.concatenate(
                [obs_buf.reshape(-1, self.obs_dim), self.vec.obs, res.final_obs[bootstrap]]
            )
            values = mlp_apply(critic_layers, torch.from_numpy(self.normalizer.normalize(all_obs)))
        all_val = values.numpy()[:, 0].astype(np.float64)
        val_buf = all_val[: steps * n].reshape(steps, n)
        next_val = np.empty_like(val_buf)
        next_val[:-1] = val_buf[1:]
        next_val[-1] = all_val[steps * n : steps * n + n]
        next_val[end_buf] = 0.0  # terminated: unused; truncated: set below
        next_val[res.final_t[bootstrap], res.final_env[bootstrap]] = all_val[steps * n + n :]
        logp_const = -float(log_std.sum()) - 0.5 * self.act_dim * LOG_2PI
        logp_buf = logp_const - 0.5 * np.square(noise, dtype=np.float64).sum(axis=2)
        adv, ret = gae_advantages(rew_buf, val_buf, next_val, term_buf, end_buf, cfg.gamma, cfg.lam)
        return _Rollout(
            obs_buf, act_buf, logp_buf, adv, ret, rew_buf, ep_returns, ep_lengths, ep_fails
        )

    def _update(self, batch: _Rollout) -> dict[str, float]:
        """``policy_updates`` epochs of minibatch PPO steps on the iteration's samples."""
        cfg = self.config
        b_obs_raw = batch.obs.reshape(-1, self.obs_dim)
        size = b_obs_raw.shape[0]
        b_obs = torch.from_numpy(self.normalizer.normalize(b_obs_raw))
        use_mirror = self.mirror is not None and cfg.mirror_weight > 0
        # With the mirror loss the actor sees each minibatch and its mirror image in one pass:
        # rows [0, m) are the observations, rows [m, 2m) their mirrors.
        b_obs_pair = (
            torch.stack(
                [
                    b_obs,
                    torch.from_numpy(self.normalizer.normalize(self.mirror.mirror_obs(b_obs_raw))),
                ]
            )
            if use_mirror and self.mirror is not None
            else None
        )
        b_actions = torch.from_numpy(batch.actions.reshape(-1, self.act_dim))
        b_logp_old = torch.from_numpy(batch.log_probs.reshape(-1).astype(np.float32))
        b_adv = torch.from_numpy(batch.advantages.reshape(-1).astype(np.float32))
        b_ret = torch.from_numpy(batch.returns.reshape(-1).astype(np.float32))
        actor_params = list(self.actor.parameters())
        critic_params = list(self.critic.parameters())
        # The epochs' permutations, drawn in order from the one generator; actor and critic step
        # through the same minibatches.
        minibatches = [
            torch.from_numpy(self._rng.permutation(size)).split(cfg.minibatch_size)
            for _epoch in range(cfg.policy_updates)
        ]

        def critic_update() -> float:
            """The critic's steps (regression on the TD(lambda) targets); the sum of v_loss."""
            total = torch.zeros((), dtype=torch.float64)
            for epoch in minibatches:
                for idx in epoch:
                    v_loss = 0.5 * (self.critic(b_obs[idx]) - b_ret[idx]).pow(2).mean()
                    self.critic_optimizer.zero_grad(set_to_none=True)
                    v_loss.backward()
                    nn.utils.clip_grad_norm_(critic_params, cfg.max_grad_norm, foreach=True)
                    self.critic_optimizer.step()
                    total += v_loss.detach()
            return float(total)

        # Actor and critic share no parameter, optimizer or random draw, so the critic's steps
        # run in a second thread (torch releases the GIL inside its kernels) while the actor's
        # run here: the same arithmetic as one after the other, on two cores when there are.
        with contextlib.ExitStack() as stack:
            if cfg.critic_thread:
                pool = stack.enter_context(
                    concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="ppo-critic")
                )
                critic_done = pool.submit(
                    _with_torch_threads, torch.get_num_threads(), critic_update
                )
            # Sums over minibatches of pg_loss, mirror_loss, approx_kl, clipped samples.
            sums = torch.zeros(4, dtype=torch.float64)
            steps = 0
            for epoch in minibatches:
                for idx in epoch:
                    # Clipped surrogate (+ mirror-symmetry loss) (- entropy bonus).
                    log_std = self.actor.log_std
                    if b_obs_pair is not None and self.mirror is not None:
                        both = self.actor(b_obs_pair[:, idx].reshape(-1, self.obs_dim))
                        mean, mirrored_mean = both[: idx.numel()], both[idx.numel() :]
                        m_loss = mirror_symmetry_loss(mean, mirrored_mean, self.mirror)
                    else:
                        mean = self.actor(b_obs[idx])
                        m_loss = torch.zeros(())
                    logp = gaussian_log_prob(mean, log_std, b_actions[idx])
                    log_ratio = logp - b_logp_old[idx]
                    ratio = log_ratio.exp()
                    mb_adv = b_adv[idx]
                    if cfg.normalize_advantages and mb_adv.numel() > 1:
                        mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                    pg_loss = torch.max(
                        -mb_adv * ratio, -mb_adv * ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip)
                    ).mean()
                    actor_loss = pg_loss
                    if cfg.ent_coef > 0:
                        entropy = (log_std + 0.5 * (LOG_2PI + 1.0)).sum()
                        actor_loss = actor_loss - cfg.ent_coef * entropy
                    if use_mirror:
                        actor_loss = actor_loss + cfg.mirror_weight * m_loss
                    self.actor_optimizer.zero_grad(set_to_none=True)
                    actor_loss.backward()
                    nn.utils.clip_grad_norm_(actor_params, cfg.max_grad_norm, foreach=True)
                    self.actor_optimizer.step()
                    with torch.no_grad():
                        sums += torch.stack(
                            [
                                pg_loss,
                                m_loss,
                                ((ratio - 1.0) - log_ratio).mean(),
                                ((ratio - 1.0).abs() > cfg.clip).sum(dtype=torch.float32),
                            ]
                        )
                    steps += 1
            v_loss_sum = critic_done.result() if cfg.critic_thread else critic_update()
        totals = sums.tolist()
        out = {
            "pg_loss": totals[0] / steps,
            "v_loss": v_loss_sum / steps,
            "mirror_loss": totals[1] / steps,
            "approx_kl": totals[2] / steps,
            "clip_fraction": totals[3] / (size * cfg.policy_updates),
        }
        if not use_mirror:
            out["mirror_loss"] = math.nan
        return out

    def train_iteration(self) -> IterationStats:
        """One iteration: rollout, PPO update, normaliser and curriculum updates."""
        with _torch_threads(self.config.torch_threads):
            t0 = time.perf_counter()
            batch = self._rollout()
            t1 = time.perf_counter()
            losses = self._update(batch)
            self.normalizer.update(batch.obs)
            t2 = time.perf_counter()
        self.samples += int(batch.rewards.size)
        self.iteration += 1
        n_ep = len(batch.episode_returns)
        stats = IterationStats(
            iteration=self.iteration,
            samples=self.samples,
            mean_return=float(np.mean(batch.episode_returns)) if n_ep else math.nan,
            mean_step_reward=float(batch.rewards.mean()),
            fail_rate=float(np.mean(batch.episode_fails)) if n_ep else math.nan,
            episodes=n_ep,
            seconds=t2 - t0,
            rollout_seconds=t1 - t0,
            update_seconds=t2 - t1,
            mean_episode_length=float(np.mean(batch.episode_lengths)) if n_ep else math.nan,
            log_std=float(self.actor.log_std.detach().mean()),
            **losses,
        )
        if self.curriculum is not None:
            self.curriculum.update(stats)
            self._apply_curriculum()
        _logger.debug("PPO iteration %s", stats)
        return stats

    def train(
        self,
        max_samples: int,
        callback: Callable[[IterationStats], bool | None] | None = None,
    ) -> list[IterationStats]:
        """Run iterations until ``self.samples >= max_samples`` or ``callback`` returns True.

        ``max_samples`` counts all samples of this trainer (a resumed trainer continues to the same
        total). The callback runs after each iteration, when the state is consistent: saving a
        checkpoint from it resumes exactly at the next iteration.
        """
        if max_samples < 0:
            raise ValueError(f"max_samples must be >= 0, got max_samples={max_samples!r}")
        history: list[IterationStats] = []
        while self.samples < max_samples:
            stats = self.train_iteration()
            history.append(stats)
            if callback is not None and callback(stats):
                break
        return history

    # -- checkpoints -----------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Everything to continue training exactly (see ``save``)."""
        return {
            "format": CHECKPOINT_FORMAT,
            "config": asdict(self.config),
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "samples": self.samples,
            "iteration": self.iteration,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "normalizer": _to_saveable(self.normalizer.state_dict()),
            "rng": self._rng.bit_generator.state,
            "eval_rng": self._eval_rng.bit_generator.state,
            "curriculum": None
            if self.curriculum is None
            else _to_saveable(self.curriculum.state_dict()),
            "curriculum_params": self._curriculum_params,
            "episode_return": torch.from_numpy(self._episode_return.copy()),
            "episode_length": torch.from_numpy(self._episode_length.copy()),
            "vec_env": _to_saveable(self.vec.state_dict()),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write a checkpoint (``torch.save``; written to a temporary file, then renamed).

        It holds the config, networks, both optimizers, the observation normaliser, the curriculum
        state, the numpy generator states (training and acting), samples and iteration counts, the
        running episode returns and the environments' replay records (``VecEnv.state_dict``:
        episode seeds, actions of the current episodes, curriculum calls).
        """
        path = os.fspath(path)
        tmp = f"{path}.tmp-{os.getpid()}"
        torch.save(self.state_dict(), tmp)
        os.replace(tmp, path)

    @staticmethod
    def _read(path: str | os.PathLike[str]) -> dict[str, Any]:
        ckpt: dict[str, Any] = torch.load(os.fspath(path), weights_only=True)
        if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"path is not a PPOTrainer checkpoint, got path={os.fspath(path)!r}")
        return ckpt

    def _check_dims(self, ckpt: dict[str, Any], path: str | os.PathLike[str]) -> None:
        if (ckpt["obs_dim"], ckpt["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError(
                f"checkpoint {os.fspath(path)!r} has (obs_dim, act_dim)="
                f"({ckpt['obs_dim']}, {ckpt['act_dim']}), the environment "
                f"({self.obs_dim}, {self.act_dim})"
            )

    def load_state_dict(self, ckpt: dict[str, Any]) -> None:
        """Restore a ``state_dict`` (same environment and config), replaying the environments."""
        self._check_dims(ckpt, "<state_dict>")
        self.actor.load_state_dict(ckpt["actor"])
        self.critic.load_state_dict(ckpt["critic"])
        self.actor_optimizer.load_state_dict(ckpt["actor_optimizer"])
        self.critic_optimizer.load_state_dict(ckpt["critic_optimizer"])
        self.normalizer.load_state_dict(_to_numpy(ckpt["normalizer"]))
        self._rng.bit_generator.state = ckpt["rng"]
        self._eval_rng.bit_generator.state = ckpt["eval_rng"]
        self.samples = int(ckpt["samples"])
        self.iteration = int(ckpt["iteration"])
        if (ckpt["curriculum"] is None) != (self.curriculum is None):
            warnings.warn(
                "the checkpoint and this trainer differ in having a curriculum; the curriculum "
                "state is not restored",
                RuntimeWarning,
                stacklevel=2,
            )
        elif self.curriculum is not None:
            self.curriculum.load_state_dict(_to_numpy(ckpt["curriculum"]))
        params = ckpt["curriculum_params"]
        self._curriculum_params = None if params is None else dict(params)
        self._episode_return = ckpt["episode_return"].numpy().copy()
        self._episode_length = ckpt["episode_length"].numpy().copy()
        diverged = self.vec.load_state_dict(_to_numpy(ckpt["vec_env"]))
        self._episode_return[diverged] = 0.0
        self._episode_length[diverged] = 0

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str],
        env_fn: EnvFn,
        curriculum: CurriculumSchedule | None = None,
        *,
        num_workers: int | None = None,
    ) -> PPOTrainer:
        """A trainer that continues the checkpointed one exactly (same config and seed).

        ``curriculum`` must be a curriculum of the same kind as the saved one (its state is
        loaded into it). ``num_workers`` overrides the saved value (results do not depend on it).
        """
        ckpt = cls._read(path)
        config_dict = dict(ckpt["config"])
        known = {f.name for f in fields(PPOConfig)}
        config = PPOConfig(**{k: v for k, v in config_dict.items() if k in known})
        if num_workers is not None:
            config = replace(config, num_workers=num_workers)
        trainer = cls(env_fn, config, curriculum)
        try:
            trainer._check_dims(ckpt, path)
            trainer.load_state_dict(ckpt)
        except BaseException:
            trainer.close()
            raise
        return trainer

    def warm_start(self, path: str | os.PathLike[str], include_log_std: bool = True) -> None:
        """Policy transfer: load actor, critic and normaliser (and log std) from a checkpoint.

        This trainer keeps its own config, optimizers, sample count and random state (new
        hyperparameters, training continues from the transferred policy). The network sizes must
        match.
        """
        ckpt = self._read(path)
        self._check_dims(ckpt, path)
        saved_hidden = tuple(ckpt["config"]["hidden_sizes"])
        if saved_hidden != self.config.hidden_sizes:
            raise ValueError(
                f"checkpoint {os.fspath(path)!r} has hidden_sizes={saved_hidden!r}, this trainer "
                f"hidden_sizes={self.config.hidden_sizes!r}"
            )
        actor_state = dict(ckpt["actor"])
        if not include_log_std:
            actor_state["log_std"] = self.actor.log_std.detach().clone()
        self.actor.load_state_dict(actor_state)
        self.critic.load_state_dict(ckpt["critic"])
        self.normalizer.load_state_dict(_to_numpy(ckpt["normalizer"]))
