"""DeepMimic humanoid imitation environment and its episode-length curriculum (SPEC 4.2).

The character is the DeepMimic humanoid that pybullet ships
(``pybullet_data/humanoid/humanoid.urdf``, loaded at ``globalScaling=0.25``, y axis up), driven by
stable-PD servos on its 12 actuated joints (8 spherical, 4 revolute), imitating a motion clip of
``pybullet_data/data/motions``. The environment is written on those data files; it does not use
the classes of pybullet's DeepMimic port (``pybullet_envs.deep_mimic``), whose reward it
reproduces (see ``docs/deepmimic.md``).

Physics: 240 Hz, 10 solver iterations, friction 0.9, self-collision; the policy acts at 30 Hz, so
one ``step`` is 8 physics steps (as in the port).

Action, ``a`` in [-1, 1]^36, in pybullet joint order (chest, neck, right hip, right knee, right
ankle, right shoulder, right elbow, left hip, ..., left elbow): for a spherical joint 4 numbers
(angle, axis x, y, z), for a revolute joint 1 (angle). The PD target is ``a * std + mean`` with
DeepMimic's action normalisation of the humanoid3d controller (the port's action offset and scale);
a spherical target is the rotation of that angle about that (normalised) axis.

Observation (197 numbers, DeepMimic's state): the clip phase in [0, 1), the root height, then for
each of the 15 links its centre-of-mass position relative to the root and its orientation
quaternion (w, x, y, z with w >= 0), both in the heading frame (the root's yaw removed), then for
each link its linear and angular velocity in the heading frame.

Reward (DeepMimic, Peng et al. 2018, eq. 6-10, with the constants of its published code and of the
port), each term ``exp(-k * error)`` between the simulated character and the reference pose of the
clip at the same time::

    r = (0.5 r_pose + 0.05 r_vel + 0.15 r_end + 0.2 r_root) / 0.9
    r_pose = exp(-2 * sum_j w_j * angle(q_j, q_ref_j)^2)            (root orientation included)
    r_vel  = exp(-0.1 * sum_j w_j * |qdot_j - qdot_ref_j|^2)        (root angular velocity included)
    r_end  = exp(-40 * mean_e |x_e - x_ref_e|^2)                    (ankles and wrists, world frame)
    r_root = exp(-5 * (|p - p_ref|^2 + 0.1 angle^2 + 0.01 |v - v_ref|^2 + 0.001 |w - w_ref|^2))

with the joint weights ``w_j`` of the DeepMimic humanoid (its ``DiffWeight`` values normalised to
sum 1). The reference pose scores 1. Early termination: a link other than the feet (the clip's
``fall_contact_bodies``) touches the ground. Reference state initialisation: each episode starts in
the reference state at a uniformly random physics step (1/240 s) of the clip's first cycle.

Curriculum (paper section 4.2): the maximum episode length is ``T(z) = 30 + 570 z`` policy steps;
``EpisodeLengthCurriculum`` starts at 30 steps (1 s) and adds 15 steps (0.5 s) per training
iteration while the fail rate is below 20 %, up to ``T(z)``.

Notations:
    quaternions are (x, y, z, w) (pybullet's order) unless said otherwise;
    ``S = 8`` spherical joints, ``R = 4`` revolute joints, ``L = 15`` links,
    ``E = 4`` end effectors.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import logging
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from itertools import chain
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import pybullet
import pybullet_data

__all__ = [
    "DEFAULT_SKILLS",
    "DeepMimicEnv",
    "EpisodeLengthCurriculum",
    "KinematicState",
    "MotionClip",
    "episode_steps",
    "known_skills",
    "make_deepmimic_env",
]

_logger = logging.getLogger(__name__)

POLICY_HZ = 30
SIM_HZ = 240
SUBSTEPS = SIM_HZ // POLICY_HZ
MIN_EPISODE_STEPS = 30  # T(0): 1 s at 30 Hz
MAX_EPISODE_STEPS = 600  # T(1): 20 s at 30 Hz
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


def episode_steps(z: float) -> int:
    """Maximum episode length ``T(z) = 30 + 570 z`` in policy steps (paper section 4.2)."""
    if not 0.0 <= z <= 1.0:
        raise ValueError(f"z must be in [0, 1], got z={z!r}")
    return int(round(MIN_EPISODE_STEPS + (MAX_EPISODE_STEPS - MIN_EPISODE_STEPS) * z))


# --------------------------------------------------------------------------------------------
# The character: joints, PD gains, action normalisation, reward weights.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Joint:
    """One actuated joint of the humanoid (pybullet link index, DeepMimic controller data)."""

    name: str
    link: int
    spherical: bool
    kp: float  # PD gain (DeepMimic humanoid3d_ctrl), kd = kp / 10
    max_force: float  # torque limit per axis
    angle_mean: float  # action normalisation of the angle: target = a * std + mean
    angle_std: float
    frame_column: int  # first column of this joint in a motion frame (w, x, y, z or angle)


# DeepMimic humanoid3d: PD gains and torque limits of humanoid3d_ctrl.txt, and the action offset
# and scale that DeepMimic derives from the joint limits (cCtCtrlUtil), as the pybullet port uses.
_JOINTS = (
    _Joint("chest", 1, True, 1000.0, 200.0, 0.0, 4.8, 8),
    _Joint("neck", 2, True, 100.0, 50.0, 0.0, 4.0, 12),
    _Joint("right_hip", 3, True, 500.0, 200.0, 0.0, 8.28, 16),
    _Joint("right_knee", 4, False, 500.0, 150.0, -1.57, 6.28, 20),
    _Joint("right_ankle", 5, True, 400.0, 90.0, 0.0, 6.28, 21),
    _Joint("right_shoulder", 6, True, 400.0, 100.0, 0.0, 12.56, 25),
    _Joint("right_elbow", 7, False, 300.0, 60.0, 1.57, 6.28, 29),
    _Joint("left_hip", 9, True, 500.0, 200.0, 0.0, 8.28, 30),
    _Joint("left_knee", 10, False, 500.0, 150.0, -1.57, 6.28, 34),
    _Joint("left_ankle", 11, True, 400.0, 90.0, 0.0, 6.28, 35),
    _Joint("left_shoulder", 12, True, 400.0, 100.0, 0.0, 9.28, 39),
    _Joint("left_elbow", 13, False, 300.0, 60.0, 1.57, 6.28, 43),
)
_AXIS_MEAN = np.array([0.0, 0.0, 0.2])  # DeepMimic's bias of the rotation axis (z)
_JOINT_LINKS = [j.link for j in _JOINTS]
_SPH = [i for i, j in enumerate(_JOINTS) if j.spherical]  # S = 8 positions in _JOINTS
_REV = [i for i, j in enumerate(_JOINTS) if not j.spherical]  # R = 4
NUM_LINKS = 15
END_EFFECTORS = (5, 8, 11, 14)  # right ankle, right wrist, left ankle, left wrist
ACTION_DIM = sum(4 if j.spherical else 1 for j in _JOINTS)  # 36
OBS_DIM = 1 + 1 + NUM_LINKS * 7 + NUM_LINKS * 6  # 197

# DeepMimic humanoid3d "DiffWeight" per link (root, chest, neck, right hip, knee, ankle, shoulder,
# elbow, wrist, left ...), normalised to sum 1 (the port's mJointWeights).
_DIFF_WEIGHT = np.array([1.0, 0.5, 0.3, 0.5, 0.3, 0.2, 0.3, 0.2, 0.0, 0.5, 0.3, 0.2, 0.3, 0.2, 0.0])
_LINK_WEIGHT = _DIFF_WEIGHT / _DIFF_WEIGHT.sum()
_ROOT_WEIGHT = float(_LINK_WEIGHT[0])
_SPH_WEIGHT = _LINK_WEIGHT[[_JOINTS[i].link for i in _SPH]]  # (S,)
_REV_WEIGHT = _LINK_WEIGHT[[_JOINTS[i].link for i in _REV]]  # (R,)

# Reward weights and scales (DeepMimic's published code and the port; com term off, as in the port).
REWARD_WEIGHTS = {"pose": 0.5, "velocity": 0.05, "end_effector": 0.15, "root": 0.2}
REWARD_SCALES = {"pose": 2.0, "velocity": 0.1, "end_effector": 40.0, "root": 5.0}
_ROOT_ERR_WEIGHTS = (1.0, 0.1, 0.01, 0.001)  # position, rotation, velocity, angular velocity


def _action_tables() -> tuple[np.ndarray, np.ndarray]:
    """Per action dimension, ``(mean, std)`` so that ``target = a * std + mean``. Shapes (36,)."""
    mean: list[float] = []
    std: list[float] = []
    for j in _JOINTS:
        mean.append(j.angle_mean)
        std.append(j.angle_std)
        if j.spherical:
            mean.extend(_AXIS_MEAN.tolist())
            std.extend([1.0, 1.0, 1.0])
    return np.array(mean), np.array(std)


_ACTION_MEAN, _ACTION_STD = _action_tables()
_ACTION_START = np.cumsum([0] + [4 if j.spherical else 1 for j in _JOINTS])[:-1]  # per joint
_SPH_ACTION = np.concatenate([np.arange(_ACTION_START[i], _ACTION_START[i] + 4) for i in _SPH])
_REV_ACTION = _ACTION_START[_REV]


# --------------------------------------------------------------------------------------------
# Quaternion helpers, vectorised over leading axes, (x, y, z, w).
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# Motion clip and kinematic states.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class KinematicState:
    """Pose and velocity of the humanoid (the simulated one, or the clip's reference).

    Attributes (world frame unless said otherwise):
        root_pos: (3,) base position. root_rot: (4,) base orientation.
        root_lin_vel: (3,) and root_ang_vel: (3,) base velocities.
        sph_rot: (S, 4) rotations of the spherical joints (parent to child), in ``_JOINTS`` order.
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
            root_pos=v[_F_ROOT_POS],
            root_rot=v[_F_ROT][:4],
            root_lin_vel=v[_F_ROOT_LIN],
            root_ang_vel=v[_F_ROOT_ANG],
            sph_rot=v[_F_ROT][4:].reshape(-1, 4),
            sph_vel=v[_F_SPH_VEL].reshape(-1, 3),
            rev_angle=v[_F_REV_ANGLE],
            rev_vel=v[_F_REV_VEL],
        )


