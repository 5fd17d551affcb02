"""GP-UCB at z_max with and without flat coordinates (issue 6, item 0).

Runs ``race.run_one(function, "gp-ucb", seed, 40)`` for seeds 0..n-1 with
``GPUCBSampler(flat_lengthscale=L)`` and prints the cost to regret <= 5 % of the range at z_max
(median, seeds that reached it) and the final regret (median [25 %, 75 %]).

Usage::

    python benchmarks/gpucb_flat.py --function hartmann6 --flat 1.5 none --seeds 10
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable

import numpy as np
import optuna

from optuna_cmfbo import race
from optuna_cmfbo.baselines import GPUCBSampler
from optuna_cmfbo.test_functions import get_function


def measure(function: str, flat: float | None, seeds: int, budget: float) -> str:
    original = race.make_sampler

    def make(
        name: str, seed: int, *, cost: Callable[[np.ndarray], np.ndarray] | None = None
    ) -> optuna.samplers.BaseSampler:
        if name == "gp-ucb":
            return GPUCBSampler(seed=seed, flat_lengthscale=flat)
        return original(name, seed, cost=cost)

    race.make_sampler = make
    try:
        fn = get_function(function)
        target = 0.05 * race._value_range(function)
        regrets, costs = [], []
        for seed in range(seeds):
            run = race.run_one(function, "gp-ucb", seed, budget)
            best = np.fmax.accumulate(np.nan_to_num(run.value, nan=-np.inf))
            regrets.append(float(fn.optimal_value - best[-1]))
            hit = np.nonzero(fn.optimal_value - best <= target)[0]
            costs.append(float(np.cumsum(run.cost)[hit[0]]) if hit.size else np.inf)
    finally:
        race.make_sampler = original
    q = np.quantile(regrets, [0.25, 0.5, 0.75])
    reached = int(np.isfinite(costs).sum())
    return (
        f"| `{function}` | {flat} | {np.median(costs):g} ({reached}/{seeds}) | "
        f"{q[1]:.3g} [{q[0]:.3g}, {q[2]:.3g}] |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--function", required=True)
    parser.add_argument("--flat", nargs="+", default=["1.5", "none"])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--budget", type=float, default=40.0)
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    logging.disable(logging.WARNING)
    print("| function | flat_lengthscale | cost to 5 % | final regret |")
    print("|---|---|---|---|")
    for value in args.flat:
        flat = None if value == "none" else float(value)
        print(measure(args.function, flat, args.seeds, args.budget), flush=True)


if __name__ == "__main__":
    main()
