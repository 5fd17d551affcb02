"""Tests for objectives/envs/morphology/env.py: the morphology humanoid, assistance, curriculum."""

from __future__ import annotations

import functools
import math
import pickle
import warnings
from collections.abc import Iterator

import numpy as np
import pybullet as pb
import pytest
from gymnasium.utils.env_checker import check_env

from objectives.envs.morphology.assistance import kp_of_z
from objectives.envs.morphology.env import (
    PHYSICS_HZ,
    REWARD_SCALE,
    MorphologyHumanoidEnv,
    evaluate,
    make_morphology_env,
)
from objectives.envs.morphology.geometry import (
    DEFAULT_MORPHOLOGY,
    JOINT_GEARS,
    JOINT_NAMES,
    MORPHOLOGY_BOUNDS,
    MORPHOLOGY_NAMES,
    OBS_NAMES,
)

DENSITY = 1000.0  # MJCF default density that PyBullet's loader applies


@pytest.fixture
def env() -> Iterator[MorphologyHumanoidEnv]:
    e = MorphologyHumanoidEnv(reset_noise=0.0)
    yield e
    e.close()


def _capsule_volume(r: float, length: float) -> float:
    return math.pi * r * r * length + 4.0 / 3.0 * math.pi * r**3


def _masses(env: MorphologyHumanoidEnv) -> dict[str, float]:
    c = env._client
    out = {"pelvis": pb.getDynamicsInfo(env.robot, -1, physicsClientId=c)[0]}
    for name, link in env.link_indices.items():
        out[name] = pb.getDynamicsInfo(env.robot, link, physicsClientId=c)[0]
    return out


def _morph(**factors: float) -> np.ndarray:
    x = DEFAULT_MORPHOLOGY.copy()
    for name, value in factors.items():
        x[MORPHOLOGY_NAMES.index(name)] = value
    return x


# ----- morphology vector -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "value"), [("thigh_length", 2.5), ("foot_radius", 0.4), ("torso_length", math.nan)]
)
def test_out_of_range_morphology_raises_naming_number(name: str, value: float) -> None:
    x = _morph(**{name: value})
    with pytest.raises(ValueError, match=name) as info:
        MorphologyHumanoidEnv(x)
    assert repr(value) in str(info.value)


def test_bounds_are_accepted() -> None:
    low = [MORPHOLOGY_BOUNDS[n][0] for n in MORPHOLOGY_NAMES]
    high = [MORPHOLOGY_BOUNDS[n][1] for n in MORPHOLOGY_NAMES]
    for x in (low, high):
        e = MorphologyHumanoidEnv(x)
        obs, _ = e.reset(seed=0)
        assert np.all(np.isfinite(obs))
        e.close()


# ----- mass follows volume -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("factor_name", "factor", "link"),
    [
        ("thigh_length", 2.0, "right_thigh"),
        ("thigh_radius", 1.5, "left_thigh"),
        ("knee_length", 0.5, "right_shin"),
        ("foot_radius", 0.5, "left_foot"),
        ("pelvis_length", 2.0, "pelvis"),
        ("waist_radius", 1.5, "waist"),
    ],
)
def test_mass_ratio_equals_volume_ratio(factor_name: str, factor: float, link: str) -> None:
    base = MorphologyHumanoidEnv()
    scaled = MorphologyHumanoidEnv(_morph(**{factor_name: factor}))
    part = factor_name.split("_")[0]
    r0, l0 = base.geometry.radius(part), base.geometry.length(part)
    r1, l1 = scaled.geometry.radius(part), scaled.geometry.length(part)
    # the factor scales exactly the named size
    kind = factor_name.split("_")[1]
    assert (l1 / l0 if kind == "length" else r1 / r0) == pytest.approx(factor)
    assert (r1 / r0 if kind == "length" else l1 / l0) == pytest.approx(1.0)
    m0, m1 = _masses(base)[link], _masses(scaled)[link]
    assert m1 / m0 == pytest.approx(_capsule_volume(r1, l1) / _capsule_volume(r0, l0), rel=1e-6)
    assert m0 == pytest.approx(DENSITY * _capsule_volume(r0, l0), rel=1e-6)
    # the other links are unchanged
    others = {k: v for k, v in _masses(scaled).items() if k not in (link, _mirror(link))}
    for k, v in others.items():
        assert v == pytest.approx(_masses(base)[k])
    base.close()
    scaled.close()


