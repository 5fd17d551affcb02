"""Morphology environment: a 15-joint PyBullet humanoid built from 12 morphology numbers.

The character of the paper's morphology experiment (paper section 4.1, SPEC 4.1): a humanoid
with 15 torque-controlled revolute joints whose link lengths and radii are scaled by the
12-dimensional morphology vector ``x`` (paper Table "Morphology hyperparameters"), trained to
walk forward with the ALLSTEPS locomotion reward (Xie et al. 2020) under a stable-PD
"hand-of-God" balancing assistance on the root whose gain is the curriculum (Yu et al. 2018):
``kp(z) = 200 - 200 z``, ``kd = kp``. See ``docs/morphology.md`` for the design choices.

Character. Every scaled link is one capsule: its *length* factor scales the capsule's segment
(joint-to-joint distance; for the pelvis, the lateral width between the hips) and its *radius*
factor the capsule radius. Left and right legs share the same numbers (sagittal symmetry). The
MJCF text is generated here and loaded with ``pybullet.loadMJCF``, which computes each link's
mass from the exact geometry volume at density 1000 kg/m^3 (so mass follows volume; the inertia
tensor is PyBullet's bounding-box approximation). The head is a fixed sphere on the torso (not
scaled); there are no arms (the morphology vector does not describe them).

Joints (15, in action order)::

    abdomen_x, abdomen_y, abdomen_z,                                  (pelvis -> waist -> torso)
    right_hip_x, right_hip_z, right_hip_y, right_knee, right_ankle_y, right_ankle_x,
    left_hip_x,  left_hip_z,  left_hip_y,  left_knee,  left_ankle_y,  left_ankle_x

Compared with ``pybullet_data/mjcf/humanoid_symmetric.xml`` (17 hinges): the 6 arm hinges are
dropped and a two-axis ankle (pitch ``ankle_y``, roll ``ankle_x``) is added to each leg; the root
is the pelvis (as in Yu et al. 2018) instead of the chest.

Notations (shapes)::

    x      (12,)  morphology, order MORPHOLOGY_NAMES, ranges MORPHOLOGY_BOUNDS
    obs    (43,)  float32, layout OBS_NAMES
    action (15,)  float32 in [-1, 1]; torque_i = action_i * env.joint_gears[i]  (N m), where
                  joint_gears = JOINT_GEARS * total mass / nominal total mass (strength="mass")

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
from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import pybullet as pb
import pybullet_data

from objectives.rl.mirror import MirrorSpec

_logger = logging.getLogger(__name__)

# --------------------------------------------------------------------------------------------
# Morphology vector
# --------------------------------------------------------------------------------------------

LENGTH_RANGE: tuple[float, float] = (0.3, 2.0)
RADIUS_RANGE: tuple[float, float] = (0.5, 1.5)
_LINKS: tuple[str, ...] = ("torso", "waist", "pelvis", "thigh", "knee", "foot")

#: Names of the 12 morphology numbers, in vector order (paper Table: lengths, then radii).
#: ``knee_*`` scales the shin link (the link below the knee), as the paper's table names it.
MORPHOLOGY_NAMES: tuple[str, ...] = tuple(f"{link}_length" for link in _LINKS) + tuple(
    f"{link}_radius" for link in _LINKS
)
#: ``(low, high)`` of each morphology number, keyed by name.
MORPHOLOGY_BOUNDS: dict[str, tuple[float, float]] = {
    name: (LENGTH_RANGE if name.endswith("_length") else RADIUS_RANGE) for name in MORPHOLOGY_NAMES
}
#: The unscaled character (all factors 1).
DEFAULT_MORPHOLOGY: np.ndarray = np.ones(len(MORPHOLOGY_NAMES))


def validate_morphology(morphology: Sequence[float] | np.ndarray) -> np.ndarray:
    """Return ``morphology`` as a float array (12,); ``ValueError`` names a bad number."""
    x = np.asarray(morphology, dtype=float)
    if x.shape != (len(MORPHOLOGY_NAMES),):
        raise ValueError(
            f"morphology must have {len(MORPHOLOGY_NAMES)} numbers {MORPHOLOGY_NAMES}, "
            f"got shape {x.shape}: morphology={morphology!r}"
        )
    for name, value in zip(MORPHOLOGY_NAMES, x, strict=True):
        low, high = MORPHOLOGY_BOUNDS[name]
        if not (low <= value <= high):  # also rejects NaN
            raise ValueError(f"morphology {name} must be in [{low}, {high}], got {name}={value!r}")
    return x


def kp_of_z(z: float) -> float:
    """Stable-PD assistance gain at difficulty z (paper 4.1.2): ``kp(z) = 200 - 200 z``."""
    _check_z(z)
    return KP_MAX * (1.0 - float(z))


def _check_z(z: float) -> None:
    if not (0.0 <= z <= 1.0):
        raise ValueError(f"z must be in [0, 1], got z={z!r}")


KP_MAX = 200.0

# --------------------------------------------------------------------------------------------
# Geometry of the character (nominal sizes in metres, loosely those of the MJCF humanoid)
# --------------------------------------------------------------------------------------------

_NOMINAL = {
    "torso_length": 0.26,  # vertical capsule segment, abdomen joint -> neck
    "waist_length": 0.165,  # vertical capsule segment, abdomen_x joint -> abdomen_y/z joint
    "pelvis_length": 0.14,  # lateral capsule segment (hip width)
    "thigh_length": 0.38,  # hip -> knee
    "knee_length": 0.37,  # shin: knee -> ankle
    "foot_length": 0.18,  # heel -> toe segment, 25 % behind the ankle
    "torso_radius": 0.08,
    "waist_radius": 0.06,
    "pelvis_radius": 0.09,
    "thigh_radius": 0.06,
    "knee_radius": 0.05,
    "foot_radius": 0.045,
}
_HEAD_RADIUS = 0.09
_WAIST_JOINT_HEIGHT = 0.1  # abdomen_x joint above the pelvis centre
_HIP_DROP = 0.04  # hip joints below the pelvis centre
_HIP_SPREAD = 0.1 / 0.14  # hip joint |y| per metre of pelvis width
_FOOT_BACK = 0.25  # fraction of the foot segment behind the ankle
DENSITY = 1000.0  # kg/m^3, MJCF's default, used by PyBullet's loader


def capsule_volume(radius: float, length: float) -> float:
    """Volume of a capsule: cylinder of ``length`` plus a sphere of ``radius`` (m^3)."""
    return math.pi * radius**2 * length + 4.0 / 3.0 * math.pi * radius**3


@dataclass(frozen=True)
class HumanoidGeometry:
    """Link sizes of a character (metres), from a morphology vector (see module docstring)."""

    sizes: dict[str, float]  # MORPHOLOGY_NAMES -> metres (lengths and radii)

    @classmethod
    def from_morphology(cls, morphology: Sequence[float] | np.ndarray) -> HumanoidGeometry:
        x = validate_morphology(morphology)
        return cls(
            {name: _NOMINAL[name] * float(v) for name, v in zip(MORPHOLOGY_NAMES, x, strict=True)}
        )

    def length(self, link: str) -> float:
        return self.sizes[f"{link}_length"]

    def radius(self, link: str) -> float:
        return self.sizes[f"{link}_radius"]

    def link_volumes(self) -> dict[str, float]:
        """Geometric volume (m^3) per body: pelvis, waist, torso (+ head), thigh, knee, foot."""
        vol = {link: capsule_volume(self.radius(link), self.length(link)) for link in _LINKS}
        vol["torso"] += 4.0 / 3.0 * math.pi * _HEAD_RADIUS**3
        return vol

    def total_volume(self) -> float:
        """Volume of the whole character (m^3): both legs counted."""
        vol = self.link_volumes()
        return sum(vol.values()) + sum(vol[link] for link in ("thigh", "knee", "foot"))

    def hip_y(self) -> float:
        return _HIP_SPREAD * self.length("pelvis")

    def standing_height(self) -> float:
        """Height of the pelvis centre above flat ground in the initial (straight-legged) pose."""
        foot = 2.0 * self.radius("foot")
        return _HIP_DROP + self.length("thigh") + self.length("knee") + foot

    def mjcf(self) -> str:
        """MJCF text of the character, pelvis at the origin (the env places it)."""
        s = self.sizes
        half = 0.5 * s["pelvis_length"]
        lw, lt = s["waist_length"], s["torso_length"]
        head_z = lt + s["torso_radius"] + _HEAD_RADIUS
        legs = "\n".join(self._leg_mjcf(side) for side in ("right", "left"))
        pelvis = _capsule("pelvis", (0, -half, 0), (0, half, 0), s["pelvis_radius"])
        waist = _capsule("waist", (0, 0, 0), (0, 0, lw), s["waist_radius"])
        torso = _capsule("torso", (0, 0, 0), (0, 0, lt), s["torso_radius"])
        head = f'<geom name="head" type="sphere" pos="0 0 {head_z:.6f}" size="{_HEAD_RADIUS:.6f}"/>'
        return f"""<mujoco model="cmfbo_humanoid">
  <compiler angle="degree" inertiafromgeom="true"/>
  <default>
    <joint limited="true" damping="0" armature="0"/>
    <geom condim="3" friction="0.9 0.1 0.1" rgba="0.8 0.6 0.4 1"/>
  </default>
  <worldbody>
    <body name="pelvis" pos="0 0 0">
      {pelvis}
      <body name="waist" pos="0 0 {_WAIST_JOINT_HEIGHT:.6f}">
        {_joint_mjcf("abdomen_x", (1, 0, 0))}
        {waist}
        <body name="torso" pos="0 0 {lw:.6f}">
          {_joint_mjcf("abdomen_y", (0, 1, 0))}
          {_joint_mjcf("abdomen_z", (0, 0, 1))}
          {torso}
          {head}
        </body>
      </body>
{legs}
    </body>
  </worldbody>
