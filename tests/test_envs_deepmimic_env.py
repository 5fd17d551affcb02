"""Tests of objectives/envs/deepmimic/env.py: the DeepMimic imitation environment, curriculum."""

from __future__ import annotations

import functools
import importlib
import importlib.util
import math
import pickle
import sys
import types
from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pybullet
import pytest
from gymnasium.utils.env_checker import check_env

from objectives.envs.deepmimic.character import ACTION_DIM, END_EFFECTORS, OBS_DIM
from objectives.envs.deepmimic.curriculum import episode_steps
from objectives.envs.deepmimic.env import DeepMimicEnv, make_deepmimic_env
from objectives.envs.deepmimic.motion import DEFAULT_SKILLS, known_skills
from objectives.envs.deepmimic.quaternion import quat_angle, quat_from_axis_angle, quat_mul

TERMS = ("pose", "velocity", "end_effector", "root")


@pytest.fixture(scope="module")
def walk() -> Iterator[DeepMimicEnv]:
    env = DeepMimicEnv("walk")
    yield env
    env.close()


# -- gymnasium API ----------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:.*infinity:UserWarning")  # velocities are unbounded
@pytest.mark.filterwarnings("ignore:.*alternative render modes:UserWarning")
def test_gymnasium_env_checker_passes() -> None:
    env = DeepMimicEnv("walk", z=0.0, render_mode="rgb_array", render_width=32, render_height=24)
    try:
        check_env(env, skip_render_check=False)
    finally:
        env.close()


def test_spaces(walk: DeepMimicEnv) -> None:
    assert isinstance(walk.action_space, gym.spaces.Box)
    assert walk.action_space.shape == (ACTION_DIM,) == (36,)
    assert np.all(walk.action_space.low == -1.0) and np.all(walk.action_space.high == 1.0)
    obs, _ = walk.reset(seed=3)
    assert obs.shape == (OBS_DIM,) == (197,) and obs.dtype == np.float32
    # phase in [0, 1), root height, then per link position (3) and (w, x, y, z) with w >= 0.
    assert 0.0 <= obs[0] < 1.0
    assert obs[1] == pytest.approx(walk.reference_state().root_pos[1], abs=1e-6)
    pose = obs[2 : 2 + 7 * 15].reshape(15, 7)
    assert np.all(pose[:, 3] >= 0.0)
    np.testing.assert_allclose(np.linalg.norm(pose[:, 3:7], axis=1), 1.0, atol=1e-5)


def test_unknown_skill_lists_known_ones() -> None:
    with pytest.raises(ValueError, match="skill='moonwalk'") as info:
        DeepMimicEnv("moonwalk")
    for skill in DEFAULT_SKILLS:
        assert skill in str(info.value)
    assert set(DEFAULT_SKILLS) <= set(known_skills())


@pytest.mark.parametrize("bad", [-0.1, 1.5])
def test_bad_z_is_value_error(bad: float) -> None:
    with pytest.raises(ValueError, match="z="):
        DeepMimicEnv("walk", z=bad)


def test_factory_is_picklable_and_seeded() -> None:
    env_fn = pickle.loads(pickle.dumps(functools.partial(make_deepmimic_env, skill="walk", z=0.5)))
    a, b = env_fn(7), env_fn(7)
    try:
        assert a.max_episode_steps == episode_steps(0.5)
        assert a.time == b.time  # same seed, same random start
        oa = a.step(np.zeros(ACTION_DIM))[0]
        ob = b.step(np.zeros(ACTION_DIM))[0]
        np.testing.assert_array_equal(oa, ob)
    finally:
        a.close()
        b.close()


def test_episode_does_not_depend_on_previous_episodes(walk: DeepMimicEnv) -> None:
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (6, ACTION_DIM))

    def rollout() -> np.ndarray:
        walk.reset(options={"start_time": 0.4})
        return np.array([walk.step(a)[1] for a in actions])

    first = rollout()
    walk.reset(seed=1)
    for a in np.random.default_rng(1).uniform(-1, 1, (15, ACTION_DIM)):  # a different history
        if walk.step(a)[2]:
            break
    np.testing.assert_array_equal(rollout(), first)


def test_render_rgb_array() -> None:
    env = DeepMimicEnv("walk", render_mode="rgb_array", render_width=64, render_height=48)
    try:
        env.reset(seed=0)
        frame = env.render()
        assert frame is not None and frame.shape == (48, 64, 3) and frame.dtype == np.uint8
        assert frame.std() > 0  # not a blank image
    finally:
        env.close()


# -- motion clip --------------------------------------------------------------------------


# -- reward ------------------------------------------------------------------------------------


