"""``cmfbo figures --storage URL --study-name NAME [--out DIR]``: the dashboard figures of a study.

Saves (or replaces) the z-aware figures of :mod:`optuna_cmfbo.figures` and the study note that
names the answer at full difficulty into an existing study, writes a note on every finished
trial, and with ``--out`` also writes the figures as PNG files. Then ``optuna-dashboard URL``
shows them on the study page. Needs optuna-dashboard (``pip install optuna-dashboard``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from cmfbo_cli._common import OBJECTIVES, quiet_libraries, reporting_errors

__all__ = ["register", "run_figures"]


def register(subparsers: Any) -> None:
    """Add ``figures`` to the ``cmfbo`` subcommands."""
    figures = subparsers.add_parser(
        "figures",
        help="save the z-aware figures and notes into a study for optuna-dashboard (and PNGs)",
        description="Write or refresh the dashboard figures and notes of an existing study.",
    )
    figures.add_argument("--storage", required=True, help="Optuna storage URL of the study")
    figures.add_argument("--study-name", required=True, help="name of the study")
    figures.add_argument("--out", default=None, help="also write the figures as PNGs here")
    figures.add_argument(
        "--fidelity-param", default="z", help="name of the fidelity parameter (default: z)"
    )
    figures.add_argument(
        "--cost-unit", default="samples", help="unit of the trials' cost (default: samples)"
    )
    figures.add_argument("--no-notes", action="store_true", help="leave study and trial notes")
    figures.set_defaults(func=reporting_errors(run_figures, "figures"))


def run_figures(args: argparse.Namespace) -> int:
    import optuna

    try:
        import optuna_dashboard  # noqa: F401
    except ImportError:
        raise ValueError(
            "optuna-dashboard is not installed; pip install optuna-dashboard"
        ) from None
    from optuna_cmfbo.figures import (
        FIGURE_IDS,
        save_study_figures,
        save_trial_notes,
        write_pngs,
    )

    quiet_libraries(args)
    prefix = "sqlite:///"
    if args.storage.startswith(prefix) and not Path(args.storage[len(prefix) :]).is_file():
        raise ValueError(f"--storage {args.storage!r}: no such SQLite file")
    try:
        names = [s.study_name for s in optuna.get_all_study_summaries(args.storage)]
    except Exception as exc:
        raise ValueError(f"--storage {args.storage!r} cannot be opened: {exc}") from None
    if args.study_name not in names:
        raise ValueError(
            f"--study-name {args.study_name!r} is not in {args.storage}; its studies: "
            f"{', '.join(names) or 'none'}"
        )
    study = optuna.load_study(study_name=args.study_name, storage=args.storage)
    figures = save_study_figures(
        study,
        fidelity_param=args.fidelity_param,
        note=not args.no_notes,
        cost_unit=args.cost_unit,
    )
    n_notes = 0
    if not args.no_notes:
        from cmfbo_cli.optimize import INTERMEDIATE_VALUES

        # a study of `cmfbo optimize` (it records its objective) reports what run_trial reports
        known = study.user_attrs.get("objective") in OBJECTIVES
        n_notes = save_trial_notes(
            study,
            fidelity_param=args.fidelity_param,
            cost_unit=args.cost_unit,
            intermediate_values=INTERMEDIATE_VALUES if known else None,
        )
    print(
        f"saved {len(figures)} figures into study {args.study_name!r} "
        f"({', '.join(FIGURE_IDS[k] for k in figures)})"
        + (f", the study note and {n_notes} trial notes" if not args.no_notes else "")
    )
    if args.out is not None:
        for path in write_pngs(figures, Path(args.out)):
            print(f"wrote {path}")
    print(f"look at them: optuna-dashboard {args.storage}")
    return 0
