"""A grid of runs that sleep, for the tests that stop a grid (tests/test_grid_reliability.py).

    python -m tests.sleeping_grid RESULTS_DIR RUNS WORKERS

Each run starts a grandchild (so that stopping must reach the run's whole process group),
writes both pids to ``<folder>/pids``, and sleeps for a minute; the grid runs them on the local
backend and exits with :attr:`cce_experiments.grid.GridOutcome.exit_code`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from cce_experiments import grid

SLEEPER = (
    "import os, subprocess, sys, time\n"
    "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
    "open(sys.argv[1], 'w').write(f'{os.getpid()} {child.pid}')\n"
    "time.sleep(60)\n"
)


def main(results: Path, count: int, workers: int) -> int:
    runs = [grid.Run(f"sleep{i}", "husky", "sleep", "cce/HuskyEven-v0", "cce", i,
                     results / "runs" / f"sleep{i}",
                     [[grid.PYTHON, "-c", SLEEPER, f"{grid.FOLDER}/pids"]])
            for i in range(count)]
    outcome = grid.run_grid("sleep", runs, runs, log_path=results / "grid.json",
                            backend="local", workers=workers, ray_address=None,
                            command="python -m tests.sleeping_grid")
    return outcome.exit_code


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])))
