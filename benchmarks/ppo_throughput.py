"""Throughput of PPO training against the environment's own speed (issue 3 figure).

Measures, for a named environment:

1. environment speed alone: one environment, random actions, one process (steps/s), measured
   before and after the PPO runs (the mean is used);
2. for k workers, the machine's capacity right now: k processes stepping one environment each at
   the same time (sum of their steps/s; equals k x env speed on an idle machine);
3. PPO samples/s with k = 1 and 2 worker processes (full iterations: rollout + update), as
   - rollout-only rate: samples / time collecting them (env steps + batched policy inference),
   - overall rate: samples / whole iteration time (the PPO update included),
   with the ratio of each to ``env speed x k`` (the issue's figure asks for >= 0.70) and to the
   capacity of step 2 (the same figure, corrected for other jobs on the machine).

The first PPO iteration (torch warm-up) is not counted. Worker start-up is reported separately.

Usage::

    python benchmarks/ppo_throughput.py pendulum
    python benchmarks/ppo_throughput.py morphology --iterations 3
    python benchmarks/ppo_throughput.py deepmimic --policy-updates 1

Other jobs on the machine change the figures: the script prints ``uptime``'s load average.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import functools
import multiprocessing as mp
import os
import subprocess
import sys
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from objectives.ppo import PPOConfig, PPOTrainer  # noqa: E402

EnvFn = Callable[[int], gym.Env]


def make_pendulum(seed: int) -> gym.Env:
    """gymnasium's Pendulum-v1 (a fallback when the PyBullet envs are not available)."""
    return gym.make("Pendulum-v1")


def env_factory(name: str) -> EnvFn:
    """Picklable ``env_fn(seed)`` for ``name``."""
    if name == "pendulum":
        return make_pendulum
    if name == "morphology":
        from objectives.morphology_env import make_morphology_env

        return functools.partial(make_morphology_env, z=0.0)  # full assistance (kp = 200)
    if name == "deepmimic":
        from objectives import deepmimic_env

        return functools.partial(deepmimic_env.make_deepmimic_env, skill="walk", z=1.0)
    raise ValueError(f"unknown env name={name!r}; known: pendulum, morphology, deepmimic")


def env_speed(env_fn: EnvFn, seconds: float, seed: int = 0) -> float:
    """Steps/s of one environment with uniform random actions (resets included)."""
    env = env_fn(seed)
    rng = np.random.default_rng(seed)
    space = env.action_space
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"action_space must be a Box, got {space!r}")
    low, high = space.low, space.high
    env.reset(seed=seed)
    for _ in range(20):  # warm-up
        env.step(rng.uniform(low, high).astype(np.float32))
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _obs, _r, terminated, truncated, _info = env.step(rng.uniform(low, high).astype(np.float32))
        steps += 1
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def capacity(env_fn: EnvFn, processes: int, seconds: float) -> float:
    """Sum of the steps/s of ``processes`` processes each stepping one env at the same time."""
    ctx = mp.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(processes, mp_context=ctx) as pool:
        futures = [pool.submit(env_speed, env_fn, seconds, i) for i in range(processes)]
        return float(sum(f.result() for f in futures))


def ppo_speed(env_fn: EnvFn, config: PPOConfig, iterations: int) -> dict[str, float]:
    """Samples/s of ``iterations`` PPO iterations after one warm-up iteration."""
    start = time.perf_counter()
    with PPOTrainer(env_fn, config) as trainer:
        startup = time.perf_counter() - start
        trainer.train_iteration()  # warm-up: torch first-call costs
        stats = [trainer.train_iteration() for _ in range(iterations)]
    samples = sum(config.steps_per_env * config.num_envs for _ in stats)
    rollout = sum(s.rollout_seconds for s in stats)
    update = sum(s.update_seconds for s in stats)
    return {
        "startup_s": startup,
        "rollout_rate": samples / rollout,
        "overall_rate": samples / (rollout + update),
        "update_s_per_iter": update / len(stats),
        "rollout_s_per_iter": rollout / len(stats),
    }


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "uptime unavailable"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("env", choices=["pendulum", "morphology", "deepmimic"])
    parser.add_argument("--env-seconds", type=float, default=5.0, help="env speed measurement")
    parser.add_argument("--iterations", type=int, default=3, help="timed PPO iterations")
    parser.add_argument("--samples-per-iteration", type=int, default=4096)
    parser.add_argument("--num-envs", type=int, default=10)
    parser.add_argument("--minibatch-size", type=int, default=256)
    parser.add_argument("--policy-updates", type=int, default=10)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()

    env_fn = env_factory(args.env)
    print(f"env={args.env}  {uptime()}")
    speed_before = env_speed(env_fn, args.env_seconds)
    print(f"environment alone (1 process, random actions): {speed_before:,.0f} steps/s")
    print(
        f"PPO: {args.samples_per_iteration} samples/iteration, {args.num_envs} envs, minibatch "
        f"{args.minibatch_size}, {args.policy_updates} policy updates, {args.iterations} timed "
        "iterations"
    )
    rows = []
    for workers in args.workers:
        config = PPOConfig(
            samples_per_iteration=args.samples_per_iteration,
            num_envs=args.num_envs,
            num_workers=workers,
            minibatch_size=args.minibatch_size,
            policy_updates=args.policy_updates,
        )
        cap = capacity(env_fn, max(workers, 1), args.env_seconds)
        rows.append((workers, cap, ppo_speed(env_fn, config, args.iterations)))
    speed_after = env_speed(env_fn, args.env_seconds)
    speed = 0.5 * (speed_before + speed_after)
    print(f"environment alone again: {speed_after:,.0f} steps/s; mean {speed:,.0f} steps/s")
    print(
        f"{'workers':>7} {'startup s':>9} {'capacity/s':>10} {'rollout/s':>10} {'ratio':>6} "
        f"{'cap.ratio':>9} {'overall/s':>10} {'ratio':>6} {'cap.ratio':>9} {'rollout s/it':>12} "
        f"{'update s/it':>11}"
    )
    for workers, cap, r in rows:
        ideal = speed * max(workers, 1)
        print(
            f"{workers:>7} {r['startup_s']:>9.2f} {cap:>10,.0f} {r['rollout_rate']:>10,.0f} "
            f"{r['rollout_rate'] / ideal:>6.2f} {r['rollout_rate'] / cap:>9.2f} "
            f"{r['overall_rate']:>10,.0f} {r['overall_rate'] / ideal:>6.2f} "
            f"{r['overall_rate'] / cap:>9.2f} {r['rollout_s_per_iter']:>12.2f} "
            f"{r['update_s_per_iter']:>11.2f}"
        )
    print(
        "ratio = rate / (env speed x workers); cap.ratio = rate / capacity (k processes stepping "
        "envs at once, now); workers=0 steps the envs in the trainer's process (k = 1)"
    )
    print(uptime())


if __name__ == "__main__":
    main()
