"""Speed of the morphology environment (policy steps per second, one process, random actions).

Prints, for the default morphology: steps/s with uniform random actions (falls, hence frequent
resets, included) with the assistance on (kp = 200) and off (kp = 0), and, for comparison in the
same run, plain PyBullet stepping of pybullet_data's MJCF humanoid (240 Hz, 4 substeps, torque
control, no reward or observation work), plus the ``uptime`` load average, since other jobs on
the machine change the figures.

    python benchmarks/morphology_env_speed.py [--seconds 5]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pybullet as pb
import pybullet_data

from objectives.envs.morphology.env import MorphologyHumanoidEnv
from objectives.envs.morphology.geometry import JOINT_NAMES


def env_speed(kp: float, seconds: float, seed: int = 0) -> tuple[float, float]:
    """(policy steps/s, mean episode length) with uniform random actions."""
    env = MorphologyHumanoidEnv(kp=kp)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    steps, episodes = 0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        action = rng.uniform(-1.0, 1.0, len(JOINT_NAMES)).astype(np.float32)
        _, _, terminated, truncated, _ = env.step(action)
        steps += 1
        if terminated or truncated:
            episodes += 1
            env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate, steps / max(episodes, 1)


def plain_humanoid_speed(seconds: float, substeps: int = 4) -> float:
    """Policy steps/s of bare PyBullet stepping of mjcf/humanoid_symmetric.xml."""
    c = pb.connect(pb.DIRECT)
    data = pybullet_data.getDataPath()
    pb.setGravity(0, 0, -9.81, physicsClientId=c)
    pb.setTimeStep(1.0 / 240.0, physicsClientId=c)
    pb.loadURDF(os.path.join(data, "plane.urdf"), physicsClientId=c)
    body = pb.loadMJCF(os.path.join(data, "mjcf", "humanoid_symmetric.xml"), physicsClientId=c)[0]
    joints = [
        j
        for j in range(pb.getNumJoints(body, physicsClientId=c))
        if pb.getJointInfo(body, j, physicsClientId=c)[2] == pb.JOINT_REVOLUTE
    ]
    pb.setJointMotorControlArray(
        body, joints, pb.VELOCITY_CONTROL, forces=[0.0] * len(joints), physicsClientId=c
    )
    rng = np.random.default_rng(0)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        torques = (40.0 * rng.uniform(-1.0, 1.0, len(joints))).tolist()
        for _ in range(substeps):
            pb.setJointMotorControlArray(
                body, joints, pb.TORQUE_CONTROL, forces=torques, physicsClientId=c
            )
            pb.stepSimulation(physicsClientId=c)
        pb.getJointStates(body, joints, physicsClientId=c)
        steps += 1
        if steps % 200 == 0:
            pb.resetBasePositionAndOrientation(body, [0, 0, 1.4], [0, 0, 0, 1], physicsClientId=c)
    rate = steps / (time.perf_counter() - start)
    pb.disconnect(physicsClientId=c)
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="duration of each measurement")
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()}")
    for kp in (200.0, 0.0):
        rate, length = env_speed(kp, args.seconds)
        print(
            f"MorphologyHumanoidEnv kp={kp:5.1f}: {rate:7.0f} steps/s (mean episode {length:.0f})"
        )
    print(f"plain MJCF humanoid (4 substeps): {plain_humanoid_speed(args.seconds):7.0f} steps/s")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
