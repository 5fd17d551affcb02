"""``cmfbo render CHECKPOINT --out FILE.png|FILE.gif``: picture a trained policy.

A PNG strip of 8 frames or an animated GIF of one deterministic rollout.
"""

from __future__ import annotations

import argparse
from typing import Any

from cmfbo_cli import arguments
from cmfbo_cli._common import reporting_errors

__all__ = ["register", "run_render"]


def register(subparsers: Any) -> None:
    """Add ``render`` to the ``cmfbo`` subcommands."""
    render = subparsers.add_parser(
        "render",
        help="render a rollout of a trained policy to a PNG strip or an animated GIF",
        description="Render a checkpoint written by 'cmfbo train' or 'cmfbo optimize'.",
    )
    render.add_argument(
        "checkpoint",
        type=arguments.existing_file,
        help="a policy .pt written by cmfbo train or cmfbo optimize (with its .json beside it)",
    )
    render.add_argument(
        "--out",
        type=arguments.image_file((".png", ".gif")),
        required=True,
        help="FILE.png (a strip of 8 frames) or FILE.gif (the whole rollout)",
    )
    render.add_argument(
        "--steps",
        type=arguments.positive_int,
        default=None,
        help="rollout length in policy steps (default: the evaluation horizon)",
    )
    render.add_argument(
        "--seed", type=arguments.nonnegative_int, default=0, help="environment seed"
    )
    render.set_defaults(func=reporting_errors(run_render, "render"))


def run_render(args: argparse.Namespace) -> int:
    from objectives.reporting.render import render_checkpoint
    from objectives.tasks import checkpoints

    try:
        checkpoints.read_metadata(args.checkpoint)
    except ValueError as exc:
        raise ValueError(f"argument checkpoint: {exc}") from None

    path, rollout = render_checkpoint(
        args.checkpoint, args.out, max_steps=args.steps, seed=args.seed
    )
    ending = "fell" if rollout.fell else "did not fall"
    steps = len(rollout.rewards)
    if not rollout.fell and args.steps is not None and steps < args.steps:
        ending += f"; the episode ends after {steps} steps"
    if path.suffix.lower() == ".png":
        shown = f"a strip of {min(8, len(rollout.frames))} frames from a {steps}-step rollout"
    else:
        shown = f"{len(rollout.frames)} frames of a {steps}-step rollout"
    print(f"wrote {path}: {shown} (return {sum(rollout.rewards):.3f}, {ending})")
    return 0
