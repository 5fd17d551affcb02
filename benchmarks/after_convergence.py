"""Share of the cost that CMFBO spends at z_max after the optimum is found (issue 6, item 5).

The function and the measure of tests/test_sampler.py::
test_after_convergence_the_budget_buys_cheap_fidelities: f = 1 - |x - c(z)|^2,
c(z) = (0.3 + 0.4 z, 0.6 - 0.2 z), cost 0.1 + z^2, 60 trials; "found" is the first z_max value
>= 0.99. Prints, per variant of benchmarks/cmfbo_variants.py and seed, the z_max cost after that
trial, the total cost after it, the final best z_max value, and the distance of the farthest
later z_max query from the optimum (0.7, 0.4) (the test's ``far``; with ``--min-gain`` the
sampler's ``min_gain``).

Usage::

    python benchmarks/after_convergence.py --variants base,noise,jump,ls --seeds 3
    python benchmarks/after_convergence.py --variants d13,sp2 --seeds 6 --min-gain 0.02
"""

from __future__ import annotations

import argparse

import numpy as np
import optuna
from cmfbo_variants import options_of

from optuna_cmfbo import CMFBOSampler
from optuna_cmfbo.attributes import COST, SIGMA, TRACE


def moving_quadratic(trial: optuna.Trial) -> float:
    z = trial.suggest_float("z", 0.0, 1.0)
    x = np.array([trial.suggest_float("x0", 0.0, 1.0), trial.suggest_float("x1", 0.0, 1.0)])
    c = np.array([0.3 + 0.4 * z, 0.6 - 0.2 * z])
    trial.set_user_attr(COST, 0.1 + z * z)
    return float(1.0 - np.sum((x - c) ** 2))


def after_the_optimum(
    sampler: CMFBOSampler, dump: bool = False
) -> tuple[float, float, float, float] | None:
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(moving_quadratic, n_trials=60)
    z = np.array([t.params["z"] for t in study.trials])
    x = np.array([[t.params["x0"], t.params["x1"]] for t in study.trials])
    value = np.array([t.value for t in study.trials])
    cost = 0.1 + z**2
    best = np.maximum.accumulate(np.where(z == 1.0, value, -np.inf))
    hits = np.nonzero(best >= 0.99)[0]
    if hits.size == 0:
        return None
    later = slice(int(hits[0]) + 1, None)
    if dump:  # the z_max queries after the optimum: x, value, sigma(x, z_max), epsilon
        for t in study.trials[later]:
            if t.params["z"] == 1.0:
                trace = t.user_attrs.get(TRACE, {})
                print(
                    f"    trial {t.number}: x=({t.params['x0']:.3f}, {t.params['x1']:.3f}) "
                    f"value={t.value:.4f} sigma={t.user_attrs.get(SIGMA, float('nan')):.4f} "
                    f"epsilon={trace.get('epsilon', float('nan')):.4f}"
                )
    top = z[later] == 1.0
    far = np.linalg.norm(x[later][top] - [0.7, 0.4], axis=1)
    return (
        float(cost[later][top].sum()),
        float(cost[later].sum()),
        float(best[-1]),
        float(far.max()) if far.size else 0.0,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--variants", default="base")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--dump", action="store_true", help="print the later z_max queries")
    parser.add_argument("--min-gain", type=float, default=None, help="CMFBOSampler(min_gain=)")
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    print(
        "| variant | seed | z_max cost after the optimum | cost after it | share | final best "
        "| farthest later z_max query |"
    )
    print("|---|---|---|---|---|---|---|")
    extra = {} if args.min_gain is None else {"min_gain": args.min_gain}
    for variant in args.variants.split(","):
        for seed in range(args.seeds):
            sampler = CMFBOSampler(seed=seed, **options_of(variant), **extra)
            out = after_the_optimum(sampler, dump=args.dump)
            if out is None:
                print(f"| {variant} | {seed} | optimum not found | | | | |", flush=True)
                continue
            at_top, total, best, far = out
            print(
                f"| {variant} | {seed} | {at_top:.1f} | {total:.1f} | {at_top / total:.0%} | "
                f"{best:.4f} | {far:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