# Flat layout of a state (STATE_DIM,), followed by the end-effector positions (E * 3) in the
# reward's vectors (FLAT_DIM,). Rotations come first (root, then the spherical joints), so that the
# reward takes all their dot products at once.
_F_ROT = slice(0, 36)  # root_rot (4) and sph_rot (S * 4)
_F_ROOT_POS = slice(36, 39)
_F_ROOT_LIN = slice(39, 42)
_F_ROOT_ANG = slice(42, 45)
_F_SPH_VEL = slice(45, 69)
_F_REV_ANGLE = slice(69, 73)
_F_REV_VEL = slice(73, 77)
_F_ENDS = slice(77, 89)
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
        self.sph_rot = np.stack([quats(_JOINTS[i].frame_column) for i in _SPH], axis=1)  # (N,S,4)
        self.rev_angle = frames[:, [_JOINTS[i].frame_column for i in _REV]].copy()  # (N, R)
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


def _skill_files(skill: str) -> tuple[str, list[int]]:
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


# --------------------------------------------------------------------------------------------
# pybullet worlds: the simulated character, and a kinematic copy for the reference's kinematics.
# --------------------------------------------------------------------------------------------


class _Client:
    """A pybullet DIRECT connection; ``client.f(...)`` is ``pybullet.f(..., physicsClientId=id)``.

    Like ``pybullet_utils._Client``, but the bound functions are cached on
    first use: the per-call overhead matters at 8 physics steps per policy step.
    """

    def __init__(self) -> None:
        self.id = pybullet.connect(pybullet.DIRECT)

    def __getattr__(self, name: str) -> Any:
        attr = getattr(pybullet, name)
        if callable(attr):
            attr = functools.partial(attr, physicsClientId=self.id)
        setattr(self, name, attr)
        return attr


