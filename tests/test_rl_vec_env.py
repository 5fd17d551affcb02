"""Tests for objectives/rl/vec_env.py: workers, auto-reset, seeding, calls, replay, shutdown."""

from __future__ import annotations

import functools
import random
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from objectives.rl.vec_env import VecEnv, episode_seed


class NoisyWalk(gym.Env):
    """1-D walk with noise from ``np_random``; falls past |x| > 1; episode length ``max_steps``.

    ``set_curriculum(drift=...)`` takes effect at the next reset. ``nondeterministic=True`` draws
    the start from Python's global ``random`` instead (not reproducible from the seed).
    """

    def __init__(self, seed: int, max_steps: int = 7, nondeterministic: bool = False) -> None:
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.max_steps = max_steps
        self.nondeterministic = nondeterministic
        self.built_with_seed = seed
        self.pending_drift = 0.0
        self.drift = 0.0
        self.x = 0.0
        self.t = 0

    def set_curriculum(self, drift: float) -> str:
        self.pending_drift = drift
        return "ok"

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.t / self.max_steps], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.drift = self.pending_drift
        self.x = (
            random.uniform(-0.5, 0.5)
            if self.nondeterministic
            else self.np_random.uniform(-0.5, 0.5)
        )
        self.t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not np.isfinite(action).all():
            raise FloatingPointError("non-finite action")
        self.x += 0.3 * float(action[0]) + self.drift + 0.05 * self.np_random.normal()
        self.t += 1
        terminated = abs(self.x) > 1.0
        truncated = self.t >= self.max_steps and not terminated
        return self._obs(), 1.0 - self.x**2, terminated, truncated, {"fail": terminated}


def _random_actions(n_envs: int, steps: int, seed: int = 123) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, size=(steps, n_envs, 1)).astype(np.float32)


def _run(vec: VecEnv, actions: np.ndarray) -> list[tuple[np.ndarray, ...]]:
    out: list[tuple[np.ndarray, ...]] = []
    for a in actions:
        r = vec.step(a)
        out.append((r.obs, r.reward, r.terminated, r.truncated, r.final_obs))
    return out


def _assert_same(a: list[tuple[np.ndarray, ...]], b: list[tuple[np.ndarray, ...]]) -> None:
    assert len(a) == len(b)
    for ta, tb in zip(a, b, strict=True):
        for xa, xb in zip(ta, tb, strict=True):
            np.testing.assert_array_equal(xa, xb)


ENV_FN = functools.partial(NoisyWalk, max_steps=7)


def test_workers_give_same_transitions_as_in_process() -> None:
    actions = _random_actions(3, 40)
    with VecEnv(ENV_FN, 3, num_workers=0, seed=5) as local:
        local.reset()
        expected = _run(local, actions)
    for workers in (1, 2, 3):
        # parent + (workers - 1) spawned processes; 3 workers: one environment each.
        with VecEnv(ENV_FN, 3, num_workers=workers, seed=5) as vec:
            assert vec.num_workers == workers and len(vec.worker_pids) == workers - 1
            vec.reset()
            got = _run(vec, actions)
        _assert_same(expected, got)
    ends = np.array([t[2] | t[3] for t in expected])
    assert ends.any() and np.array([t[2] for t in expected]).any()  # episodes ended, some fell


def test_auto_reset_and_episode_seeds() -> None:
    with VecEnv(ENV_FN, 2, num_workers=0, seed=10) as vec:
        obs0 = vec.reset()
        ref = NoisyWalk(0, max_steps=7)
        for i in range(2):
            expected, _ = ref.reset(seed=10 + i)
            np.testing.assert_array_equal(obs0[i], expected)
        assert vec.get_attr("built_with_seed") == [10, 11]
        results = [vec.step(np.zeros((2, 1), dtype=np.float32)) for _ in range(7)]
        last = results[-1]
        # Zero actions, small noise: every env truncates at step 7 and restarts with episode 1.
        assert last.truncated.all() and not last.terminated.any()
        np.testing.assert_allclose(last.final_obs[:, 1], 1.0)
        for i in range(2):
            expected, _ = ref.reset(seed=episode_seed(10 + i, 1))
            np.testing.assert_array_equal(last.obs[i], expected)
    assert episode_seed(3, 0) == 3
    assert len({episode_seed(s, k) for s in range(5) for k in range(1, 5)}) == 20


