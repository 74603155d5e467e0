"""Learning evidence: the learners of ``algos/`` on a suite of sparse-reward goal envs.

Every (env, algorithm, method, seed) trains ``algos/<algo>.py`` in a subprocess with the
script's defaults except ``--env-id --total-episodes --max-episode-steps --k0 --alpha --seed
--threads 1 --no-progress --output-dir --run-name`` (and ``--trajectory fixed
--fixed-length K`` for the fixed-K baseline), on the paper's budget of E * T = 6e4 steps. The
envs are ``cce_envs.sparse_goals``'s, none of them the paper's; per env (T its time limit):
E = 6e4 / T episodes; CCE with k0 = T / 10 and alpha = 2 T; fixed K = T. Side by side (method
``cleanrl-settings``): our PPO at CleanRL's settings and CleanRL's own
``ppo_continuous_action.py``, in CleanRL's venv. The command line is
``examples/learning_suite.py`` (its docstring: how to run it).

Runs go to ``results/learning_suite/runs/<algo>__<env>__<method>__s<seed>/``; a run is
finished when its ``summary.json`` exists (format: :mod:`cce_experiments.formats`). The
report gives, per (env, algo, method), the success rate over the last 50 training episodes
and over all of them, as IQM over seeds with a 95 % bootstrap CI
(:func:`cce_experiments.stats.iqm_with_ci`), the seeds found, the mean samples used, and the
runs still missing.

Example:
    >>> env = SUITE["cce/PointGoal-v0"]
    >>> env.max_episode_steps, env.episodes(), env.k0, env.alpha
    (200, 300, 20, 400)
"""

from __future__ import annotations

import json
import math
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import cce_envs  # noqa: F401  (registers the suite's ids)
from cce_experiments import ROOT, paper
from cce_experiments.formats import (
    build_summary,
    has_summary,
    load_run_record,
    load_summary,
    write_error,
    write_summary,
)
from cce_experiments.grid import run_local
from cce_experiments.plan import Run
from cce_experiments.stats import (
    compare,
    format_difference,
    format_estimate,
    holm,
    iqm_with_ci,
)

RESULTS = ROOT / "results" / "learning_suite"
SB3_RESULTS = ROOT / "results" / "sb3_suite"  # examples/sb3_learning_suite.py's runs
DOCS = ROOT / "docs"
# CleanRL's checkout (its commit fe8d8a0 holds the script run here, unmodified): the flag
# --cleanrl-dir, by default this environment variable; the project ships no copy of it.
CLEANRL_DIR_VARIABLE = "CLEANRL_DIR"
CLEANRL_COMMIT = "fe8d8a03c41a7ef5b523e2e354bd01c363e786bb"
CLEANRL_PYTHON = ROOT / ".venv-cleanrl" / "bin" / "python"
CLEANRL_SCRIPT = "ppo_continuous_action.py"
# CleanRL's scripts break on Gymnasium 1.x; their venv holds these (and CleanRL on its path).
CLEANRL_VENV_REQUIREMENTS = 'gymnasium==0.29.1 "numpy<2" torch==2.13.0 tyro tensorboard'

BUDGET = paper.EPISODES * paper.HUSKY_T  # steps per run, E * T: the paper's budget


LAST_N = 50  # the report's success rate is over this many last training episodes

ALGOS = ("reinforce", "ppo", "sac")

SIDE_BY_SIDE = "cleanrl-settings"  # the method of both side-by-side runs (PPO only)

# Our PPO at CleanRL's settings with rollouts that span episode ends, for 6e4 steps: the
# like-for-like partner of CleanRL's runs (SIDE_BY_SIDE's own PPO runs update at every episode
# end as well, the paper's Algorithm 1, and were made before the spanning mode existed).
SPANNING = "cleanrl-spanning"

# CCE against fixed K = T with N sub-envs (PPO only, every env): rollouts of K steps per
# sub-env, spanning episode ends (one env too, --no-boundary-at-episode-end), for 6e4 steps.
VECTOR_SIZES = (1, 4, 8)
VECTOR_METHODS = tuple(f"{method}-n{n}" for n in VECTOR_SIZES for method in ("cce", "fixed"))

METHODS = ("cce", "fixed", SIDE_BY_SIDE, SPANNING, *VECTOR_METHODS)

