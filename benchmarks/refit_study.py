"""Refit CMFBO's GP on the first trials of a stored race study and print what it believes.

For a study of ``cmfbo race`` or ``benchmarks/cmfbo_variants.py`` (nothing of it is changed):
copies its first ``--trials`` trials into an in-memory study, asks one trial of a
``CMFBOSampler`` of the variant's options (``benchmarks/cmfbo_variants.py``), and prints the
fitted GP's length scales, signal and component variances, noise std at z_min and z_max, its
prior std at z_max (``FidelityGP.prior_std``), the widest posterior std at z_max over uniform x
and the proposal. The known-surface figures of docs/race.md ("Nineteenth session of issue 6")
come from it.

With ``--function`` (the race function of the study) it also prints Algorithm 1's path for
that proposal: each visited (x, z) with the posterior mean and std there and at z_max, and the
noise-free f(x, z_max).

Usage::

    python benchmarks/refit_study.py --study "race-biased-noisy-cmfbo~d13-seed13-noise0.05" \
        --storage sqlite:///d13_biased-noisy_n0.05_s10.db --trials 44 --variant d13
    python benchmarks/refit_study.py --study "race-curriculum-cmfbo~d19-seed11" \
        --storage sqlite:///d19_curriculum_n0_s10.db --trials 14 --variant d19 \
        --function curriculum
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import optuna
from cmfbo_variants import options_of

import optuna_cmfbo.sampler as sampler_module
from optuna_cmfbo import CMFBOSampler
from optuna_cmfbo.core.gp import FidelityGP
from optuna_cmfbo.test_functions import get_function


def ask_like(study: optuna.Study, template: optuna.trial.FrozenTrial) -> optuna.Trial:
    """A new trial of ``study`` that asks for ``template``'s parameters, so that the sampler
    proposes (and fits its GP) as it did in the study the trials came from."""
    trial = study.ask()
    for name, distribution in template.distributions.items():
        trial._suggest(name, distribution)
    return trial


def fitted_gp(
    trials: list[optuna.trial.FrozenTrial], direction: optuna.study.StudyDirection, variant: str
) -> FidelityGP | None:
    """The GP a ``CMFBOSampler`` of ``variant``'s options fits on ``trials`` when asked for the
    next trial (None while those trials are still its start-up)."""
    sampler = CMFBOSampler(seed=0, **options_of(variant))
    refit = optuna.create_study(direction=direction, sampler=sampler)
    refit.add_trials(trials)
    ask_like(refit, trials[0])
    return sampler._gp


def both_models(
    study: optuna.Study, variant: str, n_trials: int, min_rows: int
) -> tuple[FidelityGP, FidelityGP, np.ndarray] | None:
    """(the multi-fidelity GP, the z_max-only GP, the z_max rows) refitted on the study's first
    ``n_trials`` complete trials; None before the sampler's model or with fewer than
    ``min_rows`` z_max rows."""
    trials = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE][:n_trials]
    gp = fitted_gp(trials, study.direction, variant)
    if gp is None or gp.z_train is None:
        return None
    alone, at_top = z_max_only_gp(gp)
    return None if at_top.size < min_rows else (gp, alone, at_top)


def z_max_only_gp(gp: FidelityGP) -> tuple[FidelityGP, np.ndarray]:
    """A GP of ``gp``'s z_max rows alone (``GPUCBSampler``'s model: priors, what Optuna's
    GPSampler has) and the indices of those rows; the GP is unfitted with fewer than 1 row."""
    assert gp.z_train is not None
    at_top = np.flatnonzero(np.abs(gp.z_train - 1.0) <= 1e-9)
    alone = FidelityGP(gp.dim_x, has_fidelity=False, seed=0, priors=True)
    if at_top.size:
        alone.fit(gp.X_train[at_top], None, gp.y_train[at_top])
    return alone, at_top


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--study", required=True)
    parser.add_argument("--storage", required=True)
    parser.add_argument("--trials", type=int, required=True, help="how many of its first trials")
    parser.add_argument("--variant", default="base")
    parser.add_argument("--points", type=int, default=20000, help="uniform x for the widest std")
    parser.add_argument("--function", help="the study's race function: print Algorithm 1's path")
    args = parser.parse_args()
    if args.trials < 1:
        raise SystemExit(f"--trials must be >= 1, got {args.trials}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    source = optuna.load_study(study_name=args.study, storage=args.storage)
    trials = source.trials[: args.trials]
    sampler = CMFBOSampler(seed=0, **options_of(args.variant))
    study = optuna.create_study(direction=source.direction, sampler=sampler)
    study.add_trials(trials)
    # Algorithm 1's result and the search space of the proposal, for --function
    seen: dict[str, Any] = {}
    acquisition = sampler_module.progressive_acquisition
    propose = sampler._propose

    def recorded_acquisition(*a: Any, **k: Any) -> Any:
        seen["result"] = acquisition(*a, **k)
        return seen["result"]

    def recorded_propose(*a: Any, **k: Any) -> Any:
        seen["space"] = a[2]
        return propose(*a, **k)

    sampler_module.progressive_acquisition = recorded_acquisition
    # Patched on this one sampler on purpose, to record the proposal's search space.
    sampler._propose = recorded_propose  # type: ignore[method-assign]
    try:
        trial = ask_like(study, trials[0])
    finally:
        sampler_module.progressive_acquisition = acquisition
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
    if args.function is None:
        return
    if "result" not in seen:
        print("no Algorithm 1 path (the proposal did not come from progressive_acquisition)")
        return
    fn = get_function(args.function)
    result, space = seen["result"], seen["space"]
    names = [f"x_{i}" for i in range(fn.dim)]
    print("Algorithm 1's path: z, x, mean and std at z, mean and std at z_max, f(x, z_max)")
    for x, z in zip(result.x_path, result.z_path, strict=True):
        params = space.decode_x(np.asarray(x, dtype=float))
        X = np.array([[float(params[n]) for n in names]])
        mean, std = gp.predict(x[None, :], z)
        top_mean, top_std = gp.predict(x[None, :], 1.0)
        print(
            f"  z={z:.2f} x={np.round(X[0], 2)} mean={mean[0]:.3f} std={std[0]:.3f} "
            f"mean(z_max)={top_mean[0]:.3f} std(z_max)={top_std[0]:.3f} "
            f"f(x, z_max)={fn.value(X, 1.0)[0]:.3f}"
        )


if __name__ == "__main__":
    main()
