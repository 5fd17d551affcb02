"""Tests for objectives/rl/mirror.py: the mirror spec validates its permutations and mirrors."""

from __future__ import annotations

import numpy as np
import pytest

from objectives.rl.mirror import MirrorSpec


def test_mirror_spec_validates_and_mirrors() -> None:
    spec = MirrorSpec(
        obs_perm=np.array([1, 0, 2]),
        obs_sign=np.array([1.0, 1.0, -1.0]),
        act_perm=np.array([1, 0]),
        act_sign=np.ones(2),
    )
    np.testing.assert_array_equal(spec.mirror_obs(np.array([[1.0, 2.0, 3.0]])), [[2.0, 1.0, -3.0]])
    np.testing.assert_array_equal(spec.mirror_act(np.array([4.0, 5.0])), [5.0, 4.0])
    with pytest.raises(ValueError, match="obs_perm"):
        MirrorSpec(np.array([0, 0]), np.ones(2), np.array([0]), np.ones(1))
    with pytest.raises(ValueError, match="act_sign"):
        MirrorSpec(np.array([0]), np.ones(1), np.array([0]), np.ones(2))
