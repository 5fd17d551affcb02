"""Per-trial cost of the CMFBO numerical core: GP refit + progressive acquisition.

Simulates the steady state of a study: a GP is fitted once on n observations (cold fit, timed
separately), then for each of `--trials` trials the point proposed by progressive_acquisition
(paper Algorithm 1) is evaluated on a synthetic f(x, z), appended, and the GP refit (warm start)
and the next proposal are timed. Prints the figures; asserts nothing.

    python benchmarks/core_speed.py                 # the two sizes of the speed requirement
    python benchmarks/core_speed.py --sizes 100x7 --trials 20
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from optuna_cmfbo.core.gp import FidelityGP  # noqa: E402
from optuna_cmfbo.core.progressive import (  # noqa: E402
    epsilon_in_objective_units,
    progressive_acquisition,
)


def objective(X: np.ndarray, z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A smooth multi-fidelity test function: returns in about [0, 1], noisier at low z."""
    d = X.shape[1]
    centre = 0.3 + 0.4 * np.arange(d) / max(d - 1, 1)
    base = np.exp(-4.0 * np.mean((X - centre) ** 2, axis=1) * d / 2)
    return base * (0.6 + 0.4 * z) + 0.02 * (1.5 - z) * rng.standard_normal(X.shape[0])


def run(n: int, d: int, trials: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    z = rng.random(n)
    y = objective(X, z, rng)
    gp = FidelityGP(d, seed=seed)
    t0 = time.perf_counter()
    gp.fit(X, z, y)
    cold = time.perf_counter() - t0
    fit_times, acq_times, steps = [], [], []
    for trial in range(trials):
        t0 = time.perf_counter()
        result = progressive_acquisition(
            gp,
            t=n + trial + 1,
            epsilon=epsilon_in_objective_units(0.02, gp.y_range),
            rng=rng,
        )
        acq_times.append(time.perf_counter() - t0)
        steps.append(len(result.z_path))
        X = np.vstack([X, result.x])
        z = np.append(z, result.z)
        y = np.append(y, objective(result.x[None, :], np.array([result.z]), rng))
        t0 = time.perf_counter()
        gp.fit(X, z, y)
        fit_times.append(time.perf_counter() - t0)
    total = np.array(fit_times) + np.array(acq_times)
    print(
        f"n={n:4d} d={d:2d}+1  cold fit {cold:.3f} s | per trial: warm fit median "
        f"{np.median(fit_times):.3f} s, acquisition median {np.median(acq_times):.3f} s, "
        f"total median {np.median(total):.3f} s, mean {np.mean(total):.3f} s, "
        f"max {np.max(total):.3f} s | z steps per trial {np.mean(steps):.1f} "
        f"(l_z={gp.hyperparameters.lengthscale_z:.2f})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=["100x7", "200x12"], help="n x d")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()}")
    for size in args.sizes:
        n, d = (int(v) for v in size.split("x"))
        run(n, d, args.trials, args.seed)
    print(f"load average {os.getloadavg()}")


if __name__ == "__main__":
    main()
