"""What the subcommands share: the objectives they know, error reporting, quiet libraries."""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable

__all__ = ["OBJECTIVES", "quiet_libraries", "reporting_errors"]

OBJECTIVES = ("morphology", "deepmimic")


def reporting_errors(func: Callable[[argparse.Namespace], int], name: str) -> Callable[..., int]:
    """Bad arguments (``ValueError``) end the command with a message and status 2."""

    def run(args: argparse.Namespace) -> int:
        try:
            return func(args)
        except ValueError as exc:
            print(f"cmfbo {name}: error: {exc}", file=sys.stderr)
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
    for name in ("GP", "GPy", "paramz", "objectives.envs"):
        logging.getLogger(name).setLevel(logging.WARNING)
