"""Learning evidence for cce_sb3: Stable-Baselines3 PPO and SAC, CCE and fixed K, on the suite.

    python examples/sb3_learning_suite.py --dry-run          # the runs, finished or not
    python examples/sb3_learning_suite.py --max-minutes 45   # run what is missing, in order
    python examples/sb3_learning_suite.py --report           # docs/sb3_learning_suite.{md,json}

The envs, budgets and CCE settings are those of the learning suite of our own scripts
(``docs/learning_suite.md``): per env with time limit T, E = 6e4 / T training episodes (a run
stops after E episodes; episodes end early at the goal, so it uses at most E * T samples),
CCE with k0 = T / 10 and alpha = 2 T, the fixed-K baseline K = T (one update per episode),
and the entropy floor of our scripts, the entropy of a Gaussian at log-std -5
(``N * (-5 + log(2 pi e) / 2)``). The learners are ``cce_sb3.CCEPPO`` and ``cce_sb3.CCESAC``
on ``ConfidenceControlledExploration`` (method ``cce``) or ``FixedTrajectoryLength(env, T)``
(method ``fixed``): one code path for both, as in our scripts. Settings are SB3 2.9's
defaults except, for PPO, ``normalize_advantage=False`` (CCEPPO's default, see its
docstring) and, for SAC, a 128-128 network and batch 128 (our SAC's, half the cost of SB3's
256-256 at batch 256). One thread per run, runs one after another.

Each finished run writes ``results/sb3_suite/<algo>__<env>__<method>__s<seed>.json`` (per
episode: success, length, K_c in force, entropy) at once; a rerun skips finished runs, so the
script resumes where it stopped; ``--max-minutes`` starts no run after that much wall time.
Runs go env by env (``--envs`` order), seed by seed, both methods of a seed together, so
that a cut leaves whole (env, algo) cells first. Their success rates are in the learning
suite's table (``python examples/learning_suite.py --report``: rows ``sb3-ppo``,
``sb3-sac``, computed as for our own scripts' rows); ``--report`` here writes the SB3
diagnostics beside it: per seed, the success over the last 50 episodes, K_c in force over
them, the updates made and the wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from stable_baselines3.common.callbacks import BaseCallback

import cce_envs  # noqa: F401  (registers the suite's ids)
from cce_experiments.formats import atomic_write
from cce_experiments.suite import (
    BUDGET,
    DOCS,
    LAST_N,
    SB3_ALGOS,
    SB3_METHODS,
    SB3_RESULTS,
    SEEDS,
    SUITE,
    SuiteEnv,
    percent,
    sb3_rows,
    sb3_run_path,
)
from cce_sb3 import CCEPPO, CCESAC
from cce_wrappers import (
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    diagonal_gaussian_entropy,
)

ALGOS = tuple(algo.removeprefix("sb3-") for algo in SB3_ALGOS)
FLOOR_LOG_STD = -5.0  # our scripts' log-std floor; its Gaussian entropy is the entropy floor
# The suite's envs by short name, cheapest (shortest T) first: the order runs go in.
SUITE_BY_NAME = {env.short: env for env in sorted(SUITE.values(),
                                                  key=lambda env: env.max_episode_steps)}


def run_path(algo: str, env: SuiteEnv, method: str, seed: int) -> Path:
    return sb3_run_path(SB3_RESULTS, f"sb3-{algo}", env, method, seed)


class EpisodeLog(BaseCallback):
    """Records every episode's outcome and stops training after ``episodes`` of them."""

    def __init__(self, episodes: int) -> None:
        super().__init__()
        self.episodes = episodes
        self.log: dict[str, list] = {"success": [], "length": [], "trajectory_length": [],
                                     "policy_entropy": [], "samples_used": []}
        self._length = 0

    def _on_step(self) -> bool:
        self._length += 1
        if not self.locals["dones"][0]:
            return True
        info = self.locals["infos"][0]
        self.log["success"].append(bool(info.get("is_success", False)))
        self.log["length"].append(self._length)
        self.log["trajectory_length"].append(int(info["trajectory_length"]))
        self.log["policy_entropy"].append(info.get("policy_entropy"))
        self.log["samples_used"].append(int(self.num_timesteps))
        self._length = 0
        return len(self.log["success"]) < self.episodes


def make_model(algo: str, env: SuiteEnv, method: str, seed: int):
    base = gym.make(env.env_id)
    assert base.spec.max_episode_steps == env.max_episode_steps
    dims = base.action_space.shape[0]
    floor = float(diagonal_gaussian_entropy(np.full(dims, FLOOR_LOG_STD)))
    if method == "cce":
        wrapped = ConfidenceControlledExploration(base, k0=env.k0, alpha=env.alpha,
                                                  entropy_floor=floor)
    else:
        wrapped = FixedTrajectoryLength(base, env.fixed_length)
    if algo == "ppo":
        return CCEPPO("MlpPolicy", wrapped, seed=seed, device="cpu")
    return CCESAC("MlpPolicy", wrapped, seed=seed, device="cpu", batch_size=128,
                  policy_kwargs={"net_arch": [128, 128]})


