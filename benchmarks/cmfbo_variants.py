"""Screen CMFBOSampler options on the race functions: the race's own studies, a few seeds.

Each (function, noise, variant, seed) is one study run by ``optuna_cmfbo.race.run_one`` (the
code of ``cmfbo race``: same objective, noise, budget and scoring), with
``CMFBOSampler(seed=seed, **options)``, where ``options`` is the variant's. The study is named
``race-<function>-cmfbo~<variant>-seed<seed>[-noise<noise>]`` in ``--storage``, so an
interrupted screen resumes where it stopped and a finished run is read back, not rerun. Prints,
per variant, the cost to regret <= 5 % of the range at z_max per seed, its median, the runs that
reached it, the final regret (median) and the sampler's seconds per trial (median).

Usage::

    python benchmarks/cmfbo_variants.py --function curriculum --variants base,ls,noise,ls+noise \
        --seeds 3 --storage sqlite:////work/runs/race/variants-curriculum.db
"""

from __future__ import annotations

import argparse
import math
import statistics
from typing import Any

import numpy as np

from optuna_cmfbo import race
from optuna_cmfbo.test_functions import get_function

# The twelfth session's sampler: no z-weighted component, UCB at z_max (the defaults since the
# thirteenth session are the component and log EI), the kinked shortfall of promising_start (a
# softplus since the fourteenth); every earlier default's variant sets it too.
# The eighteenth session's sampler: the component always counts in the flat rule, and flat
# coordinates keep a start's value (faint_component=0.01 and spread_flat since the nineteenth);
# every earlier default's variant sets it too.
_D18: dict[str, Any] = {"faint_component": 0.0, "spread_flat": False}

_D12: dict[str, Any] = {
    "fidelity_component": False,
    "z_max_acquisition": "ucb",
    "promising_smoothing": 0.0,
    **_D18,
}

