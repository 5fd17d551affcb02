"""Tests for objectives/rl/networks.py: the observation normaliser and the networks' shapes."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from objectives.rl.networks import Actor, Critic, ObsNormalizer, linear_layers, mlp_apply


def test_normaliser_is_the_identity_first_then_tracks_mean_and_variance() -> None:
    norm = ObsNormalizer(3, clip=100.0)
    obs = np.random.default_rng(0).normal(2.0, 3.0, size=(500, 3))
    np.testing.assert_allclose(norm.normalize(obs[:4]), obs[:4].astype(np.float32), rtol=1e-6)
    for batch in np.array_split(obs, 7):  # the parallel update equals one pass over all
        norm.update(batch)
    np.testing.assert_allclose(norm.mean, obs.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(norm.var, obs.var(axis=0), rtol=1e-12)
    z = norm.normalize(obs)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-5)
    np.testing.assert_allclose(z.std(axis=0), 1.0, rtol=1e-4)


def test_normaliser_clips_and_round_trips_its_state() -> None:
    norm = ObsNormalizer(2, clip=1.5)
    norm.update(np.array([[0.0, 0.0], [2.0, 2.0]]))
    assert np.abs(norm.normalize(np.array([[100.0, -100.0]]))).max() == 1.5
    other = ObsNormalizer(2)
    other.load_state_dict(norm.state_dict())
    assert other.count == norm.count and np.array_equal(other.mean, norm.mean)
    with pytest.raises(ValueError, match="obs size"):
        ObsNormalizer(3).load_state_dict(norm.state_dict())


def test_networks_have_the_promised_shapes_and_the_fast_forward_is_exact() -> None:
    torch.manual_seed(0)
    actor, critic = Actor(4, 2, (8, 8), init_log_std=-1.0), Critic(4, (8,))
    obs = torch.randn(5, 4)
    assert actor(obs).shape == (5, 2) and critic(obs).shape == (5,)
    assert torch.equal(actor.log_std.detach(), torch.full((2,), -1.0))
    with torch.no_grad():
        assert torch.equal(mlp_apply(linear_layers(actor.mean_net), obs), actor(obs))
