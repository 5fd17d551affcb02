"""Why a seed never reached the target: did it evaluate a good point at z_max at all?

For every finished study of ``--function`` at ``--noise`` in the storages (read as
``benchmarks/pooled_seeds.py`` reads them) whose best observed z_max point never came within
``--fraction`` of the range of the optimum, prints its number of z_max evaluations, the best
noise-free value among them and the noise-free value of its answer (the best *observed* z_max
point, as the race scores it). A seed whose best evaluated value is within the target but whose
answer is not lost to a lucky noisy observation (the race's rule); one whose best evaluated
value is far below never found the optimum's region (on `biased-noisy` the decoy's height at
z_max is 0.7).

Usage::

    python benchmarks/lost_seeds.py --function biased-noisy --noise 0.05 \\
        sqlite:///d19_biased-noisy_n0.05_s10.db sqlite:///gp_biased-noisy_n0.05_s10.db
"""

from __future__ import annotations

import math

import numpy as np
from pooled_seeds import checked_arguments, race_runs, seed_arguments, unfinished

from optuna_cmfbo import race
from optuna_cmfbo.test_functions import get_function


def main() -> None:
    args = checked_arguments(seed_arguments(__doc__.split("\n")[0]))
    fn = get_function(args.function)
    threshold = float(fn.optimal_value) - race.regret_target(args.function, args.fraction)
    print(f"{args.function}, noise {args.noise:g}: seeds that never reached regret <= "
          f"{args.fraction:g} x range (value {threshold:.3f})")  # fmt: skip
    print(
        "| sampler | seed | z_max evaluations | best noise-free value evaluated | answer's value |"
    )
    print("|---|---|---|---|---|")
    for sampler, seed, _, run in race_runs(args.storages, args.function, args.noise):
        cost = run.cost_to_reach(threshold)
        if math.isfinite(cost) or unfinished(run, cost, args.budget):
            continue
        top = run.at_z_max
        truth = run.true_value if run.true_value is not None else run.value
        best = float(np.max(truth[top])) if top.any() else math.nan
        print(f"| {sampler} | {seed} | {int(top.sum())} | {best:.3f} | {run.best[-1]:.3f} |")


if __name__ == "__main__":
    main()
