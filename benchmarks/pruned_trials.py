"""What should CMFBO do with a pruned trial? Left out of the GP, or observed at its last value.

A synthetic stand-in for RL training, cheap enough for many seeds: a test function's f(x, z)
(``optuna_cmfbo.test_functions``, default the 3-d ``curriculum`` one) is the end of a learning
curve ``v_k = f(x, z) (1 - exp(-4 (k + 1) / K)) + noise``, k = 0..K-1, reported at steps
``1000 (k + 1)`` (the same "samples" in every trial), each step costing lambda(z) / K. With a
pruner (``FidelityAwarePruner`` with the settings of ``cmfbo compare --pruner fidelity``) a
pruned trial pays only for the steps it ran. Three variants share the seeds and the budget
(``--budget`` in units of lambda(z_max)):

* ``none``: no pruner (the paper's loop);
* ``exclude``: pruner; a pruned trial is left out of the GP (``pruned_trials="exclude"``);
* ``last_value``: pruner; a pruned trial is observed at its z with its last reported value.

Prints, per variant, the median [IQR] over seeds of the final simple regret at z = 1 (optimal
value minus the noise-free f of the best observed z = 1 point; the best predicted point when
none ran at z = 1 is not used: such a seed scores the regret of no answer, the function's
range), the trials, the pruned trials and the share of the budget spent in pruned trials.

    nice -n 10 python benchmarks/pruned_trials.py --seeds 8 --budget 30
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import optuna

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from optuna_cmfbo import CMFBOSampler, CostBudget, FidelityAwarePruner  # noqa: E402
from optuna_cmfbo.analysis import best_trial  # noqa: E402
from optuna_cmfbo.test_functions import MultiFidelityFunction, get_function  # noqa: E402

K = 10
STEP = 1000
VARIANTS = ("none", "exclude", "last_value")


def make_objective(f: MultiFidelityFunction, noise: float, seed: int):  # type: ignore[no-untyped-def]
    names = f.param_names

    def objective(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0)
        x = np.array(
            [
                trial.suggest_float(n, float(lo), float(hi))
                for n, (lo, hi) in zip(names, f.bounds, strict=True)
            ]
        )
        final = float(f.value(x[None, :], z)[0])
        rng = np.random.default_rng([seed, trial.number])
        cost = float(f.cost(z)[0])
        for k in range(K):
            value = final * (1.0 - math.exp(-4.0 * (k + 1) / K)) + float(rng.normal(0.0, noise))
            trial.report(value, STEP * (k + 1))
            if trial.should_prune():
                trial.set_user_attr("cost", cost * (k + 1) / K)
                raise optuna.TrialPruned()
        trial.set_user_attr("cost", cost)
        return final + float(rng.normal(0.0, noise))

    return objective


def run(
    f: MultiFidelityFunction, variant: str, seed: int, budget: float, noise: float
) -> dict[str, float]:
    pruner: optuna.pruners.BasePruner = optuna.pruners.NopPruner()
    if variant != "none":
        pruner = FidelityAwarePruner(
            percentile=75.0,
            n_startup_trials=3,
            n_min_trials=2,
            n_warmup_steps=STEP * K // 4,
            step_tolerance=0.1,
            match_warm_start=True,
        )
    sampler = CMFBOSampler(
        seed=seed,
        n_startup_trials=3,
        transfer=False,
        pruned_trials="last_value" if variant == "last_value" else "exclude",
    )
    study = optuna.create_study(direction="maximize", sampler=sampler, pruner=pruner)
    study.optimize(make_objective(f, noise, seed), callbacks=[CostBudget(budget)])
    try:
        best = best_trial(study)
        x = np.array([[best.params[n] for n in f.param_names]])
        regret = float(f.regret(f.value(x, 1.0))[0])
    except ValueError:
        regret = math.nan
    pruned = study.get_trials(states=(optuna.trial.TrialState.PRUNED,))
    spent = sum(float(t.user_attrs.get("cost", 0.0)) for t in study.trials)
    return {
        "regret": regret,
        "trials": len(study.trials),
        "pruned": len(pruned),
        "pruned_share": sum(float(t.user_attrs["cost"]) for t in pruned) / spent,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--function", default="curriculum")
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--budget", type=float, default=30.0, help="in units of lambda(z_max)")
    parser.add_argument("--noise", type=float, default=0.02, help="curve noise std")
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    load = os.getloadavg()
    start = time.perf_counter()
    f = get_function(args.function)
    budget = args.budget * float(f.cost(1.0)[0])
    print(
        "| variant | final regret at z = 1, median [IQR] | no z = 1 answer | trials | pruned "
        "| budget in pruned trials |"
    )
    print("|---|---|---|---|---|---|")
    for variant in VARIANTS:
        rows = [run(f, variant, seed, budget, args.noise) for seed in range(args.seeds)]
        regrets = np.array([r["regret"] for r in rows])
        finite = regrets[np.isfinite(regrets)]
        q25, q50, q75 = np.percentile(finite, [25, 50, 75]) if len(finite) else (math.nan,) * 3
        missing = int(np.sum(~np.isfinite(regrets)))
        trials = np.mean([r["trials"] for r in rows])
        pruned = np.mean([r["pruned"] for r in rows])
        share = 100 * np.mean([r["pruned_share"] for r in rows])
        print(
            f"| {variant} | {q50:.3f} [{q25:.3f}, {q75:.3f}] | {missing} | {trials:.1f} | "
            f"{pruned:.1f} | {share:.0f} % |",
            flush=True,
        )
    print(
        f"\n`python benchmarks/pruned_trials.py {shlex.join(sys.argv[1:])}`: {args.seeds} seeds, "
        f"{time.perf_counter() - start:.0f} s, 2-core machine, load {load[0]:.1f} at the start, "
        f"{os.getloadavg()[0]:.1f} at the end"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
