"""Morphology environment: a 15-joint PyBullet humanoid built from 12 morphology numbers.

The character of the paper's morphology experiment (paper section 4.1, SPEC 4.1): a humanoid
with 15 torque-controlled revolute joints whose link lengths and radii are scaled by the
12-dimensional morphology vector ``x`` (paper Table "Morphology hyperparameters"), trained to
walk forward with the ALLSTEPS locomotion reward (Xie et al. 2020) under a stable-PD
"hand-of-God" balancing assistance on the root whose gain is the curriculum (Yu et al. 2018):
``kp(z) = 200 - 200 z``, ``kd = kp``. See ``docs/morphology.md`` for the design choices. The
character (geometry, MJCF, joints, observation layout, mirror) is built in
:mod:`objectives.envs.morphology.geometry`, the assistance in
:mod:`objectives.envs.morphology.assistance`.

Reward (per policy step, ALLSTEPS without its task and speed-penalty terms, times REWARD_SCALE)::

    r = REWARD_SCALE * (progress + tall_bonus - energy - posture - joints_at_limit)
    progress        = (x_root(t) - x_root(t-1)) / dt           (forward speed, m/s)
    tall_bonus      = 2 if the root is tall enough else -1 (and the episode terminates)
    energy          = 4.5 * mean_i |a_i * 0.1 qdot_i| + 0.225 * mean_i a_i^2
    posture         = |pitch| if pitch not in (-0.2, 0.4)  +  |roll| if roll not in (-0.4, 0.4)
    joints_at_limit = 0.1 * #{i : |normalised angle_i| > 0.99}

"Tall enough": pelvis height above the lower ankle >= 0.7 of its standing value. The progress
term is ALLSTEPS's potential-based progress toward a target infinitely far along +x; the removed
terms are the stepping-stone target/step bonuses and the speed penalty max(|v| - 1.6, 0).

Assistance (paper 4.1.2; SPEC 4.1): stable PD (Tan et al. 2011) on three pelvis coordinates,
``q = (tilt_x, tilt_y, y)`` (rotation vector from world up to the pelvis's up axis, and lateral
position; targets 0) with ``qdot = (omega_x, omega_y, v_y)`` (world frame), applied as a world
torque and force on the pelvis at every 240 Hz physics step; qddot is estimated implicitly with
the pelvis's operational-space inertia from PyBullet's mass matrix (see :func:`stable_pd`).

Objective (paper eq. for f(x, z), section 4.1.2): ``f = sum_t r_t / T`` over one episode of
``T = 500`` policy steps (60 Hz: 4 physics substeps at 240 Hz, 8.33 s) at ``kp(z)``; see
:func:`evaluate`.
"""

from __future__ import annotations

import logging
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as pb
import pybullet_data

from objectives.envs.morphology.assistance import check_z, kp_of_z
from objectives.envs.morphology.geometry import (
    DEFAULT_MORPHOLOGY,
    DENSITY,
    JOINT_GEARS,
    JOINT_HIGH,
    JOINT_LOW,
    JOINT_NAMES,
    MIRROR,
    OBS_NAMES,
    HumanoidGeometry,
    validate_morphology,
)

_logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# Environment
# --------------------------------------------------------------------------------------------

_COLOR = (0.8, 0.6, 0.4, 1.0)
REWARD_SCALE = 0.25  # a good walker earns ~1 m/s progress + 2 tall bonus - ~0.3 penalties
_TALL_BONUS = 2.0
_FALL_BONUS = -1.0
_ELECTRICITY_COST = 4.5
_STALL_TORQUE_COST = 0.225
_JOINTS_AT_LIMIT_COST = 0.1
_TALL_FRACTION = 0.7  # fall when pelvis-above-ankles < this fraction of its standing value
PHYSICS_HZ = 240
SUBSTEPS = 4  # policy at 60 Hz: 500 steps = 8.33 s (the paper's 8.25 s is 60.6 Hz)

# Initial pose (radians): knees slightly bent inside their limit, feet flat.
_INIT_POSE = {
    "right_knee": -0.05,
    "left_knee": -0.05,
    "right_ankle_y": -0.05,
    "left_ankle_y": -0.05,
}


