"""How noisy is a real task's f? The same settings trained with other seeds, at z = 1.

The synthetic races add observation noise of 2-5 % of f's range at z_max (``cmfbo race
--noise``); whether a real task's returns are that noisy decides which of the races' noisy rows
speak for it (and so, for example, ``cmfbo optimize --ei-threshold``). This trains ``--configs``
random settings (Optuna's ``RandomSampler`` at z = 1 through
:class:`optuna_cmfbo.FixedFidelitySampler`, the objective as ``cmfbo optimize`` builds it),
each ``--repeats`` times; trial ``n`` trains with its own seed (``seed * 1_000_000 + 1000 n``,
the objectives' rule), so the repeats of one setting differ by their training seed alone. It
reports each setting's mean and spread, the pooled within-setting std (the training noise),
the spread of the settings' means, and the noise as a share of the range of the means (the
races' ``--noise`` is a share of the range over the whole box, which the range of a few random
settings underestimates, so the share here is an upper bound of the races' measure).
Resumable: rerun with the same ``--storage`` to add the missing trials.

    python benchmarks/training_noise.py morphology --preset study --configs 4 --repeats 3 \\
        --storage sqlite:////work/runs/noise.db --out benchmarks/results/noise_morphology.md
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

import numpy as np
import optuna

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from preset_spread import footer, objective_of, report, task_parser, task_study_name  # noqa: E402

from optuna_cmfbo import FixedFidelitySampler  # noqa: E402

_FIDELITY = "z"


def _settings(
    trials: list[optuna.trial.FrozenTrial],
) -> dict[tuple[float, ...], tuple[dict[str, float], list[float]]]:
    """The complete trials grouped by their parameters other than z, in first-seen order:
    per setting, its parameters and the values of its trainings."""
    groups: dict[tuple[float, ...], tuple[dict[str, float], list[float]]] = {}
    for t in trials:
        if t.state == optuna.trial.TrialState.COMPLETE and t.value is not None:
            params = {k: float(v) for k, v in sorted(t.params.items()) if k != _FIDELITY}
            groups.setdefault(tuple(params.values()), (params, []))[1].append(float(t.value))
    return groups


def _check(args: argparse.Namespace) -> None:
    if args.configs < 2:
        raise SystemExit(f"--configs must be >= 2, got {args.configs}")
    if args.repeats < 2:
        raise SystemExit(f"--repeats must be >= 2, got {args.repeats}")


def main() -> int:
    parser = task_parser(__doc__.split("\n\n")[0], "study", "sqlite:///training_noise.db")
    parser.add_argument("--configs", type=int, default=4, help="random settings")
    parser.add_argument("--repeats", type=int, default=3, help="trainings of each setting")
    args = parser.parse_args()
    _check(args)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    load_start = os.getloadavg()
    _, objective = objective_of(args)
    name = task_study_name("noise", args)
    study = optuna.create_study(
        study_name=name,
        storage=args.storage,
        direction="maximize",
        sampler=FixedFidelitySampler(optuna.samplers.RandomSampler(seed=args.seed + 2000)),
        load_if_exists=True,
    )
    while True:
        groups = _settings(study.trials)
        short = [params for params, values in groups.values() if len(values) < args.repeats]
        if short:
            study.enqueue_trial(short[0])
        elif len(groups) >= args.configs:
            break
        study.optimize(objective, n_trials=1)
        print(f"trial {study.trials[-1].number}: f = {study.trials[-1].value}", flush=True)
    settings = list(_settings(study.trials).values())[: args.configs]
    trainings = [values[: args.repeats] for _, values in settings]
    means = np.array([np.mean(v) for v in trainings])
    within = np.array([np.var(v, ddof=1) for v in trainings])
    noise = float(np.sqrt(np.mean(within)))
    spread = float(np.std(means, ddof=1))
    value_range = float(np.max(means) - np.min(means))
    all_values = np.concatenate([np.asarray(v) for v in trainings])
    command = "python benchmarks/training_noise.py " + shlex.join(sys.argv[1:])
    lines = [
        f"The same settings trained with other seeds at z = 1, {args.objective}"
        + (f" {args.skill}" if args.objective == "deepmimic" else "")
        + f", preset {args.preset}: {len(trainings)} random settings x {args.repeats} trainings",
        "",
        "| setting | f of each training | mean | std |",
        "|---|---|---|---|",
    ]
    for i, values in enumerate(trainings):
        lines.append(
            f"| {i} | {', '.join(f'{v:.4g}' for v in values)} | {np.mean(values):.4g} | "
            f"{np.std(values, ddof=1):.3g} |"
        )
    lines += [
        "",
        "| training noise (pooled std) | std of the settings' means | range of the means | "
        "noise / range of the means | noise / std of the means | share of f's variance "
        "that is noise |",
        "|---|---|---|---|---|---|",
        f"| {noise:.3g} | {spread:.3g} | {value_range:.3g} | "
        f"{noise / value_range if value_range else float('inf'):.2f} | "
        f"{noise / spread if spread else float('inf'):.2f} | "
        f"{np.mean(within) / np.var(all_values, ddof=1):.2f} |",
        "",
        footer(command, load_start),
    ]
    report("\n".join(lines) + "\n", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
