"""Per seed, what each sampler of a `cmfbo compare` run found: read from its trials.csv.

    python benchmarks/compare_seeds.py benchmarks/results/race25/compare_bench/trials.csv \
        --budget 1e6

For every (sampler, seed): the best f(x, 1) among the z = 1 trials finished within the budget
(cumulative cost <= budget, a confirmation trial that fits in it included, as with
`cmfbo-reserve`: the summary's "at budget"), the best z = 1 value beyond the budget (the
confirmation trial, or the trial that crossed the budget: the summary's "incl.
confirmation"), the best value at any level with its z and trial, and the number of z = 1
trials within the budget. Then per sampler the median over seeds of the best within the
budget, counting a seed without a z = 1 trial within it as missing ("-"), and of the answer
with the trials beyond it (the better of the two).
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
from collections import defaultdict
from pathlib import Path


def _value(row: dict[str, str]) -> float:
    return float(row["value"]) if row["value"] and row["state"] == "COMPLETE" else math.nan


def _fmt(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.4g}"


def _max(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return max(finite) if finite else math.nan


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trials", type=Path, help="trials.csv written by cmfbo compare")
    parser.add_argument("--budget", type=float, required=True, help="samples per study")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.budget) and args.budget > 0):
        parser.error(f"--budget must be a number > 0, got {args.budget!r}")
    by_study: dict[tuple[str, int], list[dict[str, str]]] = defaultdict(list)
    with args.trials.open() as handle:
        for row in csv.DictReader(handle):
            by_study[(row["sampler"], int(row["seed"]))].append(row)
    print(
        "| sampler | seed | best f(x, 1) within the budget | z = 1 trials within it "
        "| beyond the budget at z = 1 | best at any z (z, trial) |"
    )
    print("|---|---:|---:|---:|---:|---|")
    within_by: dict[str, list[float]] = defaultdict(list)
    answer_by: dict[str, list[float]] = defaultdict(list)
    for (sampler, seed), rows in sorted(by_study.items()):
        top = [
            r for r in rows if r["at_z1"] == "True" and float(r["cumulative_cost"]) <= args.budget
        ]
        within = _max([_value(r) for r in top])
        beyond = [
            r for r in rows if r["at_z1"] == "True" and float(r["cumulative_cost"]) > args.budget
        ]
        past = _max([_value(r) for r in beyond])
        if beyond and not math.isnan(past):
            kind = [r for r in beyond if _value(r) == past][0]
            note = (
                f" (confirmation of #{kind['confirmation_of']})" if kind["confirmation_of"] else ""
            )
        else:
            note = ""
        done = [r for r in rows if not math.isnan(_value(r))]
        best = max(done, key=_value) if done else None
        where = (
            "-"
            if best is None
            else f"{_value(best):.4g} (z = {float(best['z']):.2g}, #{best['trial']})"
        )
        print(
            f"| {sampler} | {seed} | {_fmt(within)} | {len(top)} | {_fmt(past)}{note} | {where} |"
        )
        within_by[sampler].append(within)
        answer_by[sampler].append(_max([within, past]))
    print()
    for sampler in sorted(within_by):
        inside = [v for v in within_by[sampler] if not math.isnan(v)]
        answers = [v for v in answer_by[sampler] if not math.isnan(v)]
        n = len(within_by[sampler])
        print(
            f"{sampler}: best within the budget, median of the {len(inside)} of {n} seeds with a "
            f"z = 1 trial in it: {_fmt(statistics.median(inside) if inside else math.nan)}; "
            f"with the trials beyond it, median of {len(answers)} of {n}: "
            f"{_fmt(statistics.median(answers) if answers else math.nan)}"
        )


if __name__ == "__main__":
    main()
