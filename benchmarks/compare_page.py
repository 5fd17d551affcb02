"""Write a results page (docs/compare_results*.md) from a `cmfbo compare` output folder.

The page is the summary.md and fidelity_spread.md of the folder (headings moved one level
down), under a title, the preamble (a markdown file: what state the run is in, how it was run,
what it shows) and the figures committed in ``docs/<figures>``::

  python benchmarks/compare_page.py /work/runs/final_out \\
      benchmarks/results/compare_morphology_preamble.md
  python benchmarks/compare_page.py /work/runs/final_walk \\
      benchmarks/results/compare_deepmimic_preamble.md --task "DeepMimic walk" \\
      --figures figures/compare_deepmimic_walk_bench --page docs/compare_results_deepmimic.md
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
    parser.add_argument("--task", default="the morphology task", help="as in the title")
    parser.add_argument("--figures", default="figures/compare_morphology_bench", help="under docs/")
    parser.add_argument(
        "--storage-file", default="benchmarks/results/compare_morphology.db", help="as shown"
    )
    args = parser.parse_args()
    summary = (args.out / "summary.md").read_text().splitlines()
    spread = (args.out / "fidelity_spread.md").read_text()
    body = "\n".join("" if line.startswith("# ") else line for line in summary)
    body = body.replace("\n## ", "\n### ")
    table = spread.split("\n", 1)[1] if spread.startswith("#") else spread
    figures = args.figures
    page = (
        f"# Results: sampler comparison on {args.task} (bench preset)\n\n"
        f"{args.preamble.read_text().strip()}\n\n"
        f"![best f(x, 1) against samples, {args.task}]({figures}/best_curve.png)\n\n"
        f"![the final check's learning curves]({figures}/final_check.png)\n\n"
        "CSV files (every trial, the curves, the fidelity table, the final check) and the final\n"
        f"check's JSON records are in `docs/{figures}/`; the storage itself is\n"
        f"`{args.storage_file}`. What the table's columns mean:\n"
        "[compare.md](compare.md#outputs-in-out).\n\n"
        "## The outputs of `cmfbo compare`\n"
        f"{body}\n\n### Samples per fidelity (paper Table 4)\n\n{table}"
    )
    args.page.write_text(page)


if __name__ == "__main__":
    main()
