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
that a cut leaves whole (env, algo) cells first. The report gives, per (env, algo, method),
the success rate over the last 50 training episodes and over all of them, IQM over seeds
with a 95 % percentile-bootstrap CI (seeds resampled, as ``examples/report.py``), the mean
samples used, the missing seeds, and K_c over the last 50 episodes.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from stable_baselines3.common.callbacks import BaseCallback

import cce_envs  # noqa: F401  (registers the suite's ids)
from cce_sb3 import CCEPPO, CCESAC
from cce_wrappers import (
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    diagonal_gaussian_entropy,
)

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "sb3_suite"
DOCS = ROOT / "docs"
BUDGET = 60_000  # steps per run, E * T
LAST_N = 50
ALGOS = ("ppo", "sac")
METHODS = ("cce", "fixed")
SEEDS = (0, 1, 2, 3, 4)
FLOOR_LOG_STD = -5.0  # our scripts' log-std floor; its Gaussian entropy is the entropy floor
BOOTSTRAP_REPS = 2000


@dataclass(frozen=True)
class SuiteEnv:
    env_id: str
    T: int

    @property
    def short(self) -> str:
        return self.env_id.split("/")[-1].removesuffix("-v0")

    @property
    def k0(self) -> int:
        return self.T // 10

    @property
    def alpha(self) -> int:
        return 2 * self.T

    @property
    def episodes(self) -> int:
        return BUDGET // self.T


# The suite of docs/learning_suite.md, cheapest first.
SUITE = {env.short: env for env in (
    SuiteEnv("cce/LineGoal-v0", 100),
    SuiteEnv("cce/PointGoal-v0", 200),
    SuiteEnv("cce/PointGoalAxis-v0", 200),
    SuiteEnv("cce/PointMazeUMaze-v0", 300),
)}


def run_path(algo: str, env: SuiteEnv, method: str, seed: int) -> Path:
    return RESULTS / f"{algo}__{env.short}__{method}__s{seed}.json"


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
    assert base.spec.max_episode_steps == env.T
    dims = base.action_space.shape[0]
    floor = float(diagonal_gaussian_entropy(np.full(dims, FLOOR_LOG_STD)))
    if method == "cce":
        wrapped = ConfidenceControlledExploration(base, k0=env.k0, alpha=env.alpha,
                                                  entropy_floor=floor)
    else:
        wrapped = FixedTrajectoryLength(base, env.T)
    if algo == "ppo":
        return CCEPPO("MlpPolicy", wrapped, seed=seed, device="cpu")
    return CCESAC("MlpPolicy", wrapped, seed=seed, device="cpu", batch_size=128,
                  policy_kwargs={"net_arch": [128, 128]})


