"""How the trials of a comparison ended, per sampler and fidelity band, from its trials.csv.

Counts the COMPLETE trials by ``stop_reason`` (the objectives' stop rule: ``max_samples`` is the
per-trial sample cap, ``patience`` no improvement, ``threshold`` the target reached) at z = 0,
0 < z < 1 and z = 1, with their median cost in samples: whether the low fidelities of a preset
are cheaper than the full task (issue 7)::

  python benchmarks/trial_stops.py docs/figures/compare_morphology_bench/trials.csv
  python benchmarks/trial_stops.py docs/figures/compare_deepmimic_walk_bench/trials.csv
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path
from statistics import median


def band(z: float) -> str:
    if z <= 0.0:
        return "z = 0"
    return "z = 1" if z >= 1.0 else "0 < z < 1"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trials", type=Path, help="the trials.csv of a cmfbo compare --out")
    args = parser.parse_args()
    groups: dict[tuple[str, str], list[tuple[str, float]]] = defaultdict(list)
    with args.trials.open() as f:
        for row in csv.DictReader(f):
            if row["state"] != "COMPLETE" or not row["z"]:
                continue
            key = (row["sampler"], band(float(row["z"])))
            groups[key].append((row["stop_reason"] or "-", float(row["cost"] or "nan")))
    print("| sampler | fidelity | trials | stop reasons | median cost (samples) |")
    print("|---|---|---:|---|---:|")
    for (sampler, where), rows in sorted(groups.items()):
        reasons: dict[str, int] = defaultdict(int)
        for reason, _ in rows:
            reasons[reason] += 1
        shown = ", ".join(f"{r} {n}" for r, n in sorted(reasons.items()))
        print(f"| {sampler} | {where} | {len(rows)} | {shown} | {median(c for _, c in rows):.0f} |")


if __name__ == "__main__":
    main()
