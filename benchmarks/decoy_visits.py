"""How often a sampler evaluates a function's decoy at z_max before it reaches the target.

A decoy (``MultiFidelityFunction.decoys``) is a local optimum at z_max that the low fidelities
rate at least as high as the optimum (``misleading``'s A, ``biased-noisy``'s a). For every
finished study of ``--function`` at ``--noise`` in the storages (read as
``benchmarks/pooled_seeds.py`` reads them), counts the z_max trials whose x lies within
``--radius`` (Euclidean, the function's units) of a decoy, among the z_max trials until the
target (5 % regret by default; the whole run where it is never reached), and prints per
sampler the median and the per-seed counts. A multi-fidelity sampler that trusts the low
fidelities re-measures the decoy; a z_max-only sampler has no reason to. ``--flag KEY`` also
counts, among those z_max trials, the ones whose ``cmfbo_trace`` has KEY set (e.g.
``z_max_every``: the z_max-only model's queries) and how many of them were at a decoy.

Usage::

    python benchmarks/decoy_visits.py --function misleading --noise 0.05 \\
        sqlite:///d19_misleading_n0.05_s10.db sqlite:///gp_misleading_n0.05_s10.db
"""

from __future__ import annotations

import argparse
import math
import statistics
from collections import defaultdict

from pooled_seeds import (
    checked_arguments,
    distance_to,
    race_runs,
    seed_arguments,
    trial_x,
    unfinished,
)

from optuna_cmfbo import attributes, fidelity, race
from optuna_cmfbo.test_functions import MultiFidelityFunction, get_function


def decoy_parser(description: str) -> argparse.ArgumentParser:
    """``pooled_seeds.seed_arguments`` and ``--radius`` (a decoy's neighbourhood)."""
    parser = seed_arguments(description)
    parser.add_argument("--radius", type=float, default=0.15)
    return parser


def decoy_problem(
    parser: argparse.ArgumentParser,
) -> tuple[argparse.Namespace, MultiFidelityFunction, float]:
    """(arguments, the function, the target value at z_max) of a parser from ``decoy_parser``;
    ``--radius`` <= 0 is a usage error, a function without decoys an exit."""
    args = checked_arguments(parser)
    if not args.radius > 0:
        parser.error(f"--radius must be > 0, got {args.radius}")
    fn = get_function(args.function)
    if fn.decoys.shape[0] == 0:
        raise SystemExit(f"{args.function} has no decoy (MultiFidelityFunction.decoys is empty)")
    return args, fn, float(fn.optimal_value) - race.regret_target(args.function, args.fraction)


def main() -> None:
    parser = decoy_parser(__doc__.split("\n")[0])
    parser.add_argument("--flag", help="a cmfbo_trace key: count the z_max trials it marks")
    args, fn, threshold = decoy_problem(parser)
    names = [f"x_{i}" for i in range(fn.dim)]
    visits: dict[str, dict[int, tuple[int, int, int, int]]] = defaultdict(dict)
    for sampler, seed, study, run in race_runs(args.storages, args.function, args.noise):
        cost = run.cost_to_reach(threshold)
        if unfinished(run, cost, args.budget):
            continue
        reached = math.isfinite(cost)
        near = top = flagged = flagged_near = 0
        for trial in study.trials:
            x = trial_x(trial, names)
            if x is None or not fidelity.is_z_max(float(trial.params.get("z", 1.0))):
                continue
            if reached and float(fn.value(x[None, :], 1.0)[0]) >= threshold:
                break  # the trial that reached the target
            top += 1
            is_near = int(distance_to(fn.decoys, x) <= args.radius)
            near += is_near
            trace = trial.user_attrs.get(attributes.TRACE)
            if args.flag and isinstance(trace, dict) and trace.get(args.flag):
                flagged += 1
                flagged_near += is_near
        visits[sampler][seed] = (near, top, flagged, flagged_near)
    print(
        f"{args.function}, noise {args.noise:g}: z_max trials within {args.radius:g} of a decoy "
        f"until regret <= {args.fraction:g} x range (the whole run where never reached)"
    )
    extra = f" {args.flag} trials at a decoy / all, per seed |" if args.flag else ""
    print(
        "| sampler | seeds | decoy visits, median (mean) | z_max trials, median | per seed |"
        + extra
    )
    print("|---|---|---|---|---|" + ("---|" if args.flag else ""))
    for sampler, by_seed in sorted(visits.items()):
        seeds = sorted(by_seed)
        at_decoy = [by_seed[s][0] for s in seeds]
        at_top = [by_seed[s][1] for s in seeds]
        print(
            f"| {sampler} | {len(seeds)} | {statistics.median(at_decoy):g} "
            f"({statistics.mean(at_decoy):.1f}) | {statistics.median(at_top):g} | "
            f"{', '.join(f'{n}/{t}' for n, t in zip(at_decoy, at_top, strict=True))} |"
            + (
                " " + ", ".join(f"{by_seed[s][3]}/{by_seed[s][2]}" for s in seeds) + " |"
                if args.flag
                else ""
            )
        )


if __name__ == "__main__":
    main()
