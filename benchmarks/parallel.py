"""Parallel workers: wall time and cost to a regret target with 1, 2, 4 ... workers on one study.

Issue 8's figures: with 4 workers, >= 3x faster to the target in wall time than with 1, at a cost
to the target <= 1.3x the serial one.

Each run is ``python -m cmfbo_cli optimize synthetic --storage URL --workers N`` (the
curriculum-shaped function of ``optuna_cmfbo.test_functions``, 3-D, whose objective sleeps
``--sleep-per-cost`` seconds per evaluation at z = 1, so that, as for RL training, the sampler's
own time is small next to an evaluation), one fresh study per (workers, seed). The benchmark
polls the study; once a complete trial at z = 1 has regret <= ``--target`` it stops the run
(SIGINT: the trials still running are set to FAIL) and reads from the storage:

* wall time to target: completion of the trial that reached the target minus the start of the
  first trial;
* cost to target: summed ``cost`` of the trials that completed up to that moment (1000 per
  evaluation at z = 1, printed in those units / 1000), whatever their worker.

A run that never gets there stops at ``--budget`` and counts as not reached. The table gives the
median over seeds and the ratios to one worker (medians of the per-seed ratios); the machine's
load average is printed before and after, as other processes compete with the workers' samplers.

Usage::

  python benchmarks/parallel.py --storage postgresql+psycopg2://u@host/db --workers 1,2,4 --seeds 3
  python benchmarks/parallel.py --storage sqlite:///p.db --workers 1,2 --seeds 1 --sleep-per-cost 2
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import optuna
from optuna.trial import TrialState

from optuna_cmfbo.storage import open_storage

ROOT = Path(__file__).resolve().parents[1]
SAMPLES_PER_EVALUATION = 1000.0


@dataclass
class Run:
    workers: int
    seed: int
    reached: bool
    wall_to_target: float | None  # seconds
    cost_to_target: float | None  # evaluations at z = 1
    trials: int
    wall_total: float
    dedup_moves: int
    dedup_seconds_median: float | None
    # seconds per trial not spent sleeping (sampler, storage, process start), median; and the
    # trials that had completed when the target was reached
    overhead_median: float | None = None
    trials_to_target: int | None = None


def _study_name(prefix: str, workers: int, seed: int) -> str:
    return f"{prefix}-w{workers}-s{seed}"


def _regret_reached(study: optuna.Study, target: float) -> optuna.trial.FrozenTrial | None:
    """The first complete trial (by completion time) at z = 1 with regret <= target."""
    done = [
        t
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if t.params.get("z") == 1.0 and t.value is not None and 1.0 - t.value <= target
    ]
    return min(done, key=lambda t: t.datetime_complete) if done else None  # type: ignore[arg-type,return-value]


def _run(args: argparse.Namespace, workers: int, seed: int) -> Run:
    name = _study_name(args.prefix, workers, seed)
    cmd = [
        sys.executable, "-m", "cmfbo_cli", "optimize", "synthetic", "--storage", args.storage,
        "--study-name", name, "--workers", str(workers), "--seed", str(seed),
        "--budget", str(args.budget * SAMPLES_PER_EVALUATION),
        "--sleep-per-cost", str(args.sleep_per_cost), "--no-progress", "--no-confirm",
        "--heartbeat-interval", "5", "--grace-period", "30",
    ]  # fmt: skip
    log = open(Path(args.log_dir) / f"{name}.log", "w")  # noqa: SIM115
    start = time.time()
    process = subprocess.Popen(
        cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    hit = None
    storage = open_storage(args.storage, heartbeat_interval=None, grace_period=None)
    while process.poll() is None:
        time.sleep(1.0)
        try:
            study = optuna.load_study(study_name=name, storage=storage)
        except KeyError:
            continue
        hit = _regret_reached(study, args.target)
        if hit is not None:
            os.killpg(process.pid, signal.SIGINT)
            break
    process.wait()
    log.close()
    wall_total = time.time() - start
    study = optuna.load_study(study_name=name, storage=storage)
    trials = study.get_trials(deepcopy=False)
    hit = _regret_reached(study, args.target)
    started = [t.datetime_start for t in trials if t.datetime_start is not None]
    t0 = min(started)
    sampler = [
        float(t.system_attrs["cmfbo:deduplication"]["seconds"])
        for t in trials
        if "cmfbo:deduplication" in t.system_attrs
    ]
    moves = sum(
        int(t.system_attrs["cmfbo:deduplication"]["moves"])
        for t in trials
        if "cmfbo:deduplication" in t.system_attrs
    )
    overhead = [
        (t.datetime_complete - t.datetime_start).total_seconds()
        - args.sleep_per_cost * float(t.user_attrs["cost"]) / SAMPLES_PER_EVALUATION
        for t in trials
        if t.state == TrialState.COMPLETE
        and t.datetime_start is not None
        and t.datetime_complete is not None
        and "cost" in t.user_attrs
    ]
    wall = cost = None
    before_hit = None
    if hit is not None:
        assert hit.datetime_complete is not None
        wall = (hit.datetime_complete - t0).total_seconds()
        cost = (
            sum(
                float(t.user_attrs.get("cost", 0.0))
                for t in trials
                if t.state == TrialState.COMPLETE
                and t.datetime_complete is not None
                and t.datetime_complete <= hit.datetime_complete
            )
            / SAMPLES_PER_EVALUATION
        )
        before_hit = sum(
            1
            for t in trials
            if t.state == TrialState.COMPLETE
            and t.datetime_complete is not None
            and t.datetime_complete <= hit.datetime_complete
        )
    return Run(
        workers=workers,
        seed=seed,
        reached=hit is not None,
        wall_to_target=wall,
        cost_to_target=cost,
        trials=len(trials),
        wall_total=wall_total,
        dedup_moves=moves,
        dedup_seconds_median=statistics.median(sampler) if sampler else None,
        overhead_median=statistics.median(overhead) if overhead else None,
        trials_to_target=before_hit,
    )


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def _table(runs: list[Run], worker_counts: list[int]) -> str:
    serial = {r.seed: r for r in runs if r.workers == worker_counts[0]}
    lines = [
        f"| workers | reached | median wall to target (s) | median cost to target | "
        f"wall speed-up vs {worker_counts[0]} | cost ratio vs {worker_counts[0]} | "
        "re-proposals | median duplicate check (s) | trials to target | overhead per trial (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n in worker_counts:
        mine = [r for r in runs if r.workers == n]
        reached = [r for r in mine if r.reached]
        speed = [
            serial[r.seed].wall_to_target / r.wall_to_target  # type: ignore[operator]
            for r in reached
            if serial.get(r.seed) is not None and serial[r.seed].reached
        ]
        ratio = [
            r.cost_to_target / serial[r.seed].cost_to_target  # type: ignore[operator]
            for r in reached
            if serial.get(r.seed) is not None and serial[r.seed].reached
        ]
        wall = _median([r.wall_to_target for r in reached if r.wall_to_target is not None])
        cost = _median([r.cost_to_target for r in reached if r.cost_to_target is not None])
        check = _median([r.dedup_seconds_median for r in mine if r.dedup_seconds_median])
        to_target = _median([float(r.trials_to_target) for r in reached if r.trials_to_target])
        overhead = _median([r.overhead_median for r in mine if r.overhead_median is not None])
        lines.append(
            f"| {n} | {len(reached)}/{len(mine)} | "
            + ("-" if wall is None else f"{wall:.0f}")
            + " | "
            + ("-" if cost is None else f"{cost:.1f}")
            + " | "
            + ("-" if not speed else f"{statistics.median(speed):.2f}x")
            + " | "
            + ("-" if not ratio else f"{statistics.median(ratio):.2f}")
            + f" | {sum(r.dedup_moves for r in mine)} | "
            + ("-" if check is None else f"{check:.3f}")
            + " | "
            + ("-" if to_target is None else f"{to_target:.0f}")
            + " | "
            + ("-" if overhead is None else f"{overhead:.2f}")
            + " |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--storage", required=True, help="Optuna storage URL (PostgreSQL)")
    parser.add_argument("--workers", default="1,2,4", help="worker counts, comma-separated")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--sleep-per-cost", type=float, default=8.0, help="s per evaluation at z=1")
    parser.add_argument("--budget", type=float, default=40.0, help="in evaluations at z = 1")
    parser.add_argument("--target", type=float, default=0.1, help="regret target at z = 1")
    parser.add_argument("--prefix", default="parallel", help="study name prefix")
    parser.add_argument("--log-dir", default="parallel-logs")
    parser.add_argument("--out", default=None, help="write the runs as JSON here")
    args = parser.parse_args(argv)
    worker_counts = [int(w) for w in args.workers.split(",")]
    if any(w < 1 for w in worker_counts):
        parser.error(f"--workers must be >= 1, got --workers={args.workers!r}")
    Path(args.log_dir).mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    print(f"load before: {os.getloadavg()}, {os.cpu_count()} cores", flush=True)
    runs: list[Run] = []
    done: dict[tuple[int, int], Run] = {}
    if args.out and Path(args.out).is_file():  # resume a benchmark that was interrupted
        for item in json.loads(Path(args.out).read_text())["runs"]:
            run = Run(**item)
            done[(run.workers, run.seed)] = run
    for seed in range(args.seeds):
        for n in worker_counts:
            run = done.get((n, seed)) or _run(args, n, seed)
            runs.append(run)
            print(
                f"workers {n} seed {seed}: "
                + (
                    f"target at {run.wall_to_target:.0f} s, cost {run.cost_to_target:.1f}"
                    if run.reached
                    else "target not reached"
                )
                + f" ({run.trials} trials, {run.dedup_moves} re-proposals), load "
                f"{os.getloadavg()[0]:.1f}",
                flush=True,
            )
            if args.out:
                Path(args.out).write_text(
                    json.dumps({"args": vars(args), "runs": [asdict(r) for r in runs]}, indent=1)
                )
    print(f"load after: {os.getloadavg()}")
    print(_table(runs, worker_counts))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
