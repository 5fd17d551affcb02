"""Speed of the DeepMimic environment against pybullet's shipped port, side by side.

Measures policy steps per second on one core (both are single-threaded; per wall-clock second and
per CPU second of the process, the latter less sensitive to other processes on the machine) of

- ``port``: ``PyBulletDeepMimicEnv`` of ``pybullet_envs.deep_mimic`` stepped as its gym wrapper
  does (reward, action, 8 physics updates that re-pose its kinematic reference at every substep,
  state, fall check), and
- ``ours``: ``objectives.envs.deepmimic.env.DeepMimicEnv``,

with the same actions (``random``: uniform in [-1, 1]; ``tracking``: PD targets on the reference
pose, longer episodes), resets included, after a warm-up round, in alternating rounds so that both
see the same machine load. Then a consistency check: both from the same start with the same
actions, the simulated characters' states and the reward terms compared.

Run: ``python benchmarks/deepmimic_speed.py [--seconds 3] [--rounds 3] [--skill walk] [--core N]``

pybullet_envs' ``__init__`` imports the retired ``gym`` package; the script loads the
``pybullet_envs.deep_mimic`` sub-package without it.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import os
import statistics
import sys
import time
import types
from collections.abc import Callable, Iterator
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pybullet  # noqa: E402
import pybullet_data  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from objectives.envs.deepmimic.character import ACTION_DIM, JOINT_LINKS  # noqa: E402
from objectives.envs.deepmimic.env import _END_EFFECTOR_ROWS, DeepMimicEnv  # noqa: E402
from objectives.envs.deepmimic.reward import imitation_reward  # noqa: E402


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence stdout and stderr at the file-descriptor level (pybullet's C code prints)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


def _load_port() -> Any:
    """The port's ``pybullet_deep_mimic_env`` module, without ``pybullet_envs/__init__``."""
    if "pybullet_envs" not in sys.modules:
        spec = importlib.util.find_spec("pybullet_envs")
        if spec is None or spec.submodule_search_locations is None:
            raise SystemExit("pybullet_envs is not installed")
        package = types.ModuleType("pybullet_envs")
        package.__path__ = list(spec.submodule_search_locations)
        sys.modules["pybullet_envs"] = package
    from pybullet_envs.deep_mimic.env import pybullet_deep_mimic_env

    return pybullet_deep_mimic_env


class PortRunner:
    """The shipped port, stepped like its gym wrapper (HumanoidDeepBulletEnv.step)."""

    def __init__(self, skill: str, random_start: bool = True) -> None:
        module = _load_port()
        from pybullet_utils.arg_parser import ArgParser

        args = ArgParser()
        args.load_file(f"{pybullet_data.getDataPath()}/args/train_humanoid3d_{skill}_args.txt")
        strategy = module.InitializationStrategy
        with _quiet():
            self.env = module.PyBulletDeepMimicEnv(
                args,
                enable_draw=False,
                init_strategy=strategy.RANDOM if random_start else strategy.START,
            )
        self.mean = -self.env.build_action_offset(0)
        self.std = 1.0 / self.env.build_action_scale(0)

    @property
    def time(self) -> float:
        return float(self.env.t)

    def reset(self) -> None:
        self.env.reset()

    def step(self, action: np.ndarray) -> tuple[float, bool]:
        """One policy step; returns the port's reward (of the state before the action) and
        whether the episode ended (fall, or its 20 s limit)."""
        reward = self.env.calc_reward(0)
        self.env.set_action(0, (np.clip(action, -1, 1) * self.std + self.mean).tolist())
        for _ in range(8):
            self.env.update(1.0 / 240.0)
        self.env.record_state(0)
        return reward, bool(self.env.is_episode_end())