@pytest.mark.parametrize("skill", DEFAULT_SKILLS)
def test_reference_state_scores_one(skill: str) -> None:
    env = DeepMimicEnv(skill)
    try:
        for t in (0.0, 0.31, 1.7):
            env.reset(options={"start_time": t})
            terms = env.reward_terms()
            for name in (*TERMS, "reward"):
                assert terms[name] == pytest.approx(1.0, abs=1e-6), (skill, t, name)
    finally:
        env.close()


def _perturbed(env: DeepMimicEnv, angle: float) -> dict[str, float]:
    """Reward terms with every spherical joint rotated by ``angle`` about x from the reference."""
    env.reset(options={"start_time": 0.5})
    ref = env.reference_state()
    turn = quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.asarray(angle))
    env.set_state(ref.replace(sph_rot=quat_mul(ref.sph_rot, turn)))
    return env.reward_terms()


def test_pose_term_decreases_with_perturbation(walk: DeepMimicEnv) -> None:
    angles = [0.0, 0.05, 0.1, 0.2, 0.4]
    terms = [_perturbed(walk, a) for a in angles]
    pose = [t["pose"] for t in terms]
    assert pose[0] == pytest.approx(1.0, abs=1e-6)
    assert all(a > b for a, b in zip(pose, pose[1:], strict=False))
    assert all(t["reward"] < 1.0 for t in terms[1:])
    # pose error = sum of the spherical joints' weights * angle^2 (module docstring)
    weight = -math.log(pose[2]) / (2.0 * 0.1**2)
    assert weight == pytest.approx(-math.log(pose[1]) / (2.0 * 0.05**2), rel=1e-3)
    # the joint velocities and the root are unchanged, the end effectors move
    assert terms[-1]["root"] == pytest.approx(1.0, abs=1e-6)
    assert terms[-1]["velocity"] == pytest.approx(1.0, abs=1e-6)
    assert terms[-1]["end_effector"] < terms[1]["end_effector"] < 1.0


def test_other_terms_react_to_their_errors(walk: DeepMimicEnv) -> None:
    walk.reset(options={"start_time": 0.5})
    ref = walk.reference_state()
    walk.set_state(ref.replace(sph_vel=ref.sph_vel + 1.0))
    t = walk.reward_terms()
    assert t["velocity"] < 1.0 and t["pose"] == pytest.approx(1.0, abs=1e-6)
    walk.set_state(ref.replace(root_pos=ref.root_pos + np.array([0.1, 0.0, 0.0])))
    t = walk.reward_terms()
    # root error 0.1^2 (root weight 1), scale 5; end effectors moved by 0.1 too, scale 40
    assert t["root"] == pytest.approx(math.exp(-5.0 * 0.01), rel=1e-4)
    assert t["end_effector"] == pytest.approx(math.exp(-40.0 * 0.01), rel=1e-4)
    assert t["pose"] == pytest.approx(1.0, abs=1e-6)


def test_reference_end_effectors_match_simulated_links(walk: DeepMimicEnv) -> None:
    walk.reset(options={"start_time": 0.9})
    ref = walk.reference_state()
    links = walk._sim.getLinkStates(walk._body, END_EFFECTORS, computeForwardKinematics=1)
    np.testing.assert_allclose(
        walk.end_effector_positions(ref), np.array([s[0] for s in links]), atol=1e-9
    )


def test_step_reward_is_reward_against_reference_at_new_time(walk: DeepMimicEnv) -> None:
    walk.reset(options={"start_time": 0.2})
    _, reward, _, _, info = walk.step(np.zeros(ACTION_DIM))
    assert walk.time == pytest.approx(0.2 + 1 / 30)
    assert info["reward_terms"]["reward"] == reward
    assert walk.reward_terms()["reward"] == pytest.approx(reward, abs=1e-12)
    assert 0.0 < reward < 1.0


# -- termination and episode length -------------------------------------------------------


def test_fall_terminates(walk: DeepMimicEnv) -> None:
    walk.reset(options={"start_time": 0.0})
    ref = walk.reference_state()
    # lying on its back, a little above the ground
    lying = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.asarray(math.pi / 2))
    walk.set_state(
        ref.replace(
            root_pos=np.array([0.0, 0.15, 0.0]),
            root_rot=quat_mul(lying, ref.root_rot),
            root_lin_vel=np.zeros(3),
        )
    )
    _, _, terminated, truncated, info = walk.step(np.zeros(ACTION_DIM))
    assert terminated and not truncated and info["fail"]


def test_standing_start_does_not_terminate(walk: DeepMimicEnv) -> None:
    walk.reset(options={"start_time": 0.0})
    _, _, terminated, _, info = walk.step(np.zeros(ACTION_DIM))
    assert not terminated and not info["fail"]


