"""Pool each seed's re-trained answer from two sources into one table per sampler.

    python benchmarks/retrained_pool.py \
        --answer-noise benchmarks/results/race27/answer_noise.txt \
        --retrain-csv benchmarks/results/race28/s12/answer_retrain.csv ... \
        --against gp

A comparison's answers (each study's best f(x, 1) within the budget) were re-trained in two
ways that measure the same thing: `benchmarks/answer_noise.py` after the run (its printout's
``seed k: answer #n v; reruns a, b, c; mean m`` lines under ``## <sampler>`` headings) and
`cmfbo compare --retrain-answers K` as the run went (``answer_retrain.csv``). Both train the
answer's x again at z = 1, as it ran (same warm-start checkpoint, early stop), with training
seeds no trial used. This prints, per sampler, one row per seed (the answer, the re-trained
values, their mean, the source), then the median over seeds of the answers and of the
re-trained means (and how far the answers lie above their re-trained means), and each
sampler's median re-trained mean as a multiple of ``--against``'s, with the number of seeds
where its re-trained mean is above ``--against``'s.
A seed found in both sources is an error.
"""

from __future__ import annotations

import argparse
import csv
import re
import statistics
from collections import defaultdict
from pathlib import Path

_SEED_LINE = re.compile(r"^seed (\d+): answer #(\d+) ([0-9.eE+-]+); reruns ([^;]+); mean ")


def read_answer_noise(path: Path) -> dict[tuple[str, int], tuple[float, list[float], str]]:
    """``(sampler, seed) -> (answer, re-trained values, source)`` from an answer_noise printout."""
    rows: dict[tuple[str, int], tuple[float, list[float], str]] = {}
    sampler = None
    for line in path.read_text().splitlines():
        if line.startswith("## "):
            sampler = line[3:].strip()
            continue
        match = _SEED_LINE.match(line)
        if match is None or sampler is None:
            continue
        values = [float(v) for v in match.group(4).split(",")]
        rows[(sampler, int(match.group(1)))] = (float(match.group(3)), values, path.name)
    return rows


def read_retrain_csv(path: Path) -> dict[tuple[str, int], tuple[float, list[float], str]]:
    """The same from ``cmfbo compare --retrain-answers``'s ``answer_retrain.csv``."""
    answers: dict[tuple[str, int], float] = {}
    values: dict[tuple[str, int], list[float]] = defaultdict(list)
    with path.open(newline="") as handle:
        for row in csv.DictReader(handle):
            key = (row["sampler"], int(row["seed"]))
            answers[key] = float(row["study_value"])
            values[key].append(float(row["value"]))
    return {k: (answers[k], values[k], str(path)) for k in answers}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--answer-noise", type=Path, action="append", default=[])
    parser.add_argument("--retrain-csv", type=Path, action="append", default=[])
    parser.add_argument("--against", default="gp", help="the sampler the ratios divide by")
    args = parser.parse_args(argv)
    if not args.answer_noise and not args.retrain_csv:
        parser.error("give at least one --answer-noise or --retrain-csv")
    pooled: dict[tuple[str, int], tuple[float, list[float], str]] = {}
    sources = [(read_answer_noise, p) for p in args.answer_noise]
    sources += [(read_retrain_csv, p) for p in args.retrain_csv]
    for read, path in sources:
        for key, row in read(path).items():
            if key in pooled:
                raise SystemExit(f"{key[0]} seed {key[1]} is in {pooled[key][2]} and in {path}")
            pooled[key] = row
    samplers = sorted({s for s, _ in pooled}, key=lambda s: (s != "cmfbo-reserve", s))
    medians: dict[str, float] = {}
    for sampler in samplers:
        seeds = sorted(k for s, k in pooled if s == sampler)
        print(f"## {sampler}")
        print("| seed | answer | re-trained | mean | source |")
        print("|---:|---:|---|---:|---|")
        answers, means = [], []
        for k in seeds:
            answer, values, source = pooled[(sampler, k)]
            mean = statistics.fmean(values)
            answers.append(answer)
            means.append(mean)
            shown = ", ".join(f"{v:.4g}" for v in values)
            print(f"| {k} | {answer:.4g} | {shown} | {mean:.4g} | {source} |")
        medians[sampler] = statistics.median(means)
        answer = statistics.median(answers)
        excess = [100.0 * (a - m) / a for a, m in zip(answers, means, strict=True)]
        print(
            f"{sampler}: {len(seeds)} seeds; median of the answers {answer:.4g}, "
            f"of the re-trained means {medians[sampler]:.4g}; the answers above their "
            f"re-trained means by {statistics.median(excess):.1f} % at the median "
            f"({min(excess):.1f} % to {max(excess):.1f} %)\n"
        )
    if args.against in medians:
        against = {k: statistics.fmean(v[1]) for (s, k), v in pooled.items() if s == args.against}
        for sampler in samplers:
            ratio = medians[sampler] / medians[args.against]
            mine = {k: statistics.fmean(v[1]) for (s, k), v in pooled.items() if s == sampler}
            paired = sorted(set(mine) & set(against))
            above = sum(mine[k] > against[k] for k in paired)
            print(
                f"{sampler} / {args.against}, median re-trained means: {ratio:.3f}; "
                f"re-trained mean above {args.against}'s on {above} of {len(paired)} seeds"
            )


if __name__ == "__main__":
    main()