def _mirror(name: str) -> str:
    if name.startswith("right_"):
        return "left_" + name[6:]
    return "right_" + name[5:] if name.startswith("left_") else name


def test_torso_mass_includes_fixed_head() -> None:
    e1, e2 = MorphologyHumanoidEnv(), MorphologyHumanoidEnv(_morph(torso_length=2.0))
    g1, g2 = e1.geometry, e2.geometry
    head = _masses(e1)["torso"] - DENSITY * _capsule_volume(g1.radius("torso"), g1.length("torso"))
    head2 = _masses(e2)["torso"] - DENSITY * _capsule_volume(g2.radius("torso"), g2.length("torso"))
    assert head > 0.0 and head2 == pytest.approx(head, rel=1e-6)
    assert e1.total_mass == pytest.approx(sum(_masses(e1).values()))  # no hidden masses
    e1.close()
    e2.close()


# ----- symmetry ----------------------------------------------------------------------------


def test_left_and_right_legs_identical() -> None:
    x = np.linspace(0.4, 1.4, 12)  # an asymmetric-looking but valid morphology
    e = MorphologyHumanoidEnv(x, reset_noise=0.0)
    e.reset(seed=0)
    c = e._client
    for part in ("thigh", "shin", "foot"):
        right = pb.getDynamicsInfo(e.robot, e.link_indices[f"right_{part}"], physicsClientId=c)
        left = pb.getDynamicsInfo(e.robot, e.link_indices[f"left_{part}"], physicsClientId=c)
        assert right[0] == pytest.approx(left[0])
        np.testing.assert_allclose(right[2], left[2])
        pos_r = pb.getLinkState(e.robot, e.link_indices[f"right_{part}"], physicsClientId=c)[0]
        pos_l = pb.getLinkState(e.robot, e.link_indices[f"left_{part}"], physicsClientId=c)[0]
        np.testing.assert_allclose(pos_r, [pos_l[0], -pos_l[1], pos_l[2]], atol=1e-9)
    for name in JOINT_NAMES:
        if not name.startswith("right_"):
            continue
        ir = pb.getJointInfo(e.robot, e.joint_indices[JOINT_NAMES.index(name)], physicsClientId=c)
        il = pb.getJointInfo(
            e.robot, e.joint_indices[JOINT_NAMES.index(_mirror(name))], physicsClientId=c
        )
        assert (ir[8], ir[9]) == pytest.approx((il[8], il[9]))  # limits
        ax_r, ax_l = np.array(ir[13]), np.array(il[13])
        assert abs(ax_r @ ax_l) == pytest.approx(1.0)  # same axis up to the mirror flip
    e.close()


def test_mirror_is_an_involution(env: MorphologyHumanoidEnv) -> None:
    m = env.mirror
    assert m.obs_perm.shape == (len(OBS_NAMES),) and m.act_perm.shape == (len(JOINT_NAMES),)
    np.testing.assert_array_equal(m.obs_perm[m.obs_perm], np.arange(len(OBS_NAMES)))
    np.testing.assert_array_equal(m.obs_sign * m.obs_sign[m.obs_perm], 1.0)
    np.testing.assert_array_equal(m.act_perm[m.act_perm], np.arange(len(JOINT_NAMES)))
    assert m.act_perm[JOINT_NAMES.index("right_knee")] == JOINT_NAMES.index("left_knee")


def test_mirror_maps_symmetric_state_to_itself(env: MorphologyHumanoidEnv) -> None:
    obs, _ = env.reset(seed=0)
    m = env.mirror
    np.testing.assert_allclose(obs[m.obs_perm] * m.obs_sign, obs, atol=1e-6)
    # and a symmetric action keeps it symmetric
    a = np.zeros(len(JOINT_NAMES), dtype=np.float32)
    a[JOINT_NAMES.index("right_hip_y")] = a[JOINT_NAMES.index("left_hip_y")] = -0.3
    a[JOINT_NAMES.index("abdomen_y")] = 0.2
    for _ in range(3):
        obs, *_ = env.step(a)
    np.testing.assert_allclose(obs[m.obs_perm] * m.obs_sign, obs, atol=1e-4)


