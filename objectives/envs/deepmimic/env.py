"""DeepMimic humanoid imitation environment and its episode-length curriculum (SPEC 4.2).

The character is the DeepMimic humanoid that pybullet ships
(``pybullet_data/humanoid/humanoid.urdf``, loaded at ``globalScaling=0.25``, y axis up), driven by
stable-PD servos on its 12 actuated joints (8 spherical, 4 revolute), imitating a motion clip of
``pybullet_data/data/motions``. The environment is written on those data files; it does not use
the classes of pybullet's DeepMimic port (``pybullet_envs.deep_mimic``), whose reward it
reproduces (see ``docs/deepmimic.md``). Its parts live beside it: the joints and action tables in
:mod:`~objectives.envs.deepmimic.character`, quaternion maths in
:mod:`~objectives.envs.deepmimic.quaternion`, the clips in :mod:`~objectives.envs.deepmimic.motion`,
the reward in :mod:`~objectives.envs.deepmimic.reward` and the curriculum in
:mod:`~objectives.envs.deepmimic.curriculum`.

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

Reward: DeepMimic's imitation reward (Peng et al. 2018, eq. 6-10), formulas in
:mod:`~objectives.envs.deepmimic.reward`; the reference pose scores 1. Early termination: a link
other than the feet (the clip's ``fall_contact_bodies``) touches the ground. Reference state
initialisation: each episode starts in the reference state at a uniformly random physics step
(1/240 s) of the clip's first cycle.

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
import functools
import logging
import math
import os
import sys
from collections.abc import Iterator
from itertools import chain
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet
import pybullet_data

from objectives.envs.deepmimic.character import (
    ACTION_DIM,
    ACTION_MEAN,
    ACTION_START,
    ACTION_STD,
    END_EFFECTORS,
    JOINT_LINKS,
    JOINTS,
    NUM_LINKS,
    OBS_DIM,
    POLICY_HZ,
    REV,
    REV_ACTION,
    SIM_HZ,
    SPH,
    SPH_ACTION,
    SUBSTEPS,
)
from objectives.envs.deepmimic.curriculum import episode_steps
from objectives.envs.deepmimic.motion import F_ROOT_POS, KinematicState, MotionClip, skill_files
from objectives.envs.deepmimic.quaternion import quat_to_rotvec
from objectives.envs.deepmimic.reward import reward_flat

__all__ = ["DeepMimicEnv", "make_deepmimic_env"]

_logger = logging.getLogger(__name__)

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
    """Per actuated joint (``JOINTS`` order), position and velocity lists for pybullet."""
    sph_rot = state.sph_rot.tolist()
    rev_angle = state.rev_angle.tolist()
    positions = [sph_rot[k] if sph else [rev_angle[k]] for sph, k in _JOINT_SLOTS]
    if not with_velocity:
        return positions, []
    sph_vel = state.sph_vel.tolist()
    rev_vel = state.rev_vel.tolist()
    velocities = [sph_vel[k] if sph else [rev_vel[k]] for sph, k in _JOINT_SLOTS]
    return positions, velocities


_JOINT_SLOTS = [(j.spherical, (SPH if j.spherical else REV).index(i)) for i, j in enumerate(JOINTS)]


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
        c.resetJointStatesMultiDof(self.body, JOINT_LINKS, positions)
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
        motion_file, fall_links = skill_files(skill)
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
        for j in JOINTS:  # switch off pybullet's default joint motors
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
        self._pd_gains = [j.kp for j in JOINTS]
        self._pd_damping = [j.kp / 10.0 for j in JOINTS]
        self._pd_forces = [[j.max_force] * (3 if j.spherical else 1) for j in JOINTS]
        self._pd_zero_vel = [[0.0, 0.0, 0.0] if j.spherical else [0.0] for j in JOINTS]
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
        c.resetJointStatesMultiDof(self._body, JOINT_LINKS, positions, velocities)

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
        js = c.getJointStatesMultiDof(body, JOINT_LINKS)
        ls = c.getLinkStates(body, _ALL_LINKS, computeLinkVelocity=1, computeForwardKinematics=1)
        values = list(rot)
        for i in SPH:
            values += js[i][0]
        values += pos
        values += lin
        values += ang
        for i in SPH:
            values += js[i][1]
        values += [js[i][0][0] for i in REV]
        values += [js[i][1][0] for i in REV]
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
        return reward_flat(self._read_sim()[0], self._reference_flat(t))

    def observation(self) -> np.ndarray:
        """The observation (197,) of the simulated character's current state."""
        sim, links = self._read_sim()
        return self._observation(sim, links)

    def _observation(self, sim: np.ndarray, links: np.ndarray) -> np.ndarray:
        """DeepMimic's state (197,) from the flat state (FLAT_DIM,) and the link states (L, 13)."""
        root_pos = sim[F_ROOT_POS]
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
        target = (np.clip(action, -1.0, 1.0) * ACTION_STD + ACTION_MEAN).tolist()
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
        target[SPH_ACTION] = np.concatenate([angle[:, None], 0.5 * axis], axis=1).ravel()
        target[REV_ACTION] = state.rev_angle
        return np.clip((target - ACTION_MEAN) / ACTION_STD, -1.0, 1.0)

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
                JOINT_LINKS,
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
        terms = reward_flat(sim, self._reference_flat())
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
_ACTION_LAYOUT = [(int(k), j.spherical) for k, j in zip(ACTION_START, JOINTS, strict=True)]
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


def make_deepmimic_env(seed: int, skill: str = "walk", z: float = 1.0) -> DeepMimicEnv:
    """Picklable env factory for worker processes: ``functools.partial(make_deepmimic_env,
    skill="walk", z=z)`` is an ``env_fn(seed)``. The env's RNG is seeded by its first reset
    (``reset(seed=seed)``), and also here, through ``action_space.seed``."""
    env = DeepMimicEnv(skill=skill, z=z)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env
