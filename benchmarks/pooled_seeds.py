"""Cost to 5 % regret pooled over the seeds of several storages (issue 6, item 4).

The screens of ``benchmarks/cmfbo_variants.py`` and the races of ``cmfbo race`` keep one study
per (function, sampler, seed, noise), named by ``race.study_name``; ten seeds a storage. This
reads every finished study of ``--function`` and ``--noise`` in the given storages, groups them
by sampler name (``cmfbo~d13``, ``cmfbo~con``, ``gp``, ...), and prints per sampler the seeds,
the median [quartiles] of the cost (in full evaluations) until the regret of the best observed
z_max point is at most ``--fraction`` of the function's range at z_max, and how many seeds
reached it, as the race's tables compute them (``race.Quartiles``; "never" where the median
run did not), each seed's cost, and the median number of z_max evaluations and cost below z_max
until the target (the whole run where a seed never reached it), and why CMFBO asked those z_max
queries (its trace: Algorithm 1, the redundancy fallback, ``confirm``). A study that has not reached
the target and has not spent ``--budget`` yet (a run still going, or stopped) is left out and
named. Nothing is run: the studies are read back.

Usage::

    python benchmarks/pooled_seeds.py --function curriculum --noise 0.05 \\
        sqlite:///d13_s10.db sqlite:///d13_s20.db sqlite:///gp_s10.db sqlite:///gp_s20.db
"""

from __future__ import annotations

import argparse
import math
import re
from collections import Counter, defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import optuna
from optuna.trial import TrialState

from optuna_cmfbo import fidelity, race
from optuna_cmfbo.attributes import TRACE
from optuna_cmfbo.test_functions import get_function


def figure(value: float) -> str:
    """A cost with one decimal, or "never" (not within the budget)."""
    return f"{value:.1f}" if math.isfinite(value) else "never"


def _z_max_reasons(study: optuna.Study, upto: int) -> Counter[str]:
    """Why each of the first ``upto`` finished trials at z_max was asked there, from CMFBO's
    trace (``attributes.TRACE``): Algorithm 1's climb, the redundancy fallback, ``confirm``;
    "no trace" for other samplers and start-up trials."""
    finished = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
    trials = sorted(study.get_trials(deepcopy=False, states=finished), key=lambda t: t.number)
    counts: Counter[str] = Counter()
    for trial in trials[:upto]:
        if not fidelity.is_z_max(float(trial.params.get("z", 0.0))):
            continue
        trace = trial.user_attrs.get(TRACE) or {}
        if not trace:
            counts["no trace"] += 1
        elif trace.get("confirmed"):
            counts["confirm"] += 1
        elif trace.get("redundant"):
            counts["redundancy fallback"] += 1
        else:
            counts["Algorithm 1"] += 1
    return counts


@dataclass
class Seeds:
    """What ``read_seeds`` found, by sampler name and seed: the cost to the target (inf where it
    was never reached), (z_max evaluations, cost below z_max) until it, and why CMFBO asked its
    z_max queries until it (``_z_max_reasons``), and the cost until it by fidelity band and by
    the noise-free value of the trial's x at z_max (``_cost_bands``), summed over seeds."""

    costs: dict[str, dict[int, float]] = field(default_factory=lambda: defaultdict(dict))
    spend: dict[str, dict[int, tuple[int, float]]] = field(
        default_factory=lambda: defaultdict(dict)
    )
    reasons: dict[str, Counter[str]] = field(default_factory=lambda: defaultdict(Counter))
    bands: dict[str, defaultdict[tuple[str, str], float]] = field(
        default_factory=lambda: defaultdict(lambda: defaultdict(float))
    )


FIDELITY_BANDS = ("z_min", "between", "z_max")
VALUE_BANDS = ("< 0.3", "0.3-0.7", ">= 0.7")


def unfinished(run: race.RunResult, cost_to_target: float, budget: float) -> bool:
    """Whether a run neither reached the target (``cost_to_target`` infinite) nor spent
    ``budget``: still running, or cut short."""
    return not math.isfinite(cost_to_target) and float(run.cost.sum()) < budget - 1e-9


