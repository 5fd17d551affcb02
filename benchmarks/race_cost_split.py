"""Where each seed's cost went until it reached a regret target: z = 0, 0 < z < 1 and z_max.

Reads a race's per-trial CSV (``race_<function>[_noise<x>]_trials.csv``, written by ``cmfbo race``
and ``benchmarks/race_merge.py``; nothing is run) and prints, for one sampler and every seed, the
cost (and number of trials) at z = 0, at intermediate levels and at z_max up to and including the
first trial whose best z_max value is within ``--target`` (a fraction of the function's range at
z_max, 0.05 by default) of the optimum, or over the whole run when it never is.

Usage::

    python benchmarks/race_cost_split.py --function curriculum \
        --trials benchmarks/results/race9/race_curriculum_trials.csv --sampler cmfbo
"""

from __future__ import annotations

import argparse
import collections
import csv
import math

from optuna_cmfbo.fidelity import FULL_FIDELITY_TOLERANCE
from optuna_cmfbo.test_functions import get_function


def cost_split(
    rows: list[dict[str, str]], target_value: float
) -> tuple[bool, dict[str, float], dict[str, int]]:
    """(reached, cost per class, trials per class) of one seed's rows, in trial order."""
    cost: dict[str, float] = collections.defaultdict(float)
    count: dict[str, int] = collections.defaultdict(int)
    for row in sorted(rows, key=lambda r: int(r["trial"])):
        z = float(row["z"])
        top = z >= 1.0 - FULL_FIDELITY_TOLERANCE
        level = "z = 0" if z <= FULL_FIDELITY_TOLERANCE else ("z_max" if top else "0 < z < 1")
        cost[level] += float(row["cost"])
        count[level] += 1
        best = float(row["best_z_max"])
        if not math.isnan(best) and best >= target_value:
            return True, cost, count
    return False, cost, count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--function", required=True)
    parser.add_argument("--trials", required=True, help="a race's *_trials.csv")
    parser.add_argument("--sampler", default="cmfbo")
    parser.add_argument("--target", type=float, default=0.05)
    args = parser.parse_args()
    if not 0 < args.target < 1:
        raise ValueError(f"--target must be in (0, 1), got --target={args.target!r}")
    function = get_function(args.function)
    target_value = function.optimal_value - args.target * function.value_range()
    by_seed: dict[int, list[dict[str, str]]] = collections.defaultdict(list)
    with open(args.trials, newline="") as handle:
        for row in csv.DictReader(handle):
            if row["sampler"] == args.sampler:
                by_seed[int(row["seed"])].append(row)
    if not by_seed:
        raise ValueError(f"no rows of --sampler={args.sampler!r} in {args.trials}")
    print("| seed | reached at | z = 0 | 0 < z < 1 | z_max |")
    print("|---|---|---|---|---|")
    for seed in sorted(by_seed):
        reached, cost, count = cost_split(by_seed[seed], target_value)
        total = f"{sum(cost.values()):.1f}" if reached else "never"
        cells = [f"{cost[k]:.1f} ({count[k]})" for k in ("z = 0", "0 < z < 1", "z_max")]
        print(f"| {seed} | {total} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
