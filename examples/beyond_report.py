"""Write the "Beyond the paper" page from the round's committed runs.

    python examples/beyond_report.py            # docs/beyond-the-paper.md, docs/figures/beyond/
    python examples/beyond_report.py --readme   # and the README's table of the round

Reads ``results/beyond-the-paper/runs`` (``python examples/reproduce.py --profile
beyond-the-paper`` writes them) and, for the Husky controls, the committed grid's CCE cells in
``results/full/runs``; works while the round is still running (what is missing is listed per
cell) and before it starts (the page then lists the planned cells). The comparisons, their
Holm family and the outcomes are ``cce_experiments.beyond``'s, as the pre-registration
(docs/preregistration-beyond-the-paper.md) fixes them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cce_experiments import ROOT
from cce_experiments.beyond import (
    FIGURES,
    GRID_RUNS,
    PAGE,
    README_END,
    README_START,
    RUNS,
    write_page,
    write_readme_table,
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--runs-dir", type=Path, default=RUNS,
                        help="the round's runs (<results>/beyond-the-paper/runs)")
    parser.add_argument("--grid-runs-dir", type=Path, default=GRID_RUNS,
                        help="the committed grid's runs (<results>/full/runs)")
    parser.add_argument("--output", type=Path, default=PAGE, help="the page to write")
    parser.add_argument("--figures-dir", type=Path, default=None,
                        help="where its figures go (default: figures/beyond/ beside the page)")
    parser.add_argument("--readme", type=Path, nargs="?", const=ROOT / "README.md",
                        help="also write the round's table (one line per env) between the "
                             f"README's '{README_START}' and '{README_END}' lines (default "
                             "path: the repository's README.md)")
    args = parser.parse_args(argv)
    if args.readme is not None and not args.readme.is_file():
        parser.error(f"--readme {args.readme}: no such file (it needs the lines "
                     f"'{README_START}' and '{README_END}')")
    if args.runs_dir.parent.name != "beyond-the-paper":
        parser.error(f"--runs-dir must be a <results>/beyond-the-paper/runs folder (the "
                     f"round's plan is read from its name), got {args.runs_dir}")
    if args.output.exists() and args.output.is_dir():
        parser.error(f"--output {args.output} is a folder; it must name the page's file")
    figures = args.figures_dir or (FIGURES if args.output == PAGE
                                   else args.output.parent / "figures" / "beyond")
    page, records = write_page(args.runs_dir, args.grid_runs_dir, args.output, figures)
    if args.readme is not None:
        write_readme_table(args.readme, records, page)
    for problem in records.unreadable:
        print(f"warning: left out, unreadable: {problem}", file=sys.stderr)
    print(f"wrote {page} from {len(records.runs)} of {records.planned} planned runs "
          f"({len(records.failed)} failed)"
          + (f"; the round's table in {args.readme}" if args.readme is not None else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
