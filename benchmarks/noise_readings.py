"""How well CMFBO's GP reads the race's observation noise: the fitted noise std at z_max.

Reads the ``cmfbo_trace`` user attribute (``noise_std``: the fitted noise std at z_min and z_max,
objective units) of every trial from ``--from`` on in stored race studies of one function and
noise, and prints its quartiles as a multiple of the race's noise std (``noise`` x the
function's range at z_max), and the share of trials where the fit put less than a quarter of
it at z_max. The race adds the same noise at every fidelity (the function's own noise on top,
``biased-noisy``'s 0.15 (1 - z)), so the true multiple at z_max is 1. Nothing is refitted.

Usage::

    python benchmarks/noise_readings.py --function curriculum --noise 0.05 \\
        sqlite:///d19_curriculum_n0.05_s10.db sqlite:///d19_curriculum_n0.05_s20.db
"""

from __future__ import annotations

import argparse

import numpy as np
import optuna

from optuna_cmfbo.test_functions import get_function


def readings(storages: list[str], first: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(z_min, z_max) fitted noise std of each trial numbered >= first, and the studies."""
    low: list[float] = []
    top: list[float] = []
    studies = 0
    for storage in storages:
        for summary in optuna.get_all_study_summaries(storage):
            study = optuna.load_study(study_name=summary.study_name, storage=storage)
            studies += 1
            for trial in study.get_trials(deepcopy=False):
                trace = trial.user_attrs.get("cmfbo_trace")
                if trial.number < first or not isinstance(trace, dict):
                    continue
                noise = trace.get("noise_std")
                if isinstance(noise, list) and len(noise) == 2:
                    low.append(float(noise[0]))
                    top.append(float(noise[1]))
    return np.array(low), np.array(top), studies


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("storages", nargs="+")
    parser.add_argument("--function", required=True)
    parser.add_argument("--noise", type=float, required=True, help="the race's --noise (> 0)")
    parser.add_argument("--from", dest="first", type=int, default=20, help="first trial number")
    args = parser.parse_args()
    if not args.noise > 0:
        raise SystemExit(f"--noise must be > 0, got {args.noise}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    true_std = args.noise * get_function(args.function).value_range()
    low, top, studies = readings(args.storages, args.first)
    if top.size == 0:
        raise SystemExit("no trial with a cmfbo_trace noise_std in these storages")
    ratio = top / true_std
    quartiles = np.quantile(ratio, [0.1, 0.25, 0.5, 0.75, 0.9])
    print(
        f"{args.function}, noise {args.noise:g} (std {true_std:.4g}): fitted noise std at z_max "
        f"/ the race's, trials {args.first}+ of {studies} studies ({top.size} trials)"
    )
    print("| 10 % | 25 % | median | 75 % | 90 % | share under 0.25 | z_min / the race's, median |")
    print("|---|---|---|---|---|---|---|")
    print(
        "| "
        + " | ".join(f"{q:.2f}" for q in quartiles)
        + f" | {float(np.mean(ratio < 0.25)):.2f} | {float(np.median(low / true_std)):.2f} |"
    )


if __name__ == "__main__":
    main()
