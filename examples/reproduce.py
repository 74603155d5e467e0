"""The paper's experiment grid: algorithms x terrains x trajectory methods x seeds.

    python examples/reproduce.py --profile quick            # REINFORCE, both terrains, 5 seeds
    python examples/reproduce.py --profile full             # arrival reward: REINFORCE/PPO
                                                            # 10 seeds, SAC 5; paper-reward control
    python examples/reproduce.py --profile quick --backend ray [--ray-address auto]
    python examples/report.py                               # full: docs/results.md, figures
    python examples/report.py --profile quick               # docs/quick/results.md
    python examples/reproduce.py --profile beyond-the-paper # the round beyond the paper's
                                                            # tasks (its pre-registration)
    python examples/beyond_report.py                        # docs/beyond-the-paper.md

Every run trains with one of the single-file scripts in ``algos/`` at the paper's budget
(150 episodes x 400 steps on the Husky) and is then evaluated on held-out terrain by
``examples/evaluate.py`` (100 test episodes, the paper's count). The Ego-graph planner is
evaluated on the same test episodes without training. PointMaze Medium/Large runs train
REINFORCE with the paper's PointMaze settings and with the setting chosen on UMaze
(``--profile pointmaze-selection``; learning curves only, as in the paper).

Runs go to ``results/<profile>/runs/<run name>/`` (the training script's summary, scalars,
args and policy; ``eval.json``; ``log.txt`` with everything the run printed). A finished run
(its ``done`` file exists and its files agree with the plan: run name, learner, method, seed,
env) is skipped when the grid is started again; any other run starts again from an empty
folder, and a ``done`` run whose files are missing, do not read back or name another run is
redone; a crashed run is reported at the end (``error.txt`` holds its log tail) and does not
stop the others. A folder in ``runs/`` that is no planned run's (a copy) is named and left
alone.

One grid at a time writes ``results/<profile>/``: it holds ``grid.lock`` for its whole run,
and a second invocation on the folder refuses at once, naming the first one's pid.
``--list`` and ``--dry-run`` only read, and run beside it.

Backends: ``local`` (default) runs one process per core with concurrent.futures; ``ray``
sends each run to a Ray cluster as a one-CPU task (``ray.init()`` starts a local cluster
unless ``--ray-address`` names one). The code travels to the workers in Ray's
``working_dir``; each run executes in a scratch folder on its worker, which sends the run's
files back in pieces, and the driver writes them under ``results/``. Every node needs the
project's dependencies installed (``pip install -e ".[all]"``).

Ctrl-C or ``kill`` (SIGINT, SIGTERM) stops the grid: no queued run starts, the runs in flight
are terminated with every process they started and left not done, and ``grid.json`` records
them; the next invocation redoes them. Should the grid itself be killed (``kill -9``), each
run's watchdog kills the run's processes within a second, and the next invocation closes the
killed one's entry in ``grid.json``. Every result file is written atomically (a temporary
file, then a rename) and ``done`` last.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from cce_experiments.grid import (
    FolderInUseError,
    GridError,
    hold_results_folder,
    pending_runs,
    print_projection,
    run_grid,
    stray_folders,
    unusable_folders,
)
from cce_experiments.plan import (
    BEYOND_LEARNERS,
    LEARNERS,
    PLANNER,
    PROFILES,
    RESULTS,
    build_runs,
    select_runs,
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 2)[2])
    parser.add_argument("--profile", choices=sorted(PROFILES), default="quick")
    parser.add_argument("--backend", choices=["local", "ray"], default="local")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="parallel runs (default: one per core)")
    parser.add_argument("--ray-address", default=None,
                        help="an existing Ray cluster ('auto'); default: start a local one")
    parser.add_argument("--only", default=None,
                        help="run only the cells whose name contains this text")
    parser.add_argument("--algos", nargs="+", default=None,
                        choices=[*LEARNERS, PLANNER,
                                 *(name for name in BEYOND_LEARNERS if name not in LEARNERS)],
                        help="run only these algorithms' cells (default: all the profile's)")
    parser.add_argument("--seeds", nargs="+", type=int, default=None,
                        help="run only these seeds (default: all the profile's)")
    parser.add_argument("--list", action="store_true", help="print the runs and exit")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the runs still to do and their projected cost per "
                             "algorithm (core-hours, and hours on --workers workers), and exit")
    parser.add_argument("--results-dir", type=Path, default=RESULTS,
                        help="where results/<profile>/ goes (default: the repo's results/)")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if args.results_dir.exists() and not args.results_dir.is_dir():
        parser.error(f"--results-dir {args.results_dir} is a file; it must be a folder (it "
                     f"holds <profile>/runs/)")

    plan = build_runs(args.profile, args.results_dir)
    runs = select_runs(plan, args.only, args.algos, args.seeds)
    if args.list:
        for run in runs:
            print(run.name)
        return 0
    folder = args.results_dir / args.profile

    def pending() -> list:
        """The runs to do, after a warning per folder that is no planned run's."""
        for stray in stray_folders(folder / "runs", plan):
            print(f"warning: {stray} is no planned run's folder (a copy, or a renamed run): "
                  "the grid leaves it alone and the report leaves it out", file=sys.stderr)
        return pending_runs(runs, on_damaged=lambda run, problems: print(
            f"redoing {run.name}: it is marked done but {'; '.join(problems)}"))

    if args.dry_run:
        to_do = pending()
        names = {run.name for run in to_do}
        print_projection(args.profile, to_do, args.workers,
                         finished=[run for run in runs if run.name not in names])
        return 0
    command = " ".join(["python", "examples/reproduce.py",
                        *(sys.argv[1:] if argv is None else argv)])
    try:
        with hold_results_folder(folder, command) as lock:
            to_run = pending()
            if problems := unusable_folders(lock, to_run):
                more = f"; and {len(problems) - 3} more" if len(problems) > 3 else ""
                parser.error("; ".join(problems[:3]) + more)
            print(f"profile {args.profile}: {len(runs)} runs, {len(runs) - len(to_run)} "
                  f"already done, {len(to_run)} to run on {args.workers} workers "
                  f"({args.backend})")
            outcome = run_grid(args.profile, runs, to_run, lock=lock, backend=args.backend,
                               workers=args.workers, ray_address=args.ray_address,
                               command=command)
    except FolderInUseError as error:
        print(f"reproduce.py: {error}", file=sys.stderr)
        return 1
    except GridError as error:
        parser.error(str(error))
    ran = len(to_run) - outcome.not_started - len(outcome.interrupted)
    if outcome.stopped_by is not None:
        print(f"stopped by {outcome.stopped_by} after {outcome.wall_seconds / 60:.1f} min: "
              f"{ran - len(outcome.failed)} ran, {len(outcome.failed)} failed, "
              f"{len(outcome.interrupted)} interrupted (left not done: the next invocation "
              f"redoes them), {outcome.not_started} not started")
    else:
        print(f"done in {outcome.wall_seconds / 60:.1f} min: {ran - len(outcome.failed)} ran, "
              f"{len(outcome.failed)} failed")
    for name in outcome.failed:
        print(f"  FAILED {name}: see {folder / 'runs' / name}/error.txt")
    return outcome.exit_code


if __name__ == "__main__":
    sys.exit(main())
