"""Duplicate proposals with many workers: identical parameter sets over repeated runs.

Issue 8's target: 0 identical parameter sets over 10 runs of 4 workers. Each run is
``python -m cmfbo_cli optimize synthetic --storage URL --workers N`` on a fresh study (the
settings of the 4-worker PostgreSQL test in tests/test_cli_optimize_postgres.py: budget 3000,
1 s of sleep per evaluation at z = 1, so most evaluations are 0.1-0.3 s and trials finish while
other workers are still sampling: the hardest case for the protocol). Afterwards every pair of
trials is compared in the parameters' own units (max-norm); a pair closer than ``--tol`` is a
duplicate unless the later trial is the retry of the earlier one (the system attribute
``failed_trial``, set by Optuna's ``RetryFailedTrialCallback``), which repeats it on purpose.
For each duplicate the states, start and end times and the sampler's bookkeeping
(``cmfbo:n_observations``, ``cmfbo:deduplication``) are printed, to tell how it came about.

Without ``--storage`` a throw-away PostgreSQL server is started with tests/postgres.py.

Usage::

  python benchmarks/duplicates.py --repeat 10 --workers 4
  python benchmarks/duplicates.py --storage postgresql+psycopg2://u@host/db --repeat 3
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.trial import FrozenTrial

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _vector(trial: FrozenTrial) -> np.ndarray:
    return np.array([trial.params[k] for k in sorted(trial.params)], dtype=float)


def duplicates(trials: list[FrozenTrial], tol: float) -> list[tuple[FrozenTrial, FrozenTrial]]:
    """Pairs of trials (lower number first) within ``tol``, a retry and its source excepted."""
    pairs = []
    known = [t for t in trials if t.params]
    for a, b in itertools.combinations(known, 2):
        if b.system_attrs.get("failed_trial") == a.number:
            continue
        if sorted(a.params) != sorted(b.params):
            continue
        if float(np.max(np.abs(_vector(a) - _vector(b)))) <= tol:
            pairs.append((a, b))
    return pairs


def _describe(t: FrozenTrial) -> dict[str, Any]:
    return {
        "number": t.number,
        "state": t.state.name,
        "start": t.datetime_start.isoformat() if t.datetime_start else None,
        "complete": t.datetime_complete.isoformat() if t.datetime_complete else None,
        "params": t.params,
        "worker": t.user_attrs.get("worker"),
        "phase": t.user_attrs.get("cmfbo_phase"),
        "n_observations": t.system_attrs.get("cmfbo:n_observations"),
        "n_pending": t.system_attrs.get("cmfbo:n_pending"),
        "deduplication": t.system_attrs.get("cmfbo:deduplication"),
        "failed_trial": t.system_attrs.get("failed_trial"),
        "fixed_params": "fixed_params" in t.system_attrs,
    }


def _round(value: float) -> float:
    return round(float(value), 3)


def _run(url: str, args: argparse.Namespace, index: int, log_dir: Path) -> dict[str, Any]:
    name = f"duplicates-{index}"
    store = log_dir / f"store-{index}"
    cmd = [
        sys.executable, "-m", "cmfbo_cli", "optimize", "synthetic", "--storage", url,
        "--study-name", name, "--workers", str(args.workers), "--seed", str(index),
        "--budget", str(args.budget), "--sleep-per-cost", str(args.sleep_per_cost),
        "--artifact-store", str(store), "--no-progress",
    ]  # fmt: skip
    start = time.time()
    with open(log_dir / f"{name}.log", "w") as log:
        code = subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT).returncode
    trials = optuna.load_study(study_name=name, storage=url).get_trials(deepcopy=False)
    pairs = duplicates(trials, args.tol)
    checks = [
        t.system_attrs["cmfbo:deduplication"]
        for t in trials
        if "cmfbo:deduplication" in t.system_attrs
    ]
    moves = sum(int(c["moves"]) for c in checks)
    seconds = [float(c["seconds"]) for c in checks] or [0.0]
    waits = [float(c["wait_s"]) for c in checks] or [0.0]
    return {
        "run": index,
        "returncode": code,
        "trials": len(trials),
        "re_proposals": moves,
        "checked": len(checks),
        "check_s_median": _round(statistics.median(seconds)),
        "turn_wait_s_median": _round(statistics.median(waits)),
        "check_s_max": _round(max(seconds)),
        "duplicates": [[_describe(a), _describe(b)] for a, b in pairs],
        "seconds": round(time.time() - start, 1),
        "load": round(os.getloadavg()[0], 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--storage", default=None, help="PostgreSQL URL (default: a new server)")
    parser.add_argument("--repeat", type=int, default=10, help="runs (fresh study each)")
    parser.add_argument("--workers", type=int, default=4)
    parser.add_argument("--budget", type=float, default=3000.0, help="in samples")
    parser.add_argument("--sleep-per-cost", type=float, default=1.0)
    parser.add_argument("--tol", type=float, default=1e-3, help="max-norm, parameter units")
    parser.add_argument("--out", default=None, help="write the runs as JSON here")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat must be >= 1, got --repeat={args.repeat!r}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    server = None
    url = args.storage
    log_dir = Path(tempfile.mkdtemp(prefix="cmfbo-duplicates-"))
    print(f"load before: {os.getloadavg()}, {os.cpu_count()} cores; logs in {log_dir}", flush=True)
    runs = []
    try:
        if url is None:
            from tests.postgres import PostgresServer

            server = PostgresServer()
        for index in range(args.repeat):
            run_url = url if url is not None else server.new_database()  # type: ignore[union-attr]
            run = _run(run_url, args, index, log_dir)
            runs.append(run)
            print(
                f"run {index}: exit {run['returncode']}, {run['trials']} trials, "
                f"{run['re_proposals']} re-proposals, {len(run['duplicates'])} duplicates, "
                f"check {run['check_s_median']} s (median; turn wait {run['turn_wait_s_median']} "
                f"s, max {run['check_s_max']} s), "
                f"{run['seconds']} s, load {run['load']}",
                flush=True,
            )
            for a, b in run["duplicates"]:
                print("  " + json.dumps(a), "\n  " + json.dumps(b), flush=True)
            if args.out:
                Path(args.out).write_text(json.dumps({"args": vars(args), "runs": runs}, indent=1))
    finally:
        if server is not None:
            server.stop()
    total = sum(len(r["duplicates"]) for r in runs)
    failed = sum(r["returncode"] != 0 for r in runs)
    print(
        f"load after: {os.getloadavg()}\n{total} identical parameter sets (within {args.tol}) "
        f"over {len(runs)} runs of {args.workers} workers; {failed} runs exited non-zero"
    )
    return 1 if total or failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
