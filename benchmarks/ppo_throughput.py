"""Throughput of PPO training against the environment's own speed (issues 3 and 12).

Measures, for a named environment:

1. environment speed alone: one environment, random actions, one process (steps/s), measured
   before and after the PPO runs (the mean is used);
2. for k workers, the machine's capacity right now: k processes stepping one environment each at
   the same time (sum of their steps/s; equals k x env speed on an idle machine);
3. PPO samples/s with k = 1 and 2 processes stepping envs (``num_workers=k``: the trainer's
   process steps one group of envs itself, k - 1 spawned workers the others, each process runs
   the policy on its own envs), full iterations (rollout + update), as
   - rollout-only rate: samples / time collecting them (env steps + policy inference),
   - overall rate: samples / whole iteration time (the PPO update included),
   with the ratio of each to ``env speed x k`` (issue 12 asks >= 0.85 for the rollout and >= 0.75
   overall at k = 2) and to the capacity of step 2 (the same figure, corrected for other jobs);
4. the PPO update (``PPOTrainer._update``) against the same update written plainly in the CleanRL
   style (``cleanrl_update``, kept here as the reference), CPU seconds on the same batch;
5. a PROJECTION to 1-16 workers from the measured CPU costs (``projection``): a model, not a
   measurement, labelled as such in the output.

The first PPO iteration (torch warm-up) is not counted. Worker start-up is reported separately.

Usage::

    python benchmarks/ppo_throughput.py pendulum
    python benchmarks/ppo_throughput.py morphology --iterations 3 --mirror-weight 4
    python benchmarks/ppo_throughput.py deepmimic --policy-updates 1

Other jobs on the machine change the figures: the script prints ``uptime``'s load average.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import functools
import multiprocessing as mp
import os
import pickle
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from objectives.rl.config import PPOConfig
from objectives.rl.trainer import PPOTrainer  # noqa: E402

EnvFn = Callable[[int], gym.Env]


def make_pendulum(seed: int) -> gym.Env:
    """gymnasium's Pendulum-v1 (a fallback when the PyBullet envs are not available)."""
    return gym.make("Pendulum-v1")


def env_factory(name: str) -> EnvFn:
    """Picklable ``env_fn(seed)`` for ``name``."""
    if name == "pendulum":
        return make_pendulum
    if name == "morphology":
        from objectives.envs.morphology.env import make_morphology_env

        return functools.partial(make_morphology_env, z=0.0)  # full assistance (kp = 200)
    if name == "deepmimic":
        from objectives.envs.deepmimic import env as deepmimic_env

        return functools.partial(deepmimic_env.make_deepmimic_env, skill="walk", z=1.0)
    raise ValueError(f"unknown env name={name!r}; known: pendulum, morphology, deepmimic")


def env_speed(env_fn: EnvFn, seconds: float, seed: int = 0) -> tuple[float, float]:
    """(steps per wall second, steps per CPU second) of one env with random actions."""
    env = env_fn(seed)
    rng = np.random.default_rng(seed)
    space = env.action_space
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"action_space must be a Box, got {space!r}")
    low, high = space.low, space.high
    env.reset(seed=seed)
    for _ in range(20):  # warm-up
        env.step(rng.uniform(low, high).astype(np.float32))
    steps, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        _obs, _r, terminated, truncated, _info = env.step(rng.uniform(low, high).astype(np.float32))
        steps += 1
        if terminated or truncated:
            env.reset()
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    env.close()
    return steps / wall, steps / cpu


def capacity(env_fn: EnvFn, processes: int, seconds: float) -> float:
    """Sum of the steps/s of ``processes`` processes each stepping one env at the same time."""
    ctx = mp.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(processes, mp_context=ctx) as pool:
        futures = [pool.submit(env_speed, env_fn, seconds, i) for i in range(processes)]
        return float(sum(f.result()[0] for f in futures))


