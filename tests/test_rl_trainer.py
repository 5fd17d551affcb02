"""Tests for objectives/rl/trainer.py: rollouts, mirror loss, learning, seeding, checkpoints."""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from objectives.rl.config import PPOConfig
from objectives.rl.mirror import MirrorSpec
from objectives.rl.trainer import CurriculumSchedule, IterationStats, PPOTrainer


class PointMass(gym.Env):
    """Keep a point near 0: obs (x, last move), reward 1 - x^2, falls past |x| > 1.

    Mirror symmetric under x -> -x, a -> -a. ``set_curriculum(noise=...)`` takes effect at reset.
    """

    def __init__(self, seed: int, max_steps: int = 30, act_high: float = 1.0) -> None:
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-act_high, act_high, shape=(1,), dtype=np.float32)
        self.act_high = act_high
        self.max_steps = max_steps
        self.mirror = MirrorSpec(
            obs_perm=np.array([0, 1]),
            obs_sign=np.array([-1.0, -1.0]),
            act_perm=np.array([0]),
            act_sign=np.array([-1.0]),
        )
        self.pending_noise = self.noise = 0.02
        self.x = self.v = 0.0
        self.t = 0

    def set_curriculum(self, noise: float) -> None:
        self.pending_noise = noise

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.v], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.noise = self.pending_noise
        self.x, self.v, self.t = float(self.np_random.uniform(-0.8, 0.8)), 0.0, 0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.v = 0.2 * float(action[0]) / self.act_high + self.noise * self.np_random.normal()
        self.x += self.v
        self.t += 1
        terminated = abs(self.x) > 1.0
        truncated = self.t >= self.max_steps and not terminated
        return self._obs(), 1.0 - self.x**2, terminated, truncated, {"fail": terminated}


class Clock(gym.Env):
    """obs = t / 10, reward 1, ends after 5 steps by termination or truncation; ignores actions."""

    def __init__(self, seed: int, terminate: bool) -> None:
        self.observation_space = gym.spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.terminate = terminate
        self.t = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0], dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.t += 1
        end = self.t >= 5
        return np.array([self.t / 10], dtype=np.float32), 1.0, end and self.terminate, end, {}