def test_call_reaches_every_env_and_get_attr_default() -> None:
    with VecEnv(ENV_FN, 3, num_workers=2, seed=0) as vec:
        assert vec.call("set_curriculum", drift=0.25) == ["ok"] * 3
        assert vec.get_attr("pending_drift") == [0.25] * 3
        assert vec.get_attr("no_such_attribute", None) == [None] * 3
        vec.reset()
        assert vec.get_attr("drift") == [0.25] * 3


@pytest.mark.parametrize("num_workers", [0, 2, 3])
def test_state_dict_replay_continues_exactly(num_workers: int) -> None:
    actions = _random_actions(3, 30, seed=7)
    with VecEnv(ENV_FN, 3, num_workers=0, seed=2) as ref:
        ref.call("set_curriculum", drift=0.01)
        ref.reset()
        _run(ref, actions[:12])
        ref.call("set_curriculum", drift=-0.02)  # mid-episode: takes effect at the next reset
        _run(ref, actions[12:17])
        state = ref.state_dict()
        expected = _run(ref, actions[17:])
        expected_drift = ref.get_attr("drift")
    assert expected_drift == [-0.02] * 3  # every env reset after the second call
    assert any(len(e["actions"]) > 0 for e in state["envs"])  # mid-episode when saved
    with VecEnv(ENV_FN, 3, num_workers=num_workers, seed=2) as vec:
        vec.reset()
        diverged = vec.load_state_dict(state)
        assert not diverged.any()
        np.testing.assert_array_equal(vec.obs, state["obs"])
        got = _run(vec, actions[17:])
        assert vec.get_attr("drift") == expected_drift
    _assert_same(expected, got)


def test_nondeterministic_env_replay_warns() -> None:
    env_fn = functools.partial(NoisyWalk, max_steps=50, nondeterministic=True)
    with VecEnv(env_fn, 2, num_workers=0, seed=0) as ref:
        ref.reset()
        _run(ref, np.zeros((3, 2, 1), dtype=np.float32))
        state = ref.state_dict()
    with VecEnv(env_fn, 2, num_workers=0, seed=0) as vec:
        vec.reset()
        with pytest.warns(RuntimeWarning, match="not deterministic"):
            diverged = vec.load_state_dict(state)
        assert diverged.all()


def test_worker_error_raises_and_shuts_down() -> None:
    vec = VecEnv(ENV_FN, 2, num_workers=2, seed=0)
    vec.reset()
    procs = list(vec._procs)
    bad = np.array([[0.0], [np.nan]], dtype=np.float32)
    with pytest.raises(RuntimeError, match="FloatingPointError"):
        vec.step(bad)
    assert all(not p.is_alive() and p.exitcode is not None for p in procs)
    with pytest.raises(RuntimeError, match="closed"):
        vec.step(np.zeros((2, 1), dtype=np.float32))
    vec.close()  # idempotent


def test_parent_env_error_with_workers_raises_and_shuts_down() -> None:
    vec = VecEnv(ENV_FN, 2, num_workers=2, seed=0)
    vec.reset()
    procs = list(vec._procs)
    assert len(procs) == 1
    bad = np.array([[np.nan], [0.0]], dtype=np.float32)  # env 0 is stepped in the parent
    with pytest.raises(RuntimeError, match="FloatingPointError"):
        vec.step(bad)
    assert all(not p.is_alive() and p.exitcode is not None for p in procs)
    with pytest.raises(RuntimeError, match="closed"):
        vec.get_attr("x")


def test_in_process_error_propagates() -> None:
    with VecEnv(ENV_FN, 2, num_workers=0, seed=0) as vec:
        vec.reset()
        with pytest.raises(FloatingPointError):
            vec.step(np.array([[np.nan], [0.0]], dtype=np.float32))


def test_close_joins_workers() -> None:
    vec = VecEnv(ENV_FN, 3, num_workers=3, seed=0)
    procs = list(vec._procs)
    assert len(procs) == 2
    assert all(p.is_alive() for p in procs)
    vec.close()
    assert all(not p.is_alive() and p.exitcode == 0 for p in procs)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        VecEnv(ENV_FN, 0)
    with pytest.raises(ValueError, match="num_workers"):
        VecEnv(ENV_FN, 2, num_workers=-1)
    with pytest.raises(ValueError, match="env_fn must be picklable"):
        VecEnv(lambda seed: NoisyWalk(seed), 2, num_workers=2)
    with VecEnv(lambda seed: NoisyWalk(seed), 2, num_workers=1) as vec:  # in-process: no pickling
        assert vec.worker_pids == [] and len(vec.reset()) == 2
    with VecEnv(ENV_FN, 2, num_workers=0) as vec:
        with pytest.raises(RuntimeError, match="reset"):
            vec.step(np.zeros((2, 1), dtype=np.float32))
        vec.reset()
        with pytest.raises(ValueError, match="actions must have shape"):
            vec.step(np.zeros((3, 1), dtype=np.float32))
    assert VecEnv(ENV_FN, 1, num_workers=0).num_workers == 0


