"""Tests for objectives/envs/deepmimic/reward.py: DeepMimic's weights and terms on flat states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from objectives.envs.deepmimic.motion import F_ROOT_POS, FLAT_DIM
from objectives.envs.deepmimic.reward import REWARD_WEIGHTS, reward_flat


def test_reward_weights_are_deepmimics() -> None:
    assert REWARD_WEIGHTS == {"pose": 0.5, "velocity": 0.05, "end_effector": 0.15, "root": 0.2}


def _identity_flat() -> np.ndarray:
    flat = np.zeros(FLAT_DIM)
    flat[3:36:4] = 1.0  # identity rotations (x, y, z, w) for the root and the spherical joints
    return flat


def test_equal_states_score_one_and_a_root_offset_costs_exp_of_the_root_term() -> None:
    ref = _identity_flat()
    terms = reward_flat(ref.copy(), ref)
    assert all(terms[k] == pytest.approx(1.0) for k in (*REWARD_WEIGHTS, "reward"))
    sim = ref.copy()
    sim[F_ROOT_POS.start] += 0.1  # 10 cm off in x: only the root term changes
    moved = reward_flat(sim, ref)
    assert moved["root"] == pytest.approx(math.exp(-5.0 * 0.1**2))
    assert moved["pose"] == moved["velocity"] == moved["end_effector"] == pytest.approx(1.0)
    weight = REWARD_WEIGHTS["root"] / sum(REWARD_WEIGHTS.values())
    assert moved["reward"] == pytest.approx(1.0 - weight * (1.0 - moved["root"]))
