"""DeepMimic's imitation reward (Peng et al. 2018, eq. 6-10) of a simulated state.

Reward (DeepMimic, Peng et al. 2018, eq. 6-10, with the constants of its published code and of the
port), each term ``exp(-k * error)`` between the simulated character and the reference pose of the
clip at the same time::

    r = (0.5 r_pose + 0.05 r_vel + 0.15 r_end + 0.2 r_root) / 0.9
    r_pose = exp(-2 * sum_j w_j * angle(q_j, q_ref_j)^2)            (root orientation included)
    r_vel  = exp(-0.1 * sum_j w_j * |qdot_j - qdot_ref_j|^2)        (root angular velocity included)
    r_end  = exp(-40 * mean_e |x_e - x_ref_e|^2)                    (ankles and wrists, world frame)
    r_root = exp(-5 * (|p - p_ref|^2 + 0.1 angle^2 + 0.01 |v - v_ref|^2 + 0.001 |w - w_ref|^2))

with the joint weights ``w_j`` of the DeepMimic humanoid (its ``DiffWeight`` values normalised to
sum 1). The reference pose scores 1.
"""

from __future__ import annotations

import numpy as np

from objectives.envs.deepmimic.character import END_EFFECTORS, JOINTS, REV, SPH
from objectives.envs.deepmimic.motion import (
    F_ENDS,
    F_REV_ANGLE,
    F_REV_VEL,
    F_ROOT_ANG,
    F_ROOT_LIN,
    F_ROOT_POS,
    F_ROT,
    F_SPH_VEL,
    FLAT_DIM,
    KinematicState,
)

# DeepMimic humanoid3d "DiffWeight" per link (root, chest, neck, right hip, knee, ankle, shoulder,
# elbow, wrist, left ...), normalised to sum 1 (the port's mJointWeights).
_DIFF_WEIGHT = np.array([1.0, 0.5, 0.3, 0.5, 0.3, 0.2, 0.3, 0.2, 0.0, 0.5, 0.3, 0.2, 0.3, 0.2, 0.0])
_LINK_WEIGHT = _DIFF_WEIGHT / _DIFF_WEIGHT.sum()
_ROOT_WEIGHT = float(_LINK_WEIGHT[0])
_SPH_WEIGHT = _LINK_WEIGHT[[JOINTS[i].link for i in SPH]]  # (S,)
_REV_WEIGHT = _LINK_WEIGHT[[JOINTS[i].link for i in REV]]  # (R,)

# Reward weights and scales (DeepMimic's published code and the port; com term off, as in the port).
REWARD_WEIGHTS = {"pose": 0.5, "velocity": 0.05, "end_effector": 0.15, "root": 0.2}
REWARD_SCALES = {"pose": 2.0, "velocity": 0.1, "end_effector": 40.0, "root": 5.0}
_ROOT_ERR_WEIGHTS = (1.0, 0.1, 0.01, 0.001)  # position, rotation, velocity, angular velocity


_TERMS = ("pose", "velocity", "end_effector", "root")
_TERM_SCALES = np.array([REWARD_SCALES[k] for k in _TERMS])
_TERM_WEIGHTS = np.array([REWARD_WEIGHTS[k] for k in _TERMS]) / sum(REWARD_WEIGHTS.values())


def _reward_matrices() -> tuple[np.ndarray, np.ndarray]:
    """The reward's errors as linear maps: ``errors = W_d2 @ d**2 + W_ang @ angle**2``, with ``d``
    the difference of the flat vectors (FLAT_DIM,) and ``angle`` the rotation angles of the root
    and the spherical joints (1 + S,). Rows: pose, velocity, end effector, root (module
    docstring). Shapes (4, FLAT_DIM), (4, 1 + S)."""
    w_d2 = np.zeros((4, FLAT_DIM))
    w_ang = np.zeros((4, 1 + len(SPH)))
    w_ang[0] = np.concatenate([[_ROOT_WEIGHT], _SPH_WEIGHT])  # pose: rotations
    w_d2[0, F_REV_ANGLE] = _REV_WEIGHT  # pose: revolute angles
    w_d2[1, F_ROOT_ANG] = _ROOT_WEIGHT  # velocity
    w_d2[1, F_SPH_VEL] = np.repeat(_SPH_WEIGHT, 3)
    w_d2[1, F_REV_VEL] = _REV_WEIGHT
    w_d2[2, F_ENDS] = 1.0 / len(END_EFFECTORS)  # end effectors: mean squared distance
    w_pos, w_rot, w_vel, w_ang_vel = _ROOT_ERR_WEIGHTS  # root
    w_d2[3, F_ROOT_POS] = w_pos
    w_ang[3, 0] = w_rot
    w_d2[3, F_ROOT_LIN] = w_vel
    w_d2[3, F_ROOT_ANG] = w_ang_vel
    return w_d2, w_ang


_W_D2, _W_ANG = _reward_matrices()


def reward_flat(sim: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """DeepMimic's imitation reward (module docstring; Peng et al. 2018, eq. 6-10) of the flat
    simulated and reference vectors (FLAT_DIM,): the terms and their weighted sum ``reward``."""
    d = sim - ref
    dots = np.abs((sim[F_ROT] * ref[F_ROT]).reshape(-1, 4).sum(axis=1))
    angle_sq = (2.0 * np.arccos(np.minimum(dots, 1.0))) ** 2  # shortest angles, (1 + S,)
    terms = np.exp(-_TERM_SCALES * (_W_D2 @ (d * d) + _W_ANG @ angle_sq))
    out = dict(zip(_TERMS, terms.tolist(), strict=True))
    out["reward"] = float(_TERM_WEIGHTS @ terms)
    return out


def imitation_reward(
    sim: KinematicState, sim_ends: np.ndarray, ref: KinematicState, ref_ends: np.ndarray
) -> dict[str, float]:
    """DeepMimic's imitation reward of a simulated state against a reference state, given their
    end-effector positions (E, 3): ``{"pose", "velocity", "end_effector", "root", "reward"}``,
    all in [0, 1]."""
    return reward_flat(
        np.concatenate([sim.flat(), np.ravel(sim_ends)]),
        np.concatenate([ref.flat(), np.ravel(ref_ends)]),
    )