def test_truncation_at_curriculum_length_from_next_reset() -> None:
    env = DeepMimicEnv("walk", z=0.0)
    try:
        assert env.max_episode_steps == 30
        env.reset(seed=0)
        env.set_curriculum(max_episode_steps=2)
        assert env.max_episode_steps == 30  # takes effect at the next reset
        env.reset(options={"start_time": 0.0})
        assert env.max_episode_steps == 2
        assert not env.step(np.zeros(ACTION_DIM))[3]
        _, _, terminated, truncated, info = env.step(np.zeros(ACTION_DIM))
        assert truncated and not terminated and not info["fail"]
        with pytest.raises(ValueError, match="max_episode_steps"):
            env.set_curriculum(max_episode_steps=0)
        with pytest.raises(ValueError, match="kp"):
            env.set_curriculum(kp=1.0)
    finally:
        env.close()


# -- curriculum -----------------------------------------------------------------------------


# -- observation, actions, and the shipped port ------------------------------------------------


def test_observation_ignores_heading_and_horizontal_position(walk: DeepMimicEnv) -> None:
    walk.reset(options={"start_time": 0.6})
    ref = walk.reference_state()
    before = walk.observation()
    yaw = quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.asarray(1.1))
    r = np.array(pybullet.getMatrixFromQuaternion(yaw.tolist())).reshape(3, 3)
    walk.set_state(
        ref.replace(
            root_pos=r @ ref.root_pos + np.array([3.0, 0.0, -2.0]),
            root_rot=quat_mul(yaw, ref.root_rot),
            root_lin_vel=r @ ref.root_lin_vel,
            root_ang_vel=r @ ref.root_ang_vel,
        )
    )
    np.testing.assert_allclose(walk.observation(), before, atol=1e-5)


def test_pose_action_targets_the_pose(walk: DeepMimicEnv) -> None:
    ref = walk.reference_state(0.45)
    action = walk.pose_action(ref)
    assert action.shape == (ACTION_DIM,) and np.all(np.abs(action) <= 1.0)
    targets = walk._pd_targets(action)
    sph = np.array([t for t in targets if len(t) == 4])
    rev = np.array([t[0] for t in targets if len(t) == 1])
    np.testing.assert_allclose(quat_angle(sph, ref.sph_rot), 0.0, atol=1e-6)
    np.testing.assert_allclose(rev, ref.rev_angle, atol=1e-12)


def _port_module() -> types.ModuleType:
    """pybullet's DeepMimic port, loaded without pybullet_envs/__init__ (it imports ``gym``)."""
    if "pybullet_envs" not in sys.modules:
        spec = importlib.util.find_spec("pybullet_envs")
        assert spec is not None and spec.submodule_search_locations is not None
        package = types.ModuleType("pybullet_envs")
        package.__path__ = list(spec.submodule_search_locations)
        sys.modules["pybullet_envs"] = package
    return importlib.import_module("pybullet_envs.deep_mimic.env.pybullet_deep_mimic_env")


def test_dynamics_observation_and_action_map_match_the_shipped_port(
    walk: DeepMimicEnv, capsys: pytest.CaptureFixture[str]
) -> None:
    from pybullet_data import getDataPath
    from pybullet_utils.arg_parser import ArgParser

    port_module = _port_module()
    args = ArgParser()
    args.load_file(f"{getDataPath()}/args/train_humanoid3d_walk_args.txt")
    start = port_module.InitializationStrategy.START
    port = port_module.PyBulletDeepMimicEnv(args, enable_draw=False, init_strategy=start)
    capsys.readouterr()  # the port prints
    mean, std = -port.build_action_offset(0), 1.0 / port.build_action_scale(0)
    obs = walk.reset(options={"start_time": 0.0})[0]
    np.testing.assert_allclose(obs, port.record_state(0), atol=1e-3)
    model = port._humanoid._sim_model
    rng = np.random.default_rng(0)
    for _ in range(4):
        action = rng.uniform(-0.3, 0.3, ACTION_DIM)
        port.set_action(0, (action * std + mean).tolist())
        for _ in range(8):
            port.update(1.0 / 240.0)
        obs = walk.step(action)[0]
        ours = walk._sim.getBasePositionAndOrientation(walk._body)[0]
        theirs = port._pybullet_client.getBasePositionAndOrientation(model)[0]
        np.testing.assert_allclose(ours, theirs, atol=1e-5)
        np.testing.assert_allclose(obs, port.record_state(0), atol=1e-2)
    port._pybullet_client.disconnect()