def train_one(algo: str, env: SuiteEnv, method: str, seed: int) -> dict[str, Any]:
    torch.set_num_threads(1)
    started = time.time()
    model = make_model(algo, env, method, seed)
    log = EpisodeLog(env.episodes)
    model.learn(total_timesteps=env.episodes * env.T, callback=log)
    per_episode = log.log
    successes = np.asarray(per_episode["success"], dtype=float)
    result = {
        "algo": algo, "env_id": env.env_id, "method": method, "seed": seed,
        "T": env.T, "episodes_planned": env.episodes, "episodes": len(successes),
        "k0": env.k0, "alpha": env.alpha, "fixed_length": env.T,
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
    return [(algo, SUITE[name], method, seed) for name in envs for algo in algos
            for seed in seeds for method in METHODS]


def run_all(runs: list[tuple], max_minutes: float) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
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
        path.write_text(json.dumps(result) + "\n")
        print(f"[{index + 1}/{len(todo)}] {path.stem}: success {result['success_last']:.2f} "
              f"last {LAST_N}, {result['samples_used']} samples, final K "
              f"{result['per_episode']['trajectory_length'][-1]}, "
              f"{result['wall_time_s']:.0f} s", flush=True)
    print(f"done in {(time.time() - started) / 60:.1f} min", flush=True)


# -- the report -------------------------------------------------------------------------------
def iqm(values: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle half (scipy's trim_mean(values, 0.25))."""
    ordered = np.sort(values, axis=-1)
    cut = int(0.25 * ordered.shape[-1])
    return ordered[..., cut: ordered.shape[-1] - cut].mean(axis=-1)


def estimate(values: list[float], seed: int = 0) -> dict[str, float | int | None]:
    """IQM over seeds and its 95 % percentile-bootstrap CI (seeds resampled)."""
    scores = np.asarray(values, dtype=float)
    if scores.size == 0:
        return {"iqm": None, "ci_low": None, "ci_high": None, "n": 0}
    rng = np.random.default_rng(seed)
    samples = scores[rng.integers(0, scores.size, size=(BOOTSTRAP_REPS, scores.size))]
    low, high = np.percentile(iqm(samples), [2.5, 97.5])
    return {"iqm": float(iqm(scores)), "ci_low": float(low), "ci_high": float(high),
            "n": int(scores.size)}


def percent(value: dict[str, Any]) -> str:
    if value["iqm"] is None:
        return "n/a"
    if value["n"] < 2:
        return f"{100 * value['iqm']:.0f} (n=1)"
    return f"{100 * value['iqm']:.0f} [{100 * value['ci_low']:.0f}, {100 * value['ci_high']:.0f}]"


def build_report(envs: list[str]) -> dict[str, Any]:
    rows = []
    for name in envs:
        env = SUITE[name]
        for algo in ALGOS:
            for method in METHODS:
                found = [json.loads(run_path(algo, env, method, seed).read_text())
                         for seed in SEEDS if run_path(algo, env, method, seed).exists()]
                if not found:
                    continue
                last_k = [float(np.mean(r["per_episode"]["trajectory_length"][-LAST_N:]))
                          for r in found]
                rows.append({
                    "env_id": env.env_id, "algo": f"sb3-{algo}", "method": method,
                    "seeds": [r["seed"] for r in found],
                    "success_last": estimate([r["success_last"] for r in found]),
                    "success_all": estimate([r["success_all"] for r in found]),
                    "per_seed_success_last": [r["success_last"] for r in found],
                    "mean_samples": float(np.mean([r["samples_used"] for r in found])),
                    "mean_k_last": float(np.mean(last_k)),
                    "mean_wall_time_s": float(np.mean([r["wall_time_s"] for r in found])),
                    "missing": [s for s in SEEDS if s not in {r["seed"] for r in found}],
                })
    return {"budget": BUDGET, "last_n": LAST_N, "rows": rows,
            "runs_dir": str(RESULTS.relative_to(ROOT)),
            "settings": {"ppo": "CCEPPO, SB3 PPO defaults, normalize_advantage=False",
                         "sac": "CCESAC, SB3 SAC defaults, net_arch [128, 128], batch 128",
                         "entropy_floor": f"N * ({FLOOR_LOG_STD} + log(2 pi e) / 2)"},
            "envs": {SUITE[n].env_id: {"T": SUITE[n].T, "episodes": SUITE[n].episodes,
                                       "k0": SUITE[n].k0, "alpha": SUITE[n].alpha,
                                       "fixed_length": SUITE[n].T} for n in envs}}


def markdown(report: dict[str, Any]) -> str:
    lines = [
        "# Learning suite with Stable-Baselines3 (cce_sb3)",
        "",
        "Generated by `python examples/sb3_learning_suite.py --report` from the runs under "
        f"`{report['runs_dir']}`; how they are run: that script's docstring. Same envs, "
        "budgets, k0/alpha and fixed K as `docs/learning_suite.md` (our own scripts); "
        f"{report['settings']['ppo']}; {report['settings']['sac']}; entropy floor "
        f"{report['settings']['entropy_floor']}.",
        "",
        f"Budget {report['budget']} steps per run (E x T). Success: % of training episodes "
        f"reaching the goal, over the last {report['last_n']} and over all, IQM over seeds "
        "[95 % bootstrap CI].",
        "",
        "| env | algo | method | seeds | success % last 50 | success % all | mean samples "
        "| missing seeds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in report["rows"]:
        missing = ", ".join(map(str, row["missing"])) or "-"
        lines.append(f"| {row['env_id'].split('/')[-1].removesuffix('-v0')} | {row['algo']} "
                     f"| {row['method']} | {len(row['seeds'])} | {percent(row['success_last'])} "
                     f"| {percent(row['success_all'])} | {row['mean_samples']:.0f} | {missing} |")
    lines += ["", "Per seed, K_c in force (mean over the last 50 episodes and seeds) and wall "
              "time per run (one thread, at nice 15 on the shared 2-core machine):", "",
              "| env | algo | method | success % last 50, per seed | K_c last 50 "
              "| wall time per run (s) |",
              "|---|---|---|---|---|---|"]
    for row in report["rows"]:
        per_seed = ", ".join(f"{100 * v:.0f}" for v in row["per_seed_success_last"])
        lines.append(f"| {row['env_id'].split('/')[-1].removesuffix('-v0')} | {row['algo']} "
                     f"| {row['method']} | {per_seed} | {row['mean_k_last']:.0f} | "
                     f"{row['mean_wall_time_s']:.0f} |")
    cells_run = {(row["env_id"], row["algo"]) for row in report["rows"]}
    not_run = [f"{env.short} {algo}" for env in SUITE.values() for algo in ALGOS
               if (env.env_id, f"sb3-{algo}") not in cells_run]
    if not_run:
        lines += ["", "Not run (no seed finished): " + ", ".join(not_run) + "."]
    return "\n".join(lines) + "\n"


def write_report(envs: list[str]) -> None:
    report = build_report(envs)
    (DOCS / "sb3_learning_suite.json").write_text(json.dumps(report, indent=1) + "\n")
    (DOCS / "sb3_learning_suite.md").write_text(markdown(report))
    print(markdown(report))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=list(SUITE), choices=list(SUITE))
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    parser.add_argument("--max-minutes", type=float, default=math.inf)
    parser.add_argument("--dry-run", action="store_true")
    parser.add_argument("--report", action="store_true")
    args = parser.parse_args(argv)
    if args.report:
        write_report(list(SUITE))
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