class NoiseCurriculum:
    """Raises the env noise by 0.01 per iteration; keeps a numpy history (checkpoint round trip)."""

    def __init__(self) -> None:
        self.level = 0
        self.history = np.zeros(0)

    def env_params(self) -> dict[str, float]:
        return {"noise": 0.02 + 0.01 * self.level}

    def update(self, stats: IterationStats) -> None:
        self.level += 1
        self.history = np.append(self.history, stats.mean_step_reward)

    def state_dict(self) -> dict[str, Any]:
        return {"level": self.level, "history": self.history.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.level = int(state["level"])
        self.history = np.asarray(state["history"]).copy()


POINT = functools.partial(PointMass, max_steps=33)
SMALL: dict[str, Any] = dict(
    num_envs=3,
    num_workers=0,
    samples_per_iteration=60,
    minibatch_size=16,
    policy_updates=2,
    hidden_sizes=(16, 16),
    seed=3,
)


def _params(trainer: PPOTrainer) -> list[torch.Tensor]:
    return [p.detach().clone() for p in [*trainer.actor.parameters(), *trainer.critic.parameters()]]


def _fill_output_bias(trainer: PPOTrainer, value: float) -> None:
    last = trainer.actor.mean_net[-1]
    assert isinstance(last, torch.nn.Linear)
    with torch.no_grad():
        last.bias.fill_(value)


def _stats_tuple(s: IterationStats) -> tuple[float, ...]:
    return (
        s.iteration,
        s.samples,
        s.mean_step_reward,
        s.episodes,
        s.pg_loss,
        s.v_loss,
        s.fail_rate,
    )


# -- GAE and TD(lambda) ----------------------------------------------------------------------------


@pytest.mark.parametrize("terminate", [True, False])
def test_rollout_bootstraps_on_truncation_only(terminate: bool) -> None:
    cfg = PPOConfig(num_envs=1, num_workers=0, samples_per_iteration=10, hidden_sizes=(8,))
    with PPOTrainer(functools.partial(Clock, terminate=terminate), cfg) as trainer:
        batch = trainer._rollout()
        with torch.no_grad():
            v_final = float(trainer.critic(torch.tensor([[0.5]])))
        assert abs(v_final) > 1e-4
        expected_end = 1.0 if terminate else 1.0 + cfg.gamma * v_final
        for t in (4, 9):  # the steps that end an episode
            assert batch.returns[t, 0] == pytest.approx(expected_end, rel=1e-6)
        assert batch.episode_returns == [5.0, 5.0]
        assert batch.episode_fails == [terminate, terminate]
        stats = trainer.train_iteration()
        assert stats.fail_rate == (1.0 if terminate else 0.0)
        assert stats.mean_return == 5.0 and stats.mean_episode_length == 5.0


# -- mirror-symmetry loss --------------------------------------------------------------------------


def test_mirror_loss_zero_for_symmetric_policy_positive_otherwise() -> None:
    obs = np.random.default_rng(1).normal(size=(50, 2))
    with PPOTrainer(POINT, PPOConfig(**SMALL)) as trainer:
        assert trainer.mirror is not None
        # Zero biases make the tanh MLP odd, and the env mirror is s -> -s, a -> -a.
        with torch.no_grad():
            for m in trainer.actor.mean_net:
                if isinstance(m, torch.nn.Linear):
                    m.bias.zero_()
        assert trainer.mirror_loss(obs) == 0.0
        _fill_output_bias(trainer, 0.1)
        assert trainer.mirror_loss(obs) > 1e-3


def test_mirror_weight_reduces_asymmetry() -> None:
    obs = np.random.default_rng(2).normal(size=(200, 2))
    losses = []
    for weight in (0.0, 50.0):
        cfg = PPOConfig(**{**SMALL, "mirror_weight": weight, "actor_lr": 1e-2})
        with PPOTrainer(POINT, cfg) as trainer:
            _fill_output_bias(trainer, 0.5)  # an asymmetric start
            before = trainer.mirror_loss(obs)
            history = trainer.train(6 * 60)
            losses.append((before, trainer.mirror_loss(obs)))
            used = [math.isfinite(s.mirror_loss) for s in history]
            assert all(used) == (weight > 0) and any(used) == (weight > 0)
    (before0, after0), (before1, after1) = losses
    assert before0 == before1
    assert after1 < 0.2 * before1 and after1 < 0.2 * after0


# -- learning, seeding -----------------------------------------------------------------------------


def test_learns_a_toy_task() -> None:
    cfg = PPOConfig(
        num_envs=4,
        num_workers=0,
        samples_per_iteration=512,
        minibatch_size=64,
        policy_updates=5,
        hidden_sizes=(32, 32),
        actor_lr=1e-3,
        critic_lr=1e-3,
        seed=0,
    )
    eval_env = PointMass(0, max_steps=30)
    with PPOTrainer(functools.partial(PointMass, max_steps=30), cfg) as trainer:
        before = np.mean(trainer.evaluate(eval_env, episodes=10, seed=100))
        history = trainer.train(24 * 512)
        after = np.mean(trainer.evaluate(eval_env, episodes=10, seed=100))
    first, last = history[0].mean_step_reward, np.mean([s.mean_step_reward for s in history[-3:]])
    assert last > first + 0.1
    assert after > before + 3.0
    assert history[-1].samples == 24 * 512


def test_same_seed_same_run_and_other_seed_differs() -> None:
    runs = []
    for seed in (3, 3, 4):
        with PPOTrainer(POINT, PPOConfig(**{**SMALL, "seed": seed})) as trainer:
            history = trainer.train(3 * 60)
            runs.append(([_stats_tuple(s) for s in history], _params(trainer)))
    assert runs[0][0] == runs[1][0]
    assert all(torch.equal(a, b) for a, b in zip(runs[0][1], runs[1][1], strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(runs[0][1], runs[2][1], strict=True))


def test_same_seed_same_run_with_two_workers() -> None:
    runs = []
    for _ in range(2):
        cfg = PPOConfig(**{**SMALL, "num_workers": 2, "mirror_weight": 0.1})
        with PPOTrainer(POINT, cfg, NoiseCurriculum()) as trainer:
            assert len(trainer.vec.worker_pids) == 1
            history = trainer.train(3 * 60)
            runs.append(([_stats_tuple(s) for s in history], _params(trainer)))
    assert runs[0][0] == runs[1][0]
    assert all(torch.equal(a, b) for a, b in zip(runs[0][1], runs[1][1], strict=True))


def test_critic_in_a_second_thread_gives_the_same_run() -> None:
    out = []
    for threaded in (False, True):
        cfg = PPOConfig(**{**SMALL, "mirror_weight": 0.1, "critic_thread": threaded})
        with PPOTrainer(POINT, cfg) as trainer:
            history = trainer.train(2 * 60)
            out.append(([_stats_tuple(s) for s in history], _params(trainer)))
            assert all(math.isfinite(s.v_loss) and s.v_loss > 0 for s in history)
    assert out[0][0] == out[1][0]
    assert all(torch.equal(a, b) for a, b in zip(out[0][1], out[1][1], strict=True))


def test_results_do_not_depend_on_workers() -> None:
    out = []
    for workers in (0, 2, 3):
        with PPOTrainer(POINT, PPOConfig(**{**SMALL, "num_workers": workers})) as trainer:
            out.append(([_stats_tuple(s) for s in trainer.train(2 * 60)], _params(trainer)))
    assert out[0][0] == out[1][0]
    assert all(torch.equal(a, b) for a, b in zip(out[0][1], out[1][1], strict=True))


# -- checkpoints -----------------------------------------------------------------------------------


@pytest.mark.parametrize("resume_workers", [0, 2])
def test_checkpoint_resumes_exactly(tmp_path: Path, resume_workers: int) -> None:
    path = tmp_path / "ppo.pt"
    cfg = PPOConfig(**{**SMALL, "mirror_weight": 0.1})

    def save_at_3(stats: IterationStats) -> None:
        if stats.iteration == 3:
            trainer.save(path)

    curriculum = NoiseCurriculum()
    with PPOTrainer(POINT, cfg, curriculum) as trainer:
        uninterrupted = trainer.train(6 * 60, callback=save_at_3)
        expected_params = _params(trainer)
        expected_opt = trainer.actor_optimizer.state_dict()["state"]
        expected_norm = trainer.normalizer.state_dict()
    # Episodes (33 steps) straddle the 20-step iterations: the envs were mid-episode at the save.
    saved = torch.load(path, weights_only=True)
    assert all(len(e["actions"]) > 0 for e in saved["vec_env"]["envs"])
    resumed_curriculum = NoiseCurriculum()
    with PPOTrainer.load(path, POINT, resumed_curriculum, num_workers=resume_workers) as resumed:
        assert resumed.samples == 3 * 60 and resumed.iteration == 3
        assert resumed_curriculum.level == 3 and resumed_curriculum.history.shape == (3,)
        continued = resumed.train(6 * 60)
        assert [_stats_tuple(s) for s in continued] == [_stats_tuple(s) for s in uninterrupted[3:]]
        assert [s.mean_return for s in continued] == pytest.approx(
            [s.mean_return for s in uninterrupted[3:]], nan_ok=True
        )
        assert all(
            torch.equal(a, b) for a, b in zip(_params(resumed), expected_params, strict=True)
        )
        got_opt = resumed.actor_optimizer.state_dict()["state"]
        for k, state in expected_opt.items():
            assert torch.equal(got_opt[k]["exp_avg_sq"], state["exp_avg_sq"])
        np.testing.assert_array_equal(resumed.normalizer.mean, expected_norm["mean"])
        np.testing.assert_array_equal(resumed_curriculum.history, curriculum.history)


def test_checkpoint_holds_mid_episode_env_state(tmp_path: Path) -> None:
    path = tmp_path / "ppo.pt"
    with PPOTrainer(POINT, PPOConfig(**SMALL)) as trainer:
        trainer.train(60)
        trainer.save(path)
        saved_obs = trainer.vec.obs.copy()
    state = torch.load(path, weights_only=True)
    assert {"actor", "critic", "actor_optimizer", "critic_optimizer", "normalizer", "rng"} <= set(
        state
    )
    assert any(len(e["actions"]) > 0 for e in state["vec_env"]["envs"])
    with PPOTrainer.load(path, POINT) as resumed:
        np.testing.assert_array_equal(resumed.vec.obs, saved_obs)
        np.testing.assert_array_equal(resumed._episode_length, state["episode_length"].numpy())


def test_warm_start_transfers_policy_keeps_config(tmp_path: Path) -> None:
    path = tmp_path / "source.pt"
    obs = np.random.default_rng(3).normal(size=(5, 2))
    with PPOTrainer(POINT, PPOConfig(**SMALL)) as source:
        source.train(2 * 60)
        source.save(path)
        expected = source.act(obs)
        source_log_std = source.actor.log_std.detach().clone()
    target_cfg = PPOConfig(**{**SMALL, "seed": 9, "actor_lr": 1e-5, "init_log_std": -2.0})
    with PPOTrainer(POINT, target_cfg) as target:
        target.warm_start(path, include_log_std=False)
        np.testing.assert_array_equal(target.act(obs), expected)
        assert torch.equal(target.actor.log_std.detach(), torch.full((1,), -2.0))
        target.warm_start(path)
        assert torch.equal(target.actor.log_std.detach(), source_log_std)
        assert target.samples == 0
        assert target.actor_optimizer.param_groups[0]["lr"] == 1e-5
        target.train(60)
        assert target.samples == 60
    with (
        PPOTrainer(POINT, PPOConfig(**{**SMALL, "hidden_sizes": (8,)})) as other,
        pytest.raises(ValueError, match="hidden_sizes"),
    ):
        other.warm_start(path)


def test_load_rejects_other_files_and_envs(tmp_path: Path) -> None:
    bogus = tmp_path / "bogus.pt"
    torch.save({"hello": 1}, bogus)
    with pytest.raises(ValueError, match="not a PPOTrainer checkpoint"):
        PPOTrainer.load(bogus, POINT)
    path = tmp_path / "ppo.pt"
    with PPOTrainer(POINT, PPOConfig(**SMALL)) as trainer:
        trainer.save(path)
    with pytest.raises(ValueError, match="obs_dim"):
        PPOTrainer.load(path, functools.partial(Clock, terminate=True))


# -- acting, evaluation, curriculum, callback, config ---------------------------------------------


def test_act_rescales_to_action_bounds_and_evaluate() -> None:
    env_fn = functools.partial(PointMass, max_steps=10, act_high=2.0)
    with PPOTrainer(env_fn, PPOConfig(**SMALL)) as trainer:
        obs = np.random.default_rng(4).normal(size=(20, 2))
        _fill_output_bias(trainer, 5.0)  # means far beyond 1 -> clipped to the bound
        np.testing.assert_array_equal(trainer.act(obs), np.full((20, 1), 2.0, dtype=np.float32))
        assert trainer.act(obs[0]).shape == (1,)
        sampled = trainer.act(obs, deterministic=False)
        assert sampled.shape == (20, 1) and np.all(np.abs(sampled) <= 2.0)
        env = env_fn(0)
        episodes = trainer.evaluate_episodes(env, episodes=3, seed=7)
        assert len(episodes) == 3 and all(1 <= e.length <= 10 for e in episodes)
        assert [e.episode_return for e in episodes] == trainer.evaluate(env, episodes=3, seed=7)
        assert any(e.failed for e in episodes)  # pushing at full force leaves the interval


def test_curriculum_reaches_envs_and_callback_stops() -> None:
    curriculum = NoiseCurriculum()
    assert isinstance(curriculum, CurriculumSchedule)
    seen: list[IterationStats] = []

    def stop_at_2(stats: IterationStats) -> bool:
        seen.append(stats)
        return stats.iteration == 2

    with PPOTrainer(POINT, PPOConfig(**SMALL), curriculum) as trainer:
        assert trainer.vec.get_attr("pending_noise") == [0.02] * 3
        history = trainer.train(10_000, callback=stop_at_2)
        assert [s.iteration for s in history] == [1, 2] and seen == history
        assert curriculum.level == 2
        assert trainer.vec.get_attr("pending_noise") == pytest.approx([0.04] * 3)
        assert history[1].samples == 120 and trainer.samples == 120


def test_samples_per_iteration_rounds_up_to_envs() -> None:
    assert PPOConfig(samples_per_iteration=4096, num_envs=10).steps_per_env == 410
    with PPOTrainer(POINT, PPOConfig(**{**SMALL, "samples_per_iteration": 50})) as trainer:
        assert trainer.train_iteration().samples == 51