PPO_ONLY = (SIDE_BY_SIDE, SPANNING, *VECTOR_METHODS)

SEEDS = (0, 1, 2, 3, 4)

CLEANRL_ALGO = "cleanrl-ppo"

# Stable-Baselines3's PPO and SAC through cce_sb3 (examples/sb3_learning_suite.py runs them).
SB3_ALGOS = ("sb3-ppo", "sb3-sac")

SB3_METHODS = ("cce", "fixed")

# What the page calls each learner and method (the run names and learning_suite.json keep
# the keys).
ALGO_NAMES = {"reinforce": "REINFORCE", "ppo": "PPO", "sac": "SAC",
              CLEANRL_ALGO: "CleanRL's PPO", "sb3-ppo": "SB3 PPO", "sb3-sac": "SB3 SAC"}
METHOD_NAMES = {"cce": "CCE", "fixed": "fixed K = T",
                SIDE_BY_SIDE: "CleanRL's settings, an update at every episode end too",
                SPANNING: "CleanRL's settings"} | {
    f"{method}-n{n}": f"{name}, N = {n}" for n in VECTOR_SIZES
    for method, name in (("cce", "CCE"), ("fixed", "fixed K = T"))}


def method_name(algo: str, method: str) -> str:
    """What the page calls a row's method: CleanRL's own runs carry SIDE_BY_SIDE's key, but
    its rollouts span episode ends (it has no update at an episode end)."""
    return METHOD_NAMES[SPANNING if algo == CLEANRL_ALGO else method]


def vector_setting(method: str) -> tuple[str, int] | None:
    """``("cce" | "fixed", N)`` of one of VECTOR_METHODS, None for any other method."""
    if method not in VECTOR_METHODS:
        return None
    trajectory, n = method.rsplit("-n", 1)
    return trajectory, int(n)

# The flags of algos/ppo.py's docstring, "CleanRL's ppo_continuous_action settings" (a test
# checks that they still are): 2048-step rollouts that span episode ends, as CleanRL's do.
PPO_CLEANRL_SETTINGS = ["--hidden-sizes", "64", "64", "--activation", "tanh",
                        "--learning-rate", "3e-4", "--anneal-lr",
                        "--trajectory", "fixed", "--fixed-length", "2048",
                        "--no-boundary-at-episode-end",
                        "--minibatch-size", "64", "--update-epochs", "10",
                        "--normalize-obs", "--normalize-reward", "--clip-vloss",
                        "--norm-adv", "minibatch", "--no-skip-no-signal",
                        "--policy-std", "parameter", "--init-log-std", "0"]

# SIDE_BY_SIDE's runs of our PPO: the same but for the spanning flag (committed runs).
PPO_CLEANRL_EPISODE_END_SETTINGS = [flag for flag in PPO_CLEANRL_SETTINGS
                                    if flag != "--no-boundary-at-episode-end"]

# Training speed on this 2-core machine (README, "Performance"; CleanRL: peers/README.md),
# for --dry-run's projection only.
STEPS_PER_SECOND = {"reinforce": 2000, "ppo": 850, "sac": 45, CLEANRL_ALGO: 790}


@dataclass(frozen=True)
class SuiteEnv:
    """One env of the suite and the settings every learner gets on it."""

    env_id: str
    max_episode_steps: int  # T, the registered time limit
    random_success: float  # measured with clipped standard Gaussian actions (sparse_goals)
    cleanrl: bool  # runs under CleanRL's Gymnasium 0.29 venv (no gymnasium-robotics there)

    @property
    def short(self) -> str:
        return self.env_id.split("/")[-1].removesuffix("-v0")

    @property
    def k0(self) -> int:
        return self.max_episode_steps // 10

    @property
    def alpha(self) -> int:
        return 2 * self.max_episode_steps

    @property
    def fixed_length(self) -> int:
        return self.max_episode_steps

    def episodes(self, override: int | None = None) -> int:
        return override or BUDGET // self.max_episode_steps

SUITE = {env.env_id: env for env in (
    SuiteEnv("cce/PointGoal-v0", 200, 0.007, cleanrl=True),
    SuiteEnv("cce/PointGoalAxis-v0", 200, 0.006, cleanrl=True),
    SuiteEnv("cce/LineGoal-v0", 100, 0.011, cleanrl=True),
    SuiteEnv("cce/PointMazeUMaze-v0", 300, 0.003, cleanrl=False),
)}

