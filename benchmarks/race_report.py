"""Summary tables over many races: one row per function, one column per sampler (docs/race.md).

Reads the ``race_<function>[_noise<noise>].csv`` summaries that ``cmfbo race`` writes (one folder
or several) and prints, for each noise level, markdown tables of the median [25%, 75%] cost to
regret <= 5% of the function's range at z_max with the number of runs that reached it, the final
regret, and the sampler's seconds per trial. A cost is in multiples of cost(z_max); "never": the
median run did not reach the target within the budget.

Usage::

    python benchmarks/race_report.py race-out/             # every race_*.csv in race-out/
    python benchmarks/race_report.py race-out/ mfkg-out/ --target 0.05
"""

from __future__ import annotations

import argparse
import csv
import math
import re
from collections import defaultdict
from pathlib import Path

from optuna_cmfbo.race import _LABELS, SAMPLERS
from optuna_cmfbo.test_functions import FUNCTIONS, get_function

_NAME = re.compile(r"^race_(?P<function>[a-z0-9-]+?)(?:_noise(?P<noise>[0-9.e-]+))?\.csv$")

Row = dict[str, str]


def _read(folders: list[Path]) -> dict[tuple[float, str], list[Row]]:
    """(noise, function) -> the summary CSV's rows (a later folder adds to an earlier one)."""
    tables: dict[tuple[float, str], list[Row]] = defaultdict(list)
    for folder in folders:
        for path in sorted(folder.glob("race_*.csv")):
            match = _NAME.match(path.name)
            if match is None or match["function"] not in FUNCTIONS:
                continue
            noise = float(match["noise"] or 0.0)
            with path.open() as handle:
                tables[(noise, match["function"])].extend(csv.DictReader(handle))
    return tables


def _fmt(x: float) -> str:
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "never" if x > 0 else "none"
    return f"{x:.3g}"


def _cell(row: Row, *, count: bool) -> str:
    text = f"{_fmt(float(row['median']))} [{_fmt(float(row['q25']))}, {_fmt(float(row['q75']))}]"
    return f"{text} ({row['n_finite']}/{row['n_runs']})" if count else text


def _pick(rows: list[Row], sampler: str, metric: str, level: float | None) -> Row | None:
    for row in rows:
        if row["sampler"] != sampler or row["metric"] != metric:
            continue
        if level is None or math.isclose(float(row["level"]), level, rel_tol=1e-6):
            return row
    return None


def report(folders: list[Path], target_fraction: float = 0.05) -> str:
    tables = _read(folders)
    lines: list[str] = []
    for noise in sorted({n for n, _ in tables}):
        functions = [f for f in FUNCTIONS if (noise, f) in tables]
        samplers = [
            s
            for s in SAMPLERS
            if any(r["sampler"] == s for f in functions for r in tables[(noise, f)])
        ]
        title = "no noise" if noise == 0 else f"noise {noise:g} x range"
        header = "| function | " + " | ".join(_LABELS[s] for s in samplers) + " |"
        rule = "|" + "---|" * (len(samplers) + 1)
        sections = [
            (
                f"Cost to regret <= {100 * target_fraction:g}% of the range, {title}",
                "cost_to_regret",
                True,
            ),
            (f"Final regret, {title}", "final_regret", False),
            (f"Seconds per trial, {title}", "seconds_per_trial", False),
        ]
        for caption, metric, count in sections:
            spread = "median" if metric == "seconds_per_trial" else "median [25%, 75%]"
            lines += [f"**{caption}** ({spread} over seeds)", "", header, rule]
            for f in functions:
                level = None
                if metric == "cost_to_regret":
                    level = float(f"{target_fraction * get_function(f).value_range():.4g}")
                cells = []
                for s in samplers:
                    row = _pick(tables[(noise, f)], s, metric, level)
                    if row is None:
                        cells.append("-")
                    elif metric == "seconds_per_trial":
                        cells.append(f"{float(row['median']):.2g}")
                    else:
                        cells.append(_cell(row, count=count))
                lines.append(f"| `{f}` | " + " | ".join(cells) + " |")
            lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("folders", type=Path, nargs="+", help="folders of race_*.csv files")
    parser.add_argument(
        "--target", type=float, default=0.05, help="regret target as a fraction of the range"
    )
    args = parser.parse_args()
    print(report(args.folders, args.target))


if __name__ == "__main__":
    main()
