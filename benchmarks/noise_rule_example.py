"""The OptunaHub example under ``fidelity_noise`` with and without its 20-point rule (issue 6).

Runs ``package/samplers/cmfbo/example.py``'s objective (a narrow bump whose peak moves with z,
cost 0.1 + z^2, budget 15) with ``CMFBOSampler(seed=0)`` for each value of
``core.gp._NOISE_SLOPE_MIN_POINTS`` given (the number of observations below which the
z-dependent noise term c stays 0; 20 is the default, 0 fits c from the start) and prints the
study's answer at z = 1 and, per trial, z, the value and the fitted l_z of the trial's trace.

Usage::

    python benchmarks/noise_rule_example.py --min-points 0 20
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import optuna

import optuna_cmfbo
from optuna_cmfbo import attributes as attrs
from optuna_cmfbo.core import gp as core_gp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "package" / "samplers" / "cmfbo"))
from example import objective  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--min-points", type=int, nargs="+", default=[0, 20])
    parser.add_argument("--budget", type=float, default=15.0)
    parser.add_argument("--trials", action="store_true", help="print every trial")
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    logging.disable(logging.WARNING)
    for min_points in args.min_points:
        core_gp._NOISE_SLOPE_MIN_POINTS = min_points
        study = optuna.create_study(direction="maximize", sampler=optuna_cmfbo.CMFBOSampler(seed=0))
        study.optimize(objective, callbacks=[optuna_cmfbo.CostBudget(args.budget)])
        answer = optuna_cmfbo.best_trial(study)
        print(
            f"min points {min_points}: {len(study.trials)} trials, answer at z = 1: "
            f"trial {answer.number}, value {answer.value:.4f}"
        )
        if args.trials:
            for t in study.trials:
                trace = t.user_attrs.get(attrs.TRACE, {})
                lz = trace.get("lengthscale_z")
                print(
                    f"  {t.number:3d} z={t.params['z']:.3f} value={t.value:.4f} "
                    f"l_z={'-' if lz is None else f'{lz:.3g}'}"
                )


if __name__ == "__main__":
    main()
