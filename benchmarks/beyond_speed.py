"""Training speed of every learner of the round beyond the paper on its envs: the dry-run's rates.

For each (learner, env) of the ``beyond-the-paper`` profile (``cce_experiments.plan.BEYOND_CELLS``)
this runs the planned command of its fixed-K method once, on seed 100 (no seed of the round),
with the budget cut to about ``--seconds`` of training, in a temporary folder, in-process, on
one torch thread, and prints the summary's samples per second (the training loop's wall
clock, as the grid's other rates). Evaluation: steps per second of ``examples/sb3_train.py``'s
deterministic evaluation, per env it runs on.

A planned command this checkout cannot run yet (a flag of a branch not merged: ``--num-envs``,
``--total-timesteps``, ``--flatten-obs``, ``--no-boundary-at-episode-end``) is timed on a
stated proxy instead: the same script and settings at the same fixed K in the paper's
Algorithm 1 mode, budgeted in episodes, on the env flattened by a registration of this
benchmark (``proxy/...``), whose per-sample work is the same (PPO's epochs x samples /
minibatch, SAC's gradient steps per sample). Our discrete PPO has no proxy: SB3's rate on
DoorKey stands in for it. The line says which. ``cce_experiments.grid.BEYOND_SAMPLES_PER_SECOND``
holds the figures this printed, with the date and the machine.

Usage: ``python benchmarks/beyond_speed.py [--seconds 20] [--only sb3-ppo]``
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import io
import json
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import torch
import tyro

from cce_experiments import ROOT
from cce_experiments.grid import resolve
from cce_experiments.plan import (
    BEYOND_CELLS,
    BEYOND_ENVS,
    BEYOND_LEARNERS,
    CLEANRL_PPO_FLAGS,
    beyond_runs,
)

SEED = 100  # no seed of the round
# What a planned run's budget is cut to first, per learner: about a second of training at
# the rates expected, scaled to --seconds after this first timing.
PROBE_SAMPLES = {"sb3-ppo": 1_024, "sb3-sac": 200, "ppo": 2_048, "ppo-8-envs": 2_048,
                 "ppo-cleanrl-settings": 2_048, "sac": 200, "actor-critic": 0}


def register_proxies() -> None:
    """Flattened ids for the proxies of runs that need ``--flatten-obs``."""
    import gymnasium_robotics
    import shimmy

    gym.register_envs(gymnasium_robotics)
    gym.register_envs(shimmy)

    def point_maze() -> gym.Env:
        return gym.wrappers.FlattenObservation(gym.make("PointMaze_UMaze-v3",
                                                        continuing_task=False))

    def cartpole() -> gym.Env:
        return gym.wrappers.FlattenObservation(gym.make("dm_control/cartpole-swingup_sparse-v0"))

    for name, entry, steps in (("proxy/PointMazeUMazeFlat-v0", point_maze, 300),
                               ("proxy/CartpoleSwingupSparseFlat-v0", cartpole, 1000)):
        if name not in gym.registry:
            gym.register(name, entry_point=entry, max_episode_steps=steps)


# (learner, env) -> the proxy's script and flags, when the planned command cannot run here.
PROXY_ENV = {"MountainCarContinuous": "MountainCarContinuous-v0",
             "PointMazeUMaze": "proxy/PointMazeUMazeFlat-v0",
             "CartpoleSwingupSparse": "proxy/CartpoleSwingupSparseFlat-v0"}
PROXY_FLAGS = {"ppo": [], "sac": [], "ppo-cleanrl-settings": list(CLEANRL_PPO_FLAGS)}


def silently(function: Callable[[], dict]) -> dict:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return function()


def run_planned(command: list[str], samples: int, folder: Path) -> dict:
    """``command`` (resolved) with its budget cut to ``samples`` (the episode budget: to
    ``samples`` // T episodes), in-process; returns its summary (and evaluation)."""
    command = list(command)
    if "--eval-episodes" in command:  # an evaluation rate needs a few episodes only
        command[command.index("--eval-episodes") + 1] = "5"
    for flag in ("--total-timesteps", "--total-episodes"):
        if flag in command and samples:
            index = command.index(flag) + 1
            env = next(e for e in BEYOND_ENVS.values() if e.env_id in command)
            command[index] = str(samples if flag == "--total-timesteps"
                                 else max(1, samples // env.horizon))
    if command[1] == "-m":
        module = importlib.import_module(command[2])
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            args = tyro.cli(module.Args, args=command[3:])
        return {"summary": silently(lambda: module.main(args))}
    spec = importlib.util.spec_from_file_location("sb3_train", command[1])
    script = sys.modules.setdefault("sb3_train", importlib.util.module_from_spec(spec))
    spec.loader.exec_module(script)
    summary = silently(lambda: script.main(command[2:]))
    run_dir = Path(command[command.index("--output-dir") + 1]) / command[
        command.index("--run-name") + 1]
    evaluation = json.loads((run_dir / "eval.json").read_text())
    return {"summary": summary, "evaluation": evaluation}


def run_proxy(learner: str, env_short: str, k: int, samples: int, folder: Path) -> dict:
    module = importlib.import_module(BEYOND_LEARNERS[learner].command[-1])
    env = BEYOND_ENVS[env_short]
    argv = ["--env-id", PROXY_ENV[env_short], "--seed", str(SEED), "--total-episodes",
            str(max(1, samples // env.horizon)), "--trajectory", "fixed", "--fixed-length",
            str(k), "--output-dir", str(folder), "--run-name", f"proxy-{learner}-{env_short}",
            "--no-progress", *PROXY_FLAGS[learner]]
    args = tyro.cli(module.Args, args=argv)
    return {"summary": silently(lambda: module.main(args)), "proxy": " ".join(argv)}


def measure(learner: str, env_short: str, seconds: float, folder: Path) -> dict:
    """Time the learner's fixed-K run on the env: a first short run, then one of about
    ``seconds``; the planned command where it runs, else the proxy."""
    block = next(cell for cell in BEYOND_CELLS if (cell.learner, cell.env) == (learner,
                                                                                env_short))
    method = next(m for m in block.methods if m.startswith("fixed-") and "maxent" not in m)
    k = int(method.removeprefix("fixed-"))
    (run,) = beyond_runs([type(block)(learner, env_short, (method,), (SEED,))], folder)

    def once(samples: int, attempt: int) -> dict:
        target = folder / f"{attempt}"
        command = resolve(run.commands[0], python=sys.executable, root=ROOT,
                          folder=target / run.name)
        try:
            return run_planned(command, samples, target)
        except SystemExit:  # tyro or argparse: a flag this checkout does not have yet
            if learner == "ppo-8-envs":
                return {"unavailable": True}
            return run_proxy(learner, env_short, k, samples, target)

    first = once(PROBE_SAMPLES[learner], 0)
    if first.get("unavailable"):
        return first
    rate = first["summary"]["sps"]
    samples = 0 if learner == "actor-critic" else max(PROBE_SAMPLES[learner],
                                                       int(rate * seconds))
    result = once(samples, 1) if samples or learner != "actor-critic" else first
    return result | {"method": method}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0,
                        help="about how long each timed run trains")
    parser.add_argument("--only", nargs="+", default=None, choices=sorted(BEYOND_LEARNERS),
                        help="only these learners")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    register_proxies()
    print(f"{platform.processor() or platform.machine()}, python {sys.version.split()[0]}, "
          f"torch {torch.__version__}, {time.strftime('%Y-%m-%d %H:%M')}")
    pairs = sorted({(cell.learner, cell.env) for cell in BEYOND_CELLS
                    if args.only is None or cell.learner in args.only})
    with tempfile.TemporaryDirectory(prefix="beyond-speed-") as scratch:
        for learner, env_short in pairs:
            result = measure(learner, env_short, args.seconds, Path(scratch))
            if result.get("unavailable"):
                print(f"{learner:22s} {env_short:22s} not measurable here yet (discrete "
                      "actions and --num-envs: the features branch); SB3's DoorKey rate "
                      "stands in")
                continue
            summary = result["summary"]
            line = (f"{learner:22s} {env_short:22s} {summary['sps']:8.0f} samples/s "
                    f"({summary['samples_used']} samples, {result['method']})")
            if "evaluation" in result:
                evaluation = result["evaluation"]
                steps = sum(trial["length"] for trial in evaluation["episodes"])
                line += f"; evaluation {steps / evaluation['wall_time_s']:.0f} steps/s"
            if "proxy" in result:
                line += f"; proxy: {BEYOND_LEARNERS[learner].command[-1]} {result['proxy']}"
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