class OursRunner:
    def __init__(self, skill: str, random_start: bool = True) -> None:
        with _quiet():
            self.env = DeepMimicEnv(skill, random_start=random_start)
        self.env.reset(seed=0)

    @property
    def time(self) -> float:
        return self.env.time

    def reset(self) -> None:
        self.env.reset()

    def step(self, action: np.ndarray) -> tuple[float, bool]:
        _, reward, terminated, truncated, _ = self.env.step(action)
        return reward, terminated or truncated


def _measure(
    runner: PortRunner | OursRunner, policy: Callable[[float], np.ndarray], seconds: float
) -> tuple[float, float, float]:
    """Policy steps per wall-clock second and per CPU second of this process (resets included),
    and the mean episode length, over ``seconds`` of wall-clock time."""
    runner.reset()
    steps = episodes = 0
    start, cpu_start = time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        _, done = runner.step(policy(runner.time))
        steps += 1
        if done:
            episodes += 1
            runner.reset()
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return steps / wall, steps / cpu, steps / max(episodes, 1)


def _speed(args: argparse.Namespace) -> None:
    port, ours = PortRunner(args.skill), OursRunner(args.skill)
    rng = np.random.default_rng(0)
    tracking_actions: dict[int, np.ndarray] = {}

    def tracking(t: float) -> np.ndarray:
        """PD targets on the reference one policy step ahead (cached: the policy's own cost is
        kept out of the measurement, as for the random actions)."""
        tick = round(t * 240.0)
        if tick not in tracking_actions:
            ref = ours.env.reference_state(tick / 240.0 + 1.0 / 30.0)
            tracking_actions[tick] = ours.env.pose_action(ref)
        return tracking_actions[tick]

    for tick in range(int(ours.env.clip.cycle_time * 240) + 8 * 700):  # warm: both runners' times
        tracking(tick / 240.0)
    random_actions = rng.uniform(-1.0, 1.0, (4096, ACTION_DIM))
    counter = iter(range(1 << 62))
    policies: dict[str, Callable[[float], np.ndarray]] = {
        "random": lambda t: random_actions[next(counter) % len(random_actions)],
        "tracking": tracking,
    }
    print(f"skill={args.skill}, {args.rounds} alternating rounds of {args.seconds:g} s each")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for name, policy in policies.items():
        wall: dict[str, list[float]] = {"port": [], "ours": []}
        cpu: dict[str, list[float]] = {"port": [], "ours": []}
        lengths: dict[str, list[float]] = {"port": [], "ours": []}
        for runner in (port, ours):  # warm-up, not recorded
            _measure(runner, policy, min(args.seconds, 1.0))
        for _ in range(args.rounds):
            for label, runner in (("port", port), ("ours", ours)):
                rate, cpu_rate, length = _measure(runner, policy, args.seconds)
                wall[label].append(rate)
                cpu[label].append(cpu_rate)
                lengths[label].append(length)
        med_wall = {k: statistics.median(v) for k, v in wall.items()}
        med_cpu = {k: statistics.median(v) for k, v in cpu.items()}
        for label in ("port", "ours"):
            print(
                f"  {name:8s} {label}: {med_wall[label]:6.0f} policy steps/s wall-clock, "
                f"{med_cpu[label]:6.0f} per CPU second (medians of "
                f"{', '.join(f'{r:.0f}' for r in wall[label])} / "
                f"{', '.join(f'{r:.0f}' for r in cpu[label])}), "
                f"mean episode {statistics.mean(lengths[label]):.1f} steps"
            )
        print(
            f"  {name:8s} ratio ours / port: {med_wall['ours'] / med_wall['port']:.2f} wall-clock, "
            f"{med_cpu['ours'] / med_cpu['port']:.2f} CPU"
        )
    full, floor = _floor(ours.env, 2000)
    print(
        f"  CPU per policy step (random actions): ours {full:.0f} us, of which pybullet's stable "
        f"PD + physics + fall check + resets alone {floor:.0f} us ({floor / full:.0%})"
    )
    print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


