"""Write docs/compare_results.md from a `cmfbo compare` output folder and a preamble.

The page is the summary.md and fidelity_spread.md of the folder (headings moved one level
down), under a title, the preamble (a markdown file: what state the run is in, how it was run,
what it shows) and the best-curve figure committed in docs/figures/compare_morphology_bench::

  python benchmarks/compare_page.py /tmp/cmp_out docs/compare_results_preamble.txt
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the --out folder of cmfbo compare")
    parser.add_argument("preamble", type=Path, help="markdown put above the outputs")
    parser.add_argument("--page", type=Path, default=ROOT / "docs" / "compare_results.md")
    args = parser.parse_args()
    summary = (args.out / "summary.md").read_text().splitlines()
    spread = (args.out / "fidelity_spread.md").read_text()
    body = "\n".join("" if line.startswith("# ") else line for line in summary)
    body = body.replace("\n## ", "\n### ")
    table = spread.split("\n", 1)[1] if spread.startswith("#") else spread
    figures = "figures/compare_morphology_bench"
    page = (
        "# Results: sampler comparison on the morphology task (bench preset)\n\n"
        f"{args.preamble.read_text().strip()}\n\n"
        f"![best f(x, 1) against samples, morphology, bench preset]({figures}/best_curve.png)\n\n"
        f"![the final check's learning curves]({figures}/final_check.png)\n\n"
        "CSV files (every trial, the curves, the fidelity table, the final check) and the final\n"
        f"check's JSON records are in `docs/{figures}/`; the storage itself is\n"
        "`benchmarks/results/compare_morphology.db`. What the table's columns mean:\n"
        "[compare.md](compare.md#outputs-in-out).\n\n"
        "## The outputs of `cmfbo compare`\n"
        f"{body}\n\n### Samples per fidelity (paper Table 4)\n\n{table}"
    )
    args.page.write_text(page)


if __name__ == "__main__":
    main()
