"""Print every trial (z and the observed value, to the last digit) of race studies, so that two
code trees can be checked for the same trials: a change meant to be faster without changing
behaviour must leave these dumps identical.

Each argument is ``function:noise:seed:budget:sampler`` and runs ``optuna_cmfbo.race.run_one``
in memory (the code of ``cmfbo race``); ``cmfbo~<variant>`` names a variant of
``benchmarks/cmfbo_variants.py``.

Usage (the library under test first on PYTHONPATH)::

    PYTHONPATH=<tree> OMP_NUM_THREADS=1 python benchmarks/trial_dump.py \\
        curriculum:0:10:12:cmfbo misleading:0.05:11:12:cmfbo partial:0:12:12:cmfbo > a.txt
    cmp a.txt b.txt
"""

from __future__ import annotations

import argparse

import cmfbo_variants  # noqa: F401  (registers the cmfbo~<variant> samplers)
import optuna

from optuna_cmfbo import race


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("studies", nargs="+", help="function:noise:seed:budget:sampler")
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    for spec in args.studies:
        try:
            function, noise, seed, budget, sampler = spec.split(":")
        except ValueError:
            raise SystemExit(
                f"studies must look like 'curriculum:0:10:12:cmfbo', got {spec!r}"
            ) from None
        run = race.run_one(function, sampler, int(seed), float(budget), noise=float(noise))
        for z, value in zip(run.z, run.value, strict=True):
            print(spec, repr(float(z)), repr(float(value)), flush=True)


if __name__ == "__main__":
    main()
