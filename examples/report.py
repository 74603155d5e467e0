"""Aggregate an experiment grid into the results pages, results.json and figures.

    python examples/report.py                       # the full profile -> docs/
    python examples/report.py --profile quick       # another profile of reproduce.py
    python examples/report.py --readme              # also the README's results table
    python examples/report.py --time                # say how long the rebuild took

Writes ``docs/results.md`` (the answer on one screen: CCE against each baseline, the interval
figure, the conclusions), ``docs/results-details.md`` (every comparison, the claims' verdicts,
runs per cell, grid progress), ``docs/results.json`` and ``docs/figures/``. ``--readme``
then puts a results table of at most 15 lines, generated from ``results.json``, between the
README's ``<!-- results table: ... -->`` and ``<!-- end of results table -->`` lines.

Reads only the small files every run folder commits (``run.json``, ``summary.json``,
``eval.json``, ``done``), so it works on a fresh clone and on a grid that is still running:
what is missing is listed per cell with the command that continues the grid. The pages are
built by ``cce_experiments.page`` (statistics: ``cce_experiments.stats``; the summary and its
Holm families: ``cce_experiments.summary``; the claims: ``cce_experiments.verdicts``); how to
read them is the first section of ``docs/results-details.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from cce_experiments import ROOT
from cce_experiments.page import build_report, replace_readme_table, write_page
from cce_experiments.summary import README_END, README_START
from cce_experiments.tables import progress_summary


def main(argv: list[str] | None = None) -> int:
    started = time.perf_counter()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 2)[2])
    parser.add_argument("--profile", default="full",
                        help="the reproduce.py profile to report (default: full)")
    parser.add_argument("--results", type=Path, default=ROOT / "results",
                        help="where reproduce.py wrote its runs (results/<profile>/runs)")
    parser.add_argument("--output", type=Path, default=None,
                        help="folder for the pages and results.json (figures go to its "
                             "figures/); default: docs/ for the full profile, "
                             "docs/<profile>/ for the others")
    parser.add_argument("--readme", type=Path, nargs="?", const=ROOT / "README.md",
                        default=None,
                        help="also write the results table between the README's "
                             f"'{README_START}' and '{README_END}' lines (default path: "
                             "the repository's README.md)")
    parser.add_argument("--time", action="store_true",
                        help="print the wall time of the rebuild")
    args = parser.parse_args(argv)
    if args.output is None:  # the full grid's page is docs/results.md; no profile overwrites it
        args.output = ROOT / "docs" if args.profile == "full" else ROOT / "docs" / args.profile
    runs_dir = args.results / args.profile / "runs"
    if not runs_dir.is_dir():  # a grid that has started has this folder, even if no run is done
        parser.error(f"no runs at {runs_dir}: run examples/reproduce.py --profile "
                     f"{args.profile} first")
    if args.readme is not None and not args.readme.is_file():
        parser.error(f"--readme {args.readme}: no such file (it needs the lines "
                     f"'{README_START}' and '{README_END}')")
    report = build_report(args.profile, args.results)
    page = write_page(report, args.output, grid_log=args.results / args.profile / "grid.json")
    if args.readme is not None:
        replace_readme_table(args.readme, args.output / "results.json")
    for problem in report.unreadable:
        print(f"warning: left out, unreadable: {problem}", file=sys.stderr)
    done, total, _ = progress_summary(report.plan, report.records)
    print(f"wrote {page}, results-details.md, results.json and figures/ from {done} of "
          f"{total or '?'} planned runs ({len(report.records)} finished)"
          + (f"; README table in {args.readme}" if args.readme is not None else ""))
    if args.time:
        print(f"rebuilt in {time.perf_counter() - started:.1f} s (imports not counted)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