class TablePolicy:
    """A ``RolloutPolicy`` acting from a fixed table (T, N, 1); records the action times 2."""

    def __init__(self, table: np.ndarray) -> None:
        self.table = table

    def select(self, envs: slice) -> TablePolicy:
        return TablePolicy(self.table[:, envs])

    def __call__(self, t: int, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        assert obs.shape == (self.table.shape[1], 2)
        return 2.0 * self.table[t], self.table[t]


@pytest.mark.parametrize("num_workers", [0, 2, 3])
def test_rollout_equals_stepping_and_its_record_replays(num_workers: int) -> None:
    actions = _random_actions(3, 40, seed=16)
    with VecEnv(ENV_FN, 3, num_workers=0, seed=4) as ref:
        ref.reset()
        _run(ref, actions[:5])
        expected = _run(ref, actions[5:30])
        state_ref = ref.state_dict()
        after = _run(ref, actions[30:])
    with VecEnv(ENV_FN, 3, num_workers=num_workers, seed=4) as vec:
        vec.reset()
        _run(vec, actions[:5])
        obs_before = vec.obs.copy()
        res = vec.rollout(TablePolicy(actions[5:30]), 25)
        np.testing.assert_array_equal(res.obs[0], obs_before)
        np.testing.assert_array_equal(res.obs[1:], np.stack([e[0] for e in expected[:-1]]))
        np.testing.assert_array_equal(vec.obs, expected[-1][0])
        np.testing.assert_array_equal(res.reward, np.stack([e[1] for e in expected]))
        np.testing.assert_array_equal(res.terminated, np.stack([e[2] for e in expected]))
        np.testing.assert_array_equal(res.truncated, np.stack([e[3] for e in expected]))
        np.testing.assert_array_equal(res.env_actions, actions[5:30])
        np.testing.assert_array_equal(res.actions, 2.0 * actions[5:30])
        ended = res.terminated | res.truncated
        assert res.terminated.any() and res.truncated.any()
        t_end, i_end = np.nonzero(ended)  # row-major: sorted by step, then environment
        np.testing.assert_array_equal(res.final_t, t_end)
        np.testing.assert_array_equal(res.final_env, i_end)
        final = np.stack([e[4] for e in expected])
        np.testing.assert_array_equal(res.final_obs, final[t_end, i_end])
        state = vec.state_dict()
    # The replay record after a rollout is the one stepping writes.
    for a, b in zip(state["envs"], state_ref["envs"], strict=True):
        assert a["episode"] == b["episode"]
        np.testing.assert_array_equal(a["actions"], b["actions"])
    with VecEnv(ENV_FN, 3, num_workers=num_workers, seed=4) as resumed:
        resumed.reset()
        assert not resumed.load_state_dict(state).any()
        _assert_same(after, _run(resumed, actions[30:]))


def test_rollout_policy_error_in_a_worker_raises() -> None:
    table = _random_actions(2, 5)
    table[2, 1, 0] = np.nan  # env 1 is stepped by the spawned worker
    vec = VecEnv(ENV_FN, 2, num_workers=2, seed=0)
    vec.reset()
    procs = list(vec._procs)
    with pytest.raises(RuntimeError, match="FloatingPointError"):
        vec.rollout(TablePolicy(table), 5)
    assert all(not p.is_alive() for p in procs)
    with pytest.raises(RuntimeError, match="closed"):
        vec.rollout(TablePolicy(table), 5)
    with VecEnv(ENV_FN, 2, num_workers=0) as vec0:
        with pytest.raises(RuntimeError, match="reset"):
            vec0.rollout(TablePolicy(table), 5)
        vec0.reset()
        with pytest.raises(ValueError, match="steps"):
            vec0.rollout(TablePolicy(table), 0)
