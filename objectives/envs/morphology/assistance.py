"""The hand-of-God assistance of the morphology task: stable PD on the pelvis and its curriculum.

Assistance (paper 4.1.2; SPEC 4.1): stable PD (Tan et al. 2011) on three pelvis coordinates,
``q = (tilt_x, tilt_y, y)`` (rotation vector from world up to the pelvis's up axis, and lateral
position; targets 0) with ``qdot = (omega_x, omega_y, v_y)`` (world frame), applied as a world
torque and force on the pelvis at every 240 Hz physics step; qddot is estimated implicitly with
the pelvis's operational-space inertia from PyBullet's mass matrix (see :func:`stable_pd`).

The gain is the curriculum (Yu et al. 2018): ``kp(z) = 200 - 200 z``, ``kd = kp``;
:class:`AssistCurriculum` anneals it from kp(0) to kp(z) over training.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Protocol

import numpy as np

_logger = logging.getLogger(__name__)


def kp_of_z(z: float) -> float:
    """Stable-PD assistance gain at difficulty z (paper 4.1.2): ``kp(z) = 200 - 200 z``."""
    check_z(z)
    return KP_MAX * (1.0 - float(z))


def check_z(z: float) -> None:
    if not (0.0 <= z <= 1.0):
        raise ValueError(f"z must be in [0, 1], got z={z!r}")


KP_MAX = 200.0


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
        check_z(z)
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
