"""SAC training speed: ours (``algos/sac.py``) against CleanRL's ``sac_continuous_action.py``.

Both run at CleanRL's settings, side by side and interleaved in one invocation (this machine's
absolute speed varies by 1.5x from run to run, so only a ratio measured in one run means
anything): Pendulum-v1, 256-256 ReLU actor and critics, batch 256, policy lr 3e-4, q lr 1e-3,
one gradient step per env step (ours: ``--trajectory fixed --fixed-length 1``, so every step
is a boundary), the actor updated twice every second step, 6000 steps of which the first 1000
are uniformly random and take no gradient step, white exploration noise, the whole run in the
replay buffer, one torch thread (``OMP_NUM_THREADS=1`` and ``MKL_NUM_THREADS=1`` for both).

The figure is the whole process: steps / seconds from launch to exit, interpreter start-up
and imports included, both in wall-clock time and in the child's CPU time (user + sys, from
``getrusage``: on a machine shared with other jobs the CPU time is the steadier figure; with
one thread they agree on an idle machine). Our script's own in-loop SPS is printed too.
Ours runs as ``python -m algos.sac``. CleanRL runs unmodified from the folder
``--cleanrl-dir`` names (default: the environment variable ``CLEANRL_DIR``; the ``cleanrl/``
folder of a clone of CleanRL at commit fe8d8a03), with that folder and its parent on
``PYTHONPATH`` (for ``cleanrl_utils/``), under ``--cleanrl-python`` (default
``.venv-cleanrl/bin/python``: CleanRL's scripts need Gymnasium 0.29, ``pip install
gymnasium==0.29.1 "numpy<2" torch==2.13.0 tyro tensorboard`` in a venv of their own).

``--husky`` adds our script at the paper's settings on ``cce/HuskyEven-v0`` (64-128-512-128-64
ReLU, batch 256, one gradient step per sample, CCE K_0 = 180, alpha = 3200), against the
env's own step rate (uniform random actions, no learner), and a cProfile breakdown of where
a training step goes: physics (the env's ``step``), the wrappers, acting (the actor's
batch-1 forward), gradient steps (forward, backward, Adam, target update, minibatch gather),
the entropy probe, and the rest (Python overhead of the loop, logging).

Usage: ``python benchmarks/sac_speed.py --cleanrl-dir ~/cleanrl/cleanrl [--repeats 3]
[--steps 6000] [--husky] [--json out]`` (``--husky --skip-cleanrl``: ours alone)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import algos.sac
from cce_experiments import ROOT, paper
from cce_experiments.speed import (
    CLEANRL_DIR_VARIABLE,
    cleanrl_dir,
    env_steps_per_second,
    thread_env,
    timed,
)

SCRIPT = "sac_continuous_action.py"


def cleanrl_command(args: argparse.Namespace, workdir: str,
                    run_name: str) -> tuple[list[str], dict[str, str]]:
    folder = cleanrl_dir(args.cleanrl_dir, SCRIPT)
    command = [args.cleanrl_python, str(folder / SCRIPT), "--env-id", "Pendulum-v1", "--no-cuda",
               "--total-timesteps", str(args.steps), "--learning-starts", str(args.random_steps),
               "--seed", "1"]
    return command, thread_env(os.pathsep.join([str(folder), str(folder.parent)]))


def ours_command(args: argparse.Namespace, workdir: str,
                 run_name: str) -> tuple[list[str], dict[str, str]]:
    episodes, rest = divmod(args.steps, 200)
    if rest:
        raise SystemExit("--steps must be a multiple of 200 (Pendulum's episode length)")
    command = [sys.executable, "-m", "algos.sac", "--env-id", "Pendulum-v1",
               "--total-episodes", str(episodes), "--max-episode-steps", "200",
               "--trajectory", "fixed", "--fixed-length", "1", "--hidden-sizes", "256", "256",
               "--batch-size", "256", "--learning-rate", "3e-4", "--q-lr", "1e-3",
               "--utd-ratio", "1", "--buffer-trajectories", "0", "--noise-color", "0",
               "--entropy-backup",
               "--learning-starts", str(args.random_steps), "--threads", "1",
               "--output-dir", workdir, "--run-name", run_name, "--seed", "1",
               *args.ours_flags]
    return command, thread_env(str(ROOT))


PAPER_FLAGS = {"env_id": "cce/HuskyEven-v0", "hidden_sizes": paper.NETWORK,
               "q_lr": 3e-4, "buffer_trajectories": 10, "noise_color": 0.0,
               "entropy_backup": True, "k0": paper.HUSKY_K0["HuskyEven"],
               "alpha": float(paper.ALPHA)}  # algos/sac.py's paper flag set, batch size aside


def husky_env_rate(steps: int) -> float:
    """The Husky's own steps per CPU second under random actions (benchmarks/env_speed.py)."""
    return env_steps_per_second("cce/HuskyEven-v0", steps)  # paper imports cce_envs: registered


