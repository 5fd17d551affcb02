"""Motion clips of pybullet_data and the kinematic states the reward compares.

A clip is a sequence of keyframes of ``pybullet_data/data/motions``; ``MotionClip`` interpolates
them and differentiates them for velocities; a ``KinematicState`` is one pose and its velocities,
flattened in the layout the reward uses (``F_*`` slices).

Notations:
    quaternions are (x, y, z, w) (pybullet's order) unless said otherwise;
    ``S = 8`` spherical joints, ``R = 4`` revolute joints, ``L = 15`` links,
    ``E = 4`` end effectors.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass

import numpy as np
import pybullet_data

from objectives.envs.deepmimic.character import JOINTS, NUM_LINKS, REV, SPH
from objectives.envs.deepmimic.quaternion import quat_conj, quat_mul, quat_to_rotvec

DEFAULT_SKILLS = ("walk", "backflip", "run", "cartwheel")
# Looping clips of pybullet_data that also have DeepMimic arguments (for their fall bodies).
_LOOPING_CLIPS = DEFAULT_SKILLS + (
    "crawl",
    "dance_a",
    "dance_b",
    "jump",
    "roll",
    "spin",
    "spinkick",
)


def known_skills() -> tuple[str, ...]:
    """Names accepted as ``skill``: the looping humanoid3d clips shipped in pybullet_data."""
    return _LOOPING_CLIPS


@dataclass(frozen=True)
class KinematicState:
    """Pose and velocity of the humanoid (the simulated one, or the clip's reference).

    Attributes (world frame unless said otherwise):
        root_pos: (3,) base position. root_rot: (4,) base orientation.
        root_lin_vel: (3,) and root_ang_vel: (3,) base velocities.
        sph_rot: (S, 4) rotations of the spherical joints (parent to child), in ``JOINTS`` order.
        sph_vel: (S, 3) their angular velocities, in the child frame (pybullet's convention).
        rev_angle: (R,) and rev_vel: (R,) angles and velocities of the revolute joints.
    """

    root_pos: np.ndarray
    root_rot: np.ndarray
    root_lin_vel: np.ndarray
    root_ang_vel: np.ndarray
    sph_rot: np.ndarray
    sph_vel: np.ndarray
    rev_angle: np.ndarray
    rev_vel: np.ndarray

    def replace(self, **changes: np.ndarray) -> KinematicState:
        """A copy with some fields replaced (e.g. a perturbed pose)."""
        return dataclasses.replace(self, **changes)

    def flat(self) -> np.ndarray:
        """The state as one vector (STATE_DIM,), in the layout of ``_F_*``."""
        return np.concatenate(
            [
                self.root_rot,
                self.sph_rot.ravel(),
                self.root_pos,
                self.root_lin_vel,
                self.root_ang_vel,
                self.sph_vel.ravel(),
                self.rev_angle,
                self.rev_vel,
            ]
        )

    @classmethod
    def from_flat(cls, v: np.ndarray) -> KinematicState:
        """The state of a vector (at least STATE_DIM,) in the layout of ``_F_*`` (views of it)."""
        return cls(
            root_pos=v[F_ROOT_POS],
            root_rot=v[F_ROT][:4],
            root_lin_vel=v[F_ROOT_LIN],
            root_ang_vel=v[F_ROOT_ANG],
            sph_rot=v[F_ROT][4:].reshape(-1, 4),
            sph_vel=v[F_SPH_VEL].reshape(-1, 3),
            rev_angle=v[F_REV_ANGLE],
            rev_vel=v[F_REV_VEL],
        )


# Flat layout of a state (STATE_DIM,), followed by the end-effector positions (E * 3) in the
# reward's vectors (FLAT_DIM,). Rotations come first (root, then the spherical joints), so that the
# reward takes all their dot products at once.
F_ROT = slice(0, 36)  # root_rot (4) and sph_rot (S * 4)
F_ROOT_POS = slice(36, 39)
F_ROOT_LIN = slice(39, 42)
F_ROOT_ANG = slice(42, 45)
F_SPH_VEL = slice(45, 69)
F_REV_ANGLE = slice(69, 73)
F_REV_VEL = slice(73, 77)
F_ENDS = slice(77, 89)
STATE_DIM = 77
FLAT_DIM = 89


class MotionClip:
    """A DeepMimic motion clip (``humanoid3d_*.txt``) as a function of time.

    The reference at time ``t`` interpolates the key frames (linear for positions and revolute
    angles, slerp for rotations); velocities are the finite differences of the two key frames
    around ``t`` (constant within a key-frame interval); the clip repeats, the root moving by
    the clip's displacement each cycle (as in the port). Quaternions are normalised on loading
    and aligned with the previous key frame's hemisphere.

    Attributes:
        frame_duration: seconds between key frames. num_frames: N. cycle_time: (N - 1) * duration.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        with open(path) as f:
            data = json.load(f)
        frames = np.asarray(data["Frames"], dtype=float)  # (N, 44)
        if frames.ndim != 2 or frames.shape[1] != 44 or len(frames) < 2:
            raise ValueError(f"not a humanoid3d motion clip: path={os.fspath(path)!r}")
        self.frame_duration = float(frames[0, 0])
        self.num_frames = len(frames)
        self.cycle_time = self.frame_duration * (self.num_frames - 1)
        dt = self.frame_duration

        def quats(col: int) -> np.ndarray:  # (N, 4) (x, y, z, w) from (w, x, y, z) columns
            q = frames[:, [col + 1, col + 2, col + 3, col]]
            q = q / np.linalg.norm(q, axis=1, keepdims=True)
            for i in range(1, len(q)):
                if np.dot(q[i], q[i - 1]) < 0.0:
                    q[i] = -q[i]
            return q

        self.root_pos = frames[:, 1:4].copy()  # (N, 3)
        self.root_rot = quats(4)  # (N, 4)
        self.sph_rot = np.stack([quats(JOINTS[i].frame_column) for i in SPH], axis=1)  # (N,S,4)
        self.rev_angle = frames[:, [JOINTS[i].frame_column for i in REV]].copy()  # (N, R)
        self.cycle_offset = self.root_pos[-1] - self.root_pos[0]  # (3,)
        # Finite-difference velocities of each key-frame interval: (N - 1, ...).
        q0, q1 = self.root_rot[:-1], self.root_rot[1:]
        self.root_lin_vel = np.diff(self.root_pos, axis=0) / dt
        self.root_ang_vel = quat_to_rotvec(quat_mul(q1, quat_conj(q0))) / dt  # world frame
        s0, s1 = self.sph_rot[:-1], self.sph_rot[1:]
        self.sph_vel = quat_to_rotvec(quat_mul(quat_conj(s0), s1)) / dt  # child frame
        self.rev_vel = np.diff(self.rev_angle, axis=0) / dt
        # Rotations of each key frame stacked (root first): (N, 1 + S, 4), and the slerp angle
        # of each interval (consecutive key frames are in the same hemisphere): (N - 1, 1 + S).
        self._rot = np.concatenate([self.root_rot[:, None], self.sph_rot], axis=1)
        dot = np.sum(self._rot[:-1] * self._rot[1:], axis=-1)
        self._theta = np.arccos(np.clip(dot, -1.0, 1.0))
        sin_theta = np.sin(self._theta)
        self._small = (sin_theta < 1e-9).astype(float)  # ~equal key frames: linear weights
        self._inv_sin = np.where(self._small > 0, 0.0, 1.0 / np.maximum(sin_theta, 1e-9))

    def phase(self, t: float) -> float:
        """Clip phase in [0, 1) at time ``t`` (seconds)."""
        p = math.fmod(t / self.cycle_time, 1.0)
        return p + 1.0 if p < 0.0 else p

    def state(self, t: float) -> KinematicState:
        """The reference state at time ``t`` (seconds; any real, the clip repeats)."""
        cycle = math.floor(t / self.cycle_time)
        local = t - cycle * self.cycle_time
        i = min(int(local / self.frame_duration), self.num_frames - 2)
        f = min(max((local - i * self.frame_duration) / self.frame_duration, 0.0), 1.0)
        theta, inv_sin, small = self._theta[i], self._inv_sin[i], self._small[i]  # (1 + S,)
        wa = np.sin((1.0 - f) * theta) * inv_sin + (1.0 - f) * small
        wb = np.sin(f * theta) * inv_sin + f * small
        rot = wa[:, None] * self._rot[i] + wb[:, None] * self._rot[i + 1]  # slerp, (1 + S, 4)
        rot /= np.sqrt(np.sum(rot * rot, axis=1, keepdims=True))
        pos = self.root_pos[i] + f * (self.root_pos[i + 1] - self.root_pos[i])
        return KinematicState(
            root_pos=pos + cycle * self.cycle_offset,
            root_rot=rot[0],
            root_lin_vel=self.root_lin_vel[i],
            root_ang_vel=self.root_ang_vel[i],
            sph_rot=rot[1:],
            sph_vel=self.sph_vel[i],
            rev_angle=self.rev_angle[i] + f * (self.rev_angle[i + 1] - self.rev_angle[i]),
            rev_vel=self.rev_vel[i],
        )


def skill_files(skill: str) -> tuple[str, list[int]]:
    """Motion file and fall-contact links of a skill, from pybullet_data's DeepMimic arguments."""
    if skill not in _LOOPING_CLIPS:
        raise ValueError(f"unknown skill={skill!r}; known skills: {', '.join(_LOOPING_CLIPS)}")
    root = pybullet_data.getDataPath()
    motion = os.path.join(root, "data", "motions", f"humanoid3d_{skill}.txt")
    args = os.path.join(root, "args", f"train_humanoid3d_{skill}_args.txt")
    fall = [i for i in range(NUM_LINKS) if i not in (5, 11)]  # all but the feet
    if os.path.exists(args):
        with open(args) as f:
            for line in f:
                parts = line.split()
                if parts and parts[0] == "--fall_contact_bodies":
                    fall = [int(p) for p in parts[1:]]
    return motion, fall
