"""PPO training speed: ours (``algos/ppo.py``) against CleanRL's ``ppo_continuous_action.py``.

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
shared with other jobs). CleanRL runs unmodified from ``--cleanrl-dir`` (default
``../shared/peers/cleanrl`` relative to the repository root; or your own clone at commit
fe8d8a03) under ``--cleanrl-python`` (default ``.venv-cleanrl/bin/python``, Gymnasium 0.29:
see the peers README).

Usage: ``python benchmarks/ppo_speed.py [--repeats 3] [--steps 16384]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

from cce_experiments import ROOT
from cce_experiments.speed import thread_env, timed
from cce_experiments.suite import PPO_CLEANRL_SETTINGS  # the docstring's flag set

ROLLOUT = 2048


def commands(args: argparse.Namespace, workdir: str) -> dict[str, tuple[list[str], dict]]:
    cleanrl_dir = Path(args.cleanrl_dir).resolve()
    cleanrl = [args.cleanrl_python, str(cleanrl_dir / "ppo_continuous_action.py"),
               "--env-id", "Pendulum-v1", "--no-cuda", "--total-timesteps", str(args.steps),
               "--seed", "1"]
    ours = [sys.executable, str(ROOT / "algos" / "ppo.py"), "--env-id", "Pendulum-v1",
            "--max-episode-steps", str(ROLLOUT), "--total-episodes",
            str(args.steps // ROLLOUT), *PPO_CLEANRL_SETTINGS, "--threads", "1",
            "--no-progress", "--output-dir", workdir, "--run-name", "ours", "--seed", "1"]
    return {"cleanrl": (cleanrl, thread_env(str(cleanrl_dir))),
            "ours": (ours, thread_env(str(ROOT)))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=(
        "--cleanrl-dir defaults to ../shared/peers/cleanrl relative to the repository root."))
    parser.add_argument("--cleanrl-dir", default=str(ROOT / ".." / "shared" / "peers" / "cleanrl"),
                        help="folder holding CleanRL's ppo_continuous_action.py")
    parser.add_argument("--cleanrl-python", default=str(ROOT / ".venv-cleanrl" / "bin" / "python"),
                        help="the interpreter of CleanRL's venv (Gymnasium 0.29)")
    parser.add_argument("--steps", type=int, default=16384,
                        help=f"env steps per run, a multiple of {ROLLOUT}")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved pairs of runs")
    parser.add_argument("--timeout", type=float, default=1200, help="seconds per run")
    args = parser.parse_args()
    if args.steps % ROLLOUT or args.steps < ROLLOUT:
        parser.error(f"--steps must be a positive multiple of {ROLLOUT}, got {args.steps}")
    if not Path(args.cleanrl_python).exists():
        parser.error(f"no CleanRL interpreter at {args.cleanrl_python}: create its venv as "
                     "../shared/peers/README.md says, or pass --cleanrl-python")
    rates: dict[str, dict[str, list[float]]] = {"ours": {"wall": [], "cpu": []},
                                                "cleanrl": {"wall": [], "cpu": []}}
    with tempfile.TemporaryDirectory() as workdir:
        for repeat in range(args.repeats):
            for name in (("cleanrl", "ours") if repeat % 2 == 0 else ("ours", "cleanrl")):
                command, env = commands(args, workdir)[name]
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
