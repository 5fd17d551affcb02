"""The ``cmfbo`` command: a thin dispatcher over one module per subcommand.

Each subcommand module (:mod:`cmfbo_cli.race`, :mod:`cmfbo_cli.optimize`,
:mod:`cmfbo_cli.compare`, :mod:`cmfbo_cli.train`, :mod:`cmfbo_cli.render`,
:mod:`cmfbo_cli.figures`) exposes ``register(subparsers)``, which adds its parser and sets
``func(args) -> int``. Heavy imports (torch, pybullet, GPy) happen inside
``func``, never here, so ``cmfbo --help`` stays fast and ``cmfbo race`` runs without the ``rl``
extra.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from cmfbo_cli import compare, figures, optimize, race, render, train

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cmfbo",
        description="Curriculum-based multi-fidelity Bayesian optimization on Optuna.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at DEBUG level")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in (race, optimize, compare, train, render, figures):
        command.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
