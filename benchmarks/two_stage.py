"""A hand-set two-stage multi-fidelity strategy on a race function: how cheap can the target be?

Item 4 of issue 6 asks CMFBO for half of GPSampler's cost to 5 % regret on the
curriculum-shaped functions. This measures what a simple strategy that is told the right
fidelity reaches, noise-free: stage 1 runs Optuna's GPSampler (5 random start-up trials) on
f(x, z1) alone for n1 trials (cost n1 lambda(z1)); stage 2 evaluates the k best x of stage 1
at z_max (enqueued) and goes on with GPSampler at z_max from those k trials (no random
start-up). The cost to regret <= ``--fraction`` of the range is counted as the race counts it
(full evaluations, the best z_max value so far, budget ``--budget``). Every (z1, n1) of the
grid runs on the same seeds; the best cell of the grid is chosen after the fact, so its median
is optimistic (an oracle's choice of fidelity and length).

Usage::

    OMP_NUM_THREADS=1 python benchmarks/two_stage.py --function curriculum --seeds 10 \\
        --first-seed 10 --z1 0.4,0.6,0.8 --n1 10,15,20 --k 3
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import optuna
from pooled_seeds import figure

from optuna_cmfbo import race
from optuna_cmfbo.test_functions import get_function


def run_two_stage(
    function: str, seed: int, z1: float, n1: int, k: int, budget: float, fraction: float
) -> float:
    """The cost (full evaluations) at which the best z_max value reached the target; inf if
    not within ``budget``."""
    fn = get_function(function)
    threshold = float(fn.optimal_value) - race.regret_target(function, fraction)
    names = [f"x_{i}" for i in range(fn.dim)]
    lo, hi = fn.bounds[:, 0], fn.bounds[:, 1]

    def x_of(trial: optuna.Trial) -> np.ndarray:
        return np.array([[trial.suggest_float(n, lo[i], hi[i]) for i, n in enumerate(names)]])

    first = optuna.create_study(direction="maximize", sampler=optuna.samplers.GPSampler(seed=seed))
    first.optimize(lambda t: float(fn.value(x_of(t), z1)[0]), n_trials=n1)
    spent = n1 * float(fn.cost(z1)[0])
    full = float(fn.cost(1.0)[0])
    if spent >= budget * full:
        return math.inf
    second = optuna.create_study(  # no random start-up: the k trials are its start
        direction="maximize",
        sampler=optuna.samplers.GPSampler(seed=seed + 1_000_003, n_startup_trials=k),
    )
    ranked = sorted(
        first.trials,
        key=lambda t: float(t.value) if t.value is not None else -np.inf,
        reverse=True,
    )
    for done in ranked[:k]:
        second.enqueue_trial(done.params)
    while spent + full <= budget * full + 1e-9:
        trial = second.ask()
        value = float(fn.value(x_of(trial), 1.0)[0])
        second.tell(trial, value)
        spent += full
        if value >= threshold:
            return spent / full
    return math.inf


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--function", default="curriculum")
    parser.add_argument("--first-seed", type=int, default=10)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--z1", default="0.4,0.6,0.8", help="stage-1 fidelities, comma-separated")
    parser.add_argument("--n1", default="10,15,20", help="stage-1 trial counts, comma-separated")
    parser.add_argument("--k", type=int, default=3, help="stage-1 points evaluated at z_max")
    parser.add_argument("--budget", type=float, default=40.0)
    parser.add_argument("--fraction", type=float, default=0.05)
    args = parser.parse_args()
    z1s = [float(v) for v in args.z1.split(",")]
    n1s = [int(v) for v in args.n1.split(",")]
    for z1 in z1s:
        if not 0.0 <= z1 < 1.0:
            parser.error(f"--z1 values must be in [0, 1), got {z1}")
    if args.k < 1 or any(n < args.k for n in n1s):
        parser.error(f"--k must be >= 1 and <= every --n1, got k={args.k}, n1={n1s}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(
        f"{args.function}: two stages (GPSampler at z1 for n1 trials, its {args.k} best at "
        f"z_max, then GPSampler at z_max), cost to regret <= {args.fraction:g} x range, "
        f"budget {args.budget:g}, seeds {seeds[0]}-{seeds[-1]}"
    )
    print("| z1 | n1 | cost per seed | median [25 %, 75 %] (reached) |")
    print("|---|---|---|---|")
    for z1 in z1s:
        for n1 in n1s:
            costs = [
                run_two_stage(args.function, s, z1, n1, args.k, args.budget, args.fraction)
                for s in seeds
            ]
            q = race.Quartiles.of(costs)
            shown = ", ".join(figure(c) for c in costs)
            print(
                f"| {z1:g} | {n1} | {shown} | {figure(q.median)} [{figure(q.q25)}, "
                f"{figure(q.q75)}] ({q.n_finite}/{q.n_runs}) |",
                flush=True,
            )


if __name__ == "__main__":
    main()