def _cpu_seconds(pid: int | None) -> float:
    """user + system CPU seconds of a live process (Linux /proc), NaN where unavailable."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def ppo_speed(env_fn: EnvFn, config: PPOConfig, iterations: int) -> dict[str, float]:
    """Wall and CPU figures of ``iterations`` PPO iterations after one warm-up iteration."""
    start = time.perf_counter()
    with PPOTrainer(env_fn, config) as trainer:
        startup = time.perf_counter() - start
        trainer.train_iteration()  # warm-up: torch first-call costs
        update_cpu = [0.0]
        update = trainer._update

        def timed_update(batch: Any) -> dict[str, float]:
            c0 = time.process_time()
            out = update(batch)
            update_cpu[0] += time.process_time() - c0
            return out

        trainer._update = timed_update  # type: ignore[method-assign]
        vec_cpu = [0.0]
        vec_rollout = trainer.vec.rollout

        def timed_rollout(policy: Any, steps: int) -> Any:
            c0 = time.process_time()
            out = vec_rollout(policy, steps)
            vec_cpu[0] += time.process_time() - c0
            return out

        trainer.vec.rollout = timed_rollout  # type: ignore[method-assign]
        pids = trainer.vec.worker_pids
        workers_cpu0 = [_cpu_seconds(pid) for pid in pids]
        parent_cpu0 = time.process_time()
        stats = [trainer.train_iteration() for _ in range(iterations)]
        parent_cpu = time.process_time() - parent_cpu0
        workers_cpu = [_cpu_seconds(pid) - c for pid, c in zip(pids, workers_cpu0, strict=True)]
    steps = config.steps_per_env * iterations  # vectorised steps
    samples = steps * config.num_envs
    rollout = sum(s.rollout_seconds for s in stats)
    update_wall = sum(s.update_seconds for s in stats)
    # CPU model of an idle machine with one core per process: the parent steps its own group of
    # envs (plus policy inference, pipes) while the spawned workers step theirs, so a step takes
    # about the busiest process's CPU time; the update runs alone.
    parent_rollout_cpu = parent_cpu - update_cpu[0]
    slowest_worker = max(workers_cpu) if workers_cpu else 0.0
    model_rollout = max(slowest_worker, parent_rollout_cpu)
    return {
        "startup_s": startup,
        "rollout_rate": samples / rollout,
        "overall_rate": samples / (rollout + update_wall),
        "rollout_s_per_iter": rollout / iterations,
        "update_s_per_iter": update_wall / iterations,
        "model_rollout_rate": samples / model_rollout,
        "model_overall_rate": samples / (model_rollout + update_cpu[0]),
        "parent_ms_per_step": 1e3 * parent_rollout_cpu / steps,
        "worker_ms_per_step": 1e3 * slowest_worker / steps,
        "update_cpu_s_per_iter": update_cpu[0] / iterations,
        # This process's CPU in VecEnv.rollout (its envs and their inference; with workers also
        # the transfers) and outside it (critic pass, GAE, policy copy), per iteration.
        "vec_rollout_cpu_s_per_iter": vec_cpu[0] / iterations,
        "serial_cpu_s_per_iter": (parent_rollout_cpu - vec_cpu[0]) / iterations,
        "obs_dim": trainer.obs_dim,
        "act_dim": trainer.act_dim,
        "policy_bytes": len(pickle.dumps(trainer._rollout_policy(np.zeros((1, 1, 1))))),
    }


def cleanrl_update(trainer: PPOTrainer, batch: Any) -> dict[str, float]:
    """The reference: the trainer's update written plainly in the CleanRL style.

    One flattened batch, a minibatch index permutation per epoch (the trainer's generator, so the
    minibatches are the same as ``PPOTrainer._update``'s), ``torch.distributions.Normal`` for the
    log-likelihood, separate forward passes, ``.item()`` per statistic, the actor (with the mirror
    loss) and the critic each stepped with their own optimizer, as the trainer's settings ask
    (CleanRL's ``ppo_continuous_action.py`` shares one optimizer; the trainer's are separate).
    Kept here, not in the library: it is what ``_update`` is measured against.
    """
    import torch

    cfg, actor, critic = trainer.config, trainer.actor, trainer.critic
    norm = trainer.normalizer
    obs_raw = batch.obs.reshape(-1, trainer.obs_dim)
    b_obs = torch.tensor(norm.normalize(obs_raw))
    mirror = trainer.mirror if cfg.mirror_weight > 0 else None
    b_obs_m = None if mirror is None else torch.tensor(norm.normalize(mirror.mirror_obs(obs_raw)))
    b_actions = torch.tensor(batch.actions.reshape(-1, trainer.act_dim))
    b_logprobs = torch.tensor(batch.log_probs.reshape(-1), dtype=torch.float32)
    b_advantages = torch.tensor(batch.advantages.reshape(-1), dtype=torch.float32)
    b_returns = torch.tensor(batch.returns.reshape(-1), dtype=torch.float32)
    batch_size = b_obs.shape[0]
    pg_losses, v_losses = [], []
    for _epoch in range(cfg.policy_updates):
        b_inds = trainer._rng.permutation(batch_size)
        for start in range(0, batch_size, cfg.minibatch_size):
            mb_inds = torch.as_tensor(b_inds[start : start + cfg.minibatch_size])
            action_mean = actor(b_obs[mb_inds])
            probs = torch.distributions.Normal(action_mean, actor.log_std.exp())
            newlogprob = probs.log_prob(b_actions[mb_inds]).sum(1)
            logratio = newlogprob - b_logprobs[mb_inds]
            ratio = logratio.exp()
            mb_advantages = b_advantages[mb_inds]
            if cfg.normalize_advantages and len(mb_inds) > 1:
                mb_advantages = (mb_advantages - mb_advantages.mean()) / (
                    mb_advantages.std() + 1e-8
                )
            pg_loss1 = -mb_advantages * ratio
            pg_loss2 = -mb_advantages * torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip)
            pg_loss = torch.max(pg_loss1, pg_loss2).mean()
            loss = pg_loss - cfg.ent_coef * probs.entropy().sum(1).mean()
            if mirror is not None and b_obs_m is not None:
                mirrored = actor(b_obs_m[mb_inds])[:, torch.as_tensor(mirror.act_perm)]
                sign = torch.as_tensor(mirror.act_sign, dtype=torch.float32)
                loss = (
                    loss + cfg.mirror_weight * ((action_mean - mirrored * sign) ** 2).sum(1).mean()
                )
            trainer.actor_optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(actor.parameters(), cfg.max_grad_norm)
            trainer.actor_optimizer.step()
            newvalue = critic(b_obs[mb_inds])
            v_loss = 0.5 * ((newvalue - b_returns[mb_inds]) ** 2).mean()
            trainer.critic_optimizer.zero_grad()
            v_loss.backward()
            torch.nn.utils.clip_grad_norm_(critic.parameters(), cfg.max_grad_norm)
            trainer.critic_optimizer.step()
            pg_losses.append(pg_loss.item())
            v_losses.append(v_loss.item())
    return {"pg_loss": float(np.mean(pg_losses)), "v_loss": float(np.mean(v_losses))}


def compare_updates(env_fn: EnvFn, config: PPOConfig, repeats: int) -> dict[str, float]:
    """CPU seconds of ``PPOTrainer._update`` and of ``cleanrl_update`` on the same batches.

    One rollout, then ``repeats`` rounds, each timing both updates from the same starting state
    (networks, optimizers, generator restored), in alternating order. Also the largest absolute
    difference of the parameters they reach (the two are the same update up to rounding).
    """
    import copy

    import torch

    with PPOTrainer(env_fn, config) as trainer:
        trainer.train_iteration()  # a trained normaliser and warm torch
        batch = trainer._rollout()
        start = copy.deepcopy(
            (
                trainer.actor.state_dict(),
                trainer.critic.state_dict(),
                trainer.actor_optimizer.state_dict(),
                trainer.critic_optimizer.state_dict(),
                trainer._rng.bit_generator.state,
            )
        )

        ours = (trainer.actor_optimizer, trainer.critic_optimizer)
        plain = (  # the reference steps torch's default (per-tensor) Adam, as CleanRL does
            torch.optim.Adam(
                [{"params": g["params"]} for g in trainer.actor_optimizer.param_groups]
            ),
            torch.optim.Adam(trainer.critic.parameters()),
        )

        def restore(optimizers: tuple[Any, Any]) -> None:
            state = copy.deepcopy(start)
            trainer.actor.load_state_dict(state[0])
            trainer.critic.load_state_dict(state[1])
            for opt, saved in zip(optimizers, state[2:4], strict=True):
                opt.load_state_dict(saved)
                for group in opt.param_groups:
                    group["fused"] = opt is ours[0] or opt is ours[1]
                    group["foreach"] = False
            trainer.actor_optimizer, trainer.critic_optimizer = optimizers
            trainer._rng.bit_generator.state = state[4]

        def params() -> list[Any]:
            return [
                p.detach().clone()
                for p in (*trainer.actor.parameters(), *trainer.critic.parameters())
            ]

        times: dict[str, list[float]] = {"ours": [], "ours_1thread": [], "cleanrl": []}
        walls: dict[str, list[float]] = {name: [] for name in times}
        ends: dict[str, list[Any]] = {}
        previous = torch.get_num_threads()
        torch.set_num_threads(config.torch_threads or previous)
        try:
            for r in range(repeats):
                order = ["ours", "ours_1thread", "cleanrl"]
                for name in order if r % 2 == 0 else order[::-1]:
                    restore(plain if name == "cleanrl" else ours)
                    trainer.config.critic_thread = name == "ours"
                    c0, w0 = time.process_time(), time.perf_counter()
                    if name == "cleanrl":
                        cleanrl_update(trainer, batch)
                    else:
                        trainer._update(batch)
                    times[name].append(time.process_time() - c0)
                    walls[name].append(time.perf_counter() - w0)
                    ends[name] = params()
        finally:
            torch.set_num_threads(previous)
            trainer.actor_optimizer, trainer.critic_optimizer = ours
            trainer.config.critic_thread = config.critic_thread
        same = all(
            torch.equal(a, b) for a, b in zip(ends["ours"], ends["ours_1thread"], strict=True)
        )
        diff = max(
            float((a - b).abs().max()) for a, b in zip(ends["ours"], ends["cleanrl"], strict=True)
        )
    out = {f"{name}_s": float(np.median(t)) for name, t in times.items()}
    out |= {f"{name}_wall_s": float(np.median(t)) for name, t in walls.items()}
    return out | {"max_param_diff": diff, "threads_same_result": float(same)}


def copy_seconds_per_byte() -> float:
    """CPU seconds per byte to pickle and unpickle a float32 array (4 MB), twice over: a stand-in
    for one pipe transfer (the writer's copy and the reader's)."""
    data = {"obs": np.random.default_rng(0).standard_normal(1 << 20, dtype=np.float32)}
    c0 = time.process_time()
    for _ in range(10):
        pickle.loads(pickle.dumps(data, protocol=pickle.HIGHEST_PROTOCOL))
    return 2.0 * (time.process_time() - c0) / (10 * data["obs"].nbytes)


def projection(
    one: dict[str, float],
    cpu_rate: float,
    config: PPOConfig,
    workers: list[int],
    num_envs: int,
    per_byte: float,
) -> list[tuple[int, float, float, float, float]]:
    """CPU-time model of an idle node with one core per rollout process (labelled projection).

    From the 1-worker run: ``c`` = CPU per environment step inside ``VecEnv.rollout`` (physics
    and the policy's inference), ``s`` = the trainer's serial CPU per iteration outside it
    (critic pass, GAE), ``u`` = the update's CPU per iteration; ``x`` = bytes each worker moves
    per iteration (policy in, samples out) times ``per_byte``. With ``num_envs`` environments,
    T = ceil(samples / num_envs) steps and k processes, one iteration takes
    ``ceil(num_envs / k) T c + s + (k - 1) x`` to collect and ``u`` more to update. Rows:
    (k, rollout samples/s, its ratio to k x env speed, overall samples/s, its ratio).
    """
    samples = config.steps_per_env * config.num_envs
    c = one["vec_rollout_cpu_s_per_iter"] / samples
    s, u = one["serial_cpu_s_per_iter"], one["update_cpu_s_per_iter"]
    steps = -(-config.samples_per_iteration // num_envs)
    rows = []
    for k in workers:
        k_envs = -(-num_envs // k)
        result_bytes = steps * k_envs * (4 * (2 * one["obs_dim"] + 2 * one["act_dim"]) + 10)
        noise_bytes = 4 * steps * k_envs * one["act_dim"]
        x = (one["policy_bytes"] + noise_bytes + result_bytes) * per_byte
        collect = k_envs * steps * c + s + (k - 1) * x
        total = steps * num_envs
        ideal = k * cpu_rate
        rows.append(
            (
                k,
                total / collect,
                total / collect / ideal,
                total / (collect + u),
                total / (collect + u) / ideal,
            )
        )
    return rows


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
    parser.add_argument("--mirror-weight", type=float, default=0.0)
    parser.add_argument("--hidden", type=int, nargs="+", default=[128, 128, 128])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument(
        "--update-repeats", type=int, default=3, help="update vs CleanRL-style reference (0: skip)"
    )
    parser.add_argument(
        "--scaling",
        type=int,
        nargs="*",
        default=[1, 2, 4, 8, 16],
        help="worker counts of the projection (needs --workers 1)",
    )
    parser.add_argument(
        "--scaling-envs", type=int, default=16, help="environments in the projection"
    )
    args = parser.parse_args()

    env_fn = env_factory(args.env)
    print(f"env={args.env}  {uptime()}")
    wall_before, cpu_rate = env_speed(env_fn, args.env_seconds)
    print(
        f"environment alone (1 process, random actions): {wall_before:,.0f} steps/s wall, "
        f"{cpu_rate:,.0f} steps per CPU second"
    )
    print(
        f"PPO: {args.samples_per_iteration} samples/iteration, {args.num_envs} envs, minibatch "
        f"{args.minibatch_size}, {args.policy_updates} policy updates, mirror weight "
        f"{args.mirror_weight}, hidden {tuple(args.hidden)}, {args.iterations} timed iterations"
    )
    rows = []
    for workers in args.workers:
        config = PPOConfig(
            samples_per_iteration=args.samples_per_iteration,
            num_envs=args.num_envs,
            num_workers=workers,
            minibatch_size=args.minibatch_size,
            policy_updates=args.policy_updates,
            mirror_weight=args.mirror_weight,
            hidden_sizes=tuple(args.hidden),
        )
        cap = capacity(env_fn, max(workers, 1), args.env_seconds)
        rows.append((workers, cap, ppo_speed(env_fn, config, args.iterations)))
    wall_after, cpu_after = env_speed(env_fn, args.env_seconds)
    speed = 0.5 * (wall_before + wall_after)
    cpu_rate = 0.5 * (cpu_rate + cpu_after)
    print(
        f"environment alone again: {wall_after:,.0f} steps/s wall; mean {speed:,.0f} steps/s "
        f"wall, {cpu_rate:,.0f} steps per CPU second"
    )
    print("\nmeasured (wall clock, this machine with its current load):")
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
    print("\nCPU-time model (an idle machine, one core per worker; insensitive to other jobs):")
    print(
        f"{'workers':>7} {'parent ms/step':>14} {'worker ms/step':>14} {'update CPU s/it':>15} "
        f"{'rollout/s':>10} {'ratio':>6} {'overall/s':>10} {'ratio':>6}"
    )
    for workers, _cap, r in rows:
        ideal = cpu_rate * max(workers, 1)
        print(
            f"{workers:>7} {r['parent_ms_per_step']:>14.2f} {r['worker_ms_per_step']:>14.2f} "
            f"{r['update_cpu_s_per_iter']:>15.2f} {r['model_rollout_rate']:>10,.0f} "
            f"{r['model_rollout_rate'] / ideal:>6.2f} {r['model_overall_rate']:>10,.0f} "
            f"{r['model_overall_rate'] / ideal:>6.2f}"
        )
    print(
        "\nratio = rate / (env speed x workers), issue 12's figure (>= 0.85 rollout, >= 0.75 "
        "overall at 2 workers); cap.ratio = rate / capacity (k processes stepping envs at once, "
        "just before); workers=k: the trainer's process steps one group of envs and k - 1 spawned "
        "workers the others (0 and 1: all in the trainer's process), each running the policy on "
        "its own envs. parent ms/step: its envs, their inference, the critic pass and GAE; "
        "worker = the slowest spawned worker. Model: the rollout costs the busier process (they "
        "run side by side); the update runs while the workers wait."
    )
    base = PPOConfig(
        samples_per_iteration=args.samples_per_iteration,
        num_envs=args.num_envs,
        num_workers=1,
        minibatch_size=args.minibatch_size,
        policy_updates=args.policy_updates,
        mirror_weight=args.mirror_weight,
        hidden_sizes=tuple(args.hidden),
    )
    for workers, _cap, r in rows:
        share = r["update_s_per_iter"] / (r["rollout_s_per_iter"] + r["update_s_per_iter"])
        print(f"update share of an iteration, {workers} worker(s): {share:.2f} (wall)")
    if args.update_repeats > 0:
        cmp = compare_updates(env_fn, base, args.update_repeats)
        print(
            f"\nPPO update per iteration (median of {args.update_repeats}, same batch and start),"
            f" CPU s / wall s: ours {cmp['ours_s']:.3f} / {cmp['ours_wall_s']:.3f} (critic in a"
            f" second thread), ours in one thread {cmp['ours_1thread_s']:.3f} / "
            f"{cmp['ours_1thread_wall_s']:.3f}, CleanRL-style reference {cmp['cleanrl_s']:.3f} /"
            f" {cmp['cleanrl_wall_s']:.3f}; ours / reference: CPU "
            f"{cmp['ours_1thread_s'] / cmp['cleanrl_s']:.2f} (one thread), wall "
            f"{cmp['ours_1thread_wall_s'] / cmp['cleanrl_wall_s']:.2f}; largest parameter "
            f"difference ours - reference {cmp['max_param_diff']:.1e}; two threads = one thread "
            f"bit for bit:"
            f" {bool(cmp['threads_same_result'])}"
        )
    one = next((r for w, _c, r in rows if w == 1), None)
    if args.scaling and one is not None:
        per_byte = copy_seconds_per_byte()
        step_ms = 1e3 * one["vec_rollout_cpu_s_per_iter"] / (base.steps_per_env * base.num_envs)
        print(
            f"\nPROJECTION (CPU-time model, not measured beyond {max(args.workers)} workers): "
            f"an idle node with one core per process, {args.scaling_envs} envs, from the "
            f"1-worker run: {step_ms:.3f} ms CPU per env step (physics + inference), serial "
            f"{one['serial_cpu_s_per_iter']:.3f} s/it, update {one['update_cpu_s_per_iter']:.3f} "
            f"s/it, transfer {1e9 * per_byte:.2f} s/GB, policy {one['policy_bytes'] / 1e6:.2f} MB"
        )
        print(f"{'workers':>7} {'rollout/s':>10} {'ratio':>6} {'overall/s':>10} {'ratio':>6}")
        check = projection(one, cpu_rate, base, args.workers, args.num_envs, per_byte)
        for k, roll, roll_ratio, overall, overall_ratio in projection(
            one, cpu_rate, base, args.scaling, args.scaling_envs, per_byte
        ):
            print(
                f"{k:>7} {roll:>10,.0f} {roll_ratio:>6.2f} {overall:>10,.0f} {overall_ratio:>6.2f}"
            )
        print(f"the model at the measured worker counts ({args.num_envs} envs), for comparison:")
        for k, roll, roll_ratio, overall, overall_ratio in check:
            print(
                f"{k:>7} {roll:>10,.0f} {roll_ratio:>6.2f} {overall:>10,.0f} {overall_ratio:>6.2f}"
            )
    print(uptime())


if __name__ == "__main__":
    main()
