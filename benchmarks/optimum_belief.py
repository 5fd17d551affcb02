"""What the models believe at z_max about the optimum (and a decoy) they have not found yet.

For each stored race study and each checkpoint of ``--trials``, refits the GP of a
``CMFBOSampler`` of ``--variant``'s options on the study's first trials (as
``benchmarks/refit_study.py``) and a GP of the z_max trials alone (``GPUCBSampler``'s model,
what Optuna's GPSampler has), and prints, at the function's optimum x* (and its first decoy,
where it has one), each model's posterior mean and std at z_max, in objective units, and the
share of a fixed Sobol set of x whose log EI at z_max (over the model's incumbent, its best
posterior mean at a z_max trial) is above x*'s: 0 means the log EI search at z_max would go
to x* first, 0.5 that half of the box looks better to it. Only checkpoints before the study's
first z_max trial within ``--radius`` of x* are counted (the optimum not yet found there).
With each refit, the multi-fidelity GP's z-weighted component: its longest length scale l1 and
its variance s1^2 (standardised units), and per checkpoint how many fits had l1 at the bound 20,
a component constant in x (an offset at z_max that the first z_max trials pin down).

A multi-fidelity GP that has learned from misleading low fidelities is expected to be sure, and
wrong, at an x* that no z_max trial has seen; the z_max-only GP only knows it has not looked.

Usage::

    python benchmarks/optimum_belief.py --function misleading --noise 0.05 --trials 10,20,30 \\
        sqlite:///d19_misleading_n0.05_s10.db
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np
import optuna
from refit_study import both_models
from scipy.stats import qmc

from optuna_cmfbo.core.acquisition import LogEI
from optuna_cmfbo.core.gp import FidelityGP, GPHyperparameters
from optuna_cmfbo.test_functions import get_function

_SOBOL_POINTS = 1024
# A component length scale this long is at the fit's upper bound, 20 (without a variant's
# ``component_lengthscale_max``).
_AT_BOUND = 19.9


def _cube(fn_bounds: np.ndarray, x: np.ndarray) -> np.ndarray:
    return (x - fn_bounds[:, 0]) / (fn_bounds[:, 1] - fn_bounds[:, 0])


def _share_above(
    gp: FidelityGP, z: float | None, best: float, x: np.ndarray, points: np.ndarray
) -> float:
    """The share of ``points`` (the Sobol set) whose log EI at z exceeds x's."""
    log_ei = LogEI(gp, z, best)
    values = log_ei(points)
    return float(np.mean(values > log_ei(x[None, :])[0]))


def belief(
    study: optuna.Study, variant: str, n_trials: int, points: np.ndarray
) -> tuple[list[tuple[float, float, float, float, float, float]], GPHyperparameters] | None:
    """Per point: (MF mean, MF std, MF share above, alone mean, alone std, alone share), and
    the multi-fidelity GP's hyperparameters."""
    models = both_models(study, variant, n_trials, 2)
    if models is None:
        return None
    gp, alone, at_top = models
    best_mf = float(np.max(gp.predict(gp.X_train[at_top], 1.0)[0]))
    best_alone = float(np.max(alone.predict(gp.X_train[at_top], None)[0]))
    sobol = qmc.Sobol(gp.dim_x, scramble=True, seed=0).random(_SOBOL_POINTS)
    rows = []
    for x in points:
        mean, std = gp.predict(x[None, :], 1.0)
        mean_a, std_a = alone.predict(x[None, :], None)
        rows.append(
            (
                float(mean[0]),
                float(std[0]),
                _share_above(gp, 1.0, best_mf, x, sobol),
                float(mean_a[0]),
                float(std_a[0]),
                _share_above(alone, None, best_alone, x, sobol),
            )
        )
    return rows, gp.hyperparameters


def _component(hp: GPHyperparameters) -> tuple[float, float]:
    """The z-weighted component's longest length scale l1 and its variance s1^2 (nan, 0:
    none)."""
    if hp.component_lengthscales is None:
        return float("nan"), 0.0
    return float(np.max(hp.component_lengthscales)), float(hp.component_variance)


