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
``fall_contact_bodies``) touches the ground. Reference state initialisation: each episode starts at
a uniformly random time of the clip, in the reference state.

Curriculum (paper section 4.2): the maximum episode length is ``T(z) = 30 + 570 z`` policy steps;
``EpisodeLengthCurriculum`` starts at 30 steps (1 s) and adds 15 steps (0.5 s) per training
iteration while the fail rate is below 20 %, up to ``T(z)``.

Notations:
    quaternions are (x, y, z, w) (pybullet's order) unless said otherwise;
    ``S = 8`` spherical joints, ``R = 4`` revolute joints, ``L = 15`` links,
    ``E = 4`` end effectors.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import math
import os
from dataclasses import dataclass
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


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions. (..., 4) -> (..., 3, 3)."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - z * w),
            2 * (x * z + y * w),
            2 * (x * y + z * w),
            1 - 2 * (x * x + z * z),
            2 * (y * z - x * w),
            2 * (x * z - y * w),
            2 * (y * z + x * w),
            1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    ).reshape(q.shape[:-1] + (3, 3))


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


def _load_humanoid(client: _Client, flags: int = 0) -> int:
    client.setAdditionalSearchPath(pybullet_data.getDataPath())
    return int(
        client.loadURDF(
            _URDF,
            [0, 0.889540259, 0],
            globalScaling=_URDF_SCALE,
            flags=client.URDF_MAINTAIN_LINK_ORDER | flags,
        )
    )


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
    kinematics of a pose (the same computation as for the simulated character), set once per
    policy step. This replaces the port's second body that was re-posed at every physics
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
        random_start: reference state initialisation at a uniformly random clip time (DeepMimic);
            if False, episodes start at time 0. ``reset(options={"start_time": t})`` overrides.
        render_width, render_height: frame size of ``render()``.

    Attributes:
        time: clip time of the current state (s). steps: policy steps in this episode.
        max_episode_steps: the current episode's length limit. mirror: ``None`` (no mirror).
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

        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
        self._client: _Client | None = None
        self._reference: _ReferenceBody | None = None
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
        c = self._sim
        pos, rot = c.getBasePositionAndOrientation(self._body)
        lin, ang = c.getBaseVelocity(self._body)
        js = c.getJointStatesMultiDof(self._body, _JOINT_LINKS)
        return KinematicState(
            root_pos=np.array(pos),
            root_rot=np.array(rot),
            root_lin_vel=np.array(lin),
            root_ang_vel=np.array(ang),
            sph_rot=np.array([js[i][0] for i in _SPH]),
            sph_vel=np.array([js[i][1] for i in _SPH]),
            rev_angle=np.array([js[i][0][0] for i in _REV]),
            rev_vel=np.array([js[i][1][0] for i in _REV]),
        )

    def _link_states(self) -> np.ndarray:
        """Per link of the simulated character: centre-of-mass position (3), orientation (4),
        linear velocity (3), angular velocity (3): (L, 13)."""
        ls = self._sim.getLinkStates(
            self._body, _ALL_LINKS, computeLinkVelocity=1, computeForwardKinematics=1
        )
        return np.array([s[0] + s[1] + s[6] + s[7] for s in ls])

    # -- reward, observation, termination -----------------------------------------------

    def reward_terms(self, t: float | None = None) -> dict[str, float]:
        """The four imitation terms in [0, 1] (``pose``, ``velocity``, ``end_effector``,
        ``root``) and their weighted sum ``reward``, of the simulated character's current state
        against the reference at time ``t`` (default: the current episode time)."""
        ref = self.reference_state(t)
        sim_ends = self._link_states()[_END_EFFECTOR_ROWS, 0:3]
        return _imitation_reward(self.sim_state(), sim_ends, ref, self.end_effector_positions(ref))

    def observation(self) -> np.ndarray:
        """The observation (197,) of the simulated character's current state."""
        return self._observation(self._link_states())

    def _observation(self, links: np.ndarray) -> np.ndarray:
        """DeepMimic's state (197,) from the base pose and the link states (L, 13)."""
        pos, rot = self._sim.getBasePositionAndOrientation(self._body)
        x, y, z, w = rot
        # Heading: yaw of the root's x axis; removing it rotates about y by -heading.
        heading = math.atan2(-2.0 * (x * z - y * w), 1.0 - 2.0 * (y * y + z * z))
        ch, sh = math.cos(heading), math.sin(heading)
        r_heading = np.array([[ch, 0.0, -sh], [0.0, 1.0, 0.0], [sh, 0.0, ch]])
        vectors = links[:, [0, 1, 2, 7, 8, 9, 10, 11, 12]].reshape(NUM_LINKS * 3, 3)
        vectors[0::3] -= pos  # link positions relative to the root
        vectors = (vectors @ r_heading.T).reshape(NUM_LINKS, 9)
        # q_heading * q_link with q_heading = (0, sin(-heading / 2), 0, cos(-heading / 2)),
        # written in (w, x, y, z) with w >= 0.
        hw, hy = math.cos(0.5 * heading), -math.sin(0.5 * heading)
        qx, qy, qz, qw = links[:, 3], links[:, 4], links[:, 5], links[:, 6]
        rot_wxyz = np.stack(
            [hw * qw - hy * qy, hw * qx + hy * qz, hw * qy + hy * qw, hw * qz - hy * qx], axis=1
        )
        rot_wxyz *= np.where(rot_wxyz[:, :1] < 0.0, -1.0, 1.0)
        obs = np.empty(OBS_DIM, dtype=np.float32)
        obs[0] = self.clip.phase(self.time)
        obs[1] = pos[1]
        pose = obs[2 : 2 + 7 * NUM_LINKS].reshape(NUM_LINKS, 7)
        pose[:, 0:3] = vectors[:, 0:3]
        pose[:, 3:7] = rot_wxyz
        obs[2 + 7 * NUM_LINKS :] = vectors[:, 3:9].ravel()
        return obs

    def _fell(self) -> bool:
        """Early termination: a link not allowed to touch the ground (fall_links) touches it."""
        contacts = self._sim.getContactPoints(bodyA=self._body, bodyB=self._plane)
        return any(self._fall_mask[p[3] + 1] for p in contacts)

    def _pd_targets(self, action: np.ndarray) -> list[list[float]]:
        """PD targets per actuated joint from a normalised action (36,)."""
        target = np.clip(action, -1.0, 1.0) * _ACTION_STD + _ACTION_MEAN
        sph = target[_SPH_ACTION].reshape(len(_SPH), 4)  # (angle, axis) per spherical joint
        quats = quat_from_axis_angle(sph[:, 1:4], sph[:, 0]).tolist()
        rev = target[_REV_ACTION].tolist()
        return [quats[k] if s else [rev[k]] for s, k in _JOINT_SLOTS]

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
        elif self.random_start:
            start = float(self.np_random.uniform(0.0, self.clip.cycle_time))
        else:
            start = 0.0
        self.max_episode_steps = self._next_max_episode_steps
        self.time = start
        self.steps = 0
        # The saved initial world (contact cache included): an episode does not depend on the
        # previous one.
        self._sim.restoreState(self._initial_state)
        self.set_state(self.clip.state(start))
        return self._observation(self._link_states()), {"time": self.time}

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
        self.time += 1.0 / POLICY_HZ

        links = self._link_states()
        ref = self.clip.state(self.time)
        terms = _imitation_reward(
            self.sim_state(), links[_END_EFFECTOR_ROWS, 0:3], ref, self.end_effector_positions(ref)
        )
        terminated = self._fell()
        truncated = not terminated and self.steps >= self.max_episode_steps
        info: dict[str, Any] = {"fail": terminated, "time": self.time, "reward_terms": terms}
        return self._observation(links), terms["reward"], terminated, truncated, info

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


