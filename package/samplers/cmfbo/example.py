"""CMFBO on a two-fidelity toy problem, loaded through OptunaHub.

f(x, z) is a bump whose peak moves from x = 0.7 at the easiest difficulty z = 0 to x = 0.3 at the
original task z = 1; an evaluation at z costs 0.1 + z^2. The sampler decides z; the study stops
once the summed ``cost`` reaches the budget; the answer is the best trial at z = 1.

Run from the repository root: ``python package/samplers/cmfbo/example.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import optuna
import optunahub

HERE = Path(__file__).resolve().parent


def load() -> object:
    """The package, from this checkout (``registry_root``) rather than from the hub."""
    return optunahub.load_local_module(package="samplers/cmfbo", registry_root=str(HERE.parents[1]))


def objective(trial: optuna.Trial) -> float:
    z = trial.suggest_float("z", 0.0, 1.0)  # difficulty: chosen by the sampler
    x = trial.suggest_float("x", 0.0, 1.0)
    y = trial.suggest_float("y", 0.0, 1.0)
    trial.set_user_attr("cost", 0.1 + z**2)  # what this evaluation cost
    peak = 0.7 - 0.4 * z
    return math.exp(-((x - peak) ** 2 + (y - 0.5) ** 2) / 0.05)


def main(budget: float = 15.0, seed: int = 0) -> optuna.Study:
    cmfbo = load()
    study = optuna.create_study(direction="maximize", sampler=cmfbo.CMFBOSampler(seed=seed))
    study.optimize(objective, callbacks=[cmfbo.CostBudget(budget)])
    answer = cmfbo.best_trial(study)
    print(f"{len(study.trials)} trials; answer at z = 1: trial {answer.number}, {answer.params}")
    print(f"value {answer.value:.4f} (Optuna's best_trial, at any z: {study.best_value:.4f})")
    return study


if __name__ == "__main__":
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    main()