# Run by CleanRL's interpreter: envs/ becomes the package cce_envs (as pyproject's package-dir
# makes it), whose import registers the suite's ids; then CleanRL's script runs, unmodified,
# in the run folder (its TensorBoard files land in <folder>/runs/).
CLEANRL_LAUNCHER = """
import importlib.util, os, runpy, sys
envs, folder, script, *args = sys.argv[1:]
spec = importlib.util.spec_from_file_location(
    "cce_envs", os.path.join(envs, "__init__.py"), submodule_search_locations=[envs])
sys.modules["cce_envs"] = module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
os.chdir(folder)
sys.path.insert(0, os.path.dirname(script))  # CleanRL's folder, for cleanrl_utils
sys.argv = [script, *args]
runpy.run_path(script, run_name="__main__")
"""

CLEANRL_EPISODE = re.compile(r"global_step=(\d+), episodic_return=\[?\s*([-+0-9.eE]+)")


@dataclass(frozen=True)
class Selection:
    envs: tuple[str, ...]
    algos: tuple[str, ...]
    methods: tuple[str, ...]
    seeds: tuple[int, ...]
    episodes: int | None  # overrides E (tests, smoke runs)
    cleanrl: bool
    cleanrl_dir: Path | None  # CleanRL's checkout; None: not given (no CleanRL run can start)
    cleanrl_python: Path


def run_name(algo: str, env: SuiteEnv, method: str, seed: int) -> str:
    return f"{algo}__{env.short}__{method}__s{seed}"


def our_run(algo: str, env: SuiteEnv, method: str, seed: int, selection: Selection,
            runs_dir: Path) -> Run:
    name = run_name(algo, env, method, seed)
    budget = (["--total-timesteps", str(steps_of(env, selection))]
              if method in (SPANNING, *VECTOR_METHODS) else
              ["--total-episodes", str(env.episodes(selection.episodes))])
    command = [sys.executable, "-m", f"algos.{algo}", "--env-id", env.env_id, *budget,
               "--max-episode-steps", str(env.max_episode_steps),
               "--k0", str(env.k0), "--alpha", str(env.alpha), "--seed", str(seed),
               "--threads", "1", "--no-progress", "--output-dir", str(runs_dir),
               "--run-name", name]
    vector = vector_setting(method)
    if (vector[0] if vector else method) == "fixed":
        command += ["--trajectory", "fixed", "--fixed-length", str(env.fixed_length)]
    if vector:
        command += ["--num-envs", str(vector[1]), "--no-boundary-at-episode-end"]
    elif method == SIDE_BY_SIDE:
        command += PPO_CLEANRL_EPISODE_END_SETTINGS
    elif method == SPANNING:
        command += PPO_CLEANRL_SETTINGS
    return Run(name, "learning_suite", algo, env.env_id, method, seed, runs_dir / name,
               [command])


def cleanrl_run(env: SuiteEnv, seed: int, selection: Selection, runs_dir: Path) -> Run:
    name = run_name(CLEANRL_ALGO, env, SIDE_BY_SIDE, seed)
    steps = steps_of(env, selection)
    # Without a checkout the run can still be listed and reported, never started
    # (cleanrl_checkout_error refuses it first).
    script = (selection.cleanrl_dir / CLEANRL_SCRIPT if selection.cleanrl_dir is not None
              else Path(f"${CLEANRL_DIR_VARIABLE}") / CLEANRL_SCRIPT)
    command = [str(selection.cleanrl_python), "-c", CLEANRL_LAUNCHER, str(ROOT / "envs"),
               str(runs_dir / name), str(script),
               "--env-id", env.env_id, "--seed", str(seed), "--total-timesteps", str(steps),
               "--no-cuda"]
    return Run(name, "learning_suite", CLEANRL_ALGO, env.env_id, SIDE_BY_SIDE, seed,
               runs_dir / name, [command])


def steps_of(env: SuiteEnv, selection: Selection) -> int:
    """A run's budget in steps: E * T (with --episodes, that many episodes of T steps); the
    methods run by episodes stop sooner where episodes end at the goal."""
    return env.episodes(selection.episodes) * env.max_episode_steps


