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

from cmfbo_cli._common import OBJECTIVES, quiet_libraries, reporting_errors

__all__ = ["register", "run_train"]


def register(subparsers: Any) -> None:
    """Add ``train`` to the ``cmfbo`` subcommands."""
    from objectives.tasks.presets import DEEPMIMIC_SKILLS, PRESET_NAMES

    train = subparsers.add_parser(
        "train",
        help="train one policy, write its learning curve (CSV, PNG) and checkpoint",
        description="Train one policy with a named or given configuration.",
    )
    train.add_argument("objective", choices=OBJECTIVES)
    train.add_argument("--skill", choices=DEEPMIMIC_SKILLS, default="walk")
    train.add_argument(
        "--config",
        default="default",
        help="named configuration: DeepMimic 'default' (paper Table 1), 'walk-optimum', "
        "'backflip-optimum' (Table 3); morphology 'default' (all scales 1)",
    )
    train.add_argument("--params", default=None, help="JSON object overriding the configuration")
    train.add_argument("--samples", type=int, required=True, help="training samples")
    train.add_argument("--out", required=True, help="output folder")
    train.add_argument("--preset", choices=PRESET_NAMES, default="study")
    train.add_argument("--z", type=float, default=1.0, help="difficulty in [0, 1]")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument(
        "--early-stop", action="store_true", help="stop on the preset's threshold / patience"
    )
    train.add_argument("--workers", type=int, default=None, help="rollout worker processes")
    train.set_defaults(func=reporting_errors(run_train, "train"))


def _train_params(args: argparse.Namespace) -> dict[str, Any]:
    given: dict[str, Any] = {}
    if args.params:
        loaded = json.loads(args.params)
        if not isinstance(loaded, dict):
            raise ValueError(f"--params must be a JSON object, got params={args.params!r}")
        given = loaded
    if args.objective == "deepmimic":
        from objectives.tasks import configs

        return configs.get_config(args.config) | configs.validate_params(given)
    from objectives.envs.morphology.geometry import MORPHOLOGY_NAMES

    if args.config != "default":
        raise ValueError(f"morphology has one named config, 'default', got config={args.config!r}")
    unknown = set(given) - set(MORPHOLOGY_NAMES)
    if unknown:
        raise ValueError(f"unknown morphology params {sorted(unknown)}; known: {MORPHOLOGY_NAMES}")
    return {name: float(given.get(name, 1.0)) for name in MORPHOLOGY_NAMES}


def run_train(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from objectives.reporting import curves

    if args.samples < 1:
        raise ValueError(f"--samples must be >= 1, got samples={args.samples!r}")
    quiet_libraries(args)
    params = _train_params(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bar = tqdm(total=args.samples, unit="samples", unit_scale=True, dynamic_ncols=True)
    done = 0

    def progress(stats: Any) -> bool:
        nonlocal done
        bar.update(min(stats.samples, args.samples) - done)
        done = min(stats.samples, args.samples)
        bar.set_postfix(ret=f"{stats.mean_return:.3g}", step_r=f"{stats.mean_step_reward:.3f}")
        return False

    common: dict[str, Any] = {
        "z": args.z,
        "preset": args.preset,
        "seed": args.seed,
        "max_samples": args.samples,
        "checkpoint": out / "policy.pt",
        "early_stop": args.early_stop,
        "callback": progress,
        "num_workers": args.workers,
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