_URDF = "humanoid/humanoid.urdf"
_URDF_SCALE = 0.25


@contextlib.contextmanager
def _native_stdout_silenced() -> Iterator[None]:
    """Silence C-level stdout (pybullet's URDF importer prints a b3Warning per fixed joint)."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no usable fd 1: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _load_humanoid(client: _Client, flags: int = 0) -> int:
    client.setAdditionalSearchPath(pybullet_data.getDataPath())
    with _native_stdout_silenced():
        body = client.loadURDF(
            _URDF,
            [0, 0.889540259, 0],
            globalScaling=_URDF_SCALE,
            flags=client.URDF_MAINTAIN_LINK_ORDER | flags,
        )
    return int(body)


def _joint_lists(state: KinematicState, with_velocity: bool) -> tuple[list[Any], list[Any]]:
    """Per actuated joint (``_JOINTS`` order), position and velocity lists for pybullet."""
    sph_rot = state.sph_rot.tolist()
    rev_angle = state.rev_angle.tolist()
    positions = [sph_rot[k] if sph else [rev_angle[k]] for sph, k in _JOINT_SLOTS]
    if not with_velocity:
        return positions, []
    sph_vel = state.sph_vel.tolist()
    rev_vel = state.rev_vel.tolist()
    velocities = [sph_vel[k] if sph else [rev_vel[k]] for sph, k in _JOINT_SLOTS]
    return positions, velocities


_JOINT_SLOTS = [
    (j.spherical, (_SPH if j.spherical else _REV).index(i)) for i, j in enumerate(_JOINTS)
]


class _ReferenceBody:
    """A kinematic humanoid in its own pybullet client, never stepped: pybullet's forward
    kinematics of a pose (the same computation as for the simulated character), posed once per
    reference instant. This replaces the port's second body that was re-posed at every physics
    substep inside the simulated world."""

    def __init__(self) -> None:
        self.client = _Client()
        self.body = _load_humanoid(self.client)

    def end_effectors(self, state: KinematicState) -> np.ndarray:
        """World centre-of-mass positions of the ankles and wrists in ``state``, (E, 3)."""
        c = self.client
        c.resetBasePositionAndOrientation(
            self.body, state.root_pos.tolist(), state.root_rot.tolist()
        )
        positions, _ = _joint_lists(state, with_velocity=False)
        c.resetJointStatesMultiDof(self.body, _JOINT_LINKS, positions)
        ls = c.getLinkStates(self.body, END_EFFECTORS, computeForwardKinematics=1)
        return np.array([s[0] for s in ls])

    def close(self) -> None:
        self.client.disconnect()


# --------------------------------------------------------------------------------------------
# The environment.
# --------------------------------------------------------------------------------------------


class DeepMimicEnv(gym.Env[np.ndarray, np.ndarray]):
    """The DeepMimic humanoid imitating a motion clip (see the module docstring).

    Args:
        skill: clip name, one of ``known_skills()`` (walk, backflip, run, cartwheel, ...).
        z: target difficulty in [0, 1]; the default maximum episode length is ``T(z)``.
        render_mode: ``None`` or ``"rgb_array"`` (pybullet's CPU TinyRenderer, camera following
            the character).
        max_episode_steps: initial maximum episode length (default ``T(z)``); the curriculum
            changes it with ``set_curriculum``.
        random_start: reference state initialisation (DeepMimic) at a uniformly random physics
            step (1/240 s) of the clip's first cycle; if False, episodes start at time 0.
            ``reset(options={"start_time": t})`` overrides both.
        render_width, render_height: frame size of ``render()``.

    Attributes:
        time: clip time of the current state (s). steps: policy steps in this episode.
        max_episode_steps: the current episode's length limit. mirror: ``None`` (no mirror).

    Each env holds two pybullet DIRECT clients: the simulation, and a never-stepped kinematic
    humanoid for the reference's forward kinematics.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": POLICY_HZ}

    def __init__(
        self,
        skill: str = "walk",
        z: float = 1.0,
        render_mode: str | None = None,
        *,
        max_episode_steps: int | None = None,
        random_start: bool = True,
        render_width: int = 320,
        render_height: int = 240,
    ) -> None:
        super().__init__()
        motion_file, fall_links = _skill_files(skill)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode=!r}")
        if render_width < 1 or render_height < 1:
            raise ValueError(
                f"render size must be positive, got render_width={render_width!r}, "
                f"render_height={render_height!r}"
            )
        self.skill = skill
        self.z = float(z)
        self.max_steps_limit = episode_steps(z)
        self.render_mode = render_mode
        self.random_start = bool(random_start)
        self.render_width = int(render_width)
        self.render_height = int(render_height)
        self.camera_yaw = 0.0  # degrees about the vertical: 0 looks at the side of a walk along x
        self.mirror = None  # no mirror symmetry for DeepMimic (optional in the contract)
        self.clip = MotionClip(motion_file)
        self.fall_links = frozenset(fall_links)
        self._fall_mask = [link in self.fall_links for link in range(-1, NUM_LINKS)]  # [link + 1]
        self._next_max_episode_steps = self.max_steps_limit
        if max_episode_steps is not None:
            self.set_curriculum(max_episode_steps=max_episode_steps)
        self.max_episode_steps = self._next_max_episode_steps
        self.time = 0.0
        self.steps = 0
        self._tick: int | None = 0  # time in physics steps, None when off the 1/240 s grid
        self._cycle_ticks = max(int(self.clip.cycle_time * SIM_HZ), 1)
        self._reference_cache: dict[int, np.ndarray] = {}

        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
        self._client: _Client | None = None
        self._reference: _ReferenceBody | None = None
        _logger.debug("DeepMimicEnv(skill=%r, z=%r): %s", skill, z, motion_file)
        self._client = _Client()
        self._build_world()
        self._reference = _ReferenceBody()

    # -- world ----------------------------------------------------------------------------

    def _build_world(self) -> None:
        """The port's world: y up, 240 Hz, 10 solver iterations, friction 0.9, self-collision."""
        c = self._sim
        c.setGravity(0.0, -9.8, 0.0)
        c.setTimeStep(1.0 / SIM_HZ)
        c.setPhysicsEngineParameter(numSolverIterations=10, numSubSteps=1)
        c.setAdditionalSearchPath(pybullet_data.getDataPath())
        z_to_y = c.getQuaternionFromEuler([-math.pi / 2, 0.0, 0.0])
        self._plane = c.loadURDF("plane_implicit.urdf", [0, 0, 0], z_to_y, useMaximalCoordinates=1)
        c.changeDynamics(self._plane, -1, lateralFriction=0.9)
        self._body = _load_humanoid(
            c, c.URDF_USE_SELF_COLLISION | c.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS
        )
        for link in range(-1, c.getNumJoints(self._body)):
            c.changeDynamics(self._body, link, lateralFriction=0.9)
        c.changeDynamics(self._body, -1, linearDamping=0, angularDamping=0)
        for j in _JOINTS:  # switch off pybullet's default joint motors
            if j.spherical:
                c.setJointMotorControlMultiDof(
                    self._body,
                    j.link,
                    c.POSITION_CONTROL,
                    targetPosition=[0, 0, 0, 1],
                    targetVelocity=[0, 0, 0],
                    positionGain=0,
                    velocityGain=1,
                    force=[0, 0, 0],
                )
            else:
                c.setJointMotorControl2(self._body, j.link, c.POSITION_CONTROL, force=0)
        self._pd_gains = [j.kp for j in _JOINTS]
        self._pd_damping = [j.kp / 10.0 for j in _JOINTS]
        self._pd_forces = [[j.max_force] * (3 if j.spherical else 1) for j in _JOINTS]
        self._pd_zero_vel = [[0.0, 0.0, 0.0] if j.spherical else [0.0] for j in _JOINTS]
        self._initial_state = c.saveState()

    @property
    def _sim(self) -> _Client:
        if self._client is None:
            raise RuntimeError("the environment is closed")
        return self._client

    # -- reference and state ----------------------------------------------------------------

    def reference_state(self, t: float | None = None) -> KinematicState:
        """The clip's reference state at time ``t`` (default: the current episode time)."""
        return self.clip.state(self.time if t is None else float(t))

    def end_effector_positions(self, state: KinematicState) -> np.ndarray:
        """World centre-of-mass positions of the ankles and wrists in ``state``, (E, 3)."""
        if self._reference is None:
            raise RuntimeError("the environment is closed")
        return self._reference.end_effectors(state)

    def set_state(self, state: KinematicState) -> None:
        """Put the simulated character in ``state`` (pose and velocities)."""
        c = self._sim
        c.resetBasePositionAndOrientation(
            self._body, state.root_pos.tolist(), state.root_rot.tolist()
        )
        c.resetBaseVelocity(self._body, state.root_lin_vel.tolist(), state.root_ang_vel.tolist())
        positions, velocities = _joint_lists(state, with_velocity=True)
        c.resetJointStatesMultiDof(self._body, _JOINT_LINKS, positions, velocities)

    def sim_state(self) -> KinematicState:
        """The simulated character's current state."""
        return KinematicState.from_flat(self._read_sim()[0])

    def _read_sim(self) -> tuple[np.ndarray, np.ndarray]:
        """The simulated character now, from one read of each kind of pybullet state: the flat
        state and end effectors (FLAT_DIM,), and per link the centre-of-mass position (3),
        orientation (4), linear and angular velocity (3 + 3), (L, 13)."""
        c, body = self._sim, self._body
        pos, rot = c.getBasePositionAndOrientation(body)
        lin, ang = c.getBaseVelocity(body)
        js = c.getJointStatesMultiDof(body, _JOINT_LINKS)
        ls = c.getLinkStates(body, _ALL_LINKS, computeLinkVelocity=1, computeForwardKinematics=1)
        values = list(rot)
        for i in _SPH:
            values += js[i][0]
        values += pos
        values += lin
        values += ang
        for i in _SPH:
            values += js[i][1]
        values += [js[i][0][0] for i in _REV]
        values += [js[i][1][0] for i in _REV]
        for e in END_EFFECTORS:
            values += ls[e][0]
        links = chain.from_iterable(s[0] + s[1] + s[6] + s[7] for s in ls)
        return np.array(values), np.fromiter(links, float, 13 * NUM_LINKS).reshape(NUM_LINKS, 13)

    def _reference_flat(self, t: float | None = None) -> np.ndarray:
        """The reference state and end effectors (FLAT_DIM,) at time ``t`` (default: now).

        Times on the physics grid (multiples of 1/240 s, where random starts and policy steps
        fall) are computed once per env and cached: the same numbers, without recomputing the
        interpolation and the forward kinematics of the same instants in every episode."""
        if t is None and self._tick is not None:
            row = self._reference_cache.get(self._tick)
            if row is None:
                if len(self._reference_cache) >= _REFERENCE_CACHE_SIZE:
                    self._reference_cache.clear()
                row = self._compute_reference_flat(self._tick / SIM_HZ)
                self._reference_cache[self._tick] = row
            return row
        return self._compute_reference_flat(self.time if t is None else float(t))

    def _compute_reference_flat(self, t: float) -> np.ndarray:
        ref = self.clip.state(t)
        return np.concatenate([ref.flat(), self.end_effector_positions(ref).ravel()])

    # -- reward, observation, termination -----------------------------------------------

    def reward_terms(self, t: float | None = None) -> dict[str, float]:
        """The four imitation terms in [0, 1] (``pose``, ``velocity``, ``end_effector``,
        ``root``) and their weighted sum ``reward``, of the simulated character's current state
        against the reference at time ``t`` (default: the current episode time)."""
        return _reward_flat(self._read_sim()[0], self._reference_flat(t))

    def observation(self) -> np.ndarray:
        """The observation (197,) of the simulated character's current state."""
        sim, links = self._read_sim()
        return self._observation(sim, links)

    def _observation(self, sim: np.ndarray, links: np.ndarray) -> np.ndarray:
        """DeepMimic's state (197,) from the flat state (FLAT_DIM,) and the link states (L, 13)."""
        root_pos = sim[_F_ROOT_POS]
        x, y, z, w = sim[0:4].tolist()  # root rotation
        # Heading: yaw of the root's x axis; removing it rotates about y by -heading. The map of
        # a link's (position, rotation, velocities) into the heading frame is linear, with
        # coefficients (1, cos, sin) for vectors and (cos, sin) of the half angle for rotations.
        heading = math.atan2(-2.0 * (x * z - y * w), 1.0 - 2.0 * (y * y + z * z))
        coef = [1.0, math.cos(heading), math.sin(heading)]
        coef += [math.cos(0.5 * heading), -math.sin(0.5 * heading)]
        links[:, 0:3] -= root_pos  # positions relative to the root
        out = links @ (np.array(coef) @ _OBS_BASIS).reshape(13, 13)  # rotations as (w, x, y, z)
        out[:, 3:7] *= np.copysign(1.0, out[:, 3:4])  # w >= 0
        obs = np.empty(OBS_DIM, dtype=np.float32)
        obs[0] = self.clip.phase(self.time)
        obs[1] = root_pos[1]
        obs[2 : 2 + 7 * NUM_LINKS] = out[:, 0:7].ravel()
        obs[2 + 7 * NUM_LINKS :] = out[:, 7:13].ravel()
        return obs

    def _fell(self) -> bool:
        """Early termination: a link not allowed to touch the ground (fall_links) touches it."""
        contacts = self._sim.getContactPoints(bodyA=self._body, bodyB=self._plane)
        return any(self._fall_mask[p[3] + 1] for p in contacts)

    def _pd_targets(self, action: np.ndarray) -> list[list[float]]:
        """PD targets per actuated joint (quaternion or angle) from a normalised action (36,)."""
        target = (np.clip(action, -1.0, 1.0) * _ACTION_STD + _ACTION_MEAN).tolist()
        out: list[list[float]] = []
        for k, spherical in _ACTION_LAYOUT:  # plain floats: faster than numpy for 8 rotations
            if spherical:
                angle, x, y, z = target[k : k + 4]
                norm = math.sqrt(x * x + y * y + z * z)
                if norm < 1e-12:  # a zero axis means x, as in pybullet
                    x, y, z, norm = 1.0, 0.0, 0.0, 1.0
                sin_half = math.sin(0.5 * angle) / norm
                out.append([x * sin_half, y * sin_half, z * sin_half, math.cos(0.5 * angle)])
            else:
                out.append([target[k]])
        return out

    @staticmethod
    def pose_action(state: KinematicState) -> np.ndarray:
        """The normalised action (36,) whose PD targets are the joint rotations of ``state``
        (e.g. the reference pose: a PD-tracking baseline). Targets outside the action range
        are clipped to it."""
        rotvec = quat_to_rotvec(state.sph_rot)  # (S, 3)
        angle = np.linalg.norm(rotvec, axis=1)
        axis = np.where(angle[:, None] > 1e-12, rotvec / np.maximum(angle, 1e-12)[:, None], 0.0)
        axis[angle <= 1e-12] = [1.0, 0.0, 0.0]
        target = np.empty(ACTION_DIM)
        # Any positive multiple of the axis gives the same rotation: 0.5 keeps it in range.
        target[_SPH_ACTION] = np.concatenate([angle[:, None], 0.5 * axis], axis=1).ravel()
        target[_REV_ACTION] = state.rev_angle
        return np.clip((target - _ACTION_MEAN) / _ACTION_STD, -1.0, 1.0)

    # -- gymnasium API ----------------------------------------------------------------

    def set_curriculum(self, **params: float) -> None:
        """Curriculum hook: ``set_curriculum(max_episode_steps=n)``, from the next reset."""
        unknown = set(params) - {"max_episode_steps"}
        if unknown:
            raise ValueError(f"unknown curriculum parameters: {sorted(unknown)!r}")
        if "max_episode_steps" in params:
            steps = params["max_episode_steps"]
            if not steps >= 1:
                raise ValueError(f"max_episode_steps must be >= 1, got max_episode_steps={steps!r}")
            self._next_max_episode_steps = int(round(steps))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode in the reference state at a random clip time (or
        ``options["start_time"]``); the curriculum's episode length takes effect here."""
        super().reset(seed=seed)
        options = options or {}
        if "start_time" in options:
            start = float(options["start_time"])
            tick = round(start * SIM_HZ)
            self._tick = tick if abs(start * SIM_HZ - tick) < 1e-9 else None
        elif self.random_start:  # a uniformly random physics step of the first cycle
            self._tick = int(self.np_random.integers(0, self._cycle_ticks))
        else:
            self._tick = 0
        self.time = start if self._tick is None else self._tick / SIM_HZ
        self.max_episode_steps = self._next_max_episode_steps
        self.steps = 0
        # The saved initial world (contact cache included): an episode does not depend on the
        # previous one.
        self._sim.restoreState(self._initial_state)
        self.set_state(KinematicState.from_flat(self._reference_flat()))
        sim, links = self._read_sim()
        return self._observation(sim, links), {"time": self.time}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One policy step (1/30 s): stable PD towards the action's targets for 8 physics steps,
        then the imitation reward of the new state against the reference at the new time."""
        c = self._sim
        targets = self._pd_targets(np.asarray(action, dtype=float).reshape(ACTION_DIM))
        set_pd, step_simulation = c.setJointMotorControlMultiDofArray, c.stepSimulation
        for _ in range(SUBSTEPS):
            # pybullet's stable PD acts for one physics step only: command it before each one
            # (as the port does; commanding it once per policy step changes the dynamics).
            set_pd(
                self._body,
                _JOINT_LINKS,
                pybullet.STABLE_PD_CONTROL,
                targetPositions=targets,
                targetVelocities=self._pd_zero_vel,
                forces=self._pd_forces,
                positionGains=self._pd_gains,
                velocityGains=self._pd_damping,
            )
            step_simulation()
        self.steps += 1
        if self._tick is None:
            self.time += 1.0 / POLICY_HZ
        else:
            self._tick += SUBSTEPS
            self.time = self._tick / SIM_HZ

        sim, links = self._read_sim()
        terms = _reward_flat(sim, self._reference_flat())
        terminated = self._fell()
        truncated = not terminated and self.steps >= self.max_episode_steps
        info: dict[str, Any] = {"fail": terminated, "time": self.time, "reward_terms": terms}
        return self._observation(sim, links), terms["reward"], terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """An (H, W, 3) uint8 frame from a camera following the character (rgb_array mode)."""
        if self.render_mode != "rgb_array":
            return None
        c = self._sim
        pos, _ = c.getBasePositionAndOrientation(self._body)
        view = c.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=[pos[0], 0.7, pos[2]],
            distance=2.5,
            yaw=self.camera_yaw,
            pitch=-10.0,
            roll=0.0,
            upAxisIndex=1,
        )
        proj = c.computeProjectionMatrixFOV(
            fov=60.0, aspect=self.render_width / self.render_height, nearVal=0.1, farVal=100.0
        )
        _, _, px, _, _ = c.getCameraImage(
            self.render_width,
            self.render_height,
            viewMatrix=view,
            projectionMatrix=proj,
            renderer=c.ER_TINY_RENDERER,
        )
        rgba = np.asarray(px, dtype=np.uint8).reshape(self.render_height, self.render_width, 4)
        return rgba[:, :, :3].copy()

    def close(self) -> None:
        if self._reference is not None:
            self._reference.close()
            self._reference = None
        if self._client is not None:
            self._client.disconnect()
            self._client = None
        super().close()


_ALL_LINKS = list(range(NUM_LINKS))
_END_EFFECTOR_ROWS = list(END_EFFECTORS)
_ACTION_LAYOUT = [(int(k), j.spherical) for k, j in zip(_ACTION_START, _JOINTS, strict=True)]
_REFERENCE_CACHE_SIZE = 20_000  # ticks (about 14 MB); a 20 s episode uses at most 5,000


def _observation_basis() -> np.ndarray:
    """``M = sum_k coef_k B_k`` maps a link row (position, rotation (x, y, z, w), linear and
    angular velocity), (13,), to the heading frame by ``row @ M``, with the rotation as
    (w, x, y, z); ``coef = (1, cos h, sin h, cos(h/2), -sin(h/2))``. Shape (5, 13, 13)."""
    basis = np.zeros((5, 13, 13))
    for o in (0, 7, 10):  # vectors: x' = c x - s z, y' = y, z' = s x + c z
        basis[0, o + 1, o + 1] = 1.0
        basis[1, o, o] = basis[1, o + 2, o + 2] = 1.0
        basis[2, o + 2, o] = -1.0
        basis[2, o, o + 2] = 1.0
    qx, qy, qz, qw = 3, 4, 5, 6  # inputs; outputs (w, x, y, z) at 3, 4, 5, 6
    # q_heading * q with q_heading = (0, hy, 0, hw):
    # w' = hw w - hy y, x' = hw x + hy z, y' = hw y + hy w, z' = hw z - hy x
    for src, dst in ((qw, 3), (qx, 4), (qy, 5), (qz, 6)):
        basis[3, src, dst] = 1.0
    basis[4, qy, 3] = -1.0
    basis[4, qz, 4] = 1.0
    basis[4, qw, 5] = 1.0
    basis[4, qx, 6] = -1.0
    return basis


_OBS_BASIS = _observation_basis().reshape(5, 13 * 13)


_TERMS = ("pose", "velocity", "end_effector", "root")
_TERM_SCALES = np.array([REWARD_SCALES[k] for k in _TERMS])
_TERM_WEIGHTS = np.array([REWARD_WEIGHTS[k] for k in _TERMS]) / sum(REWARD_WEIGHTS.values())


def _reward_matrices() -> tuple[np.ndarray, np.ndarray]:
    """The reward's errors as linear maps: ``errors = W_d2 @ d**2 + W_ang @ angle**2``, with ``d``
    the difference of the flat vectors (FLAT_DIM,) and ``angle`` the rotation angles of the root
    and the spherical joints (1 + S,). Rows: pose, velocity, end effector, root (module
    docstring). Shapes (4, FLAT_DIM), (4, 1 + S)."""
    w_d2 = np.zeros((4, FLAT_DIM))
    w_ang = np.zeros((4, 1 + len(_SPH)))
    w_ang[0] = np.concatenate([[_ROOT_WEIGHT], _SPH_WEIGHT])  # pose: rotations
    w_d2[0, _F_REV_ANGLE] = _REV_WEIGHT  # pose: revolute angles
    w_d2[1, _F_ROOT_ANG] = _ROOT_WEIGHT  # velocity
    w_d2[1, _F_SPH_VEL] = np.repeat(_SPH_WEIGHT, 3)
    w_d2[1, _F_REV_VEL] = _REV_WEIGHT
    w_d2[2, _F_ENDS] = 1.0 / len(END_EFFECTORS)  # end effectors: mean squared distance
    w_pos, w_rot, w_vel, w_ang_vel = _ROOT_ERR_WEIGHTS  # root
    w_d2[3, _F_ROOT_POS] = w_pos
    w_ang[3, 0] = w_rot
    w_d2[3, _F_ROOT_LIN] = w_vel
    w_d2[3, _F_ROOT_ANG] = w_ang_vel
    return w_d2, w_ang


_W_D2, _W_ANG = _reward_matrices()


def _reward_flat(sim: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """DeepMimic's imitation reward (module docstring; Peng et al. 2018, eq. 6-10) of the flat
    simulated and reference vectors (FLAT_DIM,): the terms and their weighted sum ``reward``."""
    d = sim - ref
    dots = np.abs((sim[_F_ROT] * ref[_F_ROT]).reshape(-1, 4).sum(axis=1))
    angle_sq = (2.0 * np.arccos(np.minimum(dots, 1.0))) ** 2  # shortest angles, (1 + S,)
    terms = np.exp(-_TERM_SCALES * (_W_D2 @ (d * d) + _W_ANG @ angle_sq))
    out = dict(zip(_TERMS, terms.tolist(), strict=True))
    out["reward"] = float(_TERM_WEIGHTS @ terms)
    return out


def _imitation_reward(
    sim: KinematicState, sim_ends: np.ndarray, ref: KinematicState, ref_ends: np.ndarray
) -> dict[str, float]:
    """DeepMimic's imitation reward of a simulated state against a reference state, given their
    end-effector positions (E, 3): ``{"pose", "velocity", "end_effector", "root", "reward"}``,
    all in [0, 1]."""
    return _reward_flat(
        np.concatenate([sim.flat(), np.ravel(sim_ends)]),
        np.concatenate([ref.flat(), np.ravel(ref_ends)]),
    )


def make_deepmimic_env(seed: int, skill: str = "walk", z: float = 1.0) -> DeepMimicEnv:
    """Picklable env factory for worker processes: ``functools.partial(make_deepmimic_env,
    skill="walk", z=z)`` is an ``env_fn(seed)``. The env's RNG is seeded by its first reset
    (``reset(seed=seed)``), and also here, through ``action_space.seed``."""
    env = DeepMimicEnv(skill=skill, z=z)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env


# --------------------------------------------------------------------------------------------
# Curriculum.
# --------------------------------------------------------------------------------------------


class _IterationStatsLike(Protocol):
    """The fields of ``objectives.rl.trainer.IterationStats`` that the curriculum reads."""

    @property
    def fail_rate(self) -> float: ...

    @property
    def episodes(self) -> int: ...


class EpisodeLengthCurriculum:
    """Adaptive episode-length schedule of the paper (section 4.2, after DeepMimic).

    The maximum episode length starts at ``start_steps`` (1 s) and grows by ``increment_steps``
    (0.5 s) after every training iteration whose fail rate (fraction of ended episodes that fell)
    is below ``max_fail_rate``, up to ``T(z) = 30 + 570 z``. An iteration in which no episode
    ended gives no fail rate and holds the length.
    """

    def __init__(
        self,
        z: float,
        *,
        start_steps: int = MIN_EPISODE_STEPS,
        increment_steps: int = 15,
        max_fail_rate: float = 0.2,
    ) -> None:
        if start_steps < 1:
            raise ValueError(f"start_steps must be >= 1, got start_steps={start_steps!r}")
        if increment_steps < 0:
            raise ValueError(
                f"increment_steps must be >= 0, got increment_steps={increment_steps!r}"
            )
        if not 0.0 <= max_fail_rate <= 1.0:
            raise ValueError(
                f"max_fail_rate must be in [0, 1], got max_fail_rate={max_fail_rate!r}"
            )
        self.z = float(z)
        self.max_steps = episode_steps(z)
        self.increment_steps = int(increment_steps)
        self.max_fail_rate = float(max_fail_rate)
        self.steps = min(int(start_steps), self.max_steps)

    def env_params(self) -> dict[str, float]:
        return {"max_episode_steps": float(self.steps)}

    def update(self, stats: _IterationStatsLike) -> None:
        if stats.episodes > 0 and stats.fail_rate < self.max_fail_rate:
            self.steps = min(self.steps + self.increment_steps, self.max_steps)

    def state_dict(self) -> dict[str, Any]:
        return {"z": self.z, "steps": self.steps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if float(state["z"]) != self.z:
            raise ValueError(f"state is for z={state['z']!r}, this curriculum has z={self.z!r}")
        self.steps = int(state["steps"])
