"""The ``cmfbo`` command: a thin dispatcher over one module per subcommand.

Each subcommand module (:mod:`cmfbo_cli.race`, :mod:`cmfbo_cli.optimize`,
:mod:`cmfbo_cli.compare`, :mod:`cmfbo_cli.train`, :mod:`cmfbo_cli.render`,
:mod:`cmfbo_cli.figures`) exposes ``register(subparsers)``, which adds its parser and sets
``func(args) -> int``. Heavy imports (torch, pybullet, GPy) happen inside
``func``, never here, so ``cmfbo --help`` stays fast and ``cmfbo race`` runs without the ``rl``
extra. The parsers are :class:`cmfbo_cli.arguments.Parser`: a bad argument ends in one line and
status 2, before the subcommand runs.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence

from cmfbo_cli import compare, figures, optimize, race, render, train
from cmfbo_cli.arguments import Parser

__all__ = ["build_parser", "main"]


def build_parser() -> Parser:
    parser = Parser(
        prog="cmfbo",
        description="Curriculum-based multi-fidelity Bayesian optimization on Optuna.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at DEBUG level")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in (race, optimize, compare, train, render, figures):
        command.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``cmfbo`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    A bad argument or ``--help`` returns argparse's status (2, 0) instead of raising
    ``SystemExit``, so the command can be run in-process (tests).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return 0 if exc.code is None else exc.code if isinstance(exc.code, int) else 2
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format=(
            "%(asctime)s %(levelname)s %(name)s: %(message)s"
            if args.verbose
            else "%(levelname)s: %(message)s"
        ),
    )
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