def test_mirrored_actions_give_mirrored_observations() -> None:
    e1, e2 = MorphologyHumanoidEnv(reset_noise=0.0), MorphologyHumanoidEnv(reset_noise=0.0)
    e1.reset(seed=0)
    e2.reset(seed=0)
    m = e1.mirror
    rng = np.random.default_rng(0)
    for _ in range(4):
        a = rng.uniform(-0.5, 0.5, len(JOINT_NAMES)).astype(np.float32)
        o1, r1, *_ = e1.step(a)
        o2, r2, *_ = e2.step(a[m.act_perm] * m.act_sign)
        np.testing.assert_allclose(o2, o1[m.obs_perm] * m.obs_sign, atol=2e-3)
        assert r2 == pytest.approx(r1, abs=1e-3)
    e1.close()
    e2.close()


# ----- gymnasium API -----------------------------------------------------------------------


def test_gymnasium_env_checker_passes() -> None:
    e = MorphologyHumanoidEnv(render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unbounded Box and "no spec" notices
        check_env(e, skip_render_check=False)
    frame = e.render()
    assert frame is not None and frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 0  # not a blank image
    e.close()


def test_same_seed_same_trajectory() -> None:
    e = MorphologyHumanoidEnv()
    runs = []
    for _ in range(2):
        obs, _ = e.reset(seed=3)
        traj = [obs]
        for t in range(5):
            obs, *_ = e.step(np.full(len(JOINT_NAMES), 0.1 * t, dtype=np.float32))
            traj.append(obs)
        runs.append(np.array(traj))
    np.testing.assert_array_equal(runs[0], runs[1])
    other, _ = e.reset(seed=4)
    assert not np.array_equal(other, runs[0][0])
    e.close()


def test_truncates_at_max_episode_steps() -> None:
    e = MorphologyHumanoidEnv(max_episode_steps=3, kp=200.0)
    e.reset(seed=0)
    flags = [e.step(np.zeros(len(JOINT_NAMES), dtype=np.float32))[2:4] for _ in range(3)]
    assert flags[:2] == [(False, False), (False, False)]
    assert flags[2] == (False, True)
    e.close()


def test_fall_terminates_with_fail(env: MorphologyHumanoidEnv) -> None:
    env.reset(seed=0)
    c = env._client
    lying = pb.getQuaternionFromEuler([math.pi / 2, 0.0, 0.0])  # on its side, pelvis ~ ankles
    pb.resetBasePositionAndOrientation(env.robot, [0, 0, 0.2], lying, physicsClientId=c)
    _, reward, terminated, truncated, info = env.step(np.zeros(len(JOINT_NAMES), np.float32))
    assert terminated and not truncated and info["fail"] is True
    assert reward < 0.0  # the -1 "tall" term replaces the +2 bonus


def test_standing_reward_is_the_scaled_tall_bonus(env: MorphologyHumanoidEnv) -> None:
    env.set_curriculum(kp=200.0)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.zeros(len(JOINT_NAMES), np.float32))
    assert not terminated and info["fail"] is False
    # zero action: no energy; standing still: tiny progress; upright: no posture penalty
    assert reward == pytest.approx(REWARD_SCALE * 2.0, abs=0.05)


def test_forward_motion_is_rewarded(env: MorphologyHumanoidEnv) -> None:
    env.set_curriculum(kp=200.0)
    rewards = []
    for vx in (0.0, 1.0):
        env.reset(seed=0)
        c = env._client
        pb.resetBaseVelocity(env.robot, [vx, 0, 0], [0, 0, 0], physicsClientId=c)
        rewards.append(env.step(np.zeros(len(JOINT_NAMES), np.float32))[1])
    assert rewards[1] - rewards[0] == pytest.approx(REWARD_SCALE * 1.0, rel=0.3)


