"""``cmfbo race``: the command line of :mod:`optuna_cmfbo.race` (samplers raced on a test function).

Needs only the core install (no RL extra): the race runs the library's synthetic functions.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def _names(text: str) -> tuple[str, ...]:
    return tuple(part.strip() for part in text.split(",") if part.strip())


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
        description=(race.__doc__ or "").split("\n\n")[0],
    )
    parser.add_argument(
        "--function", default="curriculum", choices=sorted(FUNCTIONS), help="synthetic function"
    )
    parser.add_argument(
        "--samplers",
        type=_names,
        default=race.DEFAULT_SAMPLERS,
        help=f"comma-separated, from {race.SAMPLERS} (default: {race.DEFAULT_SAMPLERS})",
    )
    parser.add_argument("--seeds", type=int, default=10, help="number of seeds per sampler")
    parser.add_argument("--first-seed", type=int, default=0, help="seeds are first..first+n-1")
    parser.add_argument(
        "--budget", type=float, default=30.0, help="cost per run, in multiples of cost(z_max)"
    )
    parser.add_argument(
        "--targets",
        type=_floats,
        default=(),
        help="regret targets, function units (default: 10%%, 5%%, 1%% of its range at z_max)",
    )
    parser.add_argument(
        "--costs", type=_floats, default=(), help="costs at which to report the regret"
    )
    parser.add_argument(
        "--noise",
        type=float,
        default=0.0,
        help="observation noise std, as a fraction of the function's range at z_max (0.05: 5%%)",
    )
    parser.add_argument("--storage", default=None, help="Optuna storage URL (default: in memory)")
    parser.add_argument("--out", type=Path, default=Path("race-out"), help="output folder")
    parser.add_argument(
        "--jobs", type=int, default=os.cpu_count() or 1, help="worker processes (default: cores)"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the race the arguments describe, write its outputs and print its tables."""
    from optuna_cmfbo.race import RaceConfig, format_markdown, run_race, write_outputs

    if args.seeds < 1:
        raise ValueError(f"seeds must be >= 1, got seeds={args.seeds!r}")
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
