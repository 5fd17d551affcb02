"""Does CMFBO's query sequence depend on the unit and offset of the objective? (issue 6)

Runs the tiny curriculum-shaped function of tests/test_sampler.py (3 parameters, 8 trials,
``CMFBOSampler(seed=0, n_startup_trials=3, alpha=0.5, epsilon=0.1, n_starts=2,
n_candidates=128)``) on f and on ``scale * f + shift`` and prints, per trial, z of each and the
largest difference of their parameters. The sampler should not see the unit of y. To measure an
older commit, run this file with ``PYTHONPATH`` pointing at a checkout of it.

Usage::

    python benchmarks/unit_invariance.py --fidelity-noise on off
    PYTHONPATH=/path/to/old/checkout python benchmarks/unit_invariance.py --fidelity-noise on
"""

from __future__ import annotations

import argparse
import logging

import optuna

from optuna_cmfbo import CMFBOSampler


def curriculum(trial: optuna.Trial) -> float:
    z = trial.suggest_float("z", 0.0, 1.0)
    x = trial.suggest_float("x", 0.0, 1.0)
    y = trial.suggest_float("y", 0.0, 1.0)
    return -((x - 0.3 - 0.2 * (1 - z)) ** 2) * (1 + 3 * z) - (y - 0.6) ** 2 + 0.1 * z


def run(fidelity_noise: bool, scale: float, shift: float) -> list[dict[str, float]]:
    sampler = CMFBOSampler(
        seed=0,
        n_startup_trials=3,
        alpha=0.5,
        epsilon=0.1,
        n_starts=2,
        n_candidates=128,
        fidelity_noise=fidelity_noise,
    )
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(lambda t: scale * curriculum(t) + shift, n_trials=8)
    return [t.params for t in study.trials]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fidelity-noise", nargs="+", choices=["on", "off"], default=["on"])
    parser.add_argument("--scale", type=float, default=1000.0)
    parser.add_argument("--shift", type=float, default=-50.0)
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    logging.disable(logging.WARNING)
    for mode in args.fidelity_noise:
        a = run(mode == "on", 1.0, 0.0)
        b = run(mode == "on", args.scale, args.shift)
        print(f"fidelity_noise {mode}: f against {args.scale:g} f + {args.shift:g}")
        print("| trial | z (f) | z (scaled) | max |param difference| |")
        print("|---|---|---|---|")
        for i, (p, q) in enumerate(zip(a, b, strict=True)):
            diff = max(abs(p[k] - q[k]) for k in p)
            print(f"| {i} | {p['z']:.4g} | {q['z']:.4g} | {diff:.2g} |")


if __name__ == "__main__":
    main()
