"""Tests for objectives/envs/morphology/assistance.py: stable PD, kp(z), the curriculum."""

from __future__ import annotations

import pickle
from dataclasses import dataclass

import numpy as np
import pytest

from objectives.envs.morphology.assistance import AssistCurriculum, kp_of_z, stable_pd


def test_stable_pd_formula() -> None:
    q, qdot, kp, dt = np.array([0.1, -0.2]), np.array([-0.5, 0.3]), 150.0, 0.01
    inertia = np.array([[2.0, 0.3], [0.3, 1.0]])
    tau_pd = -kp * (q + qdot * dt) - kp * qdot
    qddot = np.linalg.solve(inertia + kp * dt * np.eye(2), tau_pd)
    expected = tau_pd - kp * qddot * dt
    np.testing.assert_allclose(stable_pd(q, qdot, kp, kp, dt, inertia), expected)
    # 1-D: the implicit term makes it weaker than plain PD, in the same direction
    one = stable_pd(q[:1], qdot[:1], kp, kp, dt, inertia[:1, :1])[0]
    assert 0 < one / tau_pd[0] < 1
    # a position target shifts q (SPEC: -kp (q + qdot dt - q_target))
    shifted = stable_pd(q + 1.0, qdot, kp, kp, dt, inertia, q_target=1.0)
    np.testing.assert_allclose(shifted, expected)


def test_kp_of_z() -> None:
    assert kp_of_z(0.0) == 200.0 and kp_of_z(1.0) == 0.0 and kp_of_z(0.25) == 150.0
    with pytest.raises(ValueError, match="z="):
        kp_of_z(-0.1)


@dataclass
class _Stats:
    iteration: int = 0
    samples: int = 0
    mean_return: float = 0.0
    mean_step_reward: float = 0.5
    fail_rate: float = 0.0
    episodes: int = 10
    seconds: float = 0.0


@pytest.mark.parametrize("z", [0.3, 0.9, 1.0])
def test_curriculum_anneals_to_kp_z_and_never_below(z: float) -> None:
    cur = AssistCurriculum(z)
    assert cur.env_params() == {"kp": pytest.approx(kp_of_z(0.0))}
    seen = [cur.kp]
    for i in range(60):
        cur.update(_Stats(iteration=i))
        seen.append(cur.env_params()["kp"])
    assert all(b <= a for a, b in zip(seen, seen[1:], strict=False))  # monotone
    assert min(seen) == pytest.approx(kp_of_z(z)) and cur.done
    assert all(k >= kp_of_z(z) - 1e-12 for k in seen)
    assert len(set(seen)) > 2  # gradual, not one jump


def test_curriculum_holds_while_failing_or_worse() -> None:
    cur = AssistCurriculum(1.0, max_fail_rate=0.2, reward_fraction=0.7)
    cur.update(_Stats(fail_rate=0.5))
    assert cur.kp == 200.0  # too many falls
    cur.update(_Stats(fail_rate=0.1, mean_step_reward=0.6))
    assert cur.kp == pytest.approx(150.0) and cur.reference_reward == pytest.approx(0.6)
    cur.update(_Stats(fail_rate=0.0, mean_step_reward=0.3))  # below 0.7 * 0.6
    assert cur.kp == pytest.approx(150.0)
    cur.update(_Stats(fail_rate=0.0, mean_step_reward=0.45, episodes=0))
    assert cur.kp == pytest.approx(112.5)


def test_curriculum_z_zero_stays_at_kp0() -> None:
    cur = AssistCurriculum(0.0)
    assert cur.done
    cur.update(_Stats())
    assert cur.kp == 200.0


def test_curriculum_state_dict_round_trip() -> None:
    a = AssistCurriculum(0.5, min_iterations=2)
    for i in range(5):
        a.update(_Stats(iteration=i, mean_step_reward=0.4 + 0.01 * i))
    b = AssistCurriculum(0.5, min_iterations=2)
    b.load_state_dict(pickle.loads(pickle.dumps(a.state_dict())))
    for i in range(5, 9):
        a.update(_Stats(iteration=i))
        b.update(_Stats(iteration=i))
        assert a.env_params() == b.env_params()
    with pytest.raises(ValueError, match="z="):
        AssistCurriculum(0.2).load_state_dict(a.state_dict())


def test_curriculum_bad_arguments() -> None:
    with pytest.raises(ValueError, match="decay"):
        AssistCurriculum(0.5, decay=1.5)
    with pytest.raises(ValueError, match="z="):
        AssistCurriculum(2.0)


def test_curriculum_max_level_iterations_forces_progress() -> None:
    cur = AssistCurriculum(1.0, max_level_iterations=3)
    kps = []
    for i in range(12):
        cur.update(_Stats(iteration=i, fail_rate=1.0))  # never good enough
        kps.append(cur.kp)
    assert kps[:2] == [200.0, 200.0] and kps[2] == pytest.approx(150.0)
    assert kps[5] == pytest.approx(112.5) and kps[-1] < kps[5]
    assert AssistCurriculum(1.0).kp == 200.0
    held = AssistCurriculum(1.0)
    for i in range(12):
        held.update(_Stats(iteration=i, fail_rate=1.0))
    assert held.kp == 200.0  # Yu et al.'s rule alone waits for performance
    with pytest.raises(ValueError, match="max_level_iterations"):
        AssistCurriculum(0.5, min_iterations=3, max_level_iterations=2)
