"""Quick start: a CMFBO study on a synthetic multi-fidelity function (seconds, no simulator).

The objective reads its difficulty z with ``trial.suggest_float("z", 0.0, 1.0)``; CMFBOSampler
chooses z (cheap easy tasks first, the original task z = 1 where the surrogate is confident) and
``CostBudget`` stops the study when the summed ``cost`` user attribute reaches the budget. The
answer is the best trial at full difficulty (``best_trial``), never a low-fidelity value.

Run:  python examples/quickstart_synthetic.py [--storage sqlite:///quickstart.db]
"""

from __future__ import annotations

import argparse

import optuna

from optuna_cmfbo import CMFBOSampler, CostBudget, best_trial
from optuna_cmfbo.analysis import sensitivity_report
from optuna_cmfbo.test_functions import Curriculum


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--storage", default=None, help="Optuna storage URL (default: in memory)")
    parser.add_argument("--budget", type=float, default=30.0, help="N_total, in cost units")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    function = Curriculum(dim=3)  # f(x, z) on [0, 1]^3, cost 0.1 + 0.9 z^2, optimum 1 at z = 1
    objective = function.make_objective(seed=args.seed)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        direction="maximize",
        sampler=CMFBOSampler(seed=args.seed),
        storage=args.storage,
        study_name="quickstart",
        load_if_exists=True,
    )
    study.optimize(objective, callbacks=[CostBudget(args.budget, show_progress_bar=True)])

    zs = [t.params["z"] for t in study.trials]
    print(f"{len(study.trials)} trials, z from {min(zs):.2f} to {max(zs):.2f}")
    best = best_trial(study)
    x = [round(best.params[name], 3) for name in function.param_names]
    print(f"best at z = 1: trial #{best.number}, f = {best.value:.4f}, x = {x}")
    regret = float(function.regret(float(best.value or 0.0)))
    print(f"regret to the known optimum {function.optimal_value}: {regret:.4f}")
    print(sensitivity_report(study))


if __name__ == "__main__":
    main()
