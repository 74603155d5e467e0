"""PPO training speed: ours (``algos.ppo``) against CleanRL's ``ppo_continuous_action.py``
and Stable-Baselines3's ``PPO``, with N envs each.

All three at CleanRL's settings, side by side and interleaved in one invocation (absolute
speeds on this machine vary by 1.5x from run to run; only a ratio measured in one run means
anything): Pendulum-v1 (T = 200), 64-64 tanh actor and critic, rollouts of 2048 / N steps per
env (2048 transitions per update, CleanRL's batch), 10 epochs of minibatches of 64, lr 3e-4
annealed, observation and reward normalisation, one torch thread (``OMP_NUM_THREADS=1``,
``MKL_NUM_THREADS=1``), N sub-envs in one process (Gymnasium's ``SyncVectorEnv``; SB3's
``DummyVecEnv``), 16384 steps. Ours runs with the flags that ``algos/ppo.py``'s docstring
lists as CleanRL's settings (rollouts that span episode ends, as CleanRL's and SB3's do) and
``--fixed-length 2048 / N --num-envs N``; CleanRL with ``--num-envs N --num-steps 2048 / N``;
SB3 with ``n_envs=N, n_steps=2048 / N, batch_size=64, n_epochs=10`` and ``VecNormalize``.

The figure is the whole process, start-up and imports included: steps over wall-clock
seconds, and over the child's CPU seconds (user + sys; the steadier figure on a machine
shared with other jobs). Ours runs as ``python -m algos.ppo``. CleanRL runs unmodified from
the folder ``--cleanrl-dir`` names (default: the environment variable ``CLEANRL_DIR``; the
``cleanrl/`` folder of a clone of CleanRL at commit fe8d8a03) under ``--cleanrl-python``
(default ``.venv-cleanrl/bin/python``: CleanRL's scripts need Gymnasium 0.29, ``pip install
gymnasium==0.29.1 "numpy<2" torch==2.13.0 tyro tensorboard`` in a venv of their own). SB3
runs in this venv (the ``sb3`` extra).

``--husky``: our PPO alone on ``cce/HuskyEven-v0`` (fixed K = 300 per sub-env, spanning),
samples/s at N = 1 and at N = 2 with ``--async-envs`` (one worker process per sub-env).

Usage: ``python benchmarks/ppo_speed.py --cleanrl-dir ~/cleanrl/cleanrl --num-envs 8
[--repeats 3] [--steps 16384]``; ``python benchmarks/ppo_speed.py --husky``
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

ROLLOUT = 2048  # transitions per update: CleanRL's batch
SCRIPT = "ppo_continuous_action.py"
DEFAULT_STEPS = 16384
HUSKY_STEPS = 4800


# SB3's PPO at CleanRL's settings, N DummyVecEnv envs under VecNormalize (argv: steps, N).
SB3_LAUNCHER = """
import sys, torch
import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize
steps, n = int(sys.argv[1]), int(sys.argv[2])
torch.set_num_threads(1)
env = VecNormalize(make_vec_env("Pendulum-v1", n_envs=n, seed=1))
model = PPO("MlpPolicy", env, n_steps=2048 // n, batch_size=64, n_epochs=10,
            learning_rate=lambda remaining: 3e-4 * remaining, seed=1, device="cpu")
model.learn(steps)
"""


def commands(args: argparse.Namespace, workdir: str, run_name: str
             ) -> dict[str, tuple[list[str], dict]]:
    n = args.num_envs
    per_env = str(ROLLOUT // n)
    # --fixed-length after the flag set's 2048: the last value given counts.
    ours = [sys.executable, "-m", "algos.ppo", "--env-id", "Pendulum-v1",
            "--total-timesteps", str(args.steps), *PPO_CLEANRL_SETTINGS,
            "--fixed-length", per_env, "--num-envs", str(n), "--threads", "1",
            "--no-progress", "--output-dir", workdir, "--run-name", run_name, "--overwrite",
            "--seed", "1"]
    runs = {"ours": (ours, thread_env(str(ROOT))),
            "sb3": ([sys.executable, "-c", SB3_LAUNCHER, str(args.steps), str(n)],
                    thread_env(str(ROOT)))}
    if args.cleanrl:
        folder = cleanrl_dir(args.cleanrl_dir, SCRIPT)
        runs["cleanrl"] = ([args.cleanrl_python, str(folder / SCRIPT), "--env-id",
                            "Pendulum-v1", "--no-cuda", "--total-timesteps", str(args.steps),
                            "--num-envs", str(n), "--num-steps", per_env, "--seed", "1"],
                           thread_env(os.pathsep.join([str(folder), str(folder.parent)])))
    return runs


def paired_ratio(rates: dict[str, dict[str, list[float]]], peer: str, kind: str) -> float:
    """The median over rounds of ours / ``peer``: each round's pair ran back to back."""
    return statistics.median(ours / theirs for ours, theirs in
                             zip(rates["ours"][kind], rates[peer][kind], strict=True))


