"""The morphology character: 12 numbers -> capsule geometry, MJCF, joints, observations, mirror.

The character of the paper's morphology experiment (paper section 4.1, SPEC 4.1): a humanoid
with 15 torque-controlled revolute joints whose link lengths and radii are scaled by the
12-dimensional morphology vector ``x`` (paper Table "Morphology hyperparameters").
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
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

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
JOINT_LOW = np.radians([_JOINT_RANGES_DEG[n][0] for n in JOINT_NAMES])
JOINT_HIGH = np.radians([_JOINT_RANGES_DEG[n][1] for n in JOINT_NAMES])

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