def _floor(env: DeepMimicEnv, steps: int) -> tuple[float, float]:
    """CPU microseconds per policy step of our env, and of what pybullet must do anyway: 8 stable
    PD commands and 8 physics steps, the fall check and the resets (same random actions)."""
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (steps, ACTION_DIM))
    c, body = env._sim, env._body

    def run(full: bool) -> float:
        env.reset(seed=0)
        start = time.process_time()
        for action in actions:
            if full:
                _, _, terminated, truncated, _ = env.step(action)
                done = terminated or truncated
            else:
                targets = env._pd_targets(action)
                for _ in range(8):
                    c.setJointMotorControlMultiDofArray(
                        body,
                        JOINT_LINKS,
                        pybullet.STABLE_PD_CONTROL,
                        targetPositions=targets,
                        targetVelocities=env._pd_zero_vel,
                        forces=env._pd_forces,
                        positionGains=env._pd_gains,
                        velocityGains=env._pd_damping,
                    )
                    c.stepSimulation()
                done = env._fell()
            if done:
                env.reset()
        return (time.process_time() - start) / steps * 1e6

    return run(True), run(False)


def _port_style_terms(env: DeepMimicEnv) -> dict[str, float]:
    """Our reward terms with the port's two departures from DeepMimic put back: reference joint
    velocities read as zero (the port reads them from its kinematic body, where pybullet keeps
    none), and simulated end effectors from link states without forward kinematics (one
    physics step old)."""
    ref = env.reference_state()
    ref = ref.replace(sph_vel=np.zeros_like(ref.sph_vel), rev_vel=np.zeros_like(ref.rev_vel))
    stale = env._sim.getLinkStates(env._body, _END_EFFECTOR_ROWS)
    return imitation_reward(
        env.sim_state(), np.array([s[0] for s in stale]), ref, env.end_effector_positions(ref)
    )


def _consistency(args: argparse.Namespace) -> None:
    port, ours = PortRunner(args.skill, random_start=False), OursRunner(args.skill, False)
    port.reset()
    ours.env.reset(options={"start_time": 0.0})
    pc = port.env._pybullet_client
    sim_model = port.env._humanoid._sim_model
    rng = np.random.default_rng(1)
    base_diff, obs_diff, reward_diff, port_style_diff = [], [], [], []
    for _ in range(args.check_steps):
        action = rng.uniform(-1.0, 1.0, ACTION_DIM) * 0.3
        # The port's reward at the start of step k + 1 is the reward of the state after step k.
        _, port_done = port.step(action)
        obs, reward, terminated, _, _ = ours.env.step(action)
        port_reward = port.env.calc_reward(0)
        base_port = np.array(pc.getBasePositionAndOrientation(sim_model)[0])
        base_ours = np.array(ours.env._sim.getBasePositionAndOrientation(ours.env._body)[0])
        base_diff.append(float(np.abs(base_port - base_ours).max()))
        obs_diff.append(float(np.abs(np.array(port.env.record_state(0)) - obs).max()))
        reward_diff.append(abs(port_reward - reward))
        port_style_diff.append(abs(port_reward - _port_style_terms(ours.env)["reward"]))
        if port_done or terminated:
            break
    print(f"consistency, {len(base_diff)} steps from t=0 with the same actions:")
    print(f"  max |base position difference|: {max(base_diff):.1e} m")
    print(f"  max |observation difference|:   {max(obs_diff):.1e}")
    print(f"  mean |reward difference|:       {statistics.mean(reward_diff):.4f} (ours vs port)")
    print(
        f"  mean |reward difference|:       {statistics.mean(port_style_diff):.5f} (ours with the "
        "port's zero reference joint velocities and stale end effectors, vs port)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--skill", default="walk")
    parser.add_argument("--seconds", type=float, default=3.0, help="per round and runner")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--check-steps", type=int, default=30)
    parser.add_argument("--core", type=int, default=None, help="pin the process to this core")
    args = parser.parse_args()
    if args.core is not None:
        os.sched_setaffinity(0, {args.core})
    _speed(args)
    _consistency(args)


if __name__ == "__main__":
    main()
