"""Morphology optimisation with CMFBO, written against the library (what ``cmfbo optimize
morphology`` does, in a page).

The objective trains a PPO walker for each proposed morphology at the difficulty z chosen by the
sampler (hand-of-God assistance kp(z) = 200 - 200 z), warm-starts it from the checkpoint the
sampler names, and reports the samples it used as the trial's ``cost``. The study is stored in
SQLite: rerun the script to resume it, and look at it with ``optuna-dashboard sqlite:///morph.db``.

Run:  python examples/morphology_study.py --preset smoke     (about a minute)
      python examples/morphology_study.py --preset study     (10-30 minutes on 2 cores)
"""

from __future__ import annotations

import argparse

import optuna

from objectives.reporting.render import render_checkpoint
from objectives.tasks.morphology import make_morphology_objective
from objectives.tasks.presets import PRESET_NAMES, morphology_preset
from optuna_cmfbo import CMFBOSampler, CostBudget, best_trial
from optuna_cmfbo.analysis import sensitivity_report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=PRESET_NAMES, default="smoke")
    parser.add_argument("--storage", default="sqlite:///morph.db")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    preset = morphology_preset(args.preset)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        direction="maximize",
        sampler=CMFBOSampler(seed=args.seed, n_startup_trials=preset.n_startup_trials),
        storage=args.storage,
        study_name=f"morphology-{args.preset}",
        load_if_exists=True,
    )
    objective = make_morphology_objective(preset, seed=args.seed)
    budget = CostBudget(preset.n_total, show_progress_bar=True)
    if not budget.exhausted(study):
        study.optimize(objective, callbacks=[budget])

    for t in study.trials:
        source = t.user_attrs.get("warm_started_from")
        print(
            f"trial {t.number:3d}  z = {t.params.get('z', float('nan')):.3f}  "
            f"f = {t.value if t.value is not None else float('nan'):.4f}  "
            f"cost = {t.user_attrs.get('cost', 0):8.0f}"
            + ("" if source is None else f"  (warm start from {source})")
        )
    try:
        best = best_trial(study)
    except ValueError as exc:  # the budget ended before any trial at z = 1
        print(exc)
    else:
        print(f"best at full difficulty: trial {best.number}, f = {best.value:.4f}")
        path, rollout = render_checkpoint(best.user_attrs["checkpoint"], "morphology_best.png")
        print(f"picture of its gait: {path} ({len(rollout.rewards)} steps)")
    print(sensitivity_report(study))


if __name__ == "__main__":  # rollout workers are spawned processes: keep the guard
    main()
