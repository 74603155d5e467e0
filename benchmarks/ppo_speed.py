"""PPO training speed: ours (``algos.ppo``) against CleanRL's ``ppo_continuous_action.py``.

Both at CleanRL's settings, side by side and interleaved in one invocation (absolute speeds
on this machine vary by 1.5x from run to run; only a ratio measured in one run means
anything): Pendulum-v1, 64-64 tanh actor and critic, 2048-step rollouts, 10 epochs of
minibatches of 64, lr 3e-4 annealed, observation and reward normalisation, one torch thread
(``OMP_NUM_THREADS=1``, ``MKL_NUM_THREADS=1``), 16384 steps. Ours runs with the flags that
``algos/ppo.py``'s docstring lists as CleanRL's settings and ``--max-episode-steps 2048``, so
that a rollout is 2048 steps of one episode (our rollouts never span episodes; CleanRL's
Pendulum episodes are 200 steps inside one rollout: the computation per step is the same).

The figure is the whole process, start-up and imports included: steps over wall-clock
seconds, and over the child's CPU seconds (user + sys; the steadier figure on a machine
shared with other jobs). Ours runs as ``python -m algos.ppo``. CleanRL runs unmodified from
the folder ``--cleanrl-dir`` names (default: the environment variable ``CLEANRL_DIR``; the
``cleanrl/`` folder of a clone of CleanRL at commit fe8d8a03) under ``--cleanrl-python``
(default ``.venv-cleanrl/bin/python``: CleanRL's scripts need Gymnasium 0.29, ``pip install
gymnasium==0.29.1 "numpy<2" torch==2.13.0 tyro tensorboard`` in a venv of their own).

Usage: ``python benchmarks/ppo_speed.py --cleanrl-dir ~/cleanrl/cleanrl [--repeats 3]
[--steps 16384]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

from cce_experiments import ROOT
from cce_experiments.speed import CLEANRL_DIR_VARIABLE, cleanrl_dir, thread_env, timed
from cce_experiments.suite import PPO_CLEANRL_SETTINGS  # the docstring's flag set

ROLLOUT = 2048
SCRIPT = "ppo_continuous_action.py"


def commands(args: argparse.Namespace, workdir: str, run_name: str
             ) -> dict[str, tuple[list[str], dict]]:
    folder = cleanrl_dir(args.cleanrl_dir, SCRIPT)
    cleanrl = [args.cleanrl_python, str(folder / SCRIPT), "--env-id", "Pendulum-v1",
               "--no-cuda", "--total-timesteps", str(args.steps), "--seed", "1"]
    ours = [sys.executable, "-m", "algos.ppo", "--env-id", "Pendulum-v1",
            "--max-episode-steps", str(ROLLOUT), "--total-episodes",
            str(args.steps // ROLLOUT), *PPO_CLEANRL_SETTINGS, "--threads", "1",
            "--no-progress", "--output-dir", workdir, "--run-name", run_name, "--seed", "1"]
    return {"cleanrl": (cleanrl, thread_env(os.pathsep.join([str(folder), str(folder.parent)]))),
            "ours": (ours, thread_env(str(ROOT)))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cleanrl-dir", default=None,
                        help=f"folder holding CleanRL's {SCRIPT} (the cleanrl/ folder of a "
                             f"clone at commit fe8d8a03); default: ${CLEANRL_DIR_VARIABLE}")
    parser.add_argument("--cleanrl-python", default=str(ROOT / ".venv-cleanrl" / "bin" / "python"),
                        help="the interpreter of CleanRL's venv (Gymnasium 0.29)")
    parser.add_argument("--steps", type=int, default=16384,
                        help=f"env steps per run, a multiple of {ROLLOUT}")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved pairs of runs")
    parser.add_argument("--timeout", type=float, default=1200, help="seconds per run")
    args = parser.parse_args()
    if args.steps % ROLLOUT or args.steps < ROLLOUT:
        parser.error(f"--steps must be a positive multiple of {ROLLOUT}, got {args.steps}")
    cleanrl_dir(args.cleanrl_dir, SCRIPT)  # refuse a missing checkout before any run
    if not Path(args.cleanrl_python).exists():
        parser.error(f"no CleanRL interpreter at {args.cleanrl_python}: create a venv with "
                     "Gymnasium 0.29 for it (see this script's docstring), or pass "
                     "--cleanrl-python")
    rates: dict[str, dict[str, list[float]]] = {"ours": {"wall": [], "cpu": []},
                                                "cleanrl": {"wall": [], "cpu": []}}
    with tempfile.TemporaryDirectory() as workdir:
        for repeat in range(args.repeats):
            for name in (("cleanrl", "ours") if repeat % 2 == 0 else ("ours", "cleanrl")):
                command, env = commands(args, workdir, f"ours-{repeat}")[name]
                seconds, cpu_seconds = timed(command, env, workdir, args.timeout)
                rates[name]["wall"].append(args.steps / seconds)
                rates[name]["cpu"].append(args.steps / cpu_seconds)
                print(f"repeat {repeat}: {name:8s} {args.steps / seconds:7.1f} steps/s wall, "
                      f"{args.steps / cpu_seconds:7.1f} per CPU second (whole process)",
                      flush=True)
    for kind in ("wall", "cpu"):
        ratios = [o / c for o, c in zip(rates["ours"][kind], rates["cleanrl"][kind],
                                        strict=True)]
        print(f"PPO, Pendulum-v1, CleanRL's settings, one thread, whole process, {kind}: ours "
              f"{statistics.median(rates['ours'][kind]):.0f} steps/s, CleanRL "
              f"{statistics.median(rates['cleanrl'][kind]):.0f}; ours / CleanRL = "
              f"{statistics.median(ratios):.2f}x (pairs: "
              f"{', '.join(f'{r:.2f}' for r in ratios)})")


if __name__ == "__main__":
    main()