</mujoco>
"""

    def _leg_mjcf(self, side: str) -> str:
        s = self.sizes
        sign = -1.0 if side == "right" else 1.0  # y of the leg; left axes mirror the right ones
        lth, lsh, lf, rf = s["thigh_length"], s["knee_length"], s["foot_length"], s["foot_radius"]
        heel, toe = -_FOOT_BACK * lf, (1.0 - _FOOT_BACK) * lf
        mx = 1 if side == "right" else -1
        j = [_joint_mjcf(f"{side}_{name}", _axis(name, mx)) for name, _, _ in _LEG_JOINTS]
        thigh = _capsule(f"{side}_thigh", (0, 0, 0), (0, 0, -lth), s["thigh_radius"])
        shin = _capsule(f"{side}_shin", (0, 0, 0), (0, 0, -lsh), s["knee_radius"])
        foot = _capsule(f"{side}_foot", (heel, 0, -rf), (toe, 0, -rf), rf)
        hip = f"0 {sign * self.hip_y():.6f} {-_HIP_DROP:.6f}"
        pad = "      "
        return f"""{pad}<body name="{side}_thigh" pos="{hip}">
{pad}  {j[0]}
{pad}  {j[1]}
{pad}  {j[2]}
{pad}  {thigh}
{pad}  <body name="{side}_shin" pos="0 0 {-lth:.6f}">
{pad}    {j[3]}
{pad}    {shin}
{pad}    <body name="{side}_foot" pos="0 0 {-lsh:.6f}">
{pad}      {j[4]}
{pad}      {j[5]}
{pad}      {foot}
{pad}    </body>
{pad}  </body>
{pad}</body>"""


def _capsule(
    name: str, start: tuple[float, float, float], end: tuple[float, float, float], radius: float
) -> str:
    fromto = " ".join(f"{v:.6f}" for v in (*start, *end))
    return f'<geom name="{name}" type="capsule" fromto="{fromto}" size="{radius:.6f}"/>'


# name, (low, high) degrees, gear (N m at |action| = 1). Right-leg axes; see _axis for the left.
_TRUNK_JOINTS: tuple[tuple[str, tuple[float, float], float], ...] = (
    ("abdomen_x", (-35.0, 35.0), 60.0),
    ("abdomen_y", (-30.0, 75.0), 80.0),  # + bends the torso forward
    ("abdomen_z", (-45.0, 45.0), 60.0),
)
_LEG_JOINTS: tuple[tuple[str, tuple[float, float], float], ...] = (
    ("hip_x", (-25.0, 5.0), 80.0),  # - abducts (leg outward)
    ("hip_z", (-60.0, 35.0), 60.0),
    ("hip_y", (-120.0, 20.0), 100.0),  # - flexes (thigh forward)
    ("knee", (-160.0, -2.0), 90.0),  # axis -y, - flexes
    ("ankle_y", (-30.0, 50.0), 60.0),  # + plantar-flexes (toes down)
    ("ankle_x", (-20.0, 20.0), 40.0),
)


def _axis(name: str, mirror_x: int) -> tuple[int, int, int]:
    """Hinge axis of a leg joint; the left leg negates x and z axes so ranges stay identical."""
    base = {
        "hip_x": (1, 0, 0),
        "hip_z": (0, 0, 1),
        "hip_y": (0, 1, 0),
        "knee": (0, -1, 0),
        "ankle_y": (0, 1, 0),
        "ankle_x": (1, 0, 0),
    }[name]
    return (base[0] * mirror_x, base[1], base[2] * mirror_x)


_JOINT_RANGES_DEG: dict[str, tuple[float, float]] = {n: r for n, r, _ in _TRUNK_JOINTS} | {
    f"{side}_{n}": r for side in ("right", "left") for n, r, _ in _LEG_JOINTS
}


def _joint_mjcf(name: str, axis: tuple[int, int, int]) -> str:
    low, high = _JOINT_RANGES_DEG[name]
    ax = " ".join(str(a) for a in axis)
    return f'<joint name="{name}" type="hinge" pos="0 0 0" axis="{ax}" range="{low} {high}"/>'


#: The 15 actuated joints, in action / observation order.
JOINT_NAMES: tuple[str, ...] = tuple(n for n, _, _ in _TRUNK_JOINTS) + tuple(
    f"{side}_{n}" for side in ("right", "left") for n, _, _ in _LEG_JOINTS
)
#: Maximum torque (N m) of each joint, action order.
JOINT_GEARS: np.ndarray = np.array(
    [g for _, _, g in _TRUNK_JOINTS] + [g for _ in range(2) for _, _, g in _LEG_JOINTS]
)
_JOINT_LOW = np.radians([_JOINT_RANGES_DEG[n][0] for n in JOINT_NAMES])
_JOINT_HIGH = np.radians([_JOINT_RANGES_DEG[n][1] for n in JOINT_NAMES])

#: Observation layout (43 numbers). Velocities and angular velocities are in the heading frame
#: (world frame rotated by the root's yaw); joint angles are normalised to [-1, 1] over their
#: range; joint speeds are 0.1 * qdot (rad/s), as in Roboschool / ALLSTEPS.
OBS_NAMES: tuple[str, ...] = (
    ("root_height", "root_roll", "root_pitch", "root_sin_yaw", "root_cos_yaw")
    + ("root_vx", "root_vy", "root_vz", "root_wx", "root_wy", "root_wz")
    + tuple(f"q_{n}" for n in JOINT_NAMES)
    + tuple(f"qdot_{n}" for n in JOINT_NAMES)
    + ("contact_right_foot", "contact_left_foot")
)

# --------------------------------------------------------------------------------------------
# Mirror symmetry (sagittal plane y = 0)
# --------------------------------------------------------------------------------------------


def _mirror_of(name: str) -> str:
    if name.startswith("right_"):
        return "left_" + name[len("right_") :]
    if name.startswith("left_"):
        return "right_" + name[len("left_") :]
    return name


# Quantities that change sign under y -> -y: lateral velocity, roll, yaw, and rotations about
# x and z of the central (abdomen) joints. Leg joints need no sign: the left axes are mirrored.
_NEGATED_JOINTS = {"abdomen_x", "abdomen_z"}
_NEGATED_OBS = {"root_roll", "root_sin_yaw", "root_vy", "root_wx", "root_wz"}


def _mirror_names(name: str) -> tuple[str, float]:
    for prefix in ("q_", "qdot_"):
        if name.startswith(prefix):
            joint = name[len(prefix) :]
            return prefix + _mirror_of(joint), -1.0 if joint in _NEGATED_JOINTS else 1.0
    if name.startswith("contact_"):
        return name.replace("right", "@").replace("left", "right").replace("@", "left"), 1.0
    return name, -1.0 if name in _NEGATED_OBS else 1.0


def _build_mirror() -> MirrorSpec:
    obs_index = {n: i for i, n in enumerate(OBS_NAMES)}
    obs = [_mirror_names(n) for n in OBS_NAMES]
    act_index = {n: i for i, n in enumerate(JOINT_NAMES)}
    return MirrorSpec(
        obs_perm=np.array([obs_index[m] for m, _ in obs], dtype=np.int64),
        obs_sign=np.array([s for _, s in obs]),
        act_perm=np.array([act_index[_mirror_of(n)] for n in JOINT_NAMES], dtype=np.int64),
        act_sign=np.array([-1.0 if n in _NEGATED_JOINTS else 1.0 for n in JOINT_NAMES]),
    )


MIRROR: MirrorSpec = _build_mirror()

# --------------------------------------------------------------------------------------------
# Stable-PD assistance
# --------------------------------------------------------------------------------------------


def stable_pd(
    q: np.ndarray,
    qdot: np.ndarray,
    kp: float,
    kd: float,
    dt: float,
    inertia: np.ndarray,
    q_target: np.ndarray | float = 0.0,
    qdot_target: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Stable PD (Tan et al. 2011; SPEC 4.1) with an implicit estimate of qddot.

    ``tau = -kp (q + qdot dt - q_target) - kd (qdot - qdot_target) - kd qddot dt`` where
    ``qddot = (inertia + kd dt I)^-1 tau_pd`` and
    ``tau_pd = -kp (q + qdot dt - q_target) - kd (qdot - qdot_target)``: Tan's implicit solve
    ``(M + Kd dt) qddot = tau_pd`` restricted to the controlled coordinates, with other
    generalised forces (gravity, contacts, joint torques, Coriolis) neglected. ``inertia`` is
    the (n, n) effective inertia of those coordinates; ``q``, ``qdot`` and the result are (n,).
    """
    tau_pd = -kp * (q + qdot * dt - q_target) - kd * (qdot - qdot_target)
    qddot = np.linalg.solve(inertia + kd * dt * np.eye(len(tau_pd)), tau_pd)
    return np.asarray(tau_pd - kd * qddot * dt, dtype=float)


