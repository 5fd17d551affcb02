"""The acquisition's random pre-screen: one call on every candidate against blocks of
``core.acquisition.PRESCREEN_ROWS`` rows (``core.acquisition.prescreen``), side by side.

For each case, a study pre-filled as in ``benchmarks/sampler_overhead.py`` (n finished trials of
the curriculum-shaped function, d parameters + z) gets one trial from CMFBOSampler, whose fitted
GP then scores 2,000 random points plus its training x, as the z_min step's pre-screen does,
with UCB(x, z_min) (mean at z_min, std at z_max: the ``means_and_std`` path of every UCB of the
sampler). Both ways are timed in alternation on the same GP and points (CPU clock, median of
``--repeats``); the values of the two must agree, and the script says whether they are
identical to the last bit.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/prescreen_speed.py
    OMP_NUM_THREADS=1 python benchmarks/prescreen_speed.py --cases 100:7,400:7,200:12 --repeats 30
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
import warnings

import numpy as np
import optuna
from sampler_overhead import Case, prefilled_study

from optuna_cmfbo import CMFBOSampler
from optuna_cmfbo.core.acquisition import PRESCREEN_ROWS, UCB, prescreen, ucb_beta


def fitted_gp(n_trials: int, dim: int, seed: int) -> object:
    """The GP that CMFBOSampler fits for the next trial of a pre-filled study."""
    study, fn = prefilled_study(Case("cmfbo", n_trials, dim), seed, z_max_share=0.1)
    sampler = study.sampler
    assert isinstance(sampler, CMFBOSampler)
    trial = study.ask()
    trial.suggest_float("z", 0.0, 1.0)
    gp = sampler._gp  # the fitted surrogate the sampler keeps between trials
    assert gp is not None
    return gp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", default="100:7,400:7", help="finished_trials:dims,...")
    parser.add_argument("--candidates", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load {os.getloadavg()[0]:.2f}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}; "
        f"CPU clock, median of {args.repeats}; blocks of {PRESCREEN_ROWS} rows"
    )
    print()
    print(
        "| trials | dims | candidates | one call (ms) | blocks (ms) | blocks / one call "
        "| identical |"
    )
    print("|---|---|---|---|---|---|---|")
    for part in args.cases.split(","):
        n_trials, dim = (int(v) for v in part.split(":"))
        gp = fitted_gp(n_trials, dim, args.seed)
        acquisition = UCB(gp, 0.0, ucb_beta(n_trials, dim), 1.0)  # type: ignore[arg-type]
        rng = np.random.default_rng(args.seed)
        X = np.vstack([rng.random((args.candidates, dim)), gp.X_train])  # type: ignore[attr-defined]
        one_call, blocks = [], []
        for _ in range(args.repeats):
            start = time.process_time()
            whole = acquisition(X)
            one_call.append(time.process_time() - start)
            start = time.process_time()
            split = prescreen(acquisition, X)
            blocks.append(time.process_time() - start)
        np.testing.assert_allclose(split, whole, rtol=1e-12, atol=1e-12)
        a, b = statistics.median(one_call) * 1e3, statistics.median(blocks) * 1e3
        print(
            f"| {n_trials} | {dim} + z | {X.shape[0]} | {a:.2f} | {b:.2f} | {b / a:.2f} | "
            f"{'yes' if np.array_equal(split, whole) else 'no (within 1e-12)'} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
