"""One race study's trials, one line each: the query, its noise-free value at z_max, the trace.

For a study of ``cmfbo race`` or ``benchmarks/cmfbo_variants.py`` (nothing is run), prints per
trial: number, z, cumulative cost, the observed value, the noise-free value at z_max f(x, 1),
the distance of x to the optimum at z_max, x, and from the ``cmfbo_trace`` attribute l_z, the
noise std at z_min and z_max, the shortest x length scales, the flat coordinates, epsilon, the
sigma along Algorithm 1's z path and whether the redundancy fallback fired; then the cost spent
at z = 0, at 0 < z < 1 and at z_max, and the best noise-free f(x, 1) of the z_max trials.
The trial dumps quoted in docs/race.md ("Ten-seed races of issue 6") come from it.

Usage::

    python benchmarks/race_trials.py --function curriculum --study race-curriculum-cmfbo-seed1 \
        --storage sqlite:///race-curriculum-cmfbo.db
"""

from __future__ import annotations

import argparse

import numpy as np
import optuna

from optuna_cmfbo import attributes as attrs
from optuna_cmfbo.test_functions import get_function


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--function", required=True)
    parser.add_argument("--study", required=True)
    parser.add_argument("--storage", required=True)
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    fn = get_function(args.function)
    study = optuna.load_study(study_name=args.study, storage=args.storage)
    optimum = fn.optimizers[0]
    total, by_band, best = 0.0, {"z = 0": 0.0, "0 < z < 1": 0.0, "z = 1": 0.0}, -np.inf
    for t in study.trials:
        x = np.array([t.params[f"x_{i}"] for i in range(fn.dim)])
        z = float(t.params["z"])
        cost = float(t.user_attrs.get(attrs.COST, 0.0))
        total += cost
        f1 = float(fn.value(x[None, :], np.array([1.0]))[0])
        band = "z = 0" if z <= 0.0 else ("z = 1" if z >= 1.0 else "0 < z < 1")
        by_band[band] += cost
        if band == "z = 1":
            best = max(best, f1)
        trace = t.user_attrs.get("cmfbo_trace", {})
        value = float("nan") if t.value is None else t.value
        print(
            f"{t.number:4d} z={z:.2f} cost={total:6.1f} y={value:.3f} f(x,1)={f1:.3f} "
            f"|x-x*|={np.linalg.norm(x - optimum):.2f} x={np.round(x, 2)} "
            f"l_z={trace.get('lengthscale_z', float('nan')):.2f} "
            f"noise std z_min/z_max={np.round(trace.get('noise_std', []), 4)} "
            f"l_x={np.round(trace.get('lengthscales_x', []), 2)} flat={trace.get('flat')} "
            f"epsilon={trace.get('epsilon', float('nan')):.3f} "
            f"sigma={np.round(trace.get('sigma_path', []), 3)} redundant={trace.get('redundant')}"
        )
    print(", ".join(f"cost at {k}: {v:.1f}" for k, v in by_band.items()))
    print(f"best noise-free f(x, 1) of the z_max trials: {best:.3f}")


if __name__ == "__main__":
    main()
