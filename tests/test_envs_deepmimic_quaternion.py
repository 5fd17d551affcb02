"""Tests for objectives/envs/deepmimic/quaternion.py: (x, y, z, w) products, angles, rotations."""

from __future__ import annotations

import numpy as np
import pybullet

from objectives.envs.deepmimic.quaternion import (
    quat_angle,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    quat_to_rotvec,
)


def _random_quats(n: int, seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_product_matches_pybullet_and_conjugate_inverts() -> None:
    a, b = _random_quats(5, 0), _random_quats(5, 1)
    for qa, qb, qab in zip(a, b, quat_mul(a, b), strict=True):
        expected = pybullet.multiplyTransforms([0, 0, 0], qa, [0, 0, 0], qb)[1]
        assert abs(abs(np.dot(expected, qab)) - 1.0) < 1e-6  # pybullet computes in float32
    np.testing.assert_allclose(np.abs(quat_mul(a, quat_conj(a))[:, 3]), 1.0, atol=1e-12)


def test_axis_angle_round_trips_through_the_rotation_vector_and_the_angle() -> None:
    axis = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    angle = np.array([0.3, 1.2])
    q = quat_from_axis_angle(axis, angle)
    np.testing.assert_allclose(quat_to_rotvec(q), axis * angle[:, None], atol=1e-12)
    identity = np.array([[0.0, 0.0, 0.0, 1.0]] * 2)
    np.testing.assert_allclose(quat_angle(identity, q), angle, atol=1e-12)
