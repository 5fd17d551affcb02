"""``cmfbo render CHECKPOINT --out FILE.png|FILE.gif``: picture a trained policy.

A PNG strip of 8 frames or an animated GIF of one deterministic rollout.
"""

from __future__ import annotations

import argparse
from typing import Any

from cmfbo_cli._common import reporting_errors

__all__ = ["register", "run_render"]


def register(subparsers: Any) -> None:
    """Add ``render`` to the ``cmfbo`` subcommands."""
    render = subparsers.add_parser(
        "render",
        help="render a rollout of a trained policy to a PNG strip or an animated GIF",
        description="Render a checkpoint written by 'cmfbo train' or 'cmfbo optimize'.",
    )
    render.add_argument("checkpoint")
    render.add_argument("--out", required=True, help="FILE.png (strip) or FILE.gif")
    render.add_argument("--steps", type=int, default=None, help="default: evaluation horizon")
    render.add_argument("--seed", type=int, default=0)
    render.set_defaults(func=reporting_errors(run_render, "render"))


def run_render(args: argparse.Namespace) -> int:
    from objectives.reporting.render import render_checkpoint

    path, rollout = render_checkpoint(
        args.checkpoint, args.out, max_steps=args.steps, seed=args.seed
    )
    ending = "fell" if rollout.fell else "did not fall"
    print(
        f"wrote {path}: {len(rollout.frames)} frames of a {len(rollout.rewards)}-step rollout "
        f"(return {sum(rollout.rewards):.3f}, {ending})"
    )
    return 0