def _imitation_reward(
    sim: KinematicState, sim_ends: np.ndarray, ref: KinematicState, ref_ends: np.ndarray
) -> dict[str, float]:
    """DeepMimic's imitation reward (module docstring; Peng et al. 2018, eq. 6-10).

    Args:
        sim, ref: simulated and reference states.
        sim_ends, ref_ends: (E, 3) their end-effector positions.
    Returns:
        ``{"pose", "velocity", "end_effector", "root", "reward"}``: terms and weighted sum,
        all in [0, 1].
    """
    # Squared errors, vectorised over joints (einsum "ij,ij->i": row-wise dot products).
    root_dot = abs(float(sim.root_rot @ ref.root_rot))
    root_angle_sq = (2.0 * math.acos(min(root_dot, 1.0))) ** 2
    sph_dot = np.abs(np.einsum("ij,ij->i", sim.sph_rot, ref.sph_rot))
    sph_angle_sq = (2.0 * np.arccos(np.minimum(sph_dot, 1.0))) ** 2  # (S,)
    d_rev = sim.rev_angle - ref.rev_angle
    d_ang = sim.root_ang_vel - ref.root_ang_vel
    root_ang_vel_sq = float(d_ang @ d_ang)
    d_sph_vel = sim.sph_vel - ref.sph_vel
    d_rev_vel = sim.rev_vel - ref.rev_vel
    d_ends = sim_ends - ref_ends
    d_pos = sim.root_pos - ref.root_pos
    d_lin = sim.root_lin_vel - ref.root_lin_vel

    pose_err = (
        _ROOT_WEIGHT * root_angle_sq
        + float(_SPH_WEIGHT @ sph_angle_sq)
        + float(_REV_WEIGHT @ (d_rev * d_rev))
    )
    vel_err = (
        _ROOT_WEIGHT * root_ang_vel_sq
        + float(_SPH_WEIGHT @ np.einsum("ij,ij->i", d_sph_vel, d_sph_vel))
        + float(_REV_WEIGHT @ (d_rev_vel * d_rev_vel))
    )
    end_err = float(np.einsum("ij,ij->", d_ends, d_ends)) / len(d_ends)
    wp, wr, wv, ww = _ROOT_ERR_WEIGHTS
    root_err = (
        wp * float(d_pos @ d_pos)
        + wr * root_angle_sq
        + wv * float(d_lin @ d_lin)
        + ww * root_ang_vel_sq
    )
    terms = {
        "pose": math.exp(-REWARD_SCALES["pose"] * pose_err),
        "velocity": math.exp(-REWARD_SCALES["velocity"] * vel_err),
        "end_effector": math.exp(-REWARD_SCALES["end_effector"] * end_err),
        "root": math.exp(-REWARD_SCALES["root"] * root_err),
    }
    total = sum(REWARD_WEIGHTS.values())
    terms["reward"] = sum(REWARD_WEIGHTS[k] * terms[k] for k in REWARD_WEIGHTS) / total
    return terms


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
    """The fields of ``objectives.ppo.IterationStats`` that the curriculum reads."""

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