# Variant name -> CMFBOSampler options; "+" joins variants ("ls+noise").
OPTIONS: dict[str, dict[str, Any]] = {
    "base": {},
    # the defaults before the sixth session (z_trend, redundant_noise_floor and flat_lengthscale
    # off); the variant keys below measured against them
    "old": {
        "z_trend": False,
        "redundant_noise_floor": 0.0,
        "flat_lengthscale": None,
        "fidelity_noise": False,
        "known_surface": False,
        "explore_correlation": False,
        "promising_start": None,
        **_D12,
    },
    # the defaults of the sixth session (fidelity_noise and known_surface off; on since the
    # seventh)
    "d6": {
        "fidelity_noise": False,
        "known_surface": False,
        "explore_correlation": False,
        "redundant_noise_floor": 0.3,
        "promising_start": None,
        **_D12,
    },
    # the defaults of the seventh session (explore_correlation off; on since the eighth)
    "d7": {
        "explore_correlation": False,
        "redundant_noise_floor": 0.3,
        "promising_start": None,
        **_D12,
    },
    # the defaults of the eighth session (redundant_noise_floor 0.3; 0.5 since the ninth)
    "d8": {
        "redundant_noise_floor": 0.3,
        "promising_start": None,
        **_D12,
    },
    # the defaults of the twelfth session (no component, UCB at z_max; comp+ei since the
    # thirteenth): the variant keys "comp", "ei", "comp+ei" are the same as "base" since then
    "d12": dict(_D12),
    # the defaults of the ninth session (promising_start None; "observed" since the tenth)
    "d9": {"promising_start": None, **_D12},
    "ls": {"fidelity_lengthscales": True},
    "noise": {"fidelity_noise": True},
    "priors": {"priors": True},
    "ei": {"z_max_acquisition": "logei"},
    "jump": {"jump_cost": 0.5},
    "j3": {"jump_cost": 0.3},
    "j7": {"jump_cost": 0.7},
    "j8": {"jump_cost": 0.8},
    "j7x": {"jump_cost": 0.7, "jump_keeps_x": True},
    "fc01": {"faint_component": 0.01},  # a component under 1 % of the variance: not counted
    "fc05": {"faint_component": 0.05},
    "j9": {"jump_cost": 0.9},
    "e01": {"epsilon": 0.01},
    "e04": {"epsilon": 0.04},
    "e08": {"epsilon": 0.08},
    "e15": {"epsilon": 0.15},
    "e25": {"epsilon": 0.25},
    "a3": {"alpha": 0.34},
    "a5": {"alpha": 0.5},
    "skip": {"skip_levels": "z_max"},
    "skipany": {"skip_levels": "any"},
    "skipgood": {"skip_levels": "promising"},
    "warp": {"fidelity_warp": True},
    "refocus": {"refocus": True},
    "beta4": {"beta_scale": 0.25},
    "beta10": {"beta_scale": 0.1},
    "beta2": {"beta_scale": 0.5},
    "npfit": {"numpy_fit": True},
    "trend": {"z_trend": True},  # "gls" was its GLS form (commit c1abe57), dropped
    "rn3": {"redundant_noise_floor": 0.3},
    "comp": {"fidelity_component": True},
    "flat": {"flat_lengthscale": 10.0},
    "flat2": {"flat_lengthscale": 2.0},
    "flat1": {"flat_lengthscale": 1.0},
    "cheap": {"cheap_fallback": True},
    "rn5": {"redundant_noise_floor": 0.5},
    "rn8": {"redundant_noise_floor": 0.8},
    "ks": {"known_surface": True},
    "noks": {"known_surface": False},  # the default's known_surface off
    "ksp5": {"known_surface_prior": 0.5},  # a known surface must be below half its prior std
    "xc": {"explore_correlation": True},
    "conf": {"confirm": True},
    "top": {"z_max_model": True},
    "topei": {"z_max_model": "logei"},
    "spread": {"spread_flat": True},
    "hnoise": {"fidelity_noise": False},  # one noise variance for every fidelity
    "prom": {"promising_start": "incumbent"},
    "prom2": {"promising_start": "observed"},  # the default since the tenth session
    # the defaults of the thirteenth session: the kinked shortfall of promising_start (the
    # default again since the fifteenth); the fourteenth's: a softplus of width 0.05 (`d14` =
    # `ps05`); `sp2`: width 0.02 bent at 2.2 widths, the fast option (docs/race.md,
    # "Fourteenth and fifteenth sessions")
    "d13": {"promising_smoothing": 0.0, **_D18},
    "d14": {"promising_smoothing": 0.05, "promising_offset": 0.0, **_D18},
    # the defaults since the nineteenth session: fc01+spread
    "d19": {"faint_component": 0.01, "spread_flat": True},
    "ps0": {"promising_smoothing": 0.0},
    "ps01": {"promising_smoothing": 0.01, "promising_offset": 0.0},
    "ps05": {"promising_smoothing": 0.05, "promising_offset": 0.0},
    "sp3": {"promising_offset": 3.0, "promising_smoothing": 0.05},
    "sp3b": {"promising_offset": 3.0, "promising_smoothing": 0.02},
    "sp2": {"promising_offset": 2.2, "promising_smoothing": 0.02},
    "con": {"promising_method": "constraint"},
    "zstep": {"z_max_step_model": True},
    "ps10": {"promising_smoothing": 0.1, "promising_offset": 0.0},
    "ps20": {"promising_smoothing": 0.2, "promising_offset": 0.0},
    "snap": {"snap_to_z_max": True},
    "lz1": {"max_lengthscale_z": 1.0},
    "lz2": {"max_lengthscale_z": 2.0},
    "r05": {"local_radius": 0.05},
    "r10": {"local_radius": 0.1},
    # the product term's amplitude exp(-b (1 - z)), b fitted (twentieth session)
    "amp": {"fidelity_amplitude": True},
    # a climb that reaches z_max keeps its last lower level's x (twentieth session)
    "keepx": {"climb_keeps_x": True},
    # a climb's z_max step stays where the last lower level's mean is within its threshold
    "anchor": {"anchor_z_max_step": True},
    # the first model-based proposals at random x at z_max until 2 / 3 are observed there
    "zs2": {"z_max_startup": 2},
    "zs3": {"z_max_startup": 3},
    # log EI at z_max over the best observed value there, Optuna GPSampler's threshold
    "eiobs": {"ei_threshold": "observed"},
    # a step that raises z to z_max also searches the whole box there (twenty-first session)
    "gz": {"global_z_max_step": True},
    # a z_min start known at z_max to within the noise std: the global z_max step instead, or
    # the climb at its x (twenty-second session)
    "kst": {"known_start": 1.0},
    "kstc": {"known_start": 1.0, "known_start_step": "climb"},
    # augmented EI at z_max (Huang et al. 2006), the fitted noise std at z_max
    "aei": {"augmented_ei": True},
    # every k-th trial GPSampler's step: log EI at z_max on the z_max trials alone
    "ze3": {"z_max_every": 3},
    "ze5": {"z_max_every": 5},
    # the component's length scales bounded above (twenty-third session): a disagreement of
    # z_max with the low fidelities stays local in x instead of an offset
    "cl1": {"component_lengthscale_max": 1.0},
    "cl05": {"component_lengthscale_max": 0.5},
    "cl03": {"component_lengthscale_max": 0.3},
}


