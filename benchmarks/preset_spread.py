"""Does a preset's f separate good from bad settings? Random search at z = 1, and its spread.

A comparison of samplers means something only if f varies over the search space by more than
its noise at the preset's scale: a preset whose trials all score about the same (say, every
DeepMimic character falls at once) ranks samplers by luck. This runs a random-search study
(Optuna's ``RandomSampler`` at z = 1 through :class:`optuna_cmfbo.FixedFidelitySampler`, the
objective as ``cmfbo compare`` builds it) and reports the spread of f over its trials, with the
time and samples per trial that size the preset. Resumable: rerun to add the missing trials.

    nice -n 10 python benchmarks/preset_spread.py morphology --preset bench --trials 12 \\
        --storage sqlite:////work/runs/spread.db --out docs/figures/bench_spread_morphology.md

Prints (and writes to ``--out``) a markdown table: f's min, quartiles, max and standard
deviation over the trials, the best / median ratio, the samples and wall seconds per trial, and
the command with the machine load.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import optuna

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from objectives.tasks.presets import (  # noqa: E402
    DEEPMIMIC_SKILLS,
    PRESET_NAMES,
    DeepMimicPreset,
    MorphologyPreset,
)
from optuna_cmfbo import FixedFidelitySampler  # noqa: E402


def objective_of(
    args: argparse.Namespace,
) -> tuple[MorphologyPreset | DeepMimicPreset, Callable[[optuna.Trial], float]]:
    """(the preset, the objective) of ``args.objective`` as ``cmfbo optimize`` builds them."""
    from objectives.tasks.presets import deepmimic_preset, morphology_preset

    if args.objective == "morphology":
        from objectives.tasks.morphology import make_morphology_objective

        preset = morphology_preset(args.preset)
        return preset, make_morphology_objective(preset, "curriculum", None, args.seed)
    from objectives.tasks.deepmimic import make_deepmimic_objective

    skill_preset = deepmimic_preset(args.preset, args.skill)
    return skill_preset, make_deepmimic_objective(
        args.skill, skill_preset, "curriculum", None, args.seed
    )


def task_parser(description: str, preset: str, storage: str) -> argparse.ArgumentParser:
    """The arguments of a script that studies one RL task at z = 1: the objective, its skill,
    preset, seed, storage and the markdown file to write (``--out``)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("objective", choices=("morphology", "deepmimic"))
    parser.add_argument("--skill", choices=DEEPMIMIC_SKILLS, default="walk")
    parser.add_argument("--preset", choices=PRESET_NAMES, default=preset)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--storage", default=storage)
    parser.add_argument("--out", default=None, help="markdown file for the tables")
    return parser


def task_study_name(prefix: str, args: argparse.Namespace) -> str:
    """``<prefix>-<objective>[-<skill>]-<preset>-s<seed>``."""
    skill = f"-{args.skill}" if args.objective == "deepmimic" else ""
    return f"{prefix}-{args.objective}{skill}-{args.preset}-s{args.seed}"


def main() -> int:
    parser = task_parser(__doc__.split("\n\n")[0], "bench", "sqlite:///preset_spread.db")
    parser.add_argument("--trials", type=int, default=12)
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    load_start = os.getloadavg()
    preset, objective = objective_of(args)
    name = task_study_name("spread", args)
    study = optuna.create_study(
        study_name=name,
        storage=args.storage,
        direction="maximize",
        sampler=FixedFidelitySampler(optuna.samplers.RandomSampler(seed=args.seed + 1000)),
        load_if_exists=True,
    )
    done = len(study.get_trials(states=(optuna.trial.TrialState.COMPLETE,)))
    if done < args.trials:
        study.optimize(objective, n_trials=args.trials - done, catch=(RuntimeError,))
    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    values = np.array([t.value for t in trials], dtype=float)
    costs = np.array([t.user_attrs.get("cost", np.nan) for t in trials], dtype=float)
    seconds = np.array([t.duration.total_seconds() for t in trials if t.duration], dtype=float)
    q25, q50, q75 = np.percentile(values, [25, 50, 75])
    command = "python benchmarks/preset_spread.py " + shlex.join(sys.argv[1:])
    lines = [
        f"Random search at z = 1, {args.objective}"
        + (f" {args.skill}" if args.objective == "deepmimic" else "")
        + f", preset {args.preset}: {len(values)} trials (per-trial cap "
        f"{preset.max_samples} samples)",
        "",
        "| f min | f 25 % | f median | f 75 % | f max | f std | max / median | distinct f "
        "| samples / trial (median) | s / trial (median) |",
        "|---|---|---|---|---|---|---|---|---|---|",
        f"| {values.min():.4f} | {q25:.4f} | {q50:.4f} | {q75:.4f} | {values.max():.4f} | "
        f"{values.std(ddof=1) if len(values) > 1 else 0.0:.4f} | "
        f"{values.max() / q50 if q50 else float('nan'):.2f} | "
        f"{len(set(np.round(values, 4)))} | {np.nanmedian(costs):.0f} | "
        f"{np.median(seconds) if len(seconds) else float('nan'):.0f} |",
        "",
        f"Values: {', '.join(f'{v:.4f}' for v in sorted(values))}",
        "",
        footer(command, load_start),
    ]
    report("\n".join(lines) + "\n", args.out)
    return 0


def footer(command: str, load_start: tuple[float, float, float]) -> str:
    """The command, the machine's cores and its load at the start and end, and the time."""
    return (
        f"Command: `{command}`; {os.cpu_count()}-core machine, load "
        + ", ".join(f"{v:.1f}" for v in load_start)
        + " at the start of this run, "
        + ", ".join(f"{v:.1f}" for v in os.getloadavg())
        + f" at its end; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}."
    )


def report(text: str, out: str | None) -> None:
    """Print ``text`` and write it to ``out`` (a markdown file), if given."""
    print(text)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text)


if __name__ == "__main__":
    sys.exit(main())
