"""Do the low fidelities help predict z_max? Leave-one-out evidence in stored race studies.

For each study of ``benchmarks/cmfbo_variants.py`` (or ``cmfbo race``) and each checkpoint of
``--trials``, refits the GP of a ``CMFBOSampler`` of ``--variant``'s options on the study's
first trials (as ``benchmarks/refit_study.py``) and compares two models on the trials observed
at z_max, by their leave-one-out log predictive density (closed form from the Cholesky factor:
``FidelityGP.leave_one_out``, in objective units):

- the multi-fidelity GP, every other row (any fidelity) conditioning the left-out one;
- a GP of the z_max rows alone (``GPUCBSampler``'s model: priors), what GPSampler would have.

A positive difference (multi-fidelity minus z_max alone, mean per z_max row) says the low
fidelities make z_max's values more predictable; a negative one that they mislead. Nothing of the
studies is changed.

Usage::

    python benchmarks/fidelity_evidence.py --variant d19 --trials 15,20,30,40 \\
        sqlite:///d19_misleading_n0_s10.db sqlite:///d19_curriculum_n0_s10.db
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np
import optuna
from refit_study import both_models

from optuna_cmfbo.core.gp import FidelityGP


def loo_log_density(gp: FidelityGP, rows: np.ndarray) -> np.ndarray:
    """Leave-one-out log predictive density (objective units) of the training rows ``rows``."""
    mean, variance = gp.leave_one_out(rows)
    residual = gp.y_train[rows] - mean
    return -0.5 * (np.log(2.0 * np.pi * variance) + residual**2 / variance)


def evidence(study: optuna.Study, variant: str, n_trials: int) -> tuple[float, float, int] | None:
    """(multi-fidelity, z_max alone, z_max rows): mean LOO log density per z_max row."""
    models = both_models(study, variant, n_trials, 3)
    if models is None:
        return None
    gp, alone, at_top = models
    multi = float(np.mean(loo_log_density(gp, at_top)))
    single = float(np.mean(loo_log_density(alone, np.arange(at_top.size))))
    return multi, single, int(at_top.size)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("storages", nargs="+")
    parser.add_argument("--variant", default="d19")
    parser.add_argument("--trials", default="15,20,30,40", help="checkpoints, comma-separated")
    args = parser.parse_args()
    checkpoints = [int(k) for k in args.trials.split(",")]
    if any(k < 2 for k in checkpoints):
        raise SystemExit(f"--trials must be >= 2 each, got {args.trials}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    rows: dict[int, list[float]] = {k: [] for k in checkpoints}
    print("| study | " + " | ".join(f"{k} trials: MF - alone (n)" for k in checkpoints) + " |")
    print("|---|" + "---|" * len(checkpoints))
    for storage in args.storages:
        for summary in optuna.get_all_study_summaries(storage):
            study = optuna.load_study(study_name=summary.study_name, storage=storage)
            cells = []
            for k in checkpoints:
                result = evidence(study, args.variant, k)
                if result is None:
                    cells.append("-")
                    continue
                multi, single, n = result
                rows[k].append(multi - single)
                cells.append(f"{multi - single:+.2f} ({n})")
            print(f"| {summary.study_name} | " + " | ".join(cells) + " |")
    print()
    for k in checkpoints:
        values = rows[k]
        if values:
            negative = sum(v < 0 for v in values)
            print(
                f"{k} trials: median MF - alone {statistics.median(values):+.2f}, "
                f"alone better on {negative} of {len(values)} studies"
            )


if __name__ == "__main__":
    main()