class _StatsLike(Protocol):
    """The fields of objectives.rl.trainer.IterationStats that AssistCurriculum reads."""

    iteration: int
    mean_step_reward: float
    fail_rate: float
    episodes: int


class AssistCurriculum:
    """Anneals the assistance gain from kp(0) to kp(z) (Yu et al. 2018, section 4.2.2).

    Yu et al. train at a fixed assistance until the policy is good enough there, then reduce the
    assistance by a constant factor (0.75 in their code, snapping to the final value when the
    remaining step is small). "Good enough" here: at least ``min_iterations`` iterations at the
    level, ``fail_rate <= max_fail_rate``, and (after the first level) a mean reward per step of
    at least ``reward_fraction`` times the one reached when the first level was passed (Yu et
    al.'s code uses 0.7 of the first stage's return). The gain never goes below ``kp(z)``.

    ``max_level_iterations`` (default None: Yu et al.'s rule only) also lowers the gain after
    that many iterations at a level whatever the performance, so that a small training budget
    still reaches kp(z) (presets may set it; the paper's budget does not need it).
    """

    def __init__(
        self,
        z: float,
        *,
        decay: float = 0.75,
        min_step: float = 5.0,
        max_fail_rate: float = 0.2,
        reward_fraction: float = 0.7,
        min_iterations: int = 1,
        max_level_iterations: int | None = None,
    ) -> None:
        _check_z(z)
        if not 0.0 < decay < 1.0:
            raise ValueError(f"decay must be in (0, 1), got decay={decay!r}")
        if min_step < 0.0:
            raise ValueError(f"min_step must be >= 0, got min_step={min_step!r}")
        if not 0.0 <= max_fail_rate <= 1.0:
            raise ValueError(
                f"max_fail_rate must be in [0, 1], got max_fail_rate={max_fail_rate!r}"
            )
        if min_iterations < 1:
            raise ValueError(f"min_iterations must be >= 1, got min_iterations={min_iterations!r}")
        if max_level_iterations is not None and max_level_iterations < min_iterations:
            raise ValueError(
                f"max_level_iterations must be >= min_iterations={min_iterations}, "
                f"got max_level_iterations={max_level_iterations!r}"
            )
        self.z = float(z)
        self.kp_target = kp_of_z(z)
        self.decay = decay
        self.min_step = min_step
        self.max_fail_rate = max_fail_rate
        self.reward_fraction = reward_fraction
        self.min_iterations = min_iterations
        self.max_level_iterations = max_level_iterations
        self.kp = kp_of_z(0.0)
        self.level = 0
        self.level_iterations = 0
        self.reference_reward: float | None = None

    @property
    def done(self) -> bool:
        """Whether the gain has reached kp(z)."""
        return self.kp <= self.kp_target

    def env_params(self) -> dict[str, float]:
        return {"kp": self.kp}

    def update(self, stats: _StatsLike) -> None:
        self.level_iterations += 1
        if self.done or self.level_iterations < self.min_iterations:
            return
        if self._good_enough(stats) or (
            self.max_level_iterations is not None
            and self.level_iterations >= self.max_level_iterations
        ):
            self._lower(stats.iteration)

    def _good_enough(self, stats: _StatsLike) -> bool:
        fail_rate = stats.fail_rate if stats.episodes > 0 else 0.0  # nobody fell this iteration
        if not (math.isfinite(fail_rate) and fail_rate <= self.max_fail_rate):
            return False
        reward = float(stats.mean_step_reward)
        if self.reference_reward is None:
            self.reference_reward = reward
            return True
        return reward >= self.reward_fraction * self.reference_reward

    def _lower(self, iteration: int) -> None:
        new_kp = self.decay * self.kp
        if new_kp - self.kp_target < self.min_step:
            new_kp = self.kp_target
        self.kp = max(new_kp, self.kp_target)
        self.level += 1
        self.level_iterations = 0
        _logger.info(
            "assistance kp -> %.3f (level %d, iteration %d)", self.kp, self.level, iteration
        )

    def state_dict(self) -> dict[str, Any]:
        return {
            "z": self.z,
            "kp": self.kp,
            "level": self.level,
            "level_iterations": self.level_iterations,
            "reference_reward": self.reference_reward,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if float(state["z"]) != self.z:
            raise ValueError(f"state is for z={state['z']!r}, this curriculum has z={self.z!r}")
        self.kp = float(state["kp"])
        self.level = int(state["level"])
        self.level_iterations = int(state["level_iterations"])
        ref = state["reference_reward"]
        self.reference_reward = None if ref is None else float(ref)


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
        _check_z(z)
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
        q = np.clip(q, _JOINT_LOW, _JOINT_HIGH)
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
        q_norm = 2.0 * (q - 0.5 * (_JOINT_LOW + _JOINT_HIGH)) / (_JOINT_HIGH - _JOINT_LOW)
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
    _check_z(z)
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
