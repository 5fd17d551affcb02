"""Two samplers' costs to 5 % regret seed by seed: how often one is ahead, and how sure.

Reads the studies of ``--function`` at ``--noise`` as ``benchmarks/pooled_seeds.py`` does
(``read_seeds``), keeps the seeds that both samplers ``--a`` and ``--b`` ran (sampler names as
pooled_seeds prints them: ``cmfbo~d19``, ``cmfbo~beta4``, ``gp``), and prints per seed both
costs (full evaluations; "never": not within the budget), then

- wins, losses, ties of ``a`` (the lower cost wins; "never" loses to any cost; two "never"
  tie) and the two-sided sign test's p-value over the seeds that are not ties;
- the median of each and the ratio of the medians a / b with a bootstrap 90 % interval
  (resampling the seeds, 10,000 times, seed 0; a resample whose median is "never" gives an
  infinite ratio, or 0 where only b's is);
- the seeds reached by each.

Item 4's targets are ratios of medians over 10 seeds; the interval says which of this project's
screens (30 seeds) could tell a ratio of 0.9 from 1.0. For two CMFBO variants the same seed
starts from the same start-up trials, so seeds are paired; for CMFBO against GPSampler they are
not (the interval still holds, the sign test is then a test of the medians alone).

Usage::

    python benchmarks/paired_seeds.py --function curriculum --a cmfbo~beta4 --b cmfbo~d19 \\
        sqlite:///beta4_s10.db sqlite:///d19_s10.db ...
"""

from __future__ import annotations

import math

import numpy as np
from pooled_seeds import checked_arguments, figure, read_seeds, seed_arguments
from scipy.stats import binomtest

_RESAMPLES = 10_000


def _ratio(a: float, b: float) -> float:
    """a / b of two medians, either possibly infinite (never reached)."""
    if not math.isfinite(a) and not math.isfinite(b):
        return math.nan
    if not math.isfinite(a):
        return math.inf
    if not math.isfinite(b):
        return 0.0
    return a / b


def compare(a: np.ndarray, b: np.ndarray, seed: int = 0) -> dict[str, float]:
    """Wins, losses and ties of a against b (costs per paired seed, inf: never), the sign
    test's p-value, the medians, their ratio and its bootstrap 5 % and 95 % quantiles."""
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"a and b must be two non-empty (n,) arrays, got {a.shape}, {b.shape}")
    wins = int(np.sum(a < b))
    losses = int(np.sum(a > b))
    ties = int(a.size - wins - losses)
    p = float(binomtest(wins, wins + losses).pvalue) if wins + losses else 1.0
    rng = np.random.default_rng(seed)
    index = rng.integers(0, a.size, size=(_RESAMPLES, a.size))
    ratios = np.array(
        [_ratio(float(np.median(a[i])), float(np.median(b[i]))) for i in index], dtype=float
    )
    ratios = ratios[~np.isnan(ratios)]
    # quantiles of the resamples themselves (no interpolation: a ratio may be infinite)
    low, high = (
        np.quantile(ratios, [0.05, 0.95], method="inverted_cdf")
        if ratios.size
        else (math.nan, math.nan)
    )
    median_a, median_b = float(np.median(a)), float(np.median(b))
    return {
        "wins": wins,
        "losses": losses,
        "ties": ties,
        "p": p,
        "median_a": median_a,
        "median_b": median_b,
        "ratio": _ratio(median_a, median_b),
        "ratio_low": float(low),
        "ratio_high": float(high),
    }


def main() -> None:
    parser = seed_arguments(__doc__.split("\n")[0])
    parser.add_argument("--a", required=True, help="a sampler name, e.g. cmfbo~beta4")
    parser.add_argument("--b", required=True, help="the sampler to compare with, e.g. gp")
    args = checked_arguments(parser)
    found = read_seeds(args.storages, args.function, args.noise, args.fraction, args.budget)
    for name in (args.a, args.b):
        if name not in found.costs:
            raise SystemExit(f"no study of sampler {name!r}; found {sorted(found.costs)}")
    common = sorted(set(found.costs[args.a]) & set(found.costs[args.b]))
    if not common:
        raise SystemExit(f"{args.a} and {args.b} share no seed")
    a = np.array([found.costs[args.a][s] for s in common])
    b = np.array([found.costs[args.b][s] for s in common])
    result = compare(a, b)
    print(
        f"{args.function}, noise {args.noise:g}: {args.a} (a) against {args.b} (b), "
        f"{len(common)} seeds {common[0]}-{common[-1]}"
    )
    print("| seed | a | b |")
    print("|---|---|---|")
    for s, x, y in zip(common, a, b, strict=True):
        print(f"| {s} | {figure(float(x))} | {figure(float(y))} |")
    print()
    print(
        f"a ahead on {result['wins']}, behind on {result['losses']}, level on {result['ties']} "
        f"(sign test p = {result['p']:.3f}); medians {figure(result['median_a'])} and "
        f"{figure(result['median_b'])}, a / b = {result['ratio']:.2f} "
        f"[90 % bootstrap {result['ratio_low']:.2f}, {result['ratio_high']:.2f}]; seeds reached "
        f"{int(np.isfinite(a).sum())} and {int(np.isfinite(b).sum())} of {len(common)}"
    )


if __name__ == "__main__":
    main()