def _first_found(study: optuna.Study, x_star: np.ndarray, radius: float, dim: int) -> int:
    """The number of the first complete z_max trial within ``radius`` of x* (len + 1: none)."""
    for t in study.trials:
        if t.state != optuna.trial.TrialState.COMPLETE or t.params.get("z", 0.0) < 1.0:
            continue
        x = np.array([t.params[f"x_{i}"] for i in range(dim)])
        if float(np.linalg.norm(x - x_star)) <= radius:
            return t.number
    return len(study.trials) + 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("storages", nargs="+")
    parser.add_argument("--function", required=True)
    parser.add_argument("--noise", type=float, default=0.0, help="the studies' noise (title)")
    parser.add_argument("--variant", default="d19")
    parser.add_argument("--trials", default="10,20,30", help="checkpoints, comma-separated")
    parser.add_argument("--radius", type=float, default=0.15)
    args = parser.parse_args()
    checkpoints = [int(k) for k in args.trials.split(",")]
    if any(k < 2 for k in checkpoints):
        raise SystemExit(f"--trials must be >= 2 each, got {args.trials}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    fn = get_function(args.function)
    names = ["optimum"] + [f"decoy {i}" for i in range(len(fn.decoys))][:1]
    raw = [fn.optimizers[0]] + [d for d in fn.decoys][:1]
    points = np.array([_cube(fn.bounds, np.asarray(x, dtype=float)) for x in raw])
    truth = [
        float(np.asarray(fn.value(np.asarray(x, dtype=float)[None, :], 1.0)).reshape(-1)[0])
        for x in raw
    ]
    print(
        f"{args.function}, noise {args.noise:g}: z_max belief at "
        + ", ".join(f"the {n} (f = {v:.2f})" for n, v in zip(names, truth, strict=True))
        + f" before a z_max trial within {args.radius:g} of the optimum"
    )
    print(
        "| study | trials | point | MF mean / std / share above | alone mean / std / share above "
        "| MF component: longest l1 / s1^2 |"
    )
    print("|---|---|---|---|---|---|")
    components: dict[int, list[tuple[float, float]]] = {}
    pooled: dict[tuple[int, str], list[tuple[float, ...]]] = {}
    for storage in args.storages:
        for summary in optuna.get_all_study_summaries(storage):
            study = optuna.load_study(study_name=summary.study_name, storage=storage)
            found = _first_found(study, fn.optimizers[0], args.radius, fn.dim)
            for k in checkpoints:
                if k > found:
                    continue
                fitted = belief(study, args.variant, k, points)
                if fitted is None:
                    continue
                rows, hp = fitted
                l1, s1 = _component(hp)
                components.setdefault(k, []).append((l1, s1))
                for name, row in zip(names, rows, strict=True):
                    pooled.setdefault((k, name), []).append(row)
                    print(
                        f"| {summary.study_name} | {k} | {name} | "
                        f"{row[0]:.2f} / {row[1]:.3f} / {row[2]:.2f} | "
                        f"{row[3]:.2f} / {row[4]:.3f} / {row[5]:.2f} | {l1:.2f} / {s1:.3g} |"
                    )
    print()
    print("| trials | point | studies | MF: median mean / std / share above | alone: the same |")
    print("|---|---|---|---|---|")
    for (k, name), pooled_rows in sorted(pooled.items()):
        med = [statistics.median(r[i] for r in pooled_rows) for i in range(6)]
        print(
            f"| {k} | {name} | {len(pooled_rows)} | {med[0]:.2f} / {med[1]:.3f} / {med[2]:.2f} | "
            f"{med[3]:.2f} / {med[4]:.3f} / {med[5]:.2f} |"
        )
    print()
    print(
        f"| trials | fits | the component's longest l1 at its bound (>= {_AT_BOUND:g}) | median "
        "longest l1 | median s1^2 |"
    )
    print("|---|---|---|---|---|")
    for k, fits in sorted(components.items()):
        longest = [f[0] for f in fits]
        print(
            f"| {k} | {len(fits)} | {sum(v >= _AT_BOUND for v in longest)} | "
            f"{statistics.median(longest):.2f} | {statistics.median(f[1] for f in fits):.3g} |"
        )


if __name__ == "__main__":
    main()
