"""What the subcommands share: the objectives they know, error reporting, quiet libraries."""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import optuna

__all__ = [
    "DEFAULT_SKILL",
    "OBJECTIVES",
    "PRUNERS",
    "add_objective_arguments",
    "hide_failed_trial_warnings",
    "make_pruner",
    "quiet_libraries",
    "reporting_errors",
    "resolve_skill",
]

OBJECTIVES = ("morphology", "deepmimic")
#: ``--pruner`` of ``cmfbo optimize`` and ``cmfbo compare``.
PRUNERS = ("none", "fidelity")
DEFAULT_SKILL = "walk"


def add_objective_arguments(
    parser: argparse.ArgumentParser, objectives: tuple[str, ...], help: str
) -> None:
    """The positional ``objective`` (one of ``objectives``) and ``--skill`` (see resolve_skill)."""
    from objectives.tasks.presets import DEEPMIMIC_SKILLS

    parser.add_argument("objective", choices=objectives, help=help)
    parser.add_argument(
        "--skill",
        choices=DEEPMIMIC_SKILLS,
        default=None,
        help=f"DeepMimic clip (default: {DEFAULT_SKILL})",
    )


def resolve_skill(args: argparse.Namespace) -> None:
    """``--skill`` belongs to deepmimic: refuse it for morphology, default it to walk."""
    if args.objective != "deepmimic":
        if args.skill is not None:
            raise ValueError(
                f"argument --skill: applies to deepmimic only, got --skill {args.skill} for "
                f"{args.objective} (leave it out)"
            )
        return
    if args.skill is None:
        args.skill = DEFAULT_SKILL


def reporting_errors(func: Callable[[argparse.Namespace], int], name: str) -> Callable[..., int]:
    """Bad arguments (``ValueError``) end the command with a one-line message and status 2."""

    def run(args: argparse.Namespace) -> int:
        try:
            return func(args)
        except ValueError as exc:
            print(f"cmfbo {name}: error: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2

    return run


def quiet_libraries(args: argparse.Namespace) -> None:
    """Keep the terminal to the progress bar and one line per trial unless ``cmfbo -v``."""
    import logging

    import optuna

    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    if getattr(args, "verbose", False):
        return
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    for name in ("GP", "GPy", "paramz", "objectives.envs", "objectives.tasks"):
        logging.getLogger(name).setLevel(logging.WARNING)


def make_pruner(name: str, preset: Any) -> optuna.pruners.BasePruner:
    """``none``: Optuna's ``NopPruner``; ``fidelity``: the settings of docs/compare.md.

    ``FidelityAwarePruner`` among peers within 0.05 of the trial's z that started the same way
    (from scratch or warm-started), at the same samples (10 % tolerance), once 3 peers exist and
    2 of them reported the step, after a quarter of the per-trial sample cap: a trial is pruned
    when its best value so far is below the lower quartile of its peers' (``percentile=75``).
    """
    import optuna

    from optuna_cmfbo import FidelityAwarePruner

    if name == "none":
        return optuna.pruners.NopPruner()
    if name != "fidelity":
        raise ValueError(f"unknown pruner={name!r}; known: {', '.join(PRUNERS)}")
    return FidelityAwarePruner(
        percentile=75.0,
        n_startup_trials=3,
        n_min_trials=2,
        n_warmup_steps=int(preset.max_samples) // 4,
        fidelity_tolerance=0.05,
        step_tolerance=0.1,
        match_warm_start=True,
    )


def hide_failed_trial_warnings(args: argparse.Namespace) -> None:
    """Drop Optuna's two warnings about a failed trial (one with the traceback) unless ``-v``.

    For a command that prints its own line per failed trial (``cmfbo optimize``, with the
    trial's ``fail_reason``).
    """
    import logging

    if getattr(args, "verbose", False):
        return
    optimize_logger = logging.getLogger("optuna.study._optimize")
    if not any(isinstance(f, _NoFailedTrialRecords) for f in optimize_logger.filters):
        optimize_logger.addFilter(_NoFailedTrialRecords())


class _NoFailedTrialRecords:
    """Drops Optuna's "Trial N failed ..." log records."""

    def filter(self, record: Any) -> bool:
        return not str(record.msg).startswith("Trial ") or " failed " not in str(record.msg)
