"""Tests for objectives/rl/rollout.py: the numpy rollout policy against the torch actor."""

from __future__ import annotations

import numpy as np
import torch

from objectives.rl.networks import Actor, ObsNormalizer, linear_layers
from objectives.rl.rollout import GaussianMlpPolicy, normalize_obs, to_env_action


def _policy(actor: Actor, norm: ObsNormalizer, noise: np.ndarray, high: float) -> GaussianMlpPolicy:
    layers = linear_layers(actor.mean_net)
    act_dim = noise.shape[-1]
    return GaussianMlpPolicy(
        weights_t=tuple(np.ascontiguousarray(w.numpy().T) for w, _b in layers),
        biases=tuple(b.numpy().copy() for _w, b in layers),
        obs_mean32=norm.mean32,
        obs_inv_std32=norm.inv_std32,
        obs_clip=norm.clip,
        std=np.exp(actor.log_std.detach().numpy()),
        noise=noise,
        act_low=np.full(act_dim, -high),
        act_high=np.full(act_dim, high),
        rescale=high != 1.0,
    )


def _setup(high: float = 1.0) -> tuple[Actor, ObsNormalizer, GaussianMlpPolicy, np.ndarray]:
    torch.manual_seed(0)
    actor = Actor(6, 3, (32, 16), init_log_std=-0.5)
    with torch.no_grad():
        for m in actor.mean_net:
            if isinstance(m, torch.nn.Linear):
                m.bias.normal_()
    rng = np.random.default_rng(0)
    norm = ObsNormalizer(6, clip=3.0)
    norm.update(rng.normal(1.0, 2.0, size=(100, 6)))
    noise = rng.standard_normal((4, 7, 3)).astype(np.float32)
    obs = rng.normal(1.0, 4.0, size=(7, 6)).astype(np.float32)
    return actor, norm, _policy(actor, norm, noise, high), obs


def test_policy_mean_matches_the_torch_actor() -> None:
    actor, norm, policy, obs = _setup()
    with torch.no_grad():
        expected = actor(torch.from_numpy(norm.normalize(obs))).numpy()
    np.testing.assert_allclose(policy.mean(obs), expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(
        normalize_obs(obs, norm.mean32, norm.inv_std32, norm.clip), norm.normalize(obs)
    )
    assert np.abs(norm.normalize(obs)).max() == 3.0  # the clip is applied


def test_each_environment_gets_the_same_action_in_any_grouping() -> None:
    _actor, _norm, policy, obs = _setup()
    action, env_action = policy(2, obs)
    np.testing.assert_array_equal(action, policy.mean(obs) + policy.std * policy.noise[2])
    for sl in (slice(0, 1), slice(1, 4), slice(4, 7), slice(3, 5)):
        part_action, part_env = policy.select(sl)(2, obs[sl])
        np.testing.assert_array_equal(part_action, action[sl])  # bit for bit
        np.testing.assert_array_equal(part_env, env_action[sl])


def test_env_actions_are_clipped_and_rescaled() -> None:
    _actor, _norm, policy, obs = _setup(high=2.0)
    action, env_action = policy(0, obs)
    np.testing.assert_allclose(env_action, 2.0 * np.clip(action, -1.0, 1.0), rtol=1e-6)
    assert env_action.dtype == np.float32
    big = np.array([[5.0, -5.0, 0.5]])
    np.testing.assert_array_equal(
        to_env_action(big, np.zeros(3), np.full(3, 4.0), True), [[4.0, 0.0, 3.0]]
    )
    np.testing.assert_array_equal(
        to_env_action(big, -np.ones(3), np.ones(3), False), [[1, -1, 0.5]]
    )
