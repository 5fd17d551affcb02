"""One evaluation of the GP's negative log-likelihood (``core.likelihood``) at n training rows,
before and after ``core.gp.keep_on_heap`` lets the C allocator keep its n x n temporaries on the
heap, side by side in one process.

For each case, the likelihood and its gradient are evaluated at the hyperparameters that
CMFBOSampler's first fit starts from, on a study pre-filled as in
``benchmarks/sampler_overhead.py`` (n finished trials of the curriculum-shaped function, d + z).
"Before" is the allocator as the sampler without ``keep_on_heap`` leaves it (the studies are
prepared with it off); the cases run in increasing n, each "before" measured first, as glibc's
threshold only rises. CPU clock, median of ``--repeats`` rounds of
``--evaluations`` evaluations each.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/likelihood_speed.py
    OMP_NUM_THREADS=1 python benchmarks/likelihood_speed.py --cases 200:7,400:7,600:7
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
import warnings
from typing import Any

import numpy as np
import optuna
from sampler_overhead import Case, prefilled_study

import optuna_cmfbo.core.gp as gp_module
from optuna_cmfbo.core.likelihood import negative_log_likelihood


def likelihood_arguments(n_trials: int, dim: int, seed: int) -> tuple[np.ndarray, tuple[Any, ...]]:
    """(theta, the other arguments) of the first likelihood evaluation of CMFBOSampler's fit."""
    captured: list[tuple[np.ndarray, tuple[Any, ...]]] = []
    original = gp_module.minimize

    def capture(fun: Any, x0: np.ndarray, *args: Any, **kwargs: Any) -> Any:
        if not captured:
            captured.append((np.array(x0, dtype=float), tuple(kwargs["args"])))
        return original(fun, x0, *args, **kwargs)

    gp_module.minimize = capture
    try:
        study, _ = prefilled_study(Case("cmfbo", n_trials, dim), seed, z_max_share=0.1)
        study.ask().suggest_float("z", 0.0, 1.0)
    finally:
        gp_module.minimize = original
    return captured[0]


def timed(theta: np.ndarray, args: tuple[Any, ...], evaluations: int, repeats: int) -> float:
    """Median CPU seconds of one evaluation."""
    rounds = []
    for _ in range(repeats):
        start = time.process_time()
        for _ in range(evaluations):
            negative_log_likelihood(theta, *args)
        rounds.append((time.process_time() - start) / evaluations)
    return statistics.median(rounds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", default="100:7,200:7,400:7", help="finished_trials:dims,...")
    parser.add_argument("--evaluations", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
    cases = sorted(tuple(int(v) for v in part.split(":")) for part in args.cases.split(","))
    keep_on_heap = gp_module.keep_on_heap
    gp_module.keep_on_heap = lambda nbytes: None  # "before": the sampler without it
    try:
        prepared = [(n, d, *likelihood_arguments(n, d, args.seed)) for n, d in cases]
    finally:
        gp_module.keep_on_heap = keep_on_heap
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load {os.getloadavg()[0]:.2f}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}; "
        f"CPU clock, median of {args.repeats} x {args.evaluations} evaluations"
    )
    print()
    print("| trials | dims | before (ms) | after keep_on_heap (ms) | after / before |")
    print("|---|---|---|---|---|")
    for n, d, theta, call_args in prepared:
        before = timed(theta, call_args, args.evaluations, args.repeats)
        keep_on_heap(gp_module.HEAP_ARRAYS * n * n * 8)
        after = timed(theta, call_args, args.evaluations, args.repeats)
        print(
            f"| {n} | {d} + z | {before * 1e3:.2f} | {after * 1e3:.2f} | {after / before:.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
