"""``cmfbo render CHECKPOINT --out FILE.png|FILE.gif``: picture a trained policy.

A PNG strip of 8 frames or an animated GIF of one deterministic rollout. ``CHECKPOINT`` is a
``.pt`` file, or a trial's ``checkpoint`` attribute ``artifact:<id>`` (a checkpoint kept only in
the study's artifact store, docs/cluster.md): with ``--storage URL`` (and ``--artifact-store``
when the store is not the default next to a SQLite file) it is downloaded with its metadata
into a temporary folder (``objectives.tasks.artifacts.download_checkpoint_artifact``).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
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
        type=_checkpoint,
        help="a policy .pt written by cmfbo train or cmfbo optimize (with its .json beside it), "
        "or artifact:<id> (a trial's checkpoint attribute) with --storage",
    )
    render.add_argument(
        "--storage",
        type=arguments.storage_url,
        default=None,
        help="for an artifact:<id> checkpoint: the study's storage URL",
    )
    render.add_argument(
        "--study-name", default=None, help="for artifact:<id>: its study (default: any)"
    )
    render.add_argument(
        "--artifact-store",
        default=None,
        help="for artifact:<id>: the study's artifact store, a folder or s3://bucket/prefix "
        "(default: the folder next to a SQLite --storage)",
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


def _checkpoint(text: str) -> str | Path:
    """``artifact:<id>`` (kept as it is) or an existing file."""
    from objectives.tasks.artifacts import ARTIFACT_PREFIX

    if text.startswith(ARTIFACT_PREFIX):
        if len(text) == len(ARTIFACT_PREFIX):
            raise argparse.ArgumentTypeError(f"expected artifact:<id>, got {text!r}")
        return text
    return arguments.existing_file(text)


def run_render(args: argparse.Namespace) -> int:
    if isinstance(args.checkpoint, str):
        with tempfile.TemporaryDirectory(prefix="cmfbo-render-") as folder:
            return _render(args, _download(args, Path(folder)))
    return _render(args, args.checkpoint)


def _download(args: argparse.Namespace, folder: Path) -> Path:
    """The ``artifact:<id>`` checkpoint of ``args``, downloaded into ``folder``."""
    from objectives.tasks.artifacts import artifact_store_for, download_checkpoint_artifact
    from optuna_cmfbo.storage import open_storage

    if args.storage is None:
        raise ValueError(
            f"argument --storage: needed to find the trial of checkpoint {args.checkpoint}"
        )
    store = artifact_store_for(args.storage, args.artifact_store)
    if store is None:
        raise ValueError(
            f"argument --artifact-store: needed for checkpoint {args.checkpoint}: the storage "
            f"{args.storage} has no default artifact store"
        )
    storage = open_storage(args.storage, heartbeat_interval=None, grace_period=None)
    try:
        return download_checkpoint_artifact(
            args.checkpoint, storage, store, folder, study_name=args.study_name
        )
    except ValueError as exc:
        raise ValueError(f"argument checkpoint: {exc}") from None


def _render(args: argparse.Namespace, checkpoint: Path) -> int:
    from objectives.reporting.render import render_checkpoint
    from objectives.tasks import checkpoints

    try:
        checkpoints.read_metadata(checkpoint)
    except ValueError as exc:
        raise ValueError(f"argument checkpoint: {exc}") from None

    path, rollout = render_checkpoint(checkpoint, args.out, max_steps=args.steps, seed=args.seed)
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