class MorphologyHumanoidEnv(gym.Env[np.ndarray, np.ndarray]):
    """Forward locomotion of the morphology humanoid, with stable-PD root assistance.

    Args:
        morphology: the 12 numbers of ``MORPHOLOGY_NAMES`` (ValueError when out of range).
        z: target difficulty in [0, 1]; the assistance gain is ``kp(z)`` unless ``kp`` or
            :meth:`set_curriculum` says otherwise.
        render_mode: ``None`` or ``"rgb_array"`` (TinyRenderer camera following the pelvis).
        max_episode_steps: episode length in policy steps (``truncated=True`` there).
        kp: initial assistance gain (default ``kp(z)``); ``kd = kp``.
        reset_noise: half-width (rad, rad/s) of the uniform noise on the initial joint state.
        strength: ``"mass"`` (default): joint torque limits ``JOINT_GEARS`` scaled by the
            character's total mass over the default character's, so torque per kilogram stays
            constant; ``"fixed"``: ``JOINT_GEARS`` for every morphology. With fixed motors the
            smallest bodies (6 kg against 40 kg) reach root speeds of 70 m/s under random actions.

    The assistance is an SPD wrench on the pelvis, applied at every physics step: torques about
    world x and y on the tilt of the pelvis (rotation vector from world up to the pelvis's up
    axis; target upright) and a force along world y on the pelvis's lateral position (target
    y = 0). There is no forward assistance. ``info["fail"]`` is ``terminated``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": PHYSICS_HZ // SUBSTEPS}

    def __init__(
        self,
        morphology: Sequence[float] | np.ndarray = DEFAULT_MORPHOLOGY,
        z: float = 0.0,
        render_mode: str | None = None,
        max_episode_steps: int = 500,
        kp: float | None = None,
        reset_noise: float = 0.05,
        strength: str = "mass",
    ) -> None:
        super().__init__()
        self.geometry = HumanoidGeometry.from_morphology(morphology)
        self.morphology = validate_morphology(morphology)
        check_z(z)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode=!r}")
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps=!r}")
        if strength not in ("mass", "fixed"):
            raise ValueError(f"strength must be 'mass' or 'fixed', got {strength=!r}")
        if reset_noise < 0.0:
            raise ValueError(f"reset_noise must be >= 0, got {reset_noise=!r}")
        self.z = float(z)
        self.render_mode = render_mode
        self.max_episode_steps = int(max_episode_steps)
        self.reset_noise = float(reset_noise)
        self.kp = kp_of_z(z) if kp is None else _check_kp(kp)
        self._pending_kp = self.kp
        self.dt = SUBSTEPS / PHYSICS_HZ
        self.mirror = MIRROR
        n = len(JOINT_NAMES)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(len(OBS_NAMES),), dtype=np.float32
        )
        self._client = pb.connect(pb.DIRECT)
        self._load_world()
        nominal = DENSITY * HumanoidGeometry.from_morphology(DEFAULT_MORPHOLOGY).total_volume()
        self.strength = strength
        self.joint_gears = JOINT_GEARS * (self.total_mass / nominal if strength == "mass" else 1.0)
        self._steps = 0
        self._x_prev = 0.0

    # ----- construction ---------------------------------------------------------------------

    def _load_world(self) -> None:
        c = self._client
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(1.0 / PHYSICS_HZ, physicsClientId=c)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        self._plane = pb.loadURDF(
            os.path.join(pybullet_data.getDataPath(), "plane.urdf"), physicsClientId=c
        )
        fd, path = tempfile.mkstemp(suffix=".xml", prefix="cmfbo_humanoid_")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(self.geometry.mjcf())
            self.robot = pb.loadMJCF(path, physicsClientId=c)[0]
        finally:
            os.unlink(path)
        by_joint: dict[str, int] = {}
        by_link: dict[str, int] = {}
        for j in range(pb.getNumJoints(self.robot, physicsClientId=c)):
            info = pb.getJointInfo(self.robot, j, physicsClientId=c)
            by_joint[info[1].decode()] = j
            by_link[info[12].decode()] = j
        self.joint_indices = [by_joint[name] for name in JOINT_NAMES]
        self.link_indices = {
            name: by_link[name]
            for name in ("waist", "torso")
            + tuple(f"{s}_{p}" for s in ("right", "left") for p in ("thigh", "shin", "foot"))
        }
        self._feet = [self.link_indices["right_foot"], self.link_indices["left_foot"]]
        if self.render_mode is not None:  # (MJCF_COLORS_FROM_FILE would print to stdout)
            for link in [-1, *self.link_indices.values()]:
                pb.changeVisualShape(self.robot, link, rgbaColor=_COLOR, physicsClientId=c)
        # Switch off the default velocity motors so that the joints are torque driven.
        pb.setJointMotorControlArray(
            self.robot,
            list(range(pb.getNumJoints(self.robot, physicsClientId=c))),
            pb.VELOCITY_CONTROL,
            forces=[0.0] * pb.getNumJoints(self.robot, physicsClientId=c),
            physicsClientId=c,
        )
        self._stand_z = self.geometry.standing_height() + 0.005
        self._stand_ankle = self._stand_z - 2.0 * self.geometry.radius("foot")
        self._init_q = np.array([_INIT_POSE.get(n, 0.0) for n in JOINT_NAMES])
        self._set_pose(self._init_q, np.zeros(len(JOINT_NAMES)))
        self.total_mass = sum(
            pb.getDynamicsInfo(self.robot, link, physicsClientId=c)[0]
            for link in range(-1, pb.getNumJoints(self.robot, physicsClientId=c))
        )
        self._movable = sorted(self.joint_indices)  # PyBullet's DOF order after the base's six
        self._assist_gain: tuple[tuple[float, ...], ...] = ((0.0,) * 3,) * 3
        self._state_id = pb.saveState(physicsClientId=c)

    def _set_pose(self, q: np.ndarray, qdot: np.ndarray) -> None:
        c = self._client
        pb.resetBasePositionAndOrientation(
            self.robot, [0.0, 0.0, self._stand_z], [0, 0, 0, 1], physicsClientId=c
        )
        pb.resetBaseVelocity(self.robot, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        for j, qj, vj in zip(self.joint_indices, q, qdot, strict=True):
            pb.resetJointState(self.robot, j, float(qj), float(vj), physicsClientId=c)

    # ----- curriculum -------------------------------------------------------------------------

    def set_curriculum(self, **params: float) -> None:
        """Set the assistance gain for the next reset: ``set_curriculum(kp=...)`` (kd = kp)."""
        unknown = set(params) - {"kp"}
        if unknown:
            raise ValueError(f"unknown curriculum parameters {sorted(unknown)}; known: ['kp']")
        if "kp" in params:
            self._pending_kp = _check_kp(params["kp"])

    # ----- gymnasium API ----------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        c = self._client
        self.kp = self._pending_kp
        pb.restoreState(self._state_id, physicsClientId=c)
        n = len(JOINT_NAMES)
        q = self._init_q + self.np_random.uniform(-self.reset_noise, self.reset_noise, n)
        q = np.clip(q, JOINT_LOW, JOINT_HIGH)
        qdot = self.np_random.uniform(-self.reset_noise, self.reset_noise, n)
        for j, qj, vj in zip(self.joint_indices, q, qdot, strict=True):
            pb.resetJointState(self.robot, j, float(qj), float(vj), physicsClientId=c)
        pb.performCollisionDetection(physicsClientId=c)  # fresh contacts for the first obs
        self._steps = 0
        self._x_prev = 0.0
        obs, _ = self._observe()
        return obs, {"kp": self.kp}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        c = self._client
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got action={action!r}")
        torques = (a * self.joint_gears).tolist()
        if self.kp > 0.0:
            self._update_assist_gain()
        for _ in range(SUBSTEPS):
            pb.setJointMotorControlArray(
                self.robot,
                self.joint_indices,
                pb.TORQUE_CONTROL,
                forces=torques,
                physicsClientId=c,
            )
            if self.kp > 0.0:
                self._apply_assist()
            pb.stepSimulation(physicsClientId=c)
        self._steps += 1
        obs, s = self._observe()
        reward, terminated = self._reward(a, s)
        truncated = (not terminated) and self._steps >= self.max_episode_steps
        return obs, reward, terminated, truncated, {"fail": terminated}

    def _observe(self) -> tuple[np.ndarray, dict[str, Any]]:
        c = self._client
        pos, orn = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
        vel, ang = pb.getBaseVelocity(self.robot, physicsClientId=c)
        roll, pitch, yaw = pb.getEulerFromQuaternion(orn)
        cy, sy = math.cos(yaw), math.sin(yaw)
        states = pb.getJointStates(self.robot, self.joint_indices, physicsClientId=c)
        q = np.array([s[0] for s in states])
        qdot = np.array([s[1] for s in states])
        q_norm = 2.0 * (q - 0.5 * (JOINT_LOW + JOINT_HIGH)) / (JOINT_HIGH - JOINT_LOW)
        contacts = {pt[3] for pt in pb.getContactPoints(self.robot, self._plane, physicsClientId=c)}
        feet = pb.getLinkStates(self.robot, self._feet, physicsClientId=c)
        obs = np.concatenate(
            [
                [pos[2] / self._stand_z - 1.0, roll, pitch, sy, cy],
                [cy * vel[0] + sy * vel[1], -sy * vel[0] + cy * vel[1], vel[2]],
                [cy * ang[0] + sy * ang[1], -sy * ang[0] + cy * ang[1], ang[2]],
                q_norm,
                0.1 * qdot,
                [float(f in contacts) for f in self._feet],
            ]
        ).astype(np.float32)
        ankle_z = min(f[4][2] for f in feet)
        info = {
            "x": pos[0],
            "z": pos[2],
            "roll": roll,
            "pitch": pitch,
            "q_norm": q_norm,
            "qdot": qdot,
            "height": pos[2] - ankle_z,
        }
        if not np.all(np.isfinite(obs)):
            _logger.warning("non-finite observation; ending the episode as a fall")
            obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)
            info["height"] = -1.0
        return obs, info

    def _reward(self, a: np.ndarray, s: dict[str, Any]) -> tuple[float, bool]:
        """ALLSTEPS reward without task and speed terms (module docstring), and the fall flag."""
        progress = (s["x"] - self._x_prev) / self.dt
        self._x_prev = s["x"]
        energy = _ELECTRICITY_COST * float(np.mean(np.abs(a * 0.1 * s["qdot"])))
        energy += _STALL_TORQUE_COST * float(np.mean(a**2))
        posture = 0.0
        if not -0.2 < s["pitch"] < 0.4:
            posture += abs(s["pitch"])
        if not -0.4 < s["roll"] < 0.4:
            posture += abs(s["roll"])
        joints = _JOINTS_AT_LIMIT_COST * int(np.count_nonzero(np.abs(s["q_norm"]) > 0.99))
        fell = bool(s["height"] < _TALL_FRACTION * self._stand_ankle)
        tall = _FALL_BONUS if fell else _TALL_BONUS
        reward = REWARD_SCALE * (progress + tall - energy - posture - joints)
        return float(reward), fell

    # ----- assistance -------------------------------------------------------------------------

    def assist_inertia(self) -> np.ndarray:
        """Effective inertia (3, 3) of the assisted coordinates (tilt_x, tilt_y, y) right now.

        The operational-space inertia ``((M^-1)_SS)^-1`` of the pelvis's world-frame angular
        velocity about x and y and its lateral velocity, from PyBullet's mass matrix M (base
        DOFs: angular then linear velocity, pelvis frame): the inertia the pelvis presents when
        the joints move freely, between the pelvis's own inertia and the whole body's.
        """
        return np.asarray(np.linalg.inv(self._assist_mobility()))

    def _assist_mobility(self) -> np.ndarray:
        """``(M^-1)_SS`` (3, 3): inverse mass matrix on (omega_x, omega_y, v_y), world frame."""
        c = self._client
        q = [s[0] for s in pb.getJointStates(self.robot, self._movable, physicsClientId=c)]
        mass = np.array(pb.calculateMassMatrix(self.robot, q, physicsClientId=c))
        _, orn = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
        rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        base = np.linalg.inv(mass)[:6, :6]  # base DOFs (angular, linear), pelvis frame
        select = np.zeros((3, 6))  # world (omega_x, omega_y, v_y) from the base DOFs
        select[0, :3], select[1, :3], select[2, 3:] = rot[0], rot[1], rot[1]
        return np.asarray(select @ base @ select.T)

    def assist_wrench(self) -> np.ndarray:
        """SPD assistance for the current state: [torque_x, torque_y (N m), force_y (N)], world.

        ``stable_pd(q, qdot, kp, kd=kp, dt=1/PHYSICS_HZ, inertia=assist_inertia())`` with
        ``q = (tilt_x, tilt_y, y)``: the rotation vector taking world up to the pelvis's up axis
        (target upright) and the lateral position (target 0); ``qdot = (omega_x, omega_y, v_y)``.
        """
        self._update_assist_gain()
        _, wrench = self._assist_wrench()
        return np.array(wrench)

    def _update_assist_gain(self) -> None:
        """SPD as a gain on the PD term (see stable_pd, with L = assist_inertia())::

            tau = L (L + kd dt I)^-1 tau_pd = (I + kd dt L^-1)^-1 tau_pd

        Recomputed once per policy step (the inertia changes slowly) and used by the substeps.
        """
        gain = np.linalg.inv(np.eye(3) + self.kp / PHYSICS_HZ * self._assist_mobility())
        self._assist_gain = tuple(tuple(float(v) for v in row) for row in gain)

    def _assist_wrench(self) -> tuple[Sequence[float], tuple[float, float, float]]:
        """Pelvis position and SPD wrench, in plain floats (this runs at every physics step)."""
        c = self._client
        pos, orn = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
        vel, ang = pb.getBaseVelocity(self.robot, physicsClientId=c)
        m = pb.getMatrixFromQuaternion(orn)
        up_x, up_y, up_z = m[2], m[5], m[8]  # third column: the pelvis's up axis in world
        sin_tilt = math.hypot(up_x, up_y)
        scale = math.atan2(sin_tilt, up_z) / sin_tilt if sin_tilt > 1e-12 else 1.0
        kp = kd = self.kp
        dt = 1.0 / PHYSICS_HZ
        q = (-up_y * scale, up_x * scale, pos[1])
        qdot = (ang[0], ang[1], vel[1])
        pd = [-kp * (qi + vi * dt) - kd * vi for qi, vi in zip(q, qdot, strict=True)]
        g = self._assist_gain
        wrench = [g[i][0] * pd[0] + g[i][1] * pd[1] + g[i][2] * pd[2] for i in range(3)]
        return pos, (wrench[0], wrench[1], wrench[2])

    def _apply_assist(self) -> None:
        c = self._client
        pos, (tx, ty, fy) = self._assist_wrench()
        pb.applyExternalTorque(self.robot, -1, [tx, ty, 0.0], pb.WORLD_FRAME, physicsClientId=c)
        pb.applyExternalForce(
            self.robot, -1, [0.0, fy, 0.0], pos, pb.WORLD_FRAME, physicsClientId=c
        )

    # ----- rendering --------------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        c = self._client
        pos, _ = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
        width, height = 320, 240
        view = pb.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=[pos[0], pos[1], 0.8 * self._stand_z],
            distance=1.0 + 2.0 * self._stand_z,
            yaw=0.0,
            pitch=-10.0,
            roll=0.0,
            upAxisIndex=2,
            physicsClientId=c,
        )
        proj = pb.computeProjectionMatrixFOV(60.0, width / height, 0.1, 20.0, physicsClientId=c)
        img = pb.getCameraImage(
            width, height, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=c
        )
        rgba = np.asarray(img[2], dtype=np.uint8).reshape(height, width, 4)
        return np.ascontiguousarray(rgba[:, :, :3])

    def close(self) -> None:
        if self._client >= 0:
            pb.disconnect(physicsClientId=self._client)
            self._client = -1


def _check_kp(kp: float) -> float:
    if not (math.isfinite(kp) and kp >= 0.0):
        raise ValueError(f"kp must be finite and >= 0, got kp={kp!r}")
    return float(kp)


def make_morphology_env(
    seed: int, *, morphology: Sequence[float] | np.ndarray = DEFAULT_MORPHOLOGY, **kwargs: Any
) -> MorphologyHumanoidEnv:
    """Picklable env factory for ``functools.partial(make_morphology_env, morphology=x, z=z)``.

    Builds the env and seeds it with ``reset(seed=seed)``.
    """
    env = MorphologyHumanoidEnv(morphology, **kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env


def evaluate(
    env_or_morphology: MorphologyHumanoidEnv | Sequence[float] | np.ndarray,
    act_fn: Callable[[np.ndarray], np.ndarray],
    z: float,
    episodes: int = 1,
    steps: int = 500,
    seed: int = 0,
) -> float:
    """f(x, z) = (sum_t r_t) / T over ``steps`` policy steps at kp(z) (paper 4.1.2).

    The mean over ``episodes`` episodes.

    ``act_fn(obs) -> action`` is the policy (the trainer's deterministic one). A fall ends the
    episode; the remaining steps contribute 0. Episode ``i`` is reset with ``seed + i``. A given
    env gets its gain set to kp(z) for the evaluation and restored afterwards.
    """
    check_z(z)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes=!r}")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps=!r}")
    if isinstance(env_or_morphology, MorphologyHumanoidEnv):
        env, own = env_or_morphology, False
    else:
        env, own = MorphologyHumanoidEnv(env_or_morphology, z=z, max_episode_steps=steps), True
    if env.max_episode_steps < steps:
        raise ValueError(
            f"steps={steps} exceeds the env's max_episode_steps={env.max_episode_steps}"
        )
    saved_kp = env._pending_kp
    env.set_curriculum(kp=kp_of_z(z))
    try:
        values = []
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode)
            total = 0.0
            for _ in range(steps):
                obs, reward, terminated, _, _ = env.step(act_fn(obs))
                total += reward
                if terminated:
                    break
            values.append(total / steps)
        return float(np.mean(values))
    finally:
        if own:
            env.close()
        else:
            env.set_curriculum(kp=saved_kp)
