"""Aggregate an experiment grid into tables, figures and ``docs/results.md``.

    python examples/report.py                       # the full profile -> docs/
    python examples/report.py --profile quick       # another profile of reproduce.py
    python examples/report.py --brief               # print the "Results in brief" block only

Reads only the small files every run folder commits (``run.json``, ``summary.json``,
``eval.json``, ``done``), so it works on a fresh clone and on a grid that is still running:
what is missing is listed per cell (seeds done of seeds planned, from
``cce_experiments.grid.build_runs``) with the command that continues the grid. The page is
built by ``cce_experiments.page`` (statistics: ``cce_experiments.stats``; claims:
``cce_experiments.verdicts``).

Cells are named ``<algo> / <terrain> / <method>[ / <reward>]``: the terrain without the
reward suffix (``HuskyEven``, ``HuskyUneven``, ``PointMazeMedium``, ...) and, for every Husky
cell, ``arrival`` (``cce/Husky*Arrival-v0``, the full grid's main cells) or ``paper`` (the
paper's reward, ``cce/HuskyEven-v0`` and ``cce/HuskyUneven-v0``). The Ego-graph planner's
cells carry the reward of the env it was evaluated in; its test metrics do not depend on it.

Statistics follow Agarwal et al. (2021): per cell, the interquartile mean (IQM) over seeds
with a 95 % percentile-bootstrap confidence interval (seeds resampled: rliable's stratified
bootstrap for one task, vectorised in numpy; rliable itself took 0.4 s per interval here).
A claim of the paper is *supported* when CCE's interval and the baseline's do not overlap
in the paper's direction, *contradicted* when they do not overlap the other way, and *not
resolved* when they overlap. A claim of no difference is *supported* only when the intervals
overlap and every difference they allow is within ``COMPARABLE_RETURN_MARGIN``. A cell with
fewer than ``MIN_SEEDS`` finished seeds has *no data yet*. Learning curves are a trailing
mean over ``SMOOTH_EPISODES`` episodes against the training samples used (the paper's budget
axis), averaged over seeds with a 95 % bootstrap band; a seed whose episodes ran out on fewer
samples holds its final value from there on, where the curve is dashed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cce_experiments import ROOT
from cce_experiments.page import (
    README_BRIEF_END,
    README_BRIEF_START,
    build_report,
    readme_brief,
    replace_readme_brief,
    write_page,
)
from cce_experiments.tables import progress_summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 2)[2])
    parser.add_argument("--profile", default="full",
                        help="the reproduce.py profile to report (default: full)")
    parser.add_argument("--results", type=Path, default=ROOT / "results",
                        help="where reproduce.py wrote its runs (results/<profile>/runs)")
    parser.add_argument("--output", type=Path, default=None,
                        help="folder for results.md and results.json (figures go to its "
                             "figures/); default: docs/ for the full profile, "
                             "docs/<profile>/ for the others")
    parser.add_argument("--brief", action="store_true",
                        help="print the 'Results in brief' block for the README and exit "
                             "(writes nothing)")
    parser.add_argument("--readme", type=Path, nargs="?", const=ROOT / "README.md",
                        default=None,
                        help="also replace the brief between the README's "
                             f"'{README_BRIEF_START}' and '{README_BRIEF_END}' lines")
    args = parser.parse_args(argv)
    if args.output is None:  # the full grid's page is docs/results.md; no profile overwrites it
        args.output = ROOT / "docs" if args.profile == "full" else ROOT / "docs" / args.profile
    runs_dir = args.results / args.profile / "runs"
    if not runs_dir.is_dir():  # a grid that has started has this folder, even if no run is done
        parser.error(f"no runs at {runs_dir}: run examples/reproduce.py --profile "
                     f"{args.profile} first")
    report = build_report(args.profile, args.results)
    if args.brief:
        print(readme_brief(report, args.output))
        return 0
    page = write_page(report, args.output, grid_log=args.results / args.profile / "grid.json")
    if args.readme is not None:
        replace_readme_brief(args.readme, readme_brief(report, args.output))
    for problem in report.unreadable:
        print(f"warning: left out, unreadable: {problem}", file=sys.stderr)
    done, total, _ = progress_summary(report.plan, report.records)
    print(f"wrote {page}, results.json and figures/ from {done} of {total or '?'} planned runs "
          f"({len(report.records)} finished)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
