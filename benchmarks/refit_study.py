"""Refit CMFBO's GP on the first trials of a stored race study and print what it believes.

For a study of ``cmfbo race`` or ``benchmarks/cmfbo_variants.py`` (nothing of it is changed):
copies its first ``--trials`` trials into an in-memory study, asks one trial of a
``CMFBOSampler`` of the variant's options (``benchmarks/cmfbo_variants.py``), and prints the
fitted GP's length scales, signal and component variances, noise std at z_min and z_max, its
prior std at z_max (``FidelityGP.prior_std``), the widest posterior std at z_max over uniform x
and the proposal. The known-surface figures of docs/race.md ("Nineteenth session of issue 6")
come from it.

Usage::

    python benchmarks/refit_study.py --study "race-biased-noisy-cmfbo~d13-seed13-noise0.05" \
        --storage sqlite:///d13_biased-noisy_n0.05_s10.db --trials 44 --variant d13
"""

from __future__ import annotations

import argparse

import numpy as np
import optuna
from cmfbo_variants import options_of

from optuna_cmfbo import CMFBOSampler


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--study", required=True)
    parser.add_argument("--storage", required=True)
    parser.add_argument("--trials", type=int, required=True, help="how many of its first trials")
    parser.add_argument("--variant", default="base")
    parser.add_argument("--points", type=int, default=20000, help="uniform x for the widest std")
    args = parser.parse_args()
    if args.trials < 1:
        raise SystemExit(f"--trials must be >= 1, got {args.trials}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    source = optuna.load_study(study_name=args.study, storage=args.storage)
    trials = source.trials[: args.trials]
    sampler = CMFBOSampler(seed=0, **options_of(args.variant))
    study = optuna.create_study(direction=source.direction, sampler=sampler)
    study.add_trials(trials)
    trial = study.ask()
    for name, distribution in trials[0].distributions.items():
        trial._suggest(name, distribution)
    gp = sampler._gp
    if gp is None:
        raise SystemExit("no GP was fitted (too few trials for the sampler's start-up)")
    hp = gp.hyperparameters
    mean, std = gp.predict(np.random.default_rng(0).random((args.points, gp.dim_x)), 1.0)
    prior = gp.prior_std(1.0)
    print(f"{args.study}, first {len(trials)} trials, variant {args.variant}")
    print(f"l_x {np.round(hp.lengthscales_x, 3)}", end=", ")
    print(f"shortest l_x {np.round(hp.shortest_lengthscales_x, 3)}, l_z {hp.lengthscale_z:.3f}")
    print(f"signal variance {hp.variance:.4g} (standardised)", end=", ")
    print(f"component variance {hp.component_variance:.4g}", end=", ")
    print(f"amplitude slope {hp.amplitude_slope:.3f}")
    print(f"noise std at z_min / z_max {gp.noise_std(0.0):.4f} / {gp.noise_std(1.0):.4f}")
    widest = float(std.max())
    print(f"prior std at z_max {prior:.4f}", end="; ")
    print(f"widest posterior std at z_max over {args.points} uniform x {widest:.4f}", end=" ")
    print(f"({widest / prior:.2f} of the prior's), median {np.median(std):.4f}")
    print(f"posterior mean at z_max, max {mean.max():.3f}")
    print(f"proposal {trial.params}")


if __name__ == "__main__":
    main()