# the defaults of the fifteenth to eighteenth sessions: d13's (the kink)
OPTIONS["d18"] = OPTIONS["d13"]


def options_of(variant: str) -> dict[str, Any]:
    merged: dict[str, Any] = {}
    for part in variant.split("+"):
        if part not in OPTIONS:
            raise ValueError(f"variant parts must be in {sorted(OPTIONS)}, got variant={variant!r}")
        merged.update(OPTIONS[part])
    return merged


def _make_sampler(name: str, seed: int, *, cost: Any = None) -> Any:
    if name.startswith("cmfbo~"):
        from optuna_cmfbo import CMFBOSampler

        return CMFBOSampler(seed=seed, **options_of(name.split("~", 1)[1]))
    return _original(name, seed, cost=cost)


_original = race.make_sampler
race.make_sampler = _make_sampler


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--function", required=True)
    parser.add_argument("--variants", default="base")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--budget", type=float, default=40.0)
    parser.add_argument("--noise", type=float, default=0.0)
    parser.add_argument("--storage", default=None)
    args = parser.parse_args()
    fn = get_function(args.function)
    target = fn.optimal_value - 0.05 * fn.value_range()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"{args.function}, noise {args.noise:g}, budget {args.budget:g}, seeds {list(seeds)}")
    print(f"numerics: {race.numerics()}")
    print(
        "| variant | cost to 5 % per seed | median (reached) | final regret (median) | "
        "z_max share | s / trial |"
    )
    print("|---|---|---|---|---|---|")
    for variant in args.variants.split(","):
        options_of(variant)  # fail early on a bad name
        costs, finals, shares, secs = [], [], [], []
        for seed in seeds:
            run = race.run_one(
                args.function,
                f"cmfbo~{variant}",
                seed,
                args.budget,
                noise=args.noise,
                storage=args.storage,
            )
            costs.append(run.cost_to_reach(target))
            finals.append(fn.optimal_value - float(run.best[-1]))
            shares.append(float(np.mean(run.at_z_max)))
            secs.append(run.seconds_per_trial)
        reached = sum(math.isfinite(c) for c in costs)
        median = statistics.median(costs)
        per_seed = ", ".join("never" if not math.isfinite(c) else f"{c:.1f}" for c in costs)
        med = "never" if not math.isfinite(median) else f"{median:.1f}"
        print(
            f"| {variant} | {per_seed} | {med} ({reached}/{len(costs)}) | "
            f"{statistics.median(finals):.3g} | {statistics.median(shares):.0%} | "
            f"{statistics.median(secs):.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
