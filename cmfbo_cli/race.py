"""``cmfbo race``: the command line of :mod:`optuna_cmfbo.race` (samplers raced on a test function).

Needs only the core install (no RL extra): the race runs the library's synthetic functions.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

from cmfbo_cli import arguments
from cmfbo_cli._common import reporting_errors

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``race`` subcommand to the ``cmfbo`` parser."""
    from optuna_cmfbo import race
    from optuna_cmfbo.test_functions import FUNCTIONS

    parser = subparsers.add_parser(
        "race",
        help=(
            "race CMFBO, BOCA, GP-UCB, TPE, GPSampler, random search (and BoTorch's MFKG) on a "
            "synthetic function"
        ),
        description=arguments.plain_text((race.__doc__ or "").split("\n\n")[0]),
    )
    parser.add_argument(
        "--function", default="curriculum", choices=sorted(FUNCTIONS), help="synthetic function"
    )
    parser.add_argument(
        "--samplers",
        type=arguments.comma_choices(race.SAMPLERS, "sampler"),
        default=race.DEFAULT_SAMPLERS,
        help=f"comma-separated, from {','.join(race.SAMPLERS)}",
    )
    parser.add_argument(
        "--seeds", type=arguments.positive_int, default=10, help="number of seeds per sampler"
    )
    parser.add_argument(
        "--first-seed", type=arguments.nonnegative_int, default=0, help="seeds are first..first+n-1"
    )
    parser.add_argument(
        "--budget",
        type=arguments.positive_float,
        default=30.0,
        help="cost per run, in multiples of cost(z_max)",
    )
    parser.add_argument(
        "--targets",
        type=arguments.comma_floats,
        default=(),
        help="regret targets > 0, comma-separated, in function units "
        "(default: 10%%, 5%%, 1%% of its range at z_max)",
    )
    parser.add_argument(
        "--costs",
        type=arguments.comma_floats,
        default=(),
        help="costs in (0, budget] at which to report the regret, comma-separated",
    )
    parser.add_argument(
        "--noise",
        type=arguments.nonnegative_float,
        default=0.0,
        help="observation noise std, as a fraction of the function's range at z_max (0.05: 5%%)",
    )
    parser.add_argument(
        "--storage",
        type=arguments.storage_url,
        default=None,
        help="Optuna storage URL (default: in memory)",
    )
    parser.add_argument(
        "--out", type=arguments.output_folder, default="race-out", help="output folder"
    )
    parser.add_argument(
        "--jobs",
        type=arguments.positive_int,
        default=os.cpu_count() or 1,
        help="worker processes (default: the number of cores)",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.set_defaults(func=reporting_errors(run, "race"))


def run(args: argparse.Namespace) -> int:
    """Run the race the arguments describe, write its outputs and print its tables."""
    from optuna_cmfbo.race import RaceConfig, format_markdown, run_race, write_outputs

    bad_targets = [t for t in args.targets if t <= 0]
    if bad_targets:
        raise ValueError(
            f"argument --targets: expected regret targets > 0, got {bad_targets[0]:g} in "
            f"{','.join(f'{t:g}' for t in args.targets)}"
        )
    bad_costs = [c for c in args.costs if not 0 < c <= args.budget]
    if bad_costs:
        raise ValueError(
            f"argument --costs: expected costs in (0, budget = {args.budget:g}], got "
            f"{bad_costs[0]:g} (raise --budget or lower --costs)"
        )
    config = RaceConfig(
        function=args.function,
        samplers=tuple(args.samplers),
        seeds=tuple(range(args.first_seed, args.first_seed + args.seeds)),
        budget=args.budget,
        targets=tuple(args.targets),
        costs=tuple(args.costs),
        noise=args.noise,
        storage=args.storage,
        jobs=args.jobs,
    )
    start = time.perf_counter()
    result = run_race(config, progress=not args.no_progress)
    paths = write_outputs(result, args.out)
    print(format_markdown(result))
    print(
        f"race took {time.perf_counter() - start:.0f} s; wrote "
        + ", ".join(map(str, paths.values()))
    )
    return 1 if result.failed else 0
