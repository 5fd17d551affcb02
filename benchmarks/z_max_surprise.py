"""Did the low fidelities over-promise? Each z_max trial against the prediction made before it.

For each stored race study (``benchmarks/cmfbo_variants.py`` or ``cmfbo race``), and for each of
its first ``--first`` complete z_max trials, refits the GP of a ``CMFBOSampler`` of
``--variant``'s options on the complete trials before it (as ``benchmarks/refit_study.py``) and
compares the observed value with that model's prediction at the trial's x at z_max: the
standardised surprise (y - mu) / sqrt(sigma^2 + noise^2), noise the fitted noise std at z_max,
and y - mu in objective units. Unlike a leave-one-out score (``benchmarks/fidelity_evidence.py``),
a z_max point is judged by a model that had not seen its neighbours at z_max yet, as a sampler
would judge it online: low fidelities that mislead should show as large negative surprises at
the first z_max trials. The proposals are the study's own (chosen by high acquisition), so some
optimism is expected everywhere; what matters is whether the functions differ.

Usage::

    python benchmarks/z_max_surprise.py --first 3 sqlite:///d19_misleading_n0_s10.db
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np
import optuna
from refit_study import fitted_gp

_Z_TOLERANCE = 1e-9


def surprises(study: optuna.Study, variant: str, first: int) -> list[tuple[float, float]]:
    """(standardised surprise, y - mu) of the study's first ``first`` z_max trials."""
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    out: list[tuple[float, float]] = []
    for i, trial in enumerate(complete):
        if len(out) >= first:
            break
        if abs(float(trial.params.get("z", 0.0)) - 1.0) > _Z_TOLERANCE or i < 2:
            continue
        gp = fitted_gp(complete[:i], study.direction, variant)
        if gp is None or gp.z_train is None:
            continue  # still the sampler's start-up: no model predicted this trial
        names = [n for n in trial.params if n != "z"]
        x = np.array([[float(trial.params[n]) for n in sorted(names)]])
        mean, std = gp.predict(x, 1.0)
        noise = gp.noise_std(1.0)
        assert trial.value is not None
        gap = float(trial.value) - float(mean[0])
        out.append((gap / float(np.sqrt(std[0] ** 2 + noise**2)), gap))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("storages", nargs="+")
    parser.add_argument("--variant", default="d19")
    parser.add_argument("--first", type=int, default=3, help="z_max trials per study")
    parser.add_argument("--below", type=float, default=-2.0, help="a detector's threshold")
    parser.add_argument("--rows", action="store_true", help="print every study's surprises")
    args = parser.parse_args()
    if args.first < 1:
        raise SystemExit(f"--first must be >= 1, got {args.first}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    means: list[float] = []
    gaps: list[float] = []
    worst: list[float] = []
    for storage in args.storages:
        for summary in optuna.get_all_study_summaries(storage):
            study = optuna.load_study(study_name=summary.study_name, storage=storage)
            values = surprises(study, args.variant, args.first)
            if not values:
                continue
            scores = [s for s, _ in values]
            means.append(statistics.fmean(scores))
            gaps.append(statistics.fmean(g for _, g in values))
            worst.append(min(scores))
            if args.rows:
                cells = ", ".join(f"{s:+.1f} ({g:+.2f})" for s, g in values)
                print(f"| {summary.study_name} | {cells} |")
    if not means:
        raise SystemExit("no z_max trial with a model before it in these storages")
    flagged = sum(m < args.below for m in means)
    print(
        f"{len(means)} studies, first {args.first} z_max trials each: mean surprise, median "
        f"{statistics.median(means):+.2f} [quartiles {np.quantile(means, 0.25):+.2f}, "
        f"{np.quantile(means, 0.75):+.2f}]; y - mu, median {statistics.median(gaps):+.3f}; "
        f"worst surprise, median {statistics.median(worst):+.2f}; mean surprise below "
        f"{args.below:g} in {flagged} of {len(means)} studies"
    )


if __name__ == "__main__":
    main()
