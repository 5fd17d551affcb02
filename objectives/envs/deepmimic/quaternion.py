"""Quaternion maths, vectorised over leading axes, in pybullet's (x, y, z, w) order."""

from __future__ import annotations

import numpy as np


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b``. Shapes (..., 4)."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by + ay * bw + az * bx - ax * bz,
            aw * bz + az * bw + ax * by - ay * bx,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion). Shape (..., 4)."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def quat_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest rotation angle in [0, pi] between unit quaternions. (..., 4), (..., 4) -> (...)."""
    dot = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.minimum(dot, 1.0))


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (axis times angle in [0, pi]) of unit quaternions, (..., 4) -> (..., 3)."""
    q = np.where(q[..., 3:4] < 0.0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:4])
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-12), 2.0)
    return q[..., :3] * scale


def quat_from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` about ``axis`` (normalised; a zero axis means x, as
    in pybullet). Shapes (..., 3), (...) -> (..., 4)."""
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    unit = np.where(norm > 1e-12, axis / np.maximum(norm, 1e-12), np.array([1.0, 0.0, 0.0]))
    half = 0.5 * angle[..., None]
    return np.concatenate([unit * np.sin(half), np.cos(half)], axis=-1)
