"""Copy every study of one or more Optuna storages into another (more seeds for a comparison).

    cp benchmarks/results/compare_morphology_bench_27.db /tmp/merged.db
    python benchmarks/merge_studies.py --to sqlite:////tmp/merged.db \
        sqlite:///benchmarks/results/compare_morphology_bench_29_lanes.db

`cmfbo compare --report-only` then reports the merged storage as one comparison. The copies
keep every trial with its attributes (`optuna.copy_study`); a study name the target already
holds is an error, so no study is counted twice.
"""

from __future__ import annotations

import argparse

import optuna


def merge(sources: list[str], target: str) -> list[str]:
    """Copy each study of ``sources`` into ``target``; returns the names copied."""
    have = {s.study_name for s in optuna.get_all_study_summaries(target)}
    names: list[tuple[str, str]] = []
    for source in sources:
        for summary in optuna.get_all_study_summaries(source):
            if summary.study_name in have or summary.study_name in {n for _, n in names}:
                raise ValueError(
                    f"study {summary.study_name!r} of {source} is already in the target"
                )
            names.append((source, summary.study_name))
    for source, name in names:
        optuna.copy_study(from_study_name=name, from_storage=source, to_storage=target)
    return [name for _, name in names]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sources", nargs="+", help="storage URLs to copy from")
    parser.add_argument("--to", required=True, help="storage URL to copy into")
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    for name in merge(args.sources, args.to):
        print(f"copied {name}")


if __name__ == "__main__":
    main()
