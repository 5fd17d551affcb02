"""Which fidelity CMFBO would choose at points of a finished study, under two epsilon rules.

Issue 7's morphology comparison found CMFBO at z = 0 for most of its trials. This replays a
stored CMFBO study: for each prefix of its first k finished trials (confirmation trials left
out) it builds an in-memory study with those trials and asks a fresh ``CMFBOSampler`` for the
next trial, once with the sampler's default rule (epsilon = 0.02 x the observed range of y) and
once with the paper's absolute threshold for returns in [0, 1] (epsilon = 0.02 in objective
units, passed as ``0.02 / observed range``). It prints the z each rule would choose, and the
range of the posterior std each study recorded at the points it chose (``cmfbo_sigma``).

Usage (the comparison's storage; a CMFBO study name pattern with ``{seed}``)::

  python benchmarks/epsilon_replay.py \\
      --storage sqlite:///benchmarks/results/compare_morphology.db \\
      --study compare-morphology-bench-cmfbo-s{seed} --seeds 3 --prefixes 6,9,12
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
import optuna

from optuna_cmfbo import CMFBOSampler
from optuna_cmfbo.attributes import CONFIRMATION_OF, SIGMA


def proposed_z(trials: list[optuna.trial.FrozenTrial], epsilon: float, seed: int) -> float:
    """z of the trial a fresh CMFBOSampler(epsilon=epsilon) proposes after ``trials``."""
    study = optuna.create_study(
        direction="maximize", sampler=CMFBOSampler(seed=seed, epsilon=epsilon)
    )
    for t in trials:
        study.add_trial(
            optuna.trial.create_trial(
                params=t.params,
                distributions=t.distributions,
                value=t.value,
                user_attrs={"cost": t.user_attrs.get("cost", 1.0)},
            )
        )
    trial = study.ask(dict(trials[0].distributions))
    return float(trial.params["z"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--storage", required=True)
    parser.add_argument("--study", required=True, help="study name with {seed}")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--prefixes", default="6,9,12", help="comma-separated k")
    parser.add_argument("--epsilon", type=float, default=0.02)
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    print("| study | k | observed range of y | z, epsilon x range | z, epsilon absolute |")
    print("|---|---:|---:|---:|---:|")
    for seed in range(args.seeds):
        name = args.study.format(seed=seed)
        src = optuna.load_study(study_name=name, storage=args.storage)
        done = [
            t
            for t in src.trials
            if t.state == optuna.trial.TrialState.COMPLETE and CONFIRMATION_OF not in t.user_attrs
        ]
        for k in (int(p) for p in args.prefixes.split(",")):
            if k > len(done):
                continue
            ys = np.array([t.value for t in done[:k]], dtype=float)
            y_range = float(ys.max() - ys.min())
            relative = proposed_z(done[:k], args.epsilon, seed)
            absolute = proposed_z(done[:k], args.epsilon / y_range, seed) if y_range > 0 else None
            shown = "-" if absolute is None else f"{absolute:.2f}"
            print(f"| {name} | {k} | {y_range:.4f} | {relative:.2f} | {shown} |")
    print()
    print("| study | GP trials | cmfbo_sigma min | max |")
    print("|---|---:|---:|---:|")
    for seed in range(args.seeds):
        name = args.study.format(seed=seed)
        src = optuna.load_study(study_name=name, storage=args.storage)
        sigmas = [float(t.user_attrs[SIGMA]) for t in src.trials if SIGMA in t.user_attrs]
        if sigmas:
            print(f"| {name} | {len(sigmas)} | {min(sigmas):.4f} | {max(sigmas):.4f} |")


if __name__ == "__main__":
    main()