def build_runs(selection: Selection, runs_dir: Path) -> list[Run]:
    runs = []
    for env_id in selection.envs:
        env = SUITE[env_id]
        side_by_side = env.cleanrl and bool({SIDE_BY_SIDE, SPANNING} & {*selection.methods})
        for algo in selection.algos:
            for method in selection.methods:
                wanted = method not in PPO_ONLY or (
                    algo == "ppo" and (env.cleanrl or method not in (SIDE_BY_SIDE, SPANNING)))
                if wanted:
                    runs += [our_run(algo, env, method, seed, selection, runs_dir)
                             for seed in selection.seeds]
        if side_by_side and "ppo" in selection.algos and selection.cleanrl:
            runs += [cleanrl_run(env, seed, selection, runs_dir) for seed in selection.seeds]
    return runs


def cleanrl_venv_missing(selection: Selection) -> str | None:
    """Why CleanRL's interpreter is not there, or None (its runs are then skipped)."""
    if not selection.cleanrl_python.exists():
        return (f"CleanRL's venv {selection.cleanrl_python} does not exist (a Python 3.11 venv "
                f"with {CLEANRL_VENV_REQUIREMENTS}; or pass --cleanrl-python)")
    return None


def cleanrl_checkout_error(selection: Selection) -> str | None:
    """Why CleanRL's checkout cannot be used, or None: not given, or without the script."""
    if selection.cleanrl_dir is None:
        return (f"CleanRL's runs need its checkout (a clone of CleanRL at {CLEANRL_COMMIT[:7]}):"
                f" pass --cleanrl-dir DIR or set the environment variable "
                f"{CLEANRL_DIR_VARIABLE}; --no-cleanrl skips those runs")
    if not (selection.cleanrl_dir / CLEANRL_SCRIPT).is_file():
        return (f"--cleanrl-dir / {CLEANRL_DIR_VARIABLE} {selection.cleanrl_dir} holds no "
                f"{CLEANRL_SCRIPT} (CleanRL's checkout at {CLEANRL_COMMIT[:7]} has it at its top)")
    return None

# -- CleanRL's output as a summary.json ---------------------------------------------------
def summarize_cleanrl(run: Run, env: SuiteEnv, total_timesteps: int) -> dict[str, Any]:
    """summary.json of a finished CleanRL run, from the episodes its stdout (log.txt) prints."""
    log = (run.folder / "log.txt").read_text()
    episodes = [(int(step), float(ret)) for step, ret in CLEANRL_EPISODE.findall(log)]
    if not episodes:
        raise RuntimeError(f"{run.folder / 'log.txt'} holds no episode line of CleanRL")
    steps = [step for step, _ in episodes]
    rollout = 2048  # CleanRL's --num-steps default: one update per 2048 steps
    iterations = total_timesteps // rollout
    per_episode = {
        "return": [ret for _, ret in episodes],
        "length": np.diff([0, *steps]).tolist(),
        "success": [ret > 0 for _, ret in episodes],
        "trajectory_length": [rollout] * len(episodes),
        "policy_entropy": [None] * len(episodes),
        "samples_used": steps,
    }
    seconds = load_run_record(run.folder)["seconds"]
    args = {"env_id": env.env_id, "trajectory": "fixed", "seed": run.seed, "run_name": run.name,
            "max_episode_steps": env.max_episode_steps, "total_timesteps": total_timesteps,
            "command": run.commands[0][3:]}
    return build_summary(algo=CLEANRL_ALGO, args=args, per_episode=per_episode,
                         samples_used=iterations * rollout,
                         unfinished_samples=iterations * rollout - steps[-1],
                         budget=total_timesteps,
                         updates=iterations, trajectories=iterations, wall_time_s=seconds,
                         initial_entropy=None, entropy_floor=None, last_n=LAST_N)


