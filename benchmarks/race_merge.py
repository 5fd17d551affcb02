"""One race's table and plot from races run separately (one ``cmfbo race`` per sampler group).

``cmfbo race`` writes ``race_<function>[_noise<noise>]_trials.csv`` into its ``--out`` folder. When
the samplers of one (function, noise) were raced in separate lanes (separate folders, as the
ten-seed races of docs/race.md were), this reads every folder's trials CSV of that function and
noise and writes the merged markdown table, summary CSV, trials CSV and PNG into ``--out``, as
one race over all their samplers would have (the trials CSVs hold no wall time per run: "-").

Usage::

    python benchmarks/race_merge.py out-cmfbo out-peers out-gp --function curriculum \
        --budget 40 --out merged/
"""

from __future__ import annotations

import argparse
from pathlib import Path

from optuna_cmfbo import race
from optuna_cmfbo.test_functions import get_function


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folders", nargs="+", type=Path)
    parser.add_argument("--function", required=True)
    parser.add_argument("--noise", type=float, default=0.0)
    parser.add_argument("--budget", type=float, required=True)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    suffix = f"_noise{args.noise:g}" if args.noise else ""
    runs: list[race.RunResult] = []
    for folder in args.folders:
        path = folder / f"race_{args.function}{suffix}_trials.csv"
        if path.exists():
            runs.extend(race.read_trials_csv(path))
    if not runs:
        raise SystemExit(f"no race_{args.function}{suffix}_trials.csv in {args.folders}")
    order = [name for name in race.SAMPLERS if any(r.sampler == name for r in runs)]
    config = race.RaceConfig(
        function=args.function,
        samplers=tuple(order),
        seeds=tuple(sorted({r.seed for r in runs})),
        budget=args.budget,
        noise=args.noise,
    )
    result = race.RaceResult(config, float(get_function(args.function).optimal_value), runs)
    args.out.mkdir(parents=True, exist_ok=True)
    for kind, path in race.write_outputs(result, args.out).items():
        print(f"{kind}: {path}")


if __name__ == "__main__":
    main()
