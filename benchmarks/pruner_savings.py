"""What the pruner saved in a comparison: pruned trials, their samples, and the samples a trial
run to the preset's cap would have cost instead (issue 7, item 4).

For each study named by the pattern (``{seed}`` for the seed): trials, pruned trials, the
samples the pruned trials spent, the samples they would have spent at the cap (the preset's
``max_samples``: the upper bound of what pruning saved, since a trial may also have ended
earlier by its patience rule), the study's total samples and its best f(x, 1)::

  python benchmarks/pruner_savings.py \\
      --storage sqlite:///benchmarks/results/compare_morphology.db \\
      --study "compare-morphology-bench-cmfbo-pruned-s{seed}" --seeds 3 --preset bench
"""

from __future__ import annotations

import argparse
import math

import optuna
from optuna.trial import TrialState

from objectives.tasks.presets import morphology_preset
from optuna_cmfbo.analysis import full_fidelity_trials
from optuna_cmfbo.callbacks import total_cost


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--storage", required=True)
    parser.add_argument("--study", required=True, help="study name with {seed}")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--preset", default="bench", help="morphology preset (for the cap)")
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    cap = float(morphology_preset(args.preset).max_samples)
    print(f"cap per trial: {cap:.0f} samples")
    print(
        "| study | trials | pruned | samples of pruned trials | at the cap | saved (at most) "
        "| total samples | best f(x, 1) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for seed in range(args.seeds):
        name = args.study.format(seed=seed)
        study = optuna.load_study(study_name=name, storage=args.storage)
        trials = study.get_trials(deepcopy=False)
        pruned = [t for t in trials if t.state == TrialState.PRUNED]
        spent = sum(float(t.user_attrs.get("cost", 0.0)) for t in pruned)
        full = [float(t.value) for t in full_fidelity_trials(study) if t.value is not None]
        best = max(full) if full else math.nan
        print(
            f"| {name} | {len(trials)} | {len(pruned)} | {spent:.0f} | {cap * len(pruned):.0f} "
            f"| {cap * len(pruned) - spent:.0f} | {total_cost(study):.0f} | {best:.4f} |"
        )


if __name__ == "__main__":
    main()
