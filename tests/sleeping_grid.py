"""A grid of runs that sleep, for the tests that stop or kill a grid
(tests/test_grid_reliability.py).

    python -m tests.sleeping_grid FOLDER RUNS WORKERS

``FOLDER`` is a profile's results folder (``runs/``, ``grid.json``, ``grid.lock``), held as
``examples/reproduce.py`` holds it. Each run starts a grandchild (so that stopping must
reach the run's whole process group), writes both pids to ``<folder>/pids``, and sleeps for
a minute; the grid runs them on the local backend and exits with
:attr:`cce_experiments.grid.GridOutcome.exit_code` (1, with one line, if the folder is held).
"""

from __future__ import annotations

import sys
from pathlib import Path

from cce_experiments import grid
from cce_experiments.plan import FOLDER, PYTHON, Run

SLEEPER = (
    "import os, subprocess, sys, time\n"
    "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
    "open(sys.argv[1], 'w').write(f'{os.getpid()} {child.pid}')\n"
    "time.sleep(60)\n"
)


def sleeping_runs(folder: Path, count: int) -> list[Run]:
    return [Run(f"sleep{i}", "husky", "sleep", "cce/HuskyEven-v0", "cce", i,
                folder / "runs" / f"sleep{i}", [[PYTHON, "-c", SLEEPER, f"{FOLDER}/pids"]])
            for i in range(count)]


def main(folder: Path, count: int, workers: int) -> int:
    runs = sleeping_runs(folder, count)
    try:
        with grid.hold_results_folder(folder, "python -m tests.sleeping_grid") as lock:
            outcome = grid.run_grid("sleep", runs, runs, lock=lock, backend="local",
                                    workers=workers, ray_address=None,
                                    command="python -m tests.sleeping_grid")
    except grid.FolderInUseError as error:
        print(error, file=sys.stderr)
        return 1
    return outcome.exit_code


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])))