def trial_x(trial: optuna.trial.FrozenTrial, names: list[str]) -> np.ndarray | None:
    """(d,) the x of a trial's parameters ``names``; None for one that failed before them."""
    if not all(n in trial.params for n in names):
        return None
    return np.array([float(trial.params[n]) for n in names])


def finished_trials(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    """The study's COMPLETE, PRUNED and FAIL trials by number: the rows of
    ``race.result_of_study``'s per-trial arrays (``cost``, ``cum_cost``), one to one."""
    finished = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
    return sorted(study.get_trials(deepcopy=False, states=finished), key=lambda t: t.number)


def distance_to(points: np.ndarray, x: np.ndarray) -> float:
    """The Euclidean distance from x (d,) to the nearest of ``points`` (k, d)."""
    return float(np.min(np.linalg.norm(points - x, axis=1)))


def _cost_bands(
    study: optuna.Study, function: str, cost: np.ndarray, upto: int
) -> dict[tuple[str, str], float]:
    """The cost of the first ``upto`` finished trials by (fidelity band, band of f(x, z_max)
    as a share of the range above the minimum at z_max): where the cost went until the
    target, and whether its x was any good where it counts."""
    fn = get_function(function)
    names = [f"x_{i}" for i in range(fn.dim)]
    low = float(fn.optimal_value) - fn.value_range()
    trials = finished_trials(study)
    bands: defaultdict[tuple[str, str], float] = defaultdict(float)
    for trial, spent in zip(trials[:upto], cost[:upto], strict=True):
        x = trial_x(trial, names)
        if x is None:
            continue  # a trial that failed before its parameters (no cost)
        z = float(trial.params.get("z", 0.0))
        band = "z_max" if fidelity.is_z_max(z) else ("z_min" if z <= 0.0 else "between")
        share = (float(fn.value(x[None, :], 1.0)[0]) - low) / fn.value_range()
        value = VALUE_BANDS[0] if share < 0.3 else VALUE_BANDS[1] if share < 0.7 else VALUE_BANDS[2]
        bands[(band, value)] += float(spent)
    return bands


def race_runs(
    storages: list[str], function: str, noise: float
) -> Iterator[tuple[str, int, optuna.Study, race.RunResult]]:
    """(sampler name, seed, study, its ``race.result_of_study``) of every study of ``function``
    at ``noise`` in ``storages`` (named by ``race.study_name``), storage by storage."""
    suffix = f"-noise{noise:g}" if noise > 0 else ""
    pattern = re.compile(rf"race-{re.escape(function)}-(.+)-seed(\d+){re.escape(suffix)}$")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    for url in storages:
        for summary in optuna.get_all_study_summaries(url):
            match = pattern.match(summary.study_name)
            if match is None:
                continue
            sampler, seed = match.group(1), int(match.group(2))
            study = optuna.load_study(study_name=summary.study_name, storage=url)
            yield sampler, seed, study, race.result_of_study(study, function, sampler, seed)


def read_seeds(
    storages: list[str], function: str, noise: float, fraction: float, budget: float
) -> Seeds:
    """Every finished study of ``function`` at ``noise`` in ``storages``, grouped by sampler.

    A study that neither reached the target nor spent ``budget`` is left out (and named on
    stdout); a (sampler, seed) in two storages is an error (SystemExit).
    """
    fn = get_function(function)
    threshold = float(fn.optimal_value) - race.regret_target(function, fraction)
    seeds = Seeds()
    for sampler, seed, study, run in race_runs(storages, function, noise):
        if seed in seeds.costs[sampler]:
            raise SystemExit(f"{sampler} seed {seed} is in two storages")
        cost = run.cost_to_reach(threshold)
        if unfinished(run, cost, budget):
            print(f"left out: {study.study_name} (unfinished, {run.n_trials} trials)")
            continue
        seeds.costs[sampler][seed] = cost
        # where the cost went until the target (the whole run where it was never reached)
        hits = np.nonzero(run.best >= threshold)[0]
        upto = int(hits[0]) + 1 if hits.size else run.n_trials
        top = run.at_z_max[:upto]
        seeds.spend[sampler][seed] = (int(top.sum()), float(run.cost[:upto][~top].sum()))
        seeds.reasons[sampler].update(_z_max_reasons(study, upto))
        for key, spent in _cost_bands(study, function, run.cost, upto).items():
            seeds.bands[sampler][key] += spent
    return seeds


def seed_arguments(description: str) -> argparse.ArgumentParser:
    """A parser with the arguments of ``read_seeds``: storages, --function, --noise,
    --fraction, --budget (``--fraction`` checked by ``checked_arguments``)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("storages", nargs="+", help="Optuna storage URLs")
    parser.add_argument("--function", required=True)
    parser.add_argument("--noise", type=float, default=0.0)
    parser.add_argument("--fraction", type=float, default=0.05)
    parser.add_argument("--budget", type=float, default=40.0)
    return parser


def checked_arguments(parser: argparse.ArgumentParser) -> argparse.Namespace:
    """The parsed arguments; ``--fraction`` outside (0, 1) is a usage error."""
    args = parser.parse_args()
    if not 0 < args.fraction < 1:
        parser.error(f"--fraction must be in (0, 1), got {args.fraction}")
    return args


def main() -> None:
    args = checked_arguments(seed_arguments(__doc__.split("\n")[0]))
    suffix = f"-noise{args.noise:g}" if args.noise > 0 else ""
    found = read_seeds(args.storages, args.function, args.noise, args.fraction, args.budget)
    costs, spend, reasons = found.costs, found.spend, found.reasons
    if not costs:
        raise SystemExit(f"no study of {args.function}{suffix} in {args.storages}")
    print(
        f"{args.function}, noise {args.noise:g}: cost to regret <= {args.fraction:g} x range "
        "(full evaluations)"
    )
    print(
        "| sampler | seeds | median [25 %, 75 %] (reached) | per seed | z_max evaluations "
        "until the target, median | cost below z_max until the target, median |"
    )
    print("|---|---|---|---|---|---|")
    for sampler, by_seed in sorted(costs.items()):
        seeds = sorted(by_seed)
        q = race.Quartiles.of([by_seed[s] for s in seeds])
        span = f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else seeds
        print(
            f"| {sampler} | {span} ({len(seeds)}) | {figure(q.median)} [{figure(q.q25)}, "
            f"{figure(q.q75)}] ({q.n_finite}/{q.n_runs}) | "
            f"{', '.join(figure(by_seed[s]) for s in seeds)} | "
            f"{np.median([spend[sampler][s][0] for s in seeds]):g} | "
            f"{np.median([spend[sampler][s][1] for s in seeds]):.1f} |"
        )

    print()
    print("z_max queries until the target, by reason (all seeds):")
    for sampler in sorted(costs):
        shares = ", ".join(f"{k} {v}" for k, v in sorted(reasons[sampler].items()))
        print(f"- {sampler}: {shares}")

    print()
    print(
        f"{args.function}, noise {args.noise:g}: cost until the target (the whole run where "
        "never reached), mean per seed, by fidelity and by the share of the range that "
        "f(x, z_max) of the trial's x reaches:"
    )
    print(
        "| sampler | " + " | ".join(f"{b}, {v}" for b in FIDELITY_BANDS for v in VALUE_BANDS) + " |"
    )
    print("|---|" + "---|" * (len(FIDELITY_BANDS) * len(VALUE_BANDS)))
    for sampler in sorted(costs):
        n = len(costs[sampler])
        cells = [found.bands[sampler][(b, v)] / n for b in FIDELITY_BANDS for v in VALUE_BANDS]
        print(f"| {sampler} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")


if __name__ == "__main__":
    main()
