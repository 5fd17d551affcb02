"""Tests for objectives/envs/deepmimic/motion.py: clip interpolation, cycles and velocities."""

from __future__ import annotations

import numpy as np
import pybullet
import pytest

from objectives.envs.deepmimic.env import DeepMimicEnv
from objectives.envs.deepmimic.motion import DEFAULT_SKILLS, MotionClip
from objectives.envs.deepmimic.quaternion import quat_from_axis_angle, quat_mul


@pytest.mark.parametrize("skill", DEFAULT_SKILLS)
def test_clip_interpolation_matches_pybullet_slerp(skill: str) -> None:
    env = DeepMimicEnv(skill)
    try:
        clip = env.clip
        t = 0.37 * clip.frame_duration + 2 * clip.frame_duration
        ref = clip.state(t)
        f = 0.37
        for k in range(ref.sph_rot.shape[0]):
            expected = pybullet.getQuaternionSlerp(
                clip.sph_rot[2, k].tolist(), clip.sph_rot[3, k].tolist(), f
            )
            assert abs(abs(np.dot(expected, ref.sph_rot[k])) - 1.0) < 1e-6
        np.testing.assert_allclose(
            ref.root_pos, clip.root_pos[2] + f * (clip.root_pos[3] - clip.root_pos[2])
        )
        # the clip repeats, the root advancing by the clip's displacement each cycle
        later = clip.state(t + 2 * clip.cycle_time)
        np.testing.assert_allclose(later.root_pos, ref.root_pos + 2 * clip.cycle_offset)
        np.testing.assert_allclose(later.sph_rot, ref.sph_rot, atol=1e-12)
        assert clip.phase(t + 2 * clip.cycle_time) == pytest.approx(clip.phase(t))
    finally:
        env.close()


def test_clip_velocities_are_finite_differences() -> None:
    from pybullet_data import getDataPath

    clip = MotionClip(f"{getDataPath()}/data/motions/humanoid3d_walk.txt")
    dt = 1e-4
    t = 0.5 * clip.frame_duration + 5 * clip.frame_duration
    a, b = clip.state(t - dt / 2), clip.state(t + dt / 2)
    np.testing.assert_allclose(a.root_lin_vel, (b.root_pos - a.root_pos) / dt, atol=1e-6)
    np.testing.assert_allclose(a.rev_vel, (b.rev_angle - a.rev_angle) / dt, atol=1e-6)
    # Angular velocity of a joint in the child frame: q(t + dt) ~ q(t) * exp(w dt / 2).
    w = a.sph_vel[2]
    step = quat_from_axis_angle(w / np.linalg.norm(w), np.asarray(np.linalg.norm(w) * dt))
    np.testing.assert_allclose(
        np.abs(np.sum(quat_mul(a.sph_rot[2], step) * b.sph_rot[2])), 1.0, atol=1e-9
    )
