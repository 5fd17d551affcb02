"""Where a CMFBO run's cost went until it reached the target: the studies of cmfbo_variants.py.

For each (variant, seed) study of ``benchmarks/cmfbo_variants.py`` in ``--storage`` (finished
ones; nothing is run), up to the trial at which the best z_max value came within 5 % of the
range of the optimum (the whole run if it never did), prints the cost spent at z_min, at
intermediate levels 0 < z < 1 and at z_max, and how much of the intermediate and z_max cost went
to points x whose noise-free value at z_max, f(x, 1), is more than half the range below the
optimum (points that cannot be the answer), and how many trials a rule of the ``cmfbo_trace``
attribute changed (``skipped_from``, ``refocused_from``; absent in studies run before it).

Usage::

    python benchmarks/cmfbo_profile.py --function curriculum --variants base,refocus \
        --storage sqlite:////tmp/sampler6/variants-curriculum.db
"""

from __future__ import annotations

import argparse

import numpy as np
import optuna

from optuna_cmfbo import attributes as attrs
from optuna_cmfbo.race import study_name
from optuna_cmfbo.test_functions import get_function


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--function", required=True)
    parser.add_argument("--variants", default="base")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--noise", type=float, default=0.0)
    parser.add_argument("--storage", required=True)
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    fn = get_function(args.function)
    target = fn.optimal_value - 0.05 * fn.value_range()
    poor = fn.optimal_value - 0.5 * fn.value_range()
    print(
        "| variant | seed | reached 5 % | cost | z = 0 | 0 < z < 1 | of it at poor x | "
        "z = 1 | of it at poor x | skipped | refocused |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for variant in args.variants.split(","):
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            name = study_name(args.function, f"cmfbo~{variant}", seed, args.noise)
            study = optuna.load_study(study_name=name, storage=args.storage)
            trials = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
            keys = [k for k in fn.param_names if k != "z"]
            X = np.array([[t.params[k] for k in keys] for t in trials])
            z = np.array([t.params["z"] for t in trials])
            cost = fn.cost(z)
            top = fn.evaluate(X, np.ones(z.size))
            best = np.maximum.accumulate(np.where(z >= 1.0, top, -np.inf))
            reached = np.nonzero(best >= target)[0]
            end = int(reached[0]) + 1 if reached.size else z.size
            c, zz, tt = cost[:end], z[:end], top[:end]
            mid = (zz > 0) & (zz < 1)
            traces = [t.user_attrs.get(attrs.TRACE, {}) for t in trials[:end]]
            print(
                f"| {variant} | {seed} | {'yes' if reached.size else 'no'} | {c.sum():.1f} | "
                f"{c[zz == 0].sum():.1f} | {c[mid].sum():.1f} | {c[mid & (tt < poor)].sum():.1f} | "
                f"{c[zz >= 1].sum():.1f} | {c[(zz >= 1) & (tt < poor)].sum():.1f} | "
                f"{sum('skipped_from' in tr for tr in traces)} | "
                f"{sum('refocused_from' in tr for tr in traces)} |"
            )


if __name__ == "__main__":
    main()
