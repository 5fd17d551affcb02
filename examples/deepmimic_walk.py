"""DeepMimic walk: the paper's Table 3 configuration against the author defaults, then (with
``--optimize``) a CMFBO study of the seven PPO hyperparameters.

Part 1 trains the walk imitation policy twice for the same number of samples, once with
DeepMimic's defaults (paper Table 1) and once with the optimum the paper found for walk (Table
3), and plots both learning curves (return against samples) into one PNG. Part 2 runs the study
the paper ran, at the chosen preset's scale: the sampler picks the episode-length difficulty
T(z) = 30 + 570 z for each hyperparameter setting, and f(x, z) weighs the normalised return by
exp(-N_sample / C).

Run:  python examples/deepmimic_walk.py --samples 40000              (curves, a few minutes)
      python examples/deepmimic_walk.py --samples 0 --optimize --preset smoke
"""

from __future__ import annotations

import argparse
from pathlib import Path

import optuna

from objectives.reporting import curves
from objectives.tasks import configs
from objectives.tasks.deepmimic import make_deepmimic_objective, train_deepmimic
from objectives.tasks.presets import PRESET_NAMES, deepmimic_preset
from optuna_cmfbo import CMFBOSampler, CostBudget, best_trial
from optuna_cmfbo.analysis import sensitivity_report


def compare(samples: int, preset: str, out: Path, seed: int) -> None:
    histories = {}
    for name in ("default", "walk-optimum"):
        result = train_deepmimic(
            configs.get_config(name),
            skill="walk",
            z=1.0,
            preset=preset,
            seed=seed,
            max_samples=samples,
            early_stop=False,
            checkpoint=out / f"{name}.pt",
        )
        curves.write_curve_csv(result.history, out / f"{name}.csv")
        histories[name] = result.history
        print(f"{name:13s} {result.train_samples} samples: f(x, 1) = {result.value:.4f}")
    path = curves.plot_curves(histories, out / "walk_curves.png", title="DeepMimic walk")
    print(f"learning curves: {path}")


def optimize(preset_name: str, storage: str, seed: int) -> None:
    preset = deepmimic_preset(preset_name, "walk")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        direction="maximize",
        sampler=CMFBOSampler(seed=seed, n_startup_trials=preset.n_startup_trials),
        storage=storage,
        study_name=f"deepmimic-walk-{preset_name}",
        load_if_exists=True,
    )
    budget = CostBudget(preset.n_total, show_progress_bar=True)
    if not budget.exhausted(study):
        study.optimize(make_deepmimic_objective("walk", preset, seed=seed), callbacks=[budget])
    try:
        best = best_trial(study)
        print(f"best at full difficulty: trial {best.number}, f = {best.value:.4f}")
        print({k: v for k, v in best.params.items() if k != "z"})
    except ValueError as exc:
        print(exc)
    print(sensitivity_report(study))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=40_000, help="per config; 0 skips part 1")
    parser.add_argument("--preset", choices=PRESET_NAMES, default="study")
    parser.add_argument("--optimize", action="store_true", help="also run the CMFBO study")
    parser.add_argument("--storage", default="sqlite:///walk.db")
    parser.add_argument("--out", default="walk_runs")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.samples > 0:
        compare(args.samples, args.preset, out, args.seed)
    if args.optimize:
        optimize(args.preset, args.storage, args.seed)


if __name__ == "__main__":  # rollout workers are spawned processes: keep the guard
    main()