def run_all(runs: list[Run], selection: Selection, jobs: int) -> int:
    pending = [run for run in runs if not has_summary(run.folder)]
    print(f"learning suite: {len(runs)} runs, {len(runs) - len(pending)} already finished, "
          f"{len(pending)} to run on {jobs} worker(s)")
    by_name = {run.name: run for run in pending}
    failures: list[str] = []
    started = time.time()

    def report(result: dict) -> None:
        run = by_name[result["name"]]
        count = f"[{len(by_name) - len(pending) + 1}/{len(by_name)}]"
        pending.remove(run)
        if result["ok"] and run.algo == CLEANRL_ALGO:
            env = SUITE[run.env_id]
            steps = steps_of(env, selection)
            try:
                write_summary(run.folder, summarize_cleanrl(run, env, steps))
            except RuntimeError as error:
                result["ok"] = False
                write_error(run.folder, str(error))
        for events in run.folder.rglob("events.out.tfevents.*"):
            events.unlink()  # TensorBoard files are neither committed nor read
        if result["ok"] and has_summary(run.folder):
            summary = load_summary(run.folder)
            rate_last, _ = success_rates(summary)
            print(f"{count} {run.name}: success {rate_last:.2f} over the last "
                  f"{min(LAST_N, summary['episodes'])} episodes, {summary['samples_used']} "
                  f"samples, {result['seconds']:.0f} s", flush=True)
        else:
            failures.append(run.name)
            print(f"{count} {run.name}: FAILED, see {run.folder / 'error.txt'}", flush=True)

    run_local(list(pending), jobs, report)
    print(f"done in {(time.time() - started) / 60:.1f} min: {len(by_name) - len(failures)} "
          f"ran, {len(failures)} failed")
    return 1 if failures else 0


def dry_run(runs: list[Run], selection: Selection, jobs: int) -> None:
    total_steps = total_seconds = 0.0
    for run in runs:
        env = SUITE[run.env_id]
        steps = steps_of(env, selection)
        seconds = steps / STEPS_PER_SECOND[run.algo]
        finished = has_summary(run.folder)
        if not finished:
            total_steps, total_seconds = total_steps + steps, total_seconds + seconds
        print(f"{'finished' if finished else 'to run  '}  {run.name:<48} <= {steps:>6} steps "
              f"~{seconds / 60:5.1f} min")
    print(f"to run: {total_steps:.0f} steps, ~{total_seconds / 3600:.1f} h of one core "
          f"(~{total_seconds / 3600 / jobs:.1f} h on {jobs} worker(s); speeds measured on "
          "the project's 2-core machine, an upper bound where runs succeed early)")


def random_policy_success(env_id: str, episodes: int, seed: int = 0) -> float:
    """Share of episodes in which the initial policy of ``algos/`` (a standard Gaussian,
    clipped to the action box) reaches the goal."""
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    successes = 0
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        terminated = truncated = False
        while not (terminated or truncated):
            action = np.clip(rng.standard_normal(low.shape), low, high).astype(np.float32)
            _, _, terminated, truncated, info = env.step(action)
        successes += bool(info["is_success"])
    env.close()
    return successes / episodes

# -- the report ---------------------------------------------------------------------------
def success_rates(summary: dict[str, Any]) -> tuple[float, float]:
    """Success rate over the last LAST_N training episodes and over all of them."""
    successes = [float(bool(s)) for s in summary["per_episode"]["success"]]
    return float(np.mean(successes[-LAST_N:])), float(np.mean(successes))


def estimate(values: list[float]) -> dict[str, float | int | None]:
    point, low, high, n = iqm_with_ci(values)
    finite = not math.isnan(point)
    return {"iqm": point if finite else None, "ci_low": low if finite else None,
            "ci_high": high if finite else None, "n": n}


def sb3_run_path(results: Path, algo: str, env: SuiteEnv, method: str, seed: int) -> Path:
    """Where ``examples/sb3_learning_suite.py`` writes one run (``algo``: ``sb3-ppo`` or
    ``sb3-sac``): ``<results>/<ppo|sac>__<env>__<method>__s<seed>.json``."""
    return results / f"{run_name(algo.removeprefix('sb3-'), env, method, seed)}.json"


