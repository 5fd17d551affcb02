"""Learning benchmark: does PPO training at the ``study`` preset's scale learn, for both objectives,
and how do DeepMimic walk's Table 3 optimum and the author defaults compare for equal samples?

Prints figures (no assertions) and writes CSV learning curves and PNG plots to ``--out``:

1. Morphology (unscaled humanoid, z = 1): f(x, 1) of the untrained policy and after the study
   preset's per-trial cap of training, and the mean training episode return of the first and
   last iterations.
2. DeepMimic walk (z = 1), the Table 3 walk configuration: the same figures.
3. DeepMimic walk, Table 3 ``walk-optimum`` against ``default`` (Table 1) for ``--samples``
   samples each, same seed: both curves in one PNG.

Run:  python benchmarks/learning.py --out bench_learning [--samples 150000] [--parts 1,2,3]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

import numpy as np


def _untrained_morphology(seed: int) -> float:
    from objectives.envs.morphology.env import MorphologyHumanoidEnv, evaluate, make_morphology_env
    from objectives.envs.morphology.geometry import DEFAULT_MORPHOLOGY
    from objectives.rl.trainer import PPOTrainer
    from objectives.tasks.morphology import morphology_ppo_config
    from objectives.tasks.presets import morphology_preset

    p = morphology_preset("study")
    config = morphology_ppo_config(p, seed=seed, num_workers=0)
    env = MorphologyHumanoidEnv(DEFAULT_MORPHOLOGY, z=1.0, max_episode_steps=p.episode_steps)
    with PPOTrainer(make_morphology_env, config) as trainer:
        return evaluate(env, trainer.act, 1.0, episodes=p.eval_episodes, steps=p.episode_steps)


def _untrained_deepmimic(config_name: str, seed: int) -> float:
    import functools
    import math

    from objectives.envs.deepmimic.env import episode_steps
    from objectives.rl.trainer import PPOTrainer
    from objectives.tasks import configs
    from objectives.tasks.deepmimic import deepmimic_ppo_config, make_env
    from objectives.tasks.presets import deepmimic_preset

    p = deepmimic_preset("study", "walk")
    config = deepmimic_ppo_config(configs.get_config(config_name), p, seed=seed, num_workers=0)
    env_fn = functools.partial(make_env, skill="walk", z=1.0)
    horizon = episode_steps(1.0)
    with PPOTrainer(env_fn, config) as trainer:
        env = env_fn(seed)
        episodes = trainer.evaluate_episodes(env, p.eval_episodes, seed=seed, max_steps=horizon)
        env.close()
    # f at N_sample = 0: the sample-efficiency factor is 1.
    return sum(e.episode_return for e in episodes) / (len(episodes) * horizon) * math.exp(0.0)


def _first_last(history: list[Any]) -> tuple[float, float]:
    returns = [s.mean_return for s in history if np.isfinite(s.mean_return)]
    return (returns[0], returns[-1]) if returns else (float("nan"), float("nan"))


def part_morphology(out: Path, seed: int) -> None:
    from objectives.reporting import curves
    from objectives.tasks.morphology import train_morphology

    untrained = _untrained_morphology(seed)
    start = time.perf_counter()
    result = train_morphology([1.0] * 12, z=1.0, preset="study", seed=seed, early_stop=False)
    seconds = time.perf_counter() - start
    first, last = _first_last(result.history)
    curves.write_curve_csv(result.history, out / "morphology_study.csv")
    curves.plot_curves({"morphology, z = 1": result.history}, out / "morphology_study.png")
    print(
        f"morphology z=1: f untrained {untrained:.4f} -> trained {result.value:.4f} after "
        f"{result.train_samples} samples ({seconds:.0f} s, "
        f"{result.train_samples / seconds:.0f} samples/s); training episode return "
        f"{first:.2f} -> {last:.2f}; assistance {result.curriculum_state.get('kp')}",
        flush=True,
    )


def part_deepmimic(out: Path, seed: int) -> None:
    from objectives.reporting import curves
    from objectives.tasks import configs
    from objectives.tasks.deepmimic import train_deepmimic

    untrained = _untrained_deepmimic("walk-optimum", seed)
    start = time.perf_counter()
    result = train_deepmimic(
        configs.get_config("walk-optimum"), z=1.0, preset="study", seed=seed, early_stop=False
    )
    seconds = time.perf_counter() - start
    first, last = _first_last(result.history)
    curves.write_curve_csv(result.history, out / "deepmimic_walk_study.csv")
    curves.plot_curves({"walk-optimum, z = 1": result.history}, out / "deepmimic_walk_study.png")
    print(
        f"deepmimic walk z=1 (walk-optimum): f untrained {untrained:.4f} -> trained "
        f"{result.value:.4f} after {result.train_samples} samples ({seconds:.0f} s, "
        f"{result.train_samples / seconds:.0f} samples/s); training episode return "
        f"{first:.2f} -> {last:.2f}; episode length limit {result.curriculum_state.get('steps')}",
        flush=True,
    )


def part_compare(out: Path, samples: int, seed: int) -> None:
    from objectives.reporting import curves
    from objectives.tasks import configs
    from objectives.tasks.deepmimic import train_deepmimic

    histories = {}
    for name in ("default", "walk-optimum"):
        start = time.perf_counter()
        result = train_deepmimic(
            configs.get_config(name),
            z=1.0,
            preset="study",
            seed=seed,
            max_samples=samples,
            early_stop=False,
        )
        seconds = time.perf_counter() - start
        first, last = _first_last(result.history)
        histories[name] = result.history
        curves.write_curve_csv(result.history, out / f"walk_{name}.csv")
        print(
            f"deepmimic walk {name:12s}: {result.train_samples} samples in {seconds:.0f} s; "
            f"episode return {first:.2f} -> {last:.2f}; f(x, 1) = {result.value:.4f}; "
            f"final episode length limit {result.curriculum_state.get('steps')}",
            flush=True,
        )
    for y in ("mean_return", "mean_episode_length"):
        curves.plot_curves(
            histories, out / f"walk_default_vs_optimum_{y}.png", y=y, title="DeepMimic walk, z = 1"
        )
    _print_sample_ratios(*_curve(histories["default"]), *_curve(histories["walk-optimum"]))


def _curve(history: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    samples = np.array([float(s.samples) for s in history])
    returns = np.array([float(s.mean_return) for s in history])
    return samples, returns


def _samples_to_reach(samples: np.ndarray, returns: np.ndarray, target: float) -> float:
    """Samples at which the 5-iteration moving average of the return first reaches ``target``."""
    window = min(5, len(returns))
    smooth = np.convolve(returns, np.ones(window) / window, mode="valid")
    hit = np.flatnonzero(smooth >= target)
    return float(samples[window - 1 + hit[0]]) if hit.size else float("nan")


def _print_sample_ratios(
    s_default: np.ndarray, r_default: np.ndarray, s_opt: np.ndarray, r_opt: np.ndarray
) -> None:
    """How many times fewer samples Table 3 needs to reach the defaults' return levels.

    Targets are 50 %, 75 % and 100 % of the defaults' gain over the untrained return (first
    iteration), measured on the 5-iteration moving average.
    """
    start = r_default[0]
    final = float(np.convolve(r_default, np.ones(5) / 5, mode="valid")[-1])
    for fraction in (0.5, 0.75, 1.0):
        target = start + fraction * (final - start)
        n_default = _samples_to_reach(s_default, r_default, target)
        n_opt = _samples_to_reach(s_opt, r_opt, target)
        print(
            f"return {target:6.2f} ({fraction:.0%} of the defaults' gain): default "
            f"{n_default:,.0f} samples, walk-optimum {n_opt:,.0f} samples, "
            f"ratio {n_default / n_opt:.2f}",
            flush=True,
        )


def part_ratios_from_csv(out: Path) -> None:
    """Recompute the sample ratios of part 3 from its CSVs in ``out`` (no training)."""
    import csv

    loaded = []
    for name in ("default", "walk-optimum"):
        with open(out / f"walk_{name}.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        loaded.append(np.array([float(r["samples"]) for r in rows]))
        loaded.append(np.array([float(r["mean_return"]) for r in rows]))
    _print_sample_ratios(*loaded)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bench_learning")
    parser.add_argument("--samples", type=int, default=150_000, help="part 3, per configuration")
    parser.add_argument(
        "--parts", default="1,2,3", help="comma list; 4 = part 3's ratios from its CSVs in --out"
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    parts = {int(p) for p in args.parts.split(",")}
    print(f"load average at start: {os.getloadavg()}", flush=True)
    if 1 in parts:
        part_morphology(out, args.seed)
    if 2 in parts:
        part_deepmimic(out, args.seed)
    if 3 in parts:
        part_compare(out, args.samples, args.seed)
    if 4 in parts:
        part_ratios_from_csv(out)
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":  # rollout workers are spawned processes: keep the guard
    main()