def test_env_factory_is_picklable() -> None:
    fn = functools.partial(make_morphology_env, morphology=_morph(foot_length=1.5), z=0.5)
    e = pickle.loads(pickle.dumps(fn))(7)
    assert isinstance(e, MorphologyHumanoidEnv) and e.kp == pytest.approx(kp_of_z(0.5))
    assert e.geometry.length("foot") == pytest.approx(
        1.5 * MorphologyHumanoidEnv().geometry.length("foot")
    )
    e.close()


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="z="):
        MorphologyHumanoidEnv(z=1.5)
    with pytest.raises(ValueError, match="render_mode"):
        MorphologyHumanoidEnv(render_mode="human")
    e = MorphologyHumanoidEnv()
    with pytest.raises(ValueError, match="kp="):
        e.set_curriculum(kp=-1.0)
    with pytest.raises(ValueError, match="max_episode_steps"):
        e.set_curriculum(max_episode_steps=10)
    e.close()


# ----- stable-PD assistance -----------------------------------------------------------------


def test_root_assist_follows_stable_pd_on_known_state(env: MorphologyHumanoidEnv) -> None:
    env.set_curriculum(kp=120.0)
    env.reset(seed=0)
    c = env._client
    roll, pitch = 0.1, -0.05
    orn = pb.getQuaternionFromEuler([roll, pitch, 0.3])
    pb.resetBasePositionAndOrientation(env.robot, [0.2, 0.04, 1.0], orn, physicsClientId=c)
    pb.resetBaseVelocity(env.robot, [0.5, -0.3, 0.0], [0.2, -0.4, 0.7], physicsClientId=c)
    # hand computation: tilt rotation vector from world z to the pelvis z axis
    up = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]
    axis = np.cross([0.0, 0.0, 1.0], up)
    angle = math.acos(up[2])
    tilt = axis / np.linalg.norm(axis) * angle
    q = np.array([tilt[0], tilt[1], 0.04])
    qdot = np.array([0.2, -0.4, -0.3])
    kp = kd = 120.0
    dt = 1.0 / PHYSICS_HZ
    inertia = env.assist_inertia()
    tau_pd = -kp * (q + qdot * dt) - kd * qdot
    qddot = np.linalg.solve(inertia + kd * dt * np.eye(3), tau_pd)
    expected = tau_pd - kd * qddot * dt
    np.testing.assert_allclose(env.assist_wrench(), expected, rtol=1e-9, atol=1e-9)
    assert np.all(np.sign(env.assist_wrench()) == np.sign(tau_pd))  # it pushes back


def test_assist_inertia_is_between_pelvis_and_whole_body(env: MorphologyHumanoidEnv) -> None:
    env.reset(seed=0)
    inertia = env.assist_inertia()
    np.testing.assert_allclose(inertia, inertia.T, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(inertia) > 0)
    pelvis_mass = _masses(env)["pelvis"]
    assert pelvis_mass < inertia[2, 2] < env.total_mass  # lateral effective mass


def test_root_assist_vanishes_at_z_one() -> None:
    e = MorphologyHumanoidEnv(z=1.0)
    assert e.kp == 0.0
    e.reset(seed=0)
    c = e._client
    orn = pb.getQuaternionFromEuler([0.3, 0.2, 0.0])
    pb.resetBasePositionAndOrientation(e.robot, [0.0, 0.3, 1.0], orn, physicsClientId=c)
    pb.resetBaseVelocity(e.robot, [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], physicsClientId=c)
    np.testing.assert_array_equal(e.assist_wrench(), 0.0)
    e.close()


def test_assist_resists_tipping_over() -> None:
    tilts = []
    for kp in (200.0, 0.0):
        e = MorphologyHumanoidEnv(kp=kp, reset_noise=0.0)
        e.reset(seed=0)
        pb.resetBaseVelocity(e.robot, [0, 0.3, 0], [1.5, 0, 0], physicsClientId=e._client)
        for _ in range(14):
            obs, *_ = e.step(np.zeros(len(JOINT_NAMES), np.float32))
        tilts.append(abs(obs[OBS_NAMES.index("root_roll")]))
        e.close()
    assert tilts[0] < 0.5 * tilts[1]


def test_set_curriculum_takes_effect_at_next_reset(env: MorphologyHumanoidEnv) -> None:
    env.reset(seed=0)
    assert env.kp == pytest.approx(kp_of_z(0.0))
    env.set_curriculum(kp=50.0)
    assert env.kp == pytest.approx(200.0)
    _, info = env.reset(seed=0)
    assert env.kp == pytest.approx(50.0) and info["kp"] == pytest.approx(50.0)


