"""Tests for objectives/rl/losses.py: GAE/TD(lambda) against their definitions, the mirror loss."""

from __future__ import annotations

import numpy as np
import torch

from objectives.rl.losses import gae_advantages, mirror_symmetry_loss
from objectives.rl.mirror import MirrorSpec


def test_gae_matches_hand_computation() -> None:
    # T = 2, N = 1, no episode end; gamma = 0.9, lam = 0.8.
    # delta_1 = 2 + 0.9 * 3.0 - 1.0 = 3.7;  A_1 = 3.7
    # delta_0 = 1 + 0.9 * 1.0 - 0.5 = 1.4;  A_0 = 1.4 + 0.9 * 0.8 * 3.7 = 4.064
    adv, ret = gae_advantages(
        rewards=np.array([[1.0], [2.0]]),
        values=np.array([[0.5], [1.0]]),
        next_values=np.array([[1.0], [3.0]]),
        terminated=np.zeros((2, 1), bool),
        episode_end=np.zeros((2, 1), bool),
        gamma=0.9,
        lam=0.8,
    )
    np.testing.assert_allclose(adv[:, 0], [4.064, 3.7])
    np.testing.assert_allclose(ret[:, 0], [4.564, 4.7])


def _lambda_returns_by_recursion(
    r: np.ndarray,
    v: np.ndarray,
    v_next: np.ndarray,
    term: np.ndarray,
    end: np.ndarray,
    g: float,
    lam: float,
) -> np.ndarray:
    """TD(lambda) return of one environment, written from its definition (one column)."""
    out = np.zeros_like(r)
    following = 0.0
    for t in reversed(range(len(r))):
        if term[t]:
            out[t] = r[t]
        elif end[t] or t == len(r) - 1:
            out[t] = r[t] + g * v_next[t]  # truncation or rollout end: bootstrap only
        else:
            out[t] = r[t] + g * ((1 - lam) * v_next[t] + lam * following)
        following = out[t]
    return out


def test_gae_with_termination_and_truncation_equals_lambda_returns() -> None:
    rng = np.random.default_rng(0)
    steps, n = 12, 3
    r, v, v_final = rng.normal(size=(3, steps, n))
    term = np.zeros((steps, n), bool)
    trunc = np.zeros((steps, n), bool)
    term[3, 0] = term[8, 1] = True
    trunc[5, 0] = trunc[2, 2] = trunc[9, 2] = True
    # V(s_{t+1}) is the next step's value within an episode, the final observation's value at an
    # episode end or at the end of the rollout.
    v_next = np.vstack([v[1:], v_final[-1:]])
    v_next[term | trunc] = v_final[term | trunc]
    adv, ret = gae_advantages(r, v, v_next, term, term | trunc, gamma=0.95, lam=0.9)
    for i in range(n):
        expected = _lambda_returns_by_recursion(
            r[:, i], v[:, i], v_next[:, i], term[:, i], (term | trunc)[:, i], 0.95, 0.9
        )
        np.testing.assert_allclose(ret[:, i], expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(adv, ret - v)


def test_mirror_loss_function_with_permutation() -> None:
    spec = MirrorSpec(np.array([1, 0]), np.ones(2), np.array([1, 0]), np.ones(2))
    s = torch.tensor([[0.3, -0.7], [1.0, 2.0]])
    symmetric = mirror_symmetry_loss(s, s[:, [1, 0]], spec)  # mu(s) = s commutes with swapping
    assert float(symmetric) == 0.0
    asymmetric = mirror_symmetry_loss(s * torch.tensor([1.0, 2.0]), s[:, [1, 0]] * 2.0, spec)
    assert float(asymmetric) > 0.0
