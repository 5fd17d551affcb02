"""When a sampler first evaluates, at z_max, a point better than a function's decoy.

On a function with a decoy (``MultiFidelityFunction.decoys``: a local optimum at z_max that the
low fidelities rate at least as high as the optimum, ``misleading``'s A), a sampler's cost to
the target splits in two: until its first z_max trial whose noise-free value f(x, z_max) beats
every decoy's (the optimum's bump "sighted"), and from there to the target (regret <= 5 % of
the range by default, scored as ``benchmarks/pooled_seeds.py`` scores it). For every finished
study of ``--function`` at ``--noise`` in the storages, grouped by sampler, this prints the
median of both parts, the z_max trials before the sighting (how many of them were within
``--radius`` of a decoy, and how close the closest came to the optimum), and the trials within
``--radius`` of the optimum below z_max before the target, at z_min and between z_min and
z_max: a model that would read the optimum's rise with z at a fixed x (``misleading``'s
z^3 B(x)) needs such evaluations to read it from. A seed that never sights the optimum counts
as never in the first part and is left out of the second, whose median is over the seeds that
sighted it (those that then never reached the target count as never). Nothing is run: the
studies are read back.

Usage::

    python benchmarks/optimum_sighting.py --function misleading --noise 0.05 \\
        sqlite:///d19_misleading_n0.05_s10.db sqlite:///gp_misleading_n0.05_s10.db
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
from decoy_visits import decoy_parser, decoy_problem
from pooled_seeds import distance_to, finished_trials, race_runs, trial_x, unfinished

from optuna_cmfbo import fidelity


@dataclass(frozen=True)
class Sighting:
    """One seed: cost until the first z_max trial better than the decoys (inf: never), cost
    to the target (inf: never), z_max trials before the sighting (all, at a decoy, the smallest
    distance of one to the optimum: inf where there were none), and trials
    near the optimum below z_max before the target (at z_min, in between)."""

    sighted: float
    target: float
    z_max_before: int
    decoy_before: int
    closest_before: float
    near_z_min: int
    near_between: int


def main() -> None:
    args, fn, threshold = decoy_problem(decoy_parser(__doc__.split("\n")[0]))
    decoy_value = float(np.max(fn.value(fn.decoys, 1.0)))
    names = [f"x_{i}" for i in range(fn.dim)]
    found: dict[str, dict[int, Sighting]] = defaultdict(dict)
    for sampler, seed, study, run in race_runs(args.storages, args.function, args.noise):
        target = run.cost_to_reach(threshold)
        if unfinished(run, target, args.budget):
            print(f"left out: {study.study_name} (unfinished, {run.n_trials} trials)")
            continue
        trials = finished_trials(study)
        sighted = math.inf
        top = at_decoy = near_low = near_mid = 0
        closest = math.inf
        for trial, spent in zip(trials, run.cum_cost, strict=True):
            if float(spent) > target + 1e-9:
                break  # past the trial that reached the target
            x = trial_x(trial, names)
            if x is None:
                continue
            z = float(trial.params.get("z", 1.0))
            if fidelity.is_z_max(z):
                if math.isinf(sighted):
                    if float(fn.value(x[None, :], 1.0)[0]) > decoy_value:
                        sighted = float(spent)
                    else:
                        top += 1
                        closest = min(closest, distance_to(fn.optimizers, x))
                        at_decoy += int(distance_to(fn.decoys, x) <= args.radius)
            elif distance_to(fn.optimizers, x) <= args.radius:
                if z <= 0.0:
                    near_low += 1
                else:
                    near_mid += 1
        found[sampler][seed] = Sighting(sighted, target, top, at_decoy, closest, near_low, near_mid)
    print(
        f"{args.function}, noise {args.noise:g}: the first z_max trial with f(x, z_max) > "
        f"{decoy_value:.3g} (the decoys' best), and regret <= {args.fraction:g} x range; "
        f"'near' = within {args.radius:g}"
    )
    print(
        "| sampler | seeds | sighted (seeds) | cost to the sighting, median | from it to the "
        "target, median over the sighted seeds (seeds reached) | z_max trials before it "
        "(at a decoy), median | their closest to the optimum, median | optimum's neighbourhood "
        "below z_max before the target: z_min, between (seeds with any between) |"
    )
    print("|---|---|---|---|---|---|---|---|")

    def med(values: list[float]) -> str:
        value = statistics.median(values) if values else math.nan
        return "never" if math.isinf(value) else f"{value:.1f}"

    for sampler, by_seed in sorted(found.items()):
        rows = [by_seed[s] for s in sorted(by_seed)]
        seen = [r for r in rows if math.isfinite(r.sighted)]
        after = [r.target - r.sighted for r in seen]
        print(
            f"| {sampler} | {len(rows)} | {sum(math.isfinite(r.sighted) for r in rows)} | "
            f"{med([r.sighted for r in rows])} | {med(after)} "
            f"({sum(math.isfinite(r.target) for r in seen)}) | "
            f"{med([r.z_max_before for r in rows])} ({med([r.decoy_before for r in rows])}) | "
            f"{statistics.median([r.closest_before for r in rows]):.2f} | "
            f"{med([r.near_z_min for r in rows])}, {med([r.near_between for r in rows])} "
            f"({sum(r.near_between > 0 for r in rows)}) |"
        )


if __name__ == "__main__":
    main()