def sb3_rows(results: Path, env_ids: list[str]) -> tuple[list[dict[str, Any]], list[str]]:
    """The report's rows for the Stable-Baselines3 learners, ``sb3-ppo`` and ``sb3-sac``, CCE
    and fixed K, on ``env_ids``, and the names of their missing runs. The runs are
    ``examples/sb3_learning_suite.py``'s, one ``<algo>__<env>__<method>__s<seed>.json`` per
    run in ``results``, holding the same ``per_episode`` success list as a ``summary.json``,
    so the rates and their CIs are computed here exactly as for our own scripts. A cell with
    no finished run still gets its row (n/a), so what is missing shows."""
    rows, missing = [], []
    for env_id in env_ids:
        env = SUITE[env_id]
        for algo in SB3_ALGOS:
            for method in SB3_METHODS:
                paths = [sb3_run_path(results, algo, env, method, seed) for seed in SEEDS]
                records = [json.loads(path.read_text()) for path in paths if path.is_file()]
                rates = [success_rates(record) for record in records]
                seeds = [record["seed"] for record in records]
                missing += [run_name(algo, env, method, seed)
                            for seed in SEEDS if seed not in seeds]
                rows.append({
                    "env_id": env_id, "algo": algo, "method": method, "seeds": seeds,
                    "success_last": estimate([last for last, _ in rates]),
                    "success_all": estimate([every for _, every in rates]),
                    "per_seed_success_last": [last for last, _ in rates],
                    "mean_samples": (float(np.mean([r["samples_used"] for r in records]))
                                     if records else None),
                    "missing": [seed for seed in SEEDS if seed not in seeds]})
    return rows, missing


def build_report(runs: list[Run], runs_dir: Path,
                 sb3_results: Path | None = None) -> dict[str, Any]:
    """The learning suite's report: a row per (env, algo, method) of ``runs``, and, from
    ``sb3_results`` (None: none), the SB3 learners' rows on the same envs, env by env."""
    groups: dict[tuple[str, str, str], list[Run]] = {}
    for run in runs:
        groups.setdefault((run.env_id, run.algo, run.method), []).append(run)
    rows, missing = [], []
    for (env_id, algo, method), members in groups.items():
        last, every, samples, seeds = [], [], [], []
        for run in members:
            if not has_summary(run.folder):
                missing.append(run.name)
                continue
            summary = load_summary(run.folder)
            rate_last, rate_all = success_rates(summary)
            last.append(rate_last)
            every.append(rate_all)
            samples.append(summary["samples_used"])
            seeds.append(run.seed)
        rows.append({"env_id": env_id, "algo": algo, "method": method, "seeds": seeds,
                     "success_last": estimate(last), "success_all": estimate(every),
                     "per_seed_success_last": last,
                     "mean_samples": float(np.mean(samples)) if samples else None,
                     "missing": [run.seed for run in members if run.seed not in seeds]})
    if sb3_results is not None:
        env_ids = list(dict.fromkeys(run.env_id for run in runs))
        sb3, sb3_missing = sb3_rows(sb3_results, env_ids)
        rows += sb3
        missing += sb3_missing
        rows.sort(key=lambda row: env_ids.index(row["env_id"]))  # stable: ours, then SB3's
    shown = runs_dir.resolve()
    return {"budget": BUDGET, "last_n": LAST_N, "rows": rows, "missing_runs": missing,
            "side_by_side": side_by_side(rows), "vector": vector_comparisons(rows),
            "runs_dir": str(shown.relative_to(ROOT) if shown.is_relative_to(ROOT) else shown),
            "envs": {env.env_id: {"T": env.max_episode_steps, "episodes": env.episodes(),
                                  "k0": env.k0, "alpha": env.alpha,
                                  "fixed_length": env.fixed_length,
                                  "random_success": env.random_success}
                     for env in SUITE.values()}}


def side_by_side(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per env and per mode of our PPO at CleanRL's settings (SPANNING, like-for-like; then
    SIDE_BY_SIDE, which also updates at every episode end): ours against CleanRL's PPO,
    success over the last LAST_N episodes (IQM over seeds); the project's bar is ours >=
    CleanRL's - 0.1."""
    by_key = {(row["env_id"], row["algo"], row["method"]): row for row in rows}
    pairs = []
    for env_id in dict.fromkeys(row["env_id"] for row in rows):
        peer = by_key.get((env_id, CLEANRL_ALGO, SIDE_BY_SIDE))
        for method in (SPANNING, SIDE_BY_SIDE):
            ours = by_key.get((env_id, "ppo", method))
            if ours is None or peer is None or None in (ours["success_last"]["iqm"],
                                                        peer["success_last"]["iqm"]):
                continue
            difference = ours["success_last"]["iqm"] - peer["success_last"]["iqm"]
            pairs.append({"env_id": env_id, "method": method, "ours": ours["success_last"],
                          "cleanrl": peer["success_last"],
                          "ours_samples": ours["mean_samples"],
                          "cleanrl_samples": peer["mean_samples"], "difference": difference,
                          "meets_bar": difference >= -0.1})
    return pairs