def train_one(algo: str, env: SuiteEnv, method: str, seed: int) -> dict[str, Any]:
    torch.set_num_threads(1)
    started = time.time()
    model = make_model(algo, env, method, seed)
    log = EpisodeLog(env.episodes())
    model.learn(total_timesteps=BUDGET, callback=log)
    per_episode = log.log
    successes = np.asarray(per_episode["success"], dtype=float)
    result = {
        "algo": algo, "env_id": env.env_id, "method": method, "seed": seed,
        "T": env.max_episode_steps, "episodes_planned": env.episodes(),
        "episodes": len(successes), "k0": env.k0, "alpha": env.alpha,
        "fixed_length": env.fixed_length,
        "samples_used": int(model.num_timesteps), "updates": model.cce_updates,
        "success_last": float(successes[-LAST_N:].mean()),
        "success_all": float(successes.mean()),
        "wall_time_s": time.time() - started,
        "versions": {"stable_baselines3": stable_baselines3.__version__,
                     "torch": torch.__version__},
        "per_episode": per_episode,
    }
    model.env.close()
    return result


def planned(envs: list[str], algos: list[str], seeds: list[int]) -> list[tuple]:
    return [(algo, SUITE_BY_NAME[name], method, seed) for name in envs for algo in algos
            for seed in seeds for method in SB3_METHODS]


def run_all(runs: list[tuple], max_minutes: float) -> None:
    SB3_RESULTS.mkdir(parents=True, exist_ok=True)
    started = time.time()
    todo = [run for run in runs if not run_path(*run).exists()]
    print(f"{len(runs)} runs, {len(runs) - len(todo)} finished, {len(todo)} to run", flush=True)
    for index, run in enumerate(todo):
        minutes = (time.time() - started) / 60
        if minutes >= max_minutes:
            print(f"stopping after {minutes:.1f} min (--max-minutes {max_minutes}): "
                  f"{len(todo) - index} runs not started", flush=True)
            return
        result = train_one(*run)
        path = run_path(*run)
        atomic_write(path, json.dumps(result) + "\n")  # a stopped run leaves no partial file
        print(f"[{index + 1}/{len(todo)}] {path.stem}: success {result['success_last']:.2f} "
              f"last {LAST_N}, {result['samples_used']} samples, final K "
              f"{result['per_episode']['trajectory_length'][-1]}, "
              f"{result['wall_time_s']:.0f} s", flush=True)
    print(f"done in {(time.time() - started) / 60:.1f} min", flush=True)


# -- the diagnostics page ---------------------------------------------------------------------
def markdown() -> str:
    """Per seed: success over the last LAST_N episodes, K_c over them, updates, wall time."""
    lines = [
        "# Learning suite with Stable-Baselines3 (cce_sb3): per-seed diagnostics",
        "",
        "Generated by `python examples/sb3_learning_suite.py --report` from the runs under "
        "`results/sb3_suite`; how they are run: that script's docstring. The success rates "
        "with their CIs, beside our own scripts', are in `docs/learning_suite.md` (rows "
        "`sb3-ppo`, `sb3-sac`).",
        "",
        f"| env | algo | method | seeds | success % last {LAST_N} (IQM [95 % CI]) | per seed "
        f"| K_c last {LAST_N} | updates per run | wall time per run (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    rows, missing = sb3_rows(SB3_RESULTS, [env.env_id for env in SUITE_BY_NAME.values()])
    for row in rows:
        env = SUITE[row["env_id"]]
        records = [json.loads(sb3_run_path(SB3_RESULTS, row["algo"], env, row["method"],
                                           seed).read_text()) for seed in row["seeds"]]
        if not records:
            continue
        per_seed = ", ".join(f"{100 * v:.0f}" for v in row["per_seed_success_last"])
        k_last = np.mean([np.mean(r["per_episode"]["trajectory_length"][-LAST_N:])
                          for r in records])
        updates = np.mean([r["updates"] for r in records])
        wall = np.mean([r["wall_time_s"] for r in records])
        lines.append(f"| {env.short} | {row['algo']} | {row['method']} | {len(records)} | "
                     f"{percent(row['success_last'])} | {per_seed} | {k_last:.0f} | "
                     f"{updates:.0f} | {wall:.0f} |")
    lines += ["", "Wall times: one thread per run, at nice 10 beside other jobs on the shared "
              "2-core machine, so they are upper bounds."]
    if missing:
        lines += ["", f"Missing runs ({len(missing)}): " + ", ".join(missing) + "."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=list(SUITE_BY_NAME),
                        choices=list(SUITE_BY_NAME))
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS), choices=SEEDS)
    parser.add_argument("--max-minutes", type=float, default=math.inf,
                        help="start no run after this many minutes (default: no limit)")
    parser.add_argument("--dry-run", action="store_true", help="list the runs, run nothing")
    parser.add_argument("--report", action="store_true",
                        help="write docs/sb3_learning_suite.md, run nothing")
    args = parser.parse_args(argv)
    if not args.max_minutes > 0:
        parser.error(f"--max-minutes must be > 0, got {args.max_minutes}")
    if args.report:
        page = markdown()
        atomic_write(DOCS / "sb3_learning_suite.md", page)
        print(page)
        return 0
    runs = planned(args.envs, args.algos, args.seeds)
    if args.dry_run:
        for run in runs:
            state = "finished" if run_path(*run).exists() else "to run  "
            print(f"{state}  {run_path(*run).stem}")
        return 0
    run_all(runs, args.max_minutes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