# ----- curriculum ----------------------------------------------------------------------------


# ----- evaluation ----------------------------------------------------------------------------


def test_evaluate_is_normalised_return_with_zero_after_fall() -> None:
    def zero(obs: np.ndarray) -> np.ndarray:
        return np.zeros(len(JOINT_NAMES), dtype=np.float32)

    e = MorphologyHumanoidEnv(z=0.5, max_episode_steps=60)
    e.set_curriculum(kp=10.0)  # evaluation must use kp(z) instead, and restore this afterwards
    steps = 60
    f = evaluate(e, zero, z=0.5, steps=steps, seed=1)
    assert e._pending_kp == pytest.approx(10.0)  # restored
    # by hand: same seed, kp(z), sum of rewards until the fall, divided by all steps
    e.set_curriculum(kp=kp_of_z(0.5))
    e.reset(seed=1)
    total, n = 0.0, 0
    for n in range(1, steps + 1):  # noqa: B007
        _, r, terminated, _, _ = e.step(zero(np.zeros(1)))
        total += r
        if terminated:
            break
    assert n < steps  # a limp character falls within the episode
    assert f == pytest.approx(total / steps)
    assert 0.0 < f < REWARD_SCALE * 2.0 * n / steps + 1e-9
    e.close()


def test_evaluate_from_morphology_and_bad_arguments() -> None:
    def zero(obs: np.ndarray) -> np.ndarray:
        return np.zeros(len(JOINT_NAMES), dtype=np.float32)

    f = evaluate(_morph(thigh_length=1.2), zero, z=1.0, steps=20)
    assert math.isfinite(f)
    with pytest.raises(ValueError, match="thigh_length"):
        evaluate(_morph(thigh_length=3.0), zero, z=1.0, steps=20)
    e = MorphologyHumanoidEnv(max_episode_steps=10)
    with pytest.raises(ValueError, match="steps"):
        evaluate(e, zero, z=1.0, steps=20)
    e.close()


# ----- actuation -----------------------------------------------------------------------------


def test_joint_strength_scales_with_total_mass() -> None:
    base = MorphologyHumanoidEnv()
    big = MorphologyHumanoidEnv(_morph(thigh_radius=1.5, torso_length=2.0))
    fixed = MorphologyHumanoidEnv(_morph(thigh_radius=1.5, torso_length=2.0), strength="fixed")
    np.testing.assert_allclose(base.joint_gears, JOINT_GEARS)
    assert big.total_mass > 1.2 * base.total_mass
    np.testing.assert_allclose(big.joint_gears / base.joint_gears, big.total_mass / base.total_mass)
    np.testing.assert_allclose(fixed.joint_gears, JOINT_GEARS)
    assert big.total_mass == pytest.approx(DENSITY * big.geometry.total_volume(), rel=1e-6)
    for e in (base, big, fixed):
        e.close()
    with pytest.raises(ValueError, match="strength"):
        MorphologyHumanoidEnv(strength="strong")


def test_action_is_torque_times_gear(monkeypatch: pytest.MonkeyPatch) -> None:
    e = MorphologyHumanoidEnv(_morph(knee_length=1.4))
    e.reset(seed=0)
    sent: list[list[float]] = []
    original = pb.setJointMotorControlArray

    def record(body: int, joints: list[int], mode: int, **kwargs: object) -> None:
        if mode == pb.TORQUE_CONTROL:
            assert joints == e.joint_indices
            sent.append(list(kwargs["forces"]))  # type: ignore[call-overload]
        original(body, joints, mode, **kwargs)

    monkeypatch.setattr(pb, "setJointMotorControlArray", record)
    a = np.linspace(-1.5, 0.9, len(JOINT_NAMES)).astype(np.float32)  # first ones clipped to -1
    e.step(a)
    assert len(sent) == 4  # every physics substep (PyBullet clears torques after each)
    for forces in sent:
        np.testing.assert_allclose(forces, np.clip(a, -1, 1) * e.joint_gears, rtol=1e-6)
    e.close()
