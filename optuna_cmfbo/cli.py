"""The ``cmfbo`` command: a thin dispatcher over subcommands defined next to what they run.

Each subcommand module exposes ``register(subparsers)``, which adds its parser and sets
``func(args) -> int``. Heavy imports (torch, pybullet) happen inside ``func``, never here.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cmfbo",
        description="Curriculum-based multi-fidelity Bayesian optimization on Optuna.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at DEBUG level")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    from optuna_cmfbo import race

    race.register(sub)
    try:
        from objectives import commands
    except ImportError as exc:  # the objectives package ships with the distribution
        raise SystemExit(f"cmfbo: cannot import the objectives package: {exc}") from exc
    commands.register(sub)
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
