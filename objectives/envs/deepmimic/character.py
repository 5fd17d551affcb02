"""The DeepMimic humanoid as the controller sees it: physics rates, joints, PD gains, actions.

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

Notations:
    quaternions are (x, y, z, w) (pybullet's order) unless said otherwise;
    ``S = 8`` spherical joints, ``R = 4`` revolute joints, ``L = 15`` links,
    ``E = 4`` end effectors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

POLICY_HZ = 30
SIM_HZ = 240
SUBSTEPS = SIM_HZ // POLICY_HZ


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
JOINTS = (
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
JOINT_LINKS = [j.link for j in JOINTS]
SPH = [i for i, j in enumerate(JOINTS) if j.spherical]  # S = 8 positions in JOINTS
REV = [i for i, j in enumerate(JOINTS) if not j.spherical]  # R = 4
NUM_LINKS = 15
END_EFFECTORS = (5, 8, 11, 14)  # right ankle, right wrist, left ankle, left wrist
ACTION_DIM = sum(4 if j.spherical else 1 for j in JOINTS)  # 36
OBS_DIM = 1 + 1 + NUM_LINKS * 7 + NUM_LINKS * 6  # 197


def _action_tables() -> tuple[np.ndarray, np.ndarray]:
    """Per action dimension, ``(mean, std)`` so that ``target = a * std + mean``. Shapes (36,)."""
    mean: list[float] = []
    std: list[float] = []
    for j in JOINTS:
        mean.append(j.angle_mean)
        std.append(j.angle_std)
        if j.spherical:
            mean.extend(_AXIS_MEAN.tolist())
            std.extend([1.0, 1.0, 1.0])
    return np.array(mean), np.array(std)


ACTION_MEAN, ACTION_STD = _action_tables()
ACTION_START = np.cumsum([0] + [4 if j.spherical else 1 for j in JOINTS])[:-1]  # per joint
SPH_ACTION = np.concatenate([np.arange(ACTION_START[i], ACTION_START[i] + 4) for i in SPH])
REV_ACTION = ACTION_START[REV]