def vector_comparisons(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per env and N (VECTOR_SIZES): CCE against fixed K = T, success over the last LAST_N
    episodes, by :func:`cce_experiments.stats.compare` (IQM difference and P(CCE better),
    95 % CIs); the verdict the pre-registration (docs/preregistration-vector-envs.md) names:
    ``helped`` or ``hurt`` when the difference's bootstrap p-value, Holm-adjusted over all the
    comparisons found, is below 0.05, else ``no difference detected``."""
    by_key = {(row["env_id"], row["method"]): row for row in rows if row["algo"] == "ppo"}
    results = []
    for env_id in dict.fromkeys(row["env_id"] for row in rows):
        for n in VECTOR_SIZES:
            cce, fixed = by_key.get((env_id, f"cce-n{n}")), by_key.get((env_id, f"fixed-n{n}"))
            if cce is None or fixed is None:
                continue
            comparison = compare(cce["per_seed_success_last"], fixed["per_seed_success_last"])
            if comparison is None:
                continue
            results.append({"env_id": env_id, "num_envs": n,
                            "cce": cce["success_last"], "fixed": fixed["success_last"],
                            "difference": list(comparison.difference),
                            "improvement": list(comparison.improvement),
                            "p": comparison.difference_p,
                            "cce_samples": cce["mean_samples"],
                            "fixed_samples": fixed["mean_samples"]})
    # One family: every (env, N) of the envs reported, Holm-adjusted at 0.05; a comparison
    # still missing a side counts as p = 1, so that missing runs never make the rest easier.
    envs = {key[0] for key in by_key if key[1] in VECTOR_METHODS}
    padding = [1.0] * (len(envs) * len(VECTOR_SIZES) - len(results))
    adjusted_p = holm([result["p"] for result in results] + padding)
    for result, adjusted in zip(results, adjusted_p, strict=False):
        result["p_holm"] = adjusted
        result["verdict"] = ("no difference detected" if adjusted >= 0.05 else
                             "helped" if result["difference"][0] > 0 else "hurt")
    return results


def percent(estimate_: dict[str, Any]) -> str:
    values = [estimate_[key] for key in ("iqm", "ci_low", "ci_high")]
    return format_estimate((*(math.nan if v is None else 100 * v for v in values),
                            estimate_["n"]), 0)


def side_by_side_table(report: dict[str, Any]) -> list[str]:
    """Our PPO at CleanRL's settings beside CleanRL's own, a row per env and mode."""
    lines = [f"| env | our PPO | success % last {report['last_n']} | CleanRL's PPO | "
             "our samples | CleanRL's samples | bar met |", "|---|---|---|---|---|---|---|"]
    for pair in report["side_by_side"]:
        mode = ("rollouts span episodes (like-for-like)" if pair["method"] == SPANNING else
                "an update at every episode end too (earlier runs)")
        lines.append(f"| {SUITE[pair['env_id']].short} | {mode} | {percent(pair['ours'])} | "
                     f"{percent(pair['cleanrl'])} | {pair['ours_samples']:.0f} | "
                     f"{pair['cleanrl_samples']:.0f} | "
                     f"{'yes' if pair['meets_bar'] else 'no'} |")
    return lines


def vector_table(report: dict[str, Any]) -> list[str]:
    """CCE against fixed K = T at N sub-envs, a row per (env, N)."""
    lines = [f"| env | N | CCE, success % last {report['last_n']} | fixed K = T | "
             "CCE - fixed, points | P(CCE better) | p (Holm) | verdict |",
             "|---|---|---|---|---|---|---|---|"]
    for row in report.get("vector", []):
        difference = [100 * value for value in row["difference"][:3]] + [row["difference"][3]]
        lines.append(f"| {SUITE[row['env_id']].short} | {row['num_envs']} | "
                     f"{percent(row['cce'])} | {percent(row['fixed'])} | "
                     f"{format_difference(tuple(difference), 0)} | "
                     f"{format_estimate(tuple(row['improvement']), 2)} | "
                     f"{row['p_holm']:.2f} | {row['verdict']} |")
    return lines


def mean_samples(row: dict[str, Any]) -> str:
    return "n/a" if row["mean_samples"] is None else f"{row['mean_samples']:.0f}"


def markdown(report: dict[str, Any]) -> str:
    lines = ["# Learning suite: sparse-reward goal envs", "",
             "Generated by `python examples/learning_suite.py --report` from the runs' "
             f"`summary.json` under `{report['runs_dir']}`; how they are run: that script's "
             "docstring.", "",
             f"Budget {report['budget']} steps per run (E x T). Success: % of training "
             f"episodes reaching the goal, over the last {report['last_n']} and over all, "
             "IQM over seeds [95 % stratified-bootstrap CI].", "",
             "| env | T | E | k0 | alpha | fixed K | random policy's success |",
             "|---|---|---|---|---|---|---|"]
    for env_id, env in report["envs"].items():
        lines.append(f"| `{env_id}` | {env['T']} | {env['episodes']} | {env['k0']} | "
                     f"{env['alpha']} | {env['fixed_length']} | "
                     f"{100 * env['random_success']:.1f} % |")
    lines += ["", f"| env | algo | method | seeds | success % last {report['last_n']} | "
              "success % all | mean samples | missing seeds |", "|---|---|---|---|---|---|---|---|"]
    for row in report["rows"]:
        missing = ", ".join(map(str, row["missing"])) or "-"
        lines.append(f"| {SUITE[row['env_id']].short} | {ALGO_NAMES[row['algo']]} | "
                     f"{method_name(row['algo'], row['method'])} | {len(row['seeds'])} | "
                     f"{percent(row['success_last'])} | {percent(row['success_all'])} | "
                     f"{mean_samples(row)} | {missing} |")
    lines.append("")
    if any(row["algo"] in SB3_ALGOS for row in report["rows"]):
        lines += ["REINFORCE, PPO, SAC: `algos/reinforce.py`, `algos/ppo.py`, `algos/sac.py` "
                  "at their defaults. SB3 PPO, SB3 SAC: Stable-Baselines3 2.9's PPO and SAC "
                  "through `cce_sb3` (`CCEPPO`, `CCESAC`), run by "
                  "`examples/sb3_learning_suite.py` (its docstring: settings) with the same "
                  "envs, budgets, k0, alpha and fixed K.", ""]
    if report["side_by_side"]:
        lines += [f"Side by side: our PPO at CleanRL's settings and CleanRL's `{CLEANRL_SCRIPT}`"
                  " (6e4 steps, 2048-step rollouts that span episode ends). Our like-for-like "
                  "runs span episodes too and have the same 6e4 steps; the earlier runs also "
                  "updated at every episode end and stopped after E episodes. The bar is ours "
                  ">= CleanRL's - 10 points.", ""]
        lines += [*side_by_side_table(report), ""]
    if report.get("vector"):
        lines += ["Parallel envs (pre-registered: `docs/preregistration-vector-envs.md`): our "
                  "PPO at its defaults with N sub-envs (`--num-envs N`, rollouts of K steps per "
                  "sub-env that span episode ends), CCE against fixed K = T, 6e4 steps; "
                  "difference and P(CCE better) with 95 % bootstrap CIs over seeds.", ""]
        lines += [*vector_table(report), ""]
    if report["missing_runs"]:
        cells: dict[str, list[str]] = {}  # seeds per cell, in the report's order
        for name in report["missing_runs"]:
            cell, seed = name.rsplit("__s", 1)
            cells.setdefault(cell, []).append(seed)
        lines += [f"Missing runs ({len(report['missing_runs'])}): "
                  + ", ".join(f"`{cell}` (seeds {', '.join(seeds)})"
                              for cell, seeds in cells.items()), ""]
    return "\n".join(lines)

def write_report(report: dict[str, Any], output: Path) -> str:
    """Write ``build_report``'s report as ``learning_suite.json`` and ``.md``; the page."""
    output.mkdir(parents=True, exist_ok=True)
    (output / "learning_suite.json").write_text(json.dumps(report, indent=1) + "\n")
    page = markdown(report)
    (output / "learning_suite.md").write_text(page)
    return page
