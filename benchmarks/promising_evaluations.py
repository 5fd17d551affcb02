"""How often Algorithm 1's z_min step evaluates its acquisition (issue 6, item 6).

With ``promising_start`` the z_min step maximises eq. 8 minus 10 x the shortfall of
UCB(x, z_max) below the best z_max mean (``core.progressive._Promising``). Its kink made the
batched L-BFGS-B search along its line again and again; ``promising_smoothing`` replaces the
kink by a softplus. This script pre-fills the study of ``benchmarks/sampler_overhead.py``
(``--rows`` trials of the curriculum function in ``--dim`` parameters plus z, a tenth at z = 1),
times ``--asks`` trials per variant of ``benchmarks/cmfbo_variants.py`` and seed, and counts the
GP evaluations of ``_Promising`` (each evaluates the 10 L-BFGS-B starts at once, or with
``promising_method="constraint"`` the SLSQP starts still running, batched).

With ``--compare`` (for variants with ``promising_method="constraint"``) it instead solves every
z_min step of those trials twice from the same starts, by the variant's SLSQP and by the
kinked penalty's L-BFGS-B (``core.acquisition.maximize``), keeps the SLSQP answer (the trials
are the variant's), and prints at how many steps SLSQP's penalised value was at least
L-BFGS-B's, and the largest amount by which it fell short (in the GP's y scales).

Usage::

    OMP_NUM_THREADS=1 python benchmarks/promising_evaluations.py --variants base,ps05,sp3
    OMP_NUM_THREADS=1 python benchmarks/promising_evaluations.py --variants d13,con
    OMP_NUM_THREADS=1 python benchmarks/promising_evaluations.py --variants con --compare
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import optuna
from sampler_overhead import Case, time_cases

from optuna_cmfbo.core import acquisition, progressive


@contextmanager
def counting_promising(counter: list[int]) -> Iterator[None]:
    """Count the GP evaluations of _Promising (its ``parts``: value, value and gradient, and
    the batched SLSQP steps of ``promising_method="constraint"``) while inside."""
    cls: Any = progressive._Promising
    parts = cls.parts

    def counted_parts(self: Any, X: np.ndarray, with_grad: bool) -> Any:
        counter[0] += 1
        return parts(self, X, with_grad)

    cls.parts = counted_parts
    try:
        yield
    finally:
        cls.parts = parts


@contextmanager
def comparing_solvers(steps: list[tuple[float, float, float]]) -> Iterator[None]:
    """While inside, each constrained z_min step is solved by L-BFGS-B on the penalty too, from
    the same starts; steps gets (SLSQP's value, L-BFGS-B's value, the y scale) per step."""
    original = progressive._maximize_promising

    def both(chooser: Any, starts: np.ndarray, *, max_iters: int, fixed: Any) -> Any:
        x, value = original(chooser, starts, max_iters=max_iters, fixed=fixed)
        _, penalty_value = acquisition.maximize(chooser, starts, max_iters=max_iters, fixed=fixed)
        steps.append((value, penalty_value, float(chooser.value_scale)))
        return x, value

    progressive._maximize_promising = both
    try:
        yield
    finally:
        progressive._maximize_promising = original


def _compare(variants: list[str], rows: int, dim: int, asks: int, seeds: int) -> None:
    print(
        "| variant | seed | z_min steps | SLSQP's value >= L-BFGS-B's | "
        "largest shortfall (y scales) |"
    )
    print("|---|---|---|---|---|")
    for variant in variants:
        for seed in range(seeds):
            steps: list[tuple[float, float, float]] = []
            with comparing_solvers(steps):
                time_cases(
                    [Case(f"cmfbo~{variant}", rows, dim)],
                    asks=asks,
                    seed=seed,
                    z_max_share=0.1,
                    clock="cpu",
                )
            gaps = [(kink - con) / scale for con, kink, scale in steps]
            at_least = sum(g <= 0.0 for g in gaps)
            print(
                f"| {variant} | {seed} | {len(steps)} | {at_least} | {max([0.0, *gaps]):.2e} |",
                flush=True,
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--variants", default="base,ps05")
    parser.add_argument("--rows", type=int, default=100)
    parser.add_argument("--dim", type=int, default=7)
    parser.add_argument("--asks", type=int, default=10)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--compare", action="store_true")
    args = parser.parse_args()
    if args.rows < 1 or args.dim < 1 or args.asks < 1 or args.seeds < 1:
        parser.error("--rows, --dim, --asks and --seeds must be >= 1")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    print(f"{args.rows} trials, {args.dim} + z, {args.asks} asks per variant and seed; cpu clock")
    if args.compare:
        _compare(args.variants.split(","), args.rows, args.dim, args.asks, args.seeds)
        return
    print("| variant | seed | z_min step evaluations | median s / trial | max s / trial |")
    print("|---|---|---|---|---|")
    for variant in args.variants.split(","):
        name = "cmfbo" if variant == "base" else f"cmfbo~{variant}"
        for seed in range(args.seeds):
            counter = [0]
            with counting_promising(counter):
                timing = time_cases(
                    [Case(name, args.rows, args.dim)],
                    asks=args.asks,
                    seed=seed,
                    z_max_share=0.1,
                    clock="cpu",
                )[0]
            times = [timing.first, *timing.rest]
            print(
                f"| {variant} | {seed} | {counter[0]} | {statistics.median(times):.3f} | "
                f"{max(times):.3f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
