"""``cmfbo train {morphology,deepmimic}``: train one policy and write its learning curve.

Trains one policy for ``--samples`` samples with a named (``--config``) or given (``--params``
JSON) configuration at ``--z`` (default 1, the original task); writes ``curve.csv``,
``curve.png`` (return against samples) and ``policy.pt`` (+ ``policy.json``) to ``--out``, and
prints f(x, z) of the trained policy.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

from cmfbo_cli import arguments
from cmfbo_cli._common import (
    OBJECTIVES,
    add_objective_arguments,
    quiet_libraries,
    reporting_errors,
    resolve_skill,
)

__all__ = ["register", "run_train"]


def register(subparsers: Any) -> None:
    """Add ``train`` to the ``cmfbo`` subcommands."""
    from objectives.tasks.presets import PRESET_NAMES

    train = subparsers.add_parser(
        "train",
        help="train one policy, write its learning curve (CSV, PNG) and checkpoint",
        description="Train one policy with a named or given configuration.",
    )
    add_objective_arguments(train, OBJECTIVES, help="what to train")
    train.add_argument(
        "--config",
        default="default",
        help="named configuration: DeepMimic 'default' (paper Table 1), 'walk-optimum', "
        "'backflip-optimum' (Table 3); morphology 'default' (all scales 1)",
    )
    train.add_argument(
        "--params",
        type=arguments.json_object,
        default=None,
        help="""JSON object overriding the configuration, e.g. '{"actor_lr": 1e-4}'""",
    )
    train.add_argument(
        "--samples", type=arguments.positive_int, required=True, help="training samples"
    )
    train.add_argument("--out", type=arguments.output_folder, required=True, help="output folder")
    train.add_argument("--preset", choices=PRESET_NAMES, default="study", help="budget preset")
    train.add_argument(
        "--z",
        type=arguments.unit_interval,
        default=1.0,
        help="difficulty in [0, 1]; 1 is the original task",
    )
    train.add_argument("--seed", type=arguments.nonnegative_int, default=0, help="training seed")
    train.add_argument(
        "--early-stop", action="store_true", help="stop on the preset's threshold / patience"
    )
    train.add_argument(
        "--workers",
        type=arguments.nonnegative_int,
        default=None,
        help="processes stepping environments, the trainer's included (default: one per "
        "available core, at most the preset's environments; 0 or 1: all in the trainer)",
    )
    train.set_defaults(func=reporting_errors(run_train, "train"))


def _train_params(args: argparse.Namespace) -> dict[str, Any]:
    """The configuration to train, checked before anything is created."""
    given: dict[str, Any] = dict(args.params or {})
    if args.objective == "deepmimic":
        from objectives.tasks import configs

        if args.config not in configs.config_names():
            raise ValueError(
                f"argument --config: unknown DeepMimic configuration {args.config!r}; choose "
                f"from {', '.join(configs.config_names())}"
            )
        try:
            return configs.get_config(args.config) | configs.validate_params(given)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"argument --params: {exc}") from None
    from objectives.envs.morphology.geometry import MORPHOLOGY_NAMES, validate_morphology

    if args.config != "default":
        raise ValueError(
            f"argument --config: morphology has one named configuration, 'default', got "
            f"{args.config!r}"
        )
    unknown = sorted(set(given) - set(MORPHOLOGY_NAMES))
    if unknown:
        raise ValueError(
            f"argument --params: unknown morphology parameter {unknown[0]!r}; known: "
            f"{', '.join(MORPHOLOGY_NAMES)}"
        )
    try:
        values = [float(given.get(name, 1.0)) for name in MORPHOLOGY_NAMES]
        validate_morphology(values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"argument --params: {exc}") from None
    return dict(zip(MORPHOLOGY_NAMES, values, strict=True))


def _auto_note(preset: Any) -> str:
    """Why the default rollout worker count is what it is."""
    from objectives.rl.config import available_cores

    return (
        f"default: {available_cores()} cores available, {preset.num_envs} environments, "
        f"preset {preset.name!r} allows {preset.num_workers}"
    )


def run_train(args: argparse.Namespace) -> int:
    resolve_skill(args)
    params = _train_params(args)
    from tqdm import tqdm

    from objectives.reporting import curves

    quiet_libraries(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    what = args.objective + (f" {args.skill}" if args.objective == "deepmimic" else "")
    bar = tqdm(
        total=args.samples,
        desc=f"training {what} at z = {args.z:g}",
        unit="samples",
        unit_scale=True,
        dynamic_ncols=True,
    )
    done = 0

    def progress(stats: Any) -> bool:
        nonlocal done
        bar.update(min(stats.samples, args.samples) - done)
        done = min(stats.samples, args.samples)
        bar.set_postfix(ret=f"{stats.mean_return:.3g}", step_r=f"{stats.mean_step_reward:.3f}")
        return False

    from objectives.tasks.presets import deepmimic_preset, morphology_preset
    from objectives.tasks.training import rollout_workers

    preset = (
        morphology_preset(args.preset)
        if args.objective == "morphology"
        else deepmimic_preset(args.preset, args.skill)
    )
    workers = rollout_workers(preset, args.workers)
    chosen = "given" if args.workers is not None else _auto_note(preset)
    tqdm.write(f"rollout workers: {workers} ({chosen}; --workers to choose)")
    common: dict[str, Any] = {
        "z": args.z,
        "preset": args.preset,
        "seed": args.seed,
        "max_samples": args.samples,
        "checkpoint": out / "policy.pt",
        "early_stop": args.early_stop,
        "callback": progress,
        "num_workers": workers,
    }
    start = time.perf_counter()
    try:
        if args.objective == "morphology":
            from objectives.tasks.morphology import train_morphology

            result = train_morphology(list(params.values()), **common)
        else:
            from objectives.tasks.deepmimic import train_deepmimic

            result = train_deepmimic(params, skill=args.skill, **common)
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    label = args.config if not args.params else "custom"
    curves.write_curve_csv(result.history, out / "curve.csv")
    title = f"{args.objective}" + (f" {args.skill}" if args.objective == "deepmimic" else "")
    curves.plot_curves({label: result.history}, out / "curve.png", title=f"{title}, z = {args.z}")
    (out / "params.json").write_text(json.dumps(params, indent=2) + "\n")
    rate = result.train_samples / seconds if seconds > 0 else math.nan
    print(
        f"trained {result.train_samples} samples in {seconds:.0f} s ({rate:.0f} samples/s), "
        f"stop: {result.stop_reason}; f(x, z={args.z}) = {result.value:.4f}"
    )
    print(f"wrote {out / 'curve.csv'}, {out / 'curve.png'}, {out / 'policy.pt'}")
    return 0