def husky_training(episodes: int, workdir: str, batch_size: int,
                   run_name: str) -> dict[str, float]:
    """Our SAC at the paper's settings, in-process: samples per CPU second and where the
    loop's time goes (the script's own ``charts/seconds_*`` timers, physics timed here)."""
    import contextlib
    import io

    import torch
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from cce_envs.husky import HuskyNavigationEnv

    torch.set_num_threads(1)
    physics = [0.0]
    original = HuskyNavigationEnv.step

    def timed_step(self: Any, action: Any) -> Any:
        start = time.perf_counter()
        try:
            return original(self, action)
        finally:
            physics[0] += time.perf_counter() - start

    args = algos.sac.Args(**PAPER_FLAGS, total_episodes=episodes, progress=False,
                          batch_size=batch_size, output_dir=workdir, run_name=run_name)
    HuskyNavigationEnv.step = timed_step
    try:
        start = time.process_time()
        with contextlib.redirect_stdout(io.StringIO()):
            summary = algos.sac.main(args)
        cpu = time.process_time() - start
    finally:
        HuskyNavigationEnv.step = original
    events = EventAccumulator(str(Path(workdir) / run_name))
    events.Reload()
    part = {name: events.Scalars(f"charts/seconds_{name}")[-1].value
            for name in ("acting", "env", "updates")}
    loop = summary["wall_time_s"]
    shares = {"physics (env step)": physics[0], "wrappers": part["env"] - physics[0],
              "acting": part["acting"], "gradient steps + entropy": part["updates"]}
    shares["overhead (loop, storage, logging)"] = loop - sum(shares.values())
    return {"batch_size": batch_size, "samples": summary["samples_used"],
            "sps_cpu": summary["samples_used"] / cpu,
            "sps_wall": summary["sps"], "ms_per_sample": 1e3 * loop / summary["samples_used"],
            **{f"share {k}": v / loop for k, v in shares.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cleanrl-dir", default=None,
                        help=f"folder holding CleanRL's {SCRIPT} (the cleanrl/ folder of a "
                             f"clone at commit fe8d8a03; cleanrl_utils/ in it or beside it); "
                             f"default: ${CLEANRL_DIR_VARIABLE}")
    parser.add_argument("--cleanrl-python", default=str(ROOT / ".venv-cleanrl" / "bin" / "python"),
                        help="the interpreter of CleanRL's venv (Gymnasium 0.29)")
    parser.add_argument("--steps", type=int, default=6000, help="env steps per run")
    parser.add_argument("--random-steps", type=int, default=1000,
                        help="uniformly random first steps, without gradient steps")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved pairs of runs")
    parser.add_argument("--timeout", type=float, default=1200, help="seconds per run")
    parser.add_argument("--ours-flags", nargs=argparse.REMAINDER, default=[],
                        help="extra flags for algos.sac (last on the command line)")
    parser.add_argument("--husky", action="store_true",
                        help="also measure ours at the paper's settings on cce/HuskyEven-v0")
    parser.add_argument("--husky-episodes", type=int, default=2,
                        help="training episodes of the Husky run (T = 400 each)")
    parser.add_argument("--husky-repeats", type=int, default=1,
                        help="interleaved repeats of the Husky measurements (best is shown)")
    parser.add_argument("--husky-batch-sizes", type=int, nargs="+", default=[256, 128],
                        help="minibatch sizes of the Husky runs (256: the paper flag set's, "
                             "128: the script's default)")
    parser.add_argument("--skip-cleanrl", action="store_true",
                        help="only the Husky measurement")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args()
    result: dict[str, object] = {"machine": platform.processor() or platform.machine()}
    with tempfile.TemporaryDirectory() as workdir:
        if not args.skip_cleanrl:
            result["pendulum"] = compare_with_cleanrl(args, workdir)
        if args.husky:
            env_rates, training = [], []
            for repeat in range(args.husky_repeats):  # env alone and training, interleaved
                env_rates.append(husky_env_rate(2000))
                for batch_size in args.husky_batch_sizes:
                    training.append(husky_training(args.husky_episodes, workdir, batch_size,
                                                   f"husky-{batch_size}-{repeat}"))
            rate = statistics.median(env_rates)
            result["husky"] = {"env_steps_per_cpu_s": round(rate, 1), "training": training}
            for batch_size in args.husky_batch_sizes:
                best = max((r for r in training if r["batch_size"] == batch_size),
                           key=lambda r: r["sps_cpu"])
                print(f"Husky (cce/HuskyEven-v0), the paper's network, batch {batch_size}, one "
                      f"thread: ours {best['sps_cpu']:.1f} samples per CPU second "
                      f"({best['sps_wall']:.1f} wall), the env alone {rate:.0f} steps per CPU "
                      f"second (ratio {best['sps_cpu'] / rate:.3f}); "
                      f"{best['ms_per_sample']:.1f} ms per sample:")
                for key, value in best.items():
                    if key.startswith("share "):
                        print(f"  {key[6:]:<36s} {value:6.1%}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")


def compare_with_cleanrl(args: argparse.Namespace, workdir: str) -> dict[str, object]:
    cleanrl_dir(args.cleanrl_dir, SCRIPT)  # refuse a missing checkout before any run
    if not Path(args.cleanrl_python).exists():
        raise SystemExit(f"no CleanRL interpreter at {args.cleanrl_python}: create a venv with "
                         "Gymnasium 0.29 for it (see this script's docstring), or pass "
                         "--cleanrl-python")
    wall: dict[str, list[float]] = {"cleanrl": [], "ours": []}
    cpu: dict[str, list[float]] = {"cleanrl": [], "ours": []}
    loop_sps: list[float] = []
    for repeat in range(args.repeats):
        order = ("cleanrl", "ours") if repeat % 2 == 0 else ("ours", "cleanrl")
        for name in order:
            build = cleanrl_command if name == "cleanrl" else ours_command
            command, env = build(args, workdir, f"ours-{repeat}")
            seconds, cpu_seconds = timed(command, env, workdir, args.timeout)
            wall[name].append(args.steps / seconds)
            cpu[name].append(args.steps / cpu_seconds)
            if name == "ours":
                summary = json.loads((Path(workdir) / f"ours-{repeat}" / "summary.json")
                                     .read_text())
                loop_sps.append(summary["sps"])
            print(f"repeat {repeat}: {name:8s} {args.steps / seconds:7.1f} steps/s wall, "
                  f"{args.steps / cpu_seconds:7.1f} per CPU second ({seconds:.1f} s, "
                  f"{cpu_seconds:.1f} CPU s, whole process)", flush=True)
    ratios = {kind: [o / c for o, c in zip(runs["ours"], runs["cleanrl"], strict=True)]
              for kind, runs in (("wall", wall), ("cpu", cpu))}
    for kind, runs in (("wall-clock", wall), ("CPU", cpu)):
        r = ratios["wall" if kind == "wall-clock" else "cpu"]
        print(f"SAC, Pendulum-v1, CleanRL's settings, one thread, whole process, {kind}: ours "
              f"{statistics.median(runs['ours']):.1f} steps/s, CleanRL "
              f"{statistics.median(runs['cleanrl']):.1f}; ours / CleanRL = "
              f"{statistics.median(r):.2f}x (median of {len(r)} interleaved pairs: "
              f"{', '.join(f'{x:.2f}' for x in r)})")
    return {"steps": args.steps, "wall_sps": wall, "cpu_sps": cpu, "ours_loop_sps": loop_sps,
            "ratio_wall": statistics.median(ratios["wall"]),
            "ratio_cpu": statistics.median(ratios["cpu"])}


if __name__ == "__main__":
    main()