def husky(args: argparse.Namespace) -> None:
    """Our PPO on the Husky: samples/s at N = 1 and N = 2 Async, interleaved."""
    steps = args.steps or HUSKY_STEPS
    settings = {"N = 1": ["--num-envs", "1"], "N = 2 Async": ["--num-envs", "2", "--async-envs"]}
    rates: dict[str, list[float]] = {name: [] for name in settings}
    with tempfile.TemporaryDirectory() as workdir:
        for repeat in range(args.repeats):
            for name in (list(settings) if repeat % 2 == 0 else list(settings)[::-1]):
                command = [sys.executable, "-m", "algos.ppo", "--env-id", "cce/HuskyEven-v0",
                           "--total-timesteps", str(steps), "--trajectory", "fixed",
                           "--fixed-length", "300", "--no-boundary-at-episode-end",
                           *settings[name], "--threads", "1", "--no-progress",
                           "--output-dir", workdir, "--run-name", "husky", "--overwrite",
                           "--seed", "1"]
                seconds, _ = timed(command, thread_env(str(ROOT)), workdir, args.timeout)
                rates[name].append(steps / seconds)
                print(f"repeat {repeat}: {name:12s} {steps / seconds:7.1f} samples/s wall "
                      "(whole process)", flush=True)
    print(f"PPO, cce/HuskyEven-v0, fixed K = 300 spanning, one thread, {steps} steps, whole "
          "process, wall: " + ", ".join(f"{name} {statistics.median(values):.0f} samples/s"
                                        for name, values in rates.items())
          + f"; N = 2 Async / N = 1 = "
          f"{statistics.median(rates['N = 2 Async']) / statistics.median(rates['N = 1']):.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cleanrl-dir", default=None,
                        help=f"folder holding CleanRL's {SCRIPT} (the cleanrl/ folder of a "
                             f"clone at commit fe8d8a03); default: ${CLEANRL_DIR_VARIABLE}")
    parser.add_argument("--cleanrl-python", default=str(ROOT / ".venv-cleanrl" / "bin" / "python"),
                        help="the interpreter of CleanRL's venv (Gymnasium 0.29)")
    parser.add_argument("--steps", type=int, default=None,
                        help=f"env steps per run, a multiple of {ROLLOUT} (default "
                             f"{DEFAULT_STEPS}; --husky: any number, default {HUSKY_STEPS})")
    parser.add_argument("--num-envs", type=int, default=8,
                        help=f"N, envs per learner, a divisor of {ROLLOUT} (default 8)")
    parser.add_argument("--cleanrl", action=argparse.BooleanOptionalAction, default=True,
                        help="run CleanRL's script too (default: on)")
    parser.add_argument("--husky", action="store_true",
                        help="our PPO on the Husky at N = 1 and N = 2 Async instead")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved rounds of runs")
    parser.add_argument("--timeout", type=float, default=1200, help="seconds per run")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    if args.steps is not None and args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    if args.husky:
        husky(args)
        return
    args.steps = args.steps or DEFAULT_STEPS
    if args.num_envs < 1 or ROLLOUT % args.num_envs:
        parser.error(f"--num-envs must divide {ROLLOUT}, got {args.num_envs}")
    if args.steps % ROLLOUT or args.steps < ROLLOUT:
        parser.error(f"--steps must be a positive multiple of {ROLLOUT}, got {args.steps}")
    if args.cleanrl:
        cleanrl_dir(args.cleanrl_dir, SCRIPT)  # refuse a missing checkout before any run
        if not Path(args.cleanrl_python).exists():
            parser.error(f"no CleanRL interpreter at {args.cleanrl_python}: create a venv with "
                         "Gymnasium 0.29 for it (see this script's docstring), pass "
                         "--cleanrl-python, or --no-cleanrl")
    names = list(commands(args, "", "").keys())
    rates = {name: {"wall": [], "cpu": []} for name in names}
    with tempfile.TemporaryDirectory() as workdir:
        for repeat in range(args.repeats):
            order = names[repeat % len(names):] + names[:repeat % len(names)]
            for name in order:
                command, env = commands(args, workdir, f"ours-{repeat}")[name]
                seconds, cpu_seconds = timed(command, env, workdir, args.timeout)
                rates[name]["wall"].append(args.steps / seconds)
                rates[name]["cpu"].append(args.steps / cpu_seconds)
                print(f"repeat {repeat}: {name:8s} {args.steps / seconds:7.1f} steps/s wall, "
                      f"{args.steps / cpu_seconds:7.1f} per CPU second (whole process)",
                      flush=True)
    for kind in ("wall", "cpu"):
        medians = {name: statistics.median(rates[name][kind]) for name in names}
        ratios = ", ".join(f"ours / {name} = {paired_ratio(rates, name, kind):.2f}x"
                           for name in names if name != "ours")
        print(f"PPO, Pendulum-v1, CleanRL's settings, N = {args.num_envs}, one thread, whole "
              f"process, {kind}: " + ", ".join(f"{name} {value:.0f} steps/s"
                                              for name, value in medians.items())
              + f"; {ratios} (median of the per-round ratios)")


if __name__ == "__main__":
    main()
