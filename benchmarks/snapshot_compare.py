"""Copy a running comparison's storage (and what resuming it needs) into the repository.

The machine of a session does not outlive it, so a comparison that takes longer than a session
(issue 7: 5 samplers x 3 seeds on 2 cores) is carried over as a commit: the SQLite storage,
copied with SQLite's backup API (consistent while the lanes keep writing), and the checkpoints
of the studies that are not finished and warm-start from earlier trials (CMFBO with policy
transfer), without which a resumed study would train those trials from scratch.

Usage::

  python benchmarks/snapshot_compare.py /work/runs/compare_morphology.db \\
      benchmarks/results/compare_morphology.db \\
      --checkpoints /work/runs/ckpt_morphology --to benchmarks/results/ckpt_morphology

and to resume in a new session::

  mkdir -p /work/runs && cp benchmarks/results/compare_morphology.db /work/runs/
  cp -r benchmarks/results/ckpt_morphology /work/runs/
  benchmarks/compare_lanes.sh /work/runs
"""

from __future__ import annotations

import argparse
import shutil
import sqlite3
from pathlib import Path

import optuna

from optuna_cmfbo.analysis import full_fidelity_trials
from optuna_cmfbo.callbacks import total_cost


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="the comparison's SQLite file")
    parser.add_argument("target", type=Path, help="where the copy goes")
    parser.add_argument("--checkpoints", type=Path, default=None, help="the --checkpoint-dir")
    parser.add_argument("--to", type=Path, default=None, help="where its needed part goes")
    parser.add_argument(
        "--transfer-samplers",
        default="cmfbo",
        help="samplers whose unfinished studies warm-start from their checkpoints",
    )
    args = parser.parse_args()
    if not args.source.is_file():
        raise SystemExit(f"snapshot_compare: no such file: {args.source}")
    args.target.parent.mkdir(parents=True, exist_ok=True)
    source = sqlite3.connect(f"file:{args.source}?mode=ro", uri=True)
    target = sqlite3.connect(args.target)
    with target:
        source.backup(target)
    source.close()
    target.close()
    print(f"{args.source} -> {args.target} ({args.target.stat().st_size / 1e6:.1f} MB)")
    if args.checkpoints is None or args.to is None:
        return
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    url = f"sqlite:///{args.target.resolve()}"
    transfer = set(args.transfer_samplers.split(","))
    if args.to.exists():
        shutil.rmtree(args.to)
    for summary in optuna.get_all_study_summaries(url):
        study = optuna.load_study(study_name=summary.study_name, storage=url)
        sampler = study.user_attrs.get("compare_sampler")
        budget = float(study.user_attrs.get("compare_budget", float("inf")))
        finished = total_cost(study) >= budget and bool(full_fidelity_trials(study))
        if sampler not in transfer or finished:  # a finished study is read back, not rerun
            continue
        folder = args.checkpoints / summary.study_name
        if folder.is_dir():
            shutil.copytree(folder, args.to / summary.study_name)
            size = sum(p.stat().st_size for p in (args.to / summary.study_name).iterdir())
            print(f"{folder} -> {args.to / summary.study_name} ({size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
