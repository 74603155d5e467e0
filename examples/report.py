"""Aggregate an experiment grid into tables, figures and ``docs/results.md``.

    python examples/report.py                       # the full profile -> docs/
    python examples/report.py --profile quick       # another profile of reproduce.py
    python examples/report.py --brief               # print the "Results in brief" block only

Reads only the small files every run folder commits (``run.json``, ``summary.json``,
``eval.json``, ``done``), so it works on a fresh clone and on a grid that is still running:
what is missing is listed per cell (seeds done of seeds planned, from
``reproduce.build_runs``) with the command that continues the grid.

Cells are named ``<algo> / <terrain> / <method>[ / <reward>]``: the terrain without the
reward suffix (``HuskyEven``, ``HuskyUneven``, ``PointMazeMedium``, ...) and, for every Husky
cell, ``arrival`` (``cce/Husky*Arrival-v0``, the full grid's main cells) or ``paper`` (the
paper's reward, ``cce/HuskyEven-v0`` and ``cce/HuskyUneven-v0``). The Ego-graph planner's
cells carry the reward of the env it was evaluated in; its test metrics do not depend on it.

Statistics follow Agarwal et al. (2021): per cell, the interquartile mean (IQM) over seeds
with a 95 % percentile-bootstrap confidence interval (seeds resampled: rliable's stratified
bootstrap for one task, vectorised in numpy; rliable itself took 0.4 s per interval here).
A claim of the paper is *supported* when CCE's interval and the baseline's do not overlap
in the paper's direction, *contradicted* when they do not overlap the other way, and *not
resolved* when they overlap. A claim of no difference is *supported* only when the intervals
overlap and every difference they allow is within ``COMPARABLE_RETURN_MARGIN``. A cell with
fewer than ``MIN_SEEDS`` finished seeds has *no data yet*. Learning curves are a trailing
mean over ``SMOOTH_EPISODES`` episodes against the training samples used (the paper's budget
axis), averaged over seeds with a 95 % bootstrap band; a seed whose episodes ran out on fewer
samples holds its final value from there on, where the curve is dashed.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy.stats import trim_mean

from cce_wrappers.checkpoint import load_summary

ROOT = Path(__file__).resolve().parent.parent
BOOTSTRAP_REPS = 2000
CURVE_REPS = 500
MIN_SEEDS = 3  # finished seeds a cell needs before a verdict rests on it
SMOOTH_EPISODES = 10  # window of the learning curves
LAST_EPISODES = 10  # "final" training performance: the mean over the last 10 episodes
DPI = 100

Estimate = tuple[float, float, float, int]  # IQM, CI low, CI high, seeds
CellKey = tuple[str, str, str, str | None]  # algo, terrain, method, reward (None: PointMaze)
NO_ESTIMATE: Estimate = (math.nan, math.nan, math.nan, 0)

ALGO_ORDER = ["reinforce", "ppo", "sac", "ego-graph"]
REWARD_LABEL = {"arrival": "arrival reward", "paper": "paper's reward", None: ""}
METHOD_ORDER = ["ego-graph", "fixed-300-maxent", "fixed-200", "fixed-300",
                "fixed-100", "fixed-280", "fixed-280-maxent", "cce"]
METHOD_LABEL = {"ego-graph": "Ego-graph (planner)", "fixed-300-maxent": "fixed 300 + max entropy",
                "fixed-200": "fixed 200", "fixed-300": "fixed 300", "fixed-100": "fixed 100",
                "fixed-280": "fixed 280", "fixed-280-maxent": "fixed 280 + max entropy",
                "cce": "CCE"}
METHOD_COLOR = {"cce": "tab:orange", "fixed-200": "tab:blue", "fixed-300": "tab:green",
                "fixed-300-maxent": "tab:purple", "ego-graph": "tab:gray",
                "fixed-100": "tab:blue", "fixed-280": "tab:green",
                "fixed-280-maxent": "tab:purple"}
HUSKY_BASELINES = ("fixed-200", "fixed-300", "fixed-300-maxent")
POINTMAZE_BASELINES = ("fixed-100", "fixed-280", "fixed-280-maxent")
# PointMaze's training return is the fraction of episodes that reach the goal: a claim that
# CCE is comparable is supported only if the CIs rule out a gap of more than 20 points.
COMPARABLE_RETURN_MARGIN = 0.2
# The paper's Table I (REINFORCE, 100 simulated trials): SR %, PL m, EC.
PAPER_TABLE = {
    ("HuskyEven", "fixed-300-maxent"): (58, 22.47, None),
    ("HuskyEven", "fixed-200"): (32, 25.58, None),
    ("HuskyEven", "fixed-300"): (65, 18.75, None),
    ("HuskyEven", "cce"): (84, 11.62, None),
    ("HuskyUneven", "ego-graph"): (54, 20.36, 2.189),
    ("HuskyUneven", "fixed-300-maxent"): (28, 41.32, 3.163),
    ("HuskyUneven", "fixed-200"): (8, 9.25, 3.116),
    ("HuskyUneven", "fixed-300"): (31, 32.44, 2.236),
    ("HuskyUneven", "cce"): (72, 16.28, 1.985),
}
# Every figure file this script writes; one not drawn this time is deleted (no stale figure).
FIGURES = {
    "training_arrival": "training_arrival.png",
    "training_paper": "training_paper_reward.png",
    "budget": "budget_saved.png",
    "schedule": "cce_schedule.png",
    "paths_HuskyEven": "paths_HuskyEven.png",
    "paths_HuskyUneven": "paths_HuskyUneven.png",
    "pointmaze": "pointmaze.png",
}
OLD_FIGURES = ("learning_curves.png", "trajectory_length.png", "policy_entropy.png",
               "pointmaze_learning_curves.png")
MAIN_FIGURE = "training_arrival"


def split_env(env_id: str) -> tuple[str, str | None]:
    """``cce/HuskyEvenArrival-v0`` -> ``("HuskyEven", "arrival")``; the paper's reward ids
    give ``"paper"``, any other env (PointMaze) ``None``."""
    short = env_id.split("/")[-1].removesuffix("-v0")
    if not short.startswith("Husky"):
        return short, None
    if short.endswith("Arrival"):
        return short.removesuffix("Arrival"), "arrival"
    return short, "paper"


def cell_name(key: CellKey) -> str:
    """``"reinforce / HuskyEven / cce / arrival"`` (PointMaze cells have no reward part)."""
    return " / ".join(part for part in key if part)


def label(method: str) -> str:
    return METHOD_LABEL.get(method, method)


def rank(items: Iterable[str], order: list[str]) -> list[str]:
    return sorted(items, key=lambda x: (order.index(x) if x in order else len(order), x))


@dataclass
class RunRecord:
    """What the report needs of one finished run folder."""

    name: str
    group: str  # "husky" or "pointmaze"
    algo: str
    terrain: str  # HuskyEven, HuskyUneven, PointMazeMedium, ...
    reward: str | None  # "arrival", "paper" (Husky) or None
    method: str
    seed: int
    returns: np.ndarray = field(default_factory=lambda: np.zeros(0))
    successes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trajectory_lengths: np.ndarray = field(default_factory=lambda: np.zeros(0))
    entropies: np.ndarray = field(default_factory=lambda: np.zeros(0))
    samples_used: np.ndarray = field(default_factory=lambda: np.zeros(0))  # cumulative
    budget_saved: float = math.nan
    budget_saved_success: float = math.nan
    budget_saved_failure: float = math.nan
    max_episode_steps: int | None = None  # T, from the run's arguments
    evaluation: dict | None = None

    @property
    def key(self) -> CellKey:
        return (self.algo, self.terrain, self.method, self.reward)


def load_training(record: RunRecord, summary: dict) -> None:
    """Per-episode curves of ``summary.json`` (format: :mod:`cce_wrappers.checkpoint`)."""
    episodes = summary["per_episode"]
    record.returns = np.asarray(episodes["return"], dtype=float)
    record.trajectory_lengths = np.asarray(episodes["trajectory_length"], dtype=float)
    record.entropies = np.asarray(
        [math.nan if h is None else h for h in episodes["policy_entropy"]], dtype=float)
    record.successes = np.asarray(
        [math.nan if ok is None else float(ok) for ok in episodes["success"]], dtype=float)
    samples = episodes.get("samples_used") or np.cumsum(episodes["length"]).tolist()
    record.samples_used = np.asarray(samples, dtype=float)
    record.budget_saved = float(summary["budget_saved"])
    record.budget_saved_success = float(summary.get("budget_saved_success", math.nan))
    record.budget_saved_failure = float(summary.get("budget_saved_failure", math.nan))
    steps = summary.get("args", {}).get("max_episode_steps")
    record.max_episode_steps = None if steps is None else int(steps)


def load_runs(runs_dir: Path) -> tuple[list[RunRecord], list[str]]:
    """The finished runs under ``runs_dir`` (a ``done`` marker) and the names of the failed
    ones (an ``error.txt`` and no ``done``); runs still going are neither."""
    records, failed = [], []
    for folder in sorted(p for p in runs_dir.iterdir() if p.is_dir()):
        if not (folder / "done").exists():
            if (folder / "error.txt").exists():
                failed.append(folder.name)
            continue
        run = json.loads((folder / "run.json").read_text())
        terrain, reward = split_env(run["env_id"])
        record = RunRecord(name=run["name"], group=run["group"], algo=run["algo"],
                           terrain=terrain, reward=reward, method=run["method"],
                           seed=int(run["seed"]))
        if (folder / "summary.json").exists():
            load_training(record, load_summary(folder))
        if (folder / "eval.json").exists():
            record.evaluation = json.loads((folder / "eval.json").read_text())
        records.append(record)
    return records, failed


# -- statistics -------------------------------------------------------------------------
def iqm_with_ci(values: Iterable[float], seed: int = 0,
                reps: int = BOOTSTRAP_REPS) -> Estimate:
    """IQM over runs and its 95 % percentile-bootstrap CI (runs resampled); NaNs dropped."""
    scores = np.asarray([v for v in values if v is not None and not math.isnan(v)],
                        dtype=float)
    if scores.size == 0:
        return NO_ESTIMATE
    if scores.size == 1:
        return float(scores[0]), float(scores[0]), float(scores[0]), 1
    rng = np.random.default_rng(seed)
    samples = scores[rng.integers(0, scores.size, size=(reps, scores.size))]
    low, high = np.percentile(trim_mean(samples, 0.25, axis=1), [2.5, 97.5])
    return float(trim_mean(scores, 0.25)), float(low), float(high), int(scores.size)


def mean_with_band(matrix: np.ndarray, seed: int = 0, reps: int = CURVE_REPS
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs (rows) per column and a 95 % bootstrap band (runs resampled)."""
    mean = matrix.mean(axis=0)
    if matrix.shape[0] == 1:
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    means = matrix[rng.integers(0, matrix.shape[0], size=(reps, matrix.shape[0]))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5], axis=0)
    return mean, low, high


def smoothed(values: np.ndarray, window: int = SMOOTH_EPISODES) -> np.ndarray:
    """Trailing mean over the last ``window`` episodes (fewer at the start); NaNs skipped."""
    out = np.full(values.shape, math.nan)
    for index in range(values.size):
        part = values[max(0, index - window + 1): index + 1]
        if not np.isnan(part).all():
            out[index] = np.nanmean(part)
    return out


def last_mean(values: np.ndarray, n: int = LAST_EPISODES) -> float:
    part = values[-n:]
    return math.nan if part.size == 0 or np.isnan(part).all() else float(np.nanmean(part))


def first_valid(values: np.ndarray) -> float:
    valid = values[~np.isnan(values)]
    return float(valid[0]) if valid.size else math.nan


def last_valid(values: np.ndarray) -> float:
    valid = values[~np.isnan(values)]
    return float(valid[-1]) if valid.size else math.nan


EVAL_METRICS = [  # (key in eval.json's metrics, header, scale, decimals)
    ("success_rate", "SR %", 100.0, 0),
    ("path_length", "PL m", 1.0, 2),
    ("elevation_cost", "EC", 1.0, 3),
    ("flip_rate", "flip %", 100.0, 0),
]
# Training metrics per run: (name, header, function of a run, decimals).
TRAIN_METRICS: list[tuple[str, str, Callable[[RunRecord], float], int]] = [
    ("final_return", f"return, last {LAST_EPISODES} episodes",
     lambda r: last_mean(r.returns), 1),
    ("final_training_success", f"training SR %, last {LAST_EPISODES} episodes",
     lambda r: 100 * last_mean(r.successes), 0),
    ("budget_saved", "budget saved %", lambda r: 100 * r.budget_saved, 1),
    ("budget_saved_success", "by successes %", lambda r: 100 * r.budget_saved_success, 1),
    ("budget_saved_failure", "by failures %", lambda r: 100 * r.budget_saved_failure, 1),
    ("k_first", "K_c first", lambda r: first_valid(r.trajectory_lengths), 0),
    ("k_last", "K_c last", lambda r: last_valid(r.trajectory_lengths), 0),
    ("k_rise", "K_c last - first",
     lambda r: last_valid(r.trajectory_lengths) - first_valid(r.trajectory_lengths), 0),
    ("entropy_first", "H first", lambda r: first_valid(r.entropies), 3),
    ("entropy_last", "H last", lambda r: last_valid(r.entropies), 3),
    ("entropy_drop", "H first - last",
     lambda r: first_valid(r.entropies) - last_valid(r.entropies), 3),
]


def runs_per_cell(records: Iterable[RunRecord]) -> dict[CellKey, list[RunRecord]]:
    """The runs grouped by cell, in the order given."""
    cells: dict[CellKey, list[RunRecord]] = defaultdict(list)
    for record in records:
        cells[record.key].append(record)
    return cells


def cell_estimates(records: list[RunRecord]) -> dict[CellKey, dict[str, Estimate]]:
    """Per cell, every metric as ``(IQM, low, high, seeds)``: the test metrics of
    ``eval.json`` (SR and flip rate in %) and the training metrics of ``summary.json``."""
    estimates = {}
    for key, runs in runs_per_cell(records).items():
        row: dict[str, Estimate] = {}
        evaluated = [r.evaluation["metrics"] for r in runs if r.evaluation]
        if evaluated:
            for metric, _, scale, _ in EVAL_METRICS:
                row[metric] = iqm_with_ci(math.nan if m.get(metric) is None
                                          else scale * m[metric] for m in evaluated)
        trained = [r for r in runs if r.returns.size]
        if trained:
            for metric, _, function, _ in TRAIN_METRICS:
                row[metric] = iqm_with_ci(function(r) for r in trained)
        estimates[key] = row
    return estimates


def fmt(estimate: Estimate | None, decimals: int) -> str:
    """``IQM [low, high]`` of an estimate; ``(n=1)`` for one seed; ``n/a`` without value."""
    if estimate is None or math.isnan(estimate[0]):
        return "n/a"
    point, low, high, n = estimate
    if n < 2:
        return f"{point:.{decimals}f} (n=1)"
    return f"{point:.{decimals}f} [{low:.{decimals}f}, {high:.{decimals}f}]"


# -- what the profile plans, and what is missing ----------------------------------------
@functools.cache
def reproduce_module():
    """``examples/reproduce.py`` (the grid this page reports on), imported on first use."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import reproduce

    return reproduce


def planned_seeds(profile: str, results: Path) -> dict[CellKey, list[int]] | None:
    """Seeds per cell that ``examples/reproduce.py --profile <profile>`` runs (None when the
    profile is not one of reproduce.py's)."""
    reproduce = reproduce_module()
    if profile not in reproduce.PROFILES:
        return None
    plan: dict[CellKey, list[int]] = defaultdict(list)
    for run in reproduce.build_runs(profile, results):
        terrain, reward = split_env(run.env_id)
        plan[(run.algo, terrain, run.method, reward)].append(run.seed)
    return dict(plan)


def seed_ranges(seeds: Iterable[int]) -> str:
    """``[0, 1, 2, 5]`` -> ``"s0-2, s5"``."""
    seeds = sorted(seeds)
    parts, start = [], None
    for index, seed in enumerate(seeds):
        if start is None:
            start = seed
        if index + 1 == len(seeds) or seeds[index + 1] != seed + 1:
            parts.append(f"s{start}" if start == seed else f"s{start}-{seed}")
            start = None
    return ", ".join(parts)


def algo_rank(algo: str) -> int:
    return ALGO_ORDER.index(algo) if algo in ALGO_ORDER else len(ALGO_ORDER)


def cell_order(key: CellKey) -> tuple:
    """Arrival cells first, then the paper's reward, then PointMaze; by algorithm, terrain,
    method."""
    algo, terrain, method, reward = key
    method_rank = METHOD_ORDER.index(method) if method in METHOD_ORDER else len(METHOD_ORDER)
    return ({"arrival": 0, "paper": 1}.get(reward, 2), terrain.startswith("PointMaze"),
            algo_rank(algo), terrain, method_rank, method)


def done_seeds(records: list[RunRecord]) -> dict[CellKey, list[int]]:
    done: dict[CellKey, list[int]] = defaultdict(list)
    for record in records:
        done[record.key].append(record.seed)
    return done


def continue_commands(profile: str) -> list[str]:
    return [f"python examples/reproduce.py --profile {profile}   # finished runs are skipped",
            f"python examples/reproduce.py --profile {profile} --backend ray   "
            "# the same on a Ray cluster",
            f"python examples/reproduce.py --profile {profile} --dry-run --workers 2   "
            "# what is left and its projected cost",
            f"python examples/report.py --profile {profile}   # then regenerate this page"]


def table_head(*columns: str) -> list[str]:
    """A markdown table's header row and its separator, one ``---`` per column."""
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]


def progress_table(profile: str, plan: dict[CellKey, list[int]] | None,
                   records: list[RunRecord]) -> list[str]:
    """Per cell: seeds done of planned and the missing ones."""
    done = done_seeds(records)
    keys = sorted(set(done) | set(plan or {}), key=cell_order)
    lines = table_head("algorithm", "env", "reward", "method", "seeds done / planned",
                       "missing")
    for key in keys:
        algo, terrain, method, reward = key
        have = sorted(set(done.get(key, [])))
        want = sorted(set((plan or {}).get(key, [])))
        missing = sorted(set(want) - set(have))
        planned = str(len(want)) if plan is not None else "?"
        lines.append(f"| {algo} | {terrain} | {reward or '-'} | {label(method)} | "
                     f"{len(have)} / {planned} | {seed_ranges(missing) or '-'} |")
    return lines


def progress_summary(plan: dict[CellKey, list[int]] | None, records: list[RunRecord]
                     ) -> tuple[int, int, dict[str, tuple[int, int]]]:
    """Runs done, runs planned, and per algorithm (done, planned), over planned cells."""
    done = {(r.key, r.seed) for r in records}
    per_algo: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    if plan is None:
        for record in records:
            per_algo[record.algo][0] += 1
        return len(records), 0, {a: (d, p) for a, (d, p) in per_algo.items()}
    for key, seeds in plan.items():
        for seed in seeds:
            per_algo[key[0]][1] += 1
            per_algo[key[0]][0] += (key, seed) in done
    total_done = sum(d for d, _ in per_algo.values())
    total = sum(p for _, p in per_algo.values())
    return total_done, total, {a: (d, p) for a, (d, p) in per_algo.items()}


# -- verdicts ---------------------------------------------------------------------------
def verdict(cce: Estimate, baseline: Estimate, higher_is_better: bool) -> str:
    """Compare two estimates by their 95 % CIs: ``supported`` (CCE better, no overlap),
    ``contradicted`` (CCE worse, no overlap) or ``not resolved`` (overlap)."""
    if math.isnan(cce[0]) or math.isnan(baseline[0]):
        return "not resolved: no value for one side"
    better = cce[1] > baseline[2] if higher_is_better else cce[2] < baseline[1]
    worse = cce[2] < baseline[1] if higher_is_better else cce[1] > baseline[2]
    if better:
        return "supported: the 95 % CIs do not overlap"
    if worse:
        return "contradicted: CCE is worse and the 95 % CIs do not overlap"
    if cce[0] == baseline[0]:
        return "not resolved: the CIs overlap and the IQMs are equal"
    leaning = (cce[0] > baseline[0]) == higher_is_better
    return ("not resolved: the CIs overlap; the IQMs "
            f"{'favour' if leaning else 'go against'} CCE")


def comparable_verdict(cce: Estimate, baseline: Estimate, margin: float) -> str:
    """For a claim of *no* difference: a separation of the CIs contradicts it; overlap
    supports it only if every difference the two CIs allow is within ``margin`` (two wide
    intervals overlap without showing that the methods are alike)."""
    if math.isnan(cce[0]) or math.isnan(baseline[0]):
        return "not resolved: no value for one side"
    if cce[1] > baseline[2]:
        return "contradicted: CCE is better and the 95 % CIs do not overlap"
    if cce[2] < baseline[1]:
        return "contradicted: CCE is worse and the 95 % CIs do not overlap"
    widest = max(cce[2] - baseline[1], baseline[2] - cce[1])
    if widest <= margin:
        return f"supported: the 95 % CIs overlap and differ by at most {widest:g} <= {margin:g}"
    return (f"not resolved: the 95 % CIs overlap but allow a difference of {widest:g} "
            f"> {margin:g}")


def sign_verdict(estimate: Estimate) -> str:
    """For a claim that a per-run change is positive: its CI above 0, below 0, or across."""
    if math.isnan(estimate[0]):
        return "not resolved: no value"
    if estimate[1] > 0:
        return "supported: the 95 % CI is above 0"
    if estimate[2] < 0:
        return "contradicted: the 95 % CI is below 0"
    return "not resolved: the 95 % CI includes 0"


@dataclass(frozen=True)
class Claim:
    """One claim of the paper, tested per algorithm (and reward) where data exists."""

    ident: str
    source: str
    text: str
    terrain: str
    metric: str
    decimals: int
    kind: str = "better"  # "better", "comparable" (no difference) or "positive" (CCE alone)
    margin: float = 0.0  # "comparable": the largest difference that still counts as none
    higher_is_better: bool = True
    baselines: tuple[str, ...] = HUSKY_BASELINES
    paper: str = ""


CLAIMS = [
    Claim("T1-even", "Table I", "CCE has a higher test success rate than fixed 200, fixed 300 "
          "and fixed 300 + max entropy on even terrain", "HuskyEven", "success_rate", 0,
          paper="SR 84 % vs 32 / 65 / 58 %"),
    Claim("T1-uneven", "Table I", "CCE has a higher test success rate than the fixed-length "
          "baselines on uneven terrain", "HuskyUneven", "success_rate", 0,
          paper="SR 72 % vs 8 / 31 / 28 %"),
    Claim("T2", "Table I", "CCE has a higher test success rate than the Ego-graph planner on "
          "uneven terrain", "HuskyUneven", "success_rate", 0, baselines=("ego-graph",),
          paper="SR 72 % vs 54 %"),
    Claim("T3-even", "Table I", "CCE's successful test paths are shorter than the fixed-length "
          "baselines' on even terrain", "HuskyEven", "path_length", 2,
          higher_is_better=False, paper="PL 11.62 m vs 25.58 / 18.75 / 22.47 m"),
    Claim("T3-uneven", "Table I", "CCE's successful test paths on uneven terrain are shorter "
          "than fixed 300's, fixed 300 + max entropy's and Ego-graph's (the paper's fixed 200 "
          "is shorter still: not claimed)", "HuskyUneven", "path_length", 2,
          higher_is_better=False, baselines=("fixed-300", "fixed-300-maxent", "ego-graph"),
          paper="PL 16.28 m vs 32.44 / 41.32 / 20.36 m"),
    Claim("T4", "Table I", "CCE has a lower elevation cost than every baseline and Ego-graph on "
          "uneven terrain", "HuskyUneven", "elevation_cost", 3, higher_is_better=False,
          baselines=(*HUSKY_BASELINES, "ego-graph"),
          paper="EC 1.985 vs 3.116 / 2.236 / 3.163 / 2.189"),
]
TERRAINS = (("HuskyEven", "even", 180), ("HuskyUneven", "uneven", 200))  # and CCE's k0
CLAIMS += [
    Claim(f"F1-{short}", f"Fig. {short}-training (fig:{short}_training)", "CCE converges to a "
          f"higher cumulative reward than every fixed-length baseline ({short} terrain; return "
          f"of the last {LAST_EPISODES} training episodes)", terrain, "final_return", 1,
          paper="every algorithm, curves only")
    for terrain, short, _ in TERRAINS]
CLAIMS += [
    Claim(f"F2-{short}", f"Fig. {short}-training (fig:{short}_training)", "CCE saves more of "
          f"the training sample budget than fixed 300 and fixed 300 + max entropy ({short} "
          "terrain; fixed 200 saves comparably, the paper says)", terrain, "budget_saved", 1,
          baselines=("fixed-300", "fixed-300-maxent"), paper="bar plots, every algorithm")
    for terrain, short, _ in TERRAINS]
CLAIMS += [
    Claim(f"F3-{short}", f"Fig. {short}-training (fig:{short}_training)", "CCE's saving comes "
          "from reaching goals, fixed 200's from flip-overs: CCE saves more budget by "
          f"successful episodes than fixed 200 ({short} terrain; implied by the caption)",
          terrain, "budget_saved_success", 1, baselines=("fixed-200",),
          paper="caption, no number")
    for terrain, short, _ in TERRAINS]
CLAIMS += [
    Claim(f"K1-{short}", "Sec. IV text", f"CCE's K_c rises over training ({short} terrain; "
          "K_c at the last episode - at the first)", terrain, "k_rise", 0, kind="positive",
          baselines=(), paper=f"{k0} -> 300 in every run")
    for terrain, short, k0 in TERRAINS]
CLAIMS += [
    Claim(f"K2-{short}", "Sec. III premise", "the policy entropy of CCE runs falls over "
          f"training, so K_c rises ({short} terrain; H at the first episode - at the last)",
          terrain, "entropy_drop", 3, kind="positive", baselines=(),
          paper="premise of eq. 5, no number")
    for terrain, short, _ in TERRAINS]
CLAIMS += [
    Claim("P1", "Fig. PointMaze (fig:pointmaze)", "CCE attains higher training performance "
          f"than fixed 100, fixed 280 and fixed 280 + max entropy on PointMaze-Medium (return "
          f"of the last {LAST_EPISODES} episodes)", "PointMazeMedium", "final_return", 3,
          baselines=POINTMAZE_BASELINES, paper="curves, 5 trials"),
    Claim("P2", "Fig. PointMaze (fig:pointmaze)", "CCE performs comparably to the baselines on "
          f"PointMaze-Large (return of the last {LAST_EPISODES} episodes)", "PointMazeLarge",
          "final_return", 3, kind="comparable", margin=COMPARABLE_RETURN_MARGIN,
          baselines=POINTMAZE_BASELINES,
          paper="curves, 5 trials"),
]


VERDICT_WORDS = ("supported", "contradicted", "not resolved", "no data yet")


def claim_lines(claim: Claim, estimates: dict[CellKey, dict[str, Estimate]],
                records: list[RunRecord], plan: dict[CellKey, list[int]] | None
                ) -> list[tuple[str, str]]:
    """One ``(verdict word, line)`` per algorithm and reward that the plan or the data has
    for the claim's terrain."""
    done = done_seeds(records)
    combos = {(k[0], k[3]) for k in set(plan or {}) | set(done)
              if k[1] == claim.terrain and k[2] == "cce"}
    out = []

    def counts(key: CellKey) -> tuple[int, str]:
        have = len(set(done.get(key, [])))
        return have, (str(len(set(plan[key]))) if plan and key in plan else "?")

    def planner_key(reward: str | None) -> CellKey | None:
        candidates = [k for k in set(done) | set(plan or {}) if k[0] == "ego-graph"
                      and k[1] == claim.terrain]
        same = [k for k in candidates if k[3] == reward]
        return (same or sorted(candidates, key=str) or [None])[0]

    for algo, reward in sorted(combos, key=lambda c: cell_order((c[0], "", "", c[1]))):
        who = f"{algo}" + (f", {REWARD_LABEL[reward]}" if reward else "")
        cce_key = (algo, claim.terrain, "cce", reward)
        keys = {"cce": cce_key}
        for baseline in claim.baselines:
            keys[baseline] = (planner_key(reward) if baseline == "ego-graph"
                              else (algo, claim.terrain, baseline, reward))
        missing = {m: k for m, k in keys.items() if k is None or counts(k)[0] < MIN_SEEDS}
        seeds_text = ", ".join(f"{label(m)} {counts(k)[0]}/{counts(k)[1]}"
                               for m, k in keys.items() if k is not None)
        if "cce" in missing or len(missing) == len(keys):
            out.append(("no data yet", f"  - {who}: **no data yet** (seeds done/planned: "
                                       f"{seeds_text}; a verdict needs {MIN_SEEDS})"))
            continue
        cce = estimates.get(cce_key, {}).get(claim.metric, NO_ESTIMATE)
        if cce[3] < MIN_SEEDS:
            out.append(("not resolved", f"  - {who}: **not resolved**: {claim.metric} is "
                        f"defined for {cce[3]} of CCE's {counts(cce_key)[0]} runs (PL needs "
                        "a successful test trial)"))
            continue
        if (claim.metric == "elevation_cost" and "success_rate" in estimates.get(cce_key, {})
                and estimates[cce_key]["success_rate"][0] == 0):
            out.append(("not resolved", f"  - {who}: **not resolved**: CCE's policies reached no "
                        "goal, and a robot that hardly moves climbs nothing (EC "
                        f"{fmt(cce, claim.decimals)})"))
            continue
        cce_text = f"CCE {fmt(cce, claim.decimals)}"
        if claim.kind == "positive":
            word_text = sign_verdict(cce)
            extra = ""
            if claim.metric == "k_rise":
                row = estimates[cce_key]
                extra = (f" (K_c {fmt(row.get('k_first'), 0)} -> "
                         f"{fmt(row.get('k_last'), 0)})")
            elif claim.metric == "entropy_drop":
                row = estimates[cce_key]
                extra = (f" (H {fmt(row.get('entropy_first'), 3)} -> "
                         f"{fmt(row.get('entropy_last'), 3)})")
            word = word_text.split(":")[0]
            out.append((word, f"  - {who}: **{word}**{word_text[len(word):]}; {cce_text}"
                              f"{extra}"))
            continue
        parts, words = [], []
        for method, key in keys.items():
            if method == "cce":
                continue
            if method in missing:
                have, want = counts(key) if key else (0, "?")
                parts.append(f"{label(method)}: no data yet ({have}/{want} seeds)")
                words.append("no data yet")
                continue
            base = estimates.get(key, {}).get(claim.metric, NO_ESTIMATE)
            text = (comparable_verdict(cce, base, claim.margin) if claim.kind == "comparable"
                    else verdict(cce, base, claim.higher_is_better))
            words.append(text.split(":")[0])
            parts.append(f"{label(method)} {fmt(base, claim.decimals)}: {words[-1]}")
        if "contradicted" in words:
            word = "contradicted"
        elif all(w == "supported" for w in words):
            word = "supported"
        elif all(w in ("supported", "no data yet") for w in words):
            word = "no data yet"  # what decides it is a baseline still to be run
        else:
            word = "not resolved"
        out.append((word, f"  - {who}: **{word}**: {cce_text} vs " + "; ".join(parts)))
    return out


def verdict_section(estimates: dict[CellKey, dict[str, Estimate]], records: list[RunRecord],
                    plan: dict[CellKey, list[int]] | None) -> tuple[list[str], dict[str, int]]:
    """The claims, one verdict line per algorithm (and reward) each; and the counts."""
    lines, tally = [], dict.fromkeys(VERDICT_WORDS, 0)
    for claim in CLAIMS:
        results = claim_lines(claim, estimates, records, plan)
        if not results:
            continue
        lines.append(f"- **{claim.ident}: {claim.text}.** {claim.source}; paper: {claim.paper}.")
        for word, line in results:
            tally[word] += 1
            lines.append(line)
    return lines, tally


# -- tables -----------------------------------------------------------------------------
def navigation_table(estimates: dict[CellKey, dict[str, Estimate]],
                     done: dict[CellKey, list[int]]) -> list[str]:
    """Test metrics (paper Table I) per Husky cell with an evaluation."""
    lines = table_head("reward", "terrain", "algorithm", "method", "seeds", "SR %", "PL m", "EC",
                       "flip %", "paper (REINFORCE) SR / PL / EC")
    keys = [k for k in estimates if k[3] is not None and "success_rate" in estimates[k]]
    if not keys:
        return ["*(No evaluated run yet.)*"]
    for key in sorted(keys, key=lambda k: (cell_order(k)[0], k[1], cell_order(k)[2:])):
        algo, terrain, method, reward = key
        row = estimates[key]
        paper = PAPER_TABLE.get((terrain, method))
        paper_text = " / ".join("-" if v is None else str(v) for v in paper) if paper else ""
        metrics = " | ".join(fmt(row[m], d) for m, _, _, d in EVAL_METRICS)
        lines.append(f"| {reward} | {terrain} | {algo} | {label(method)} | "
                     f"{len(done.get(key, []))} | {metrics} | {paper_text} |")
    return lines


def training_table(estimates: dict[CellKey, dict[str, Estimate]],
                   done: dict[CellKey, list[int]], pointmaze: bool) -> list[str]:
    names = ["final_return", "final_training_success", "budget_saved", "budget_saved_success",
             "budget_saved_failure"]
    headers = {m: h for m, h, _, _ in TRAIN_METRICS}
    decimals = {m: d for m, _, _, d in TRAIN_METRICS}
    keys = [k for k in estimates if "final_return" in estimates[k]
            and k[1].startswith("PointMaze") == pointmaze]
    if not keys:
        return ["*(No finished training run yet.)*"]
    lines = table_head("env", "reward", "algorithm", "method", "seeds",
                       *(headers[m] for m in names))
    for key in sorted(keys, key=cell_order):
        algo, terrain, method, reward = key
        row = estimates[key]
        lines.append(f"| {terrain} | {reward or '-'} | {algo} | {label(method)} | "
                     f"{len(done.get(key, []))} | "
                     + " | ".join(fmt(row[m], 3 if pointmaze and m == "final_return"
                                      else decimals[m]) for m in names) + " |")
    return lines


def schedule_table(estimates: dict[CellKey, dict[str, Estimate]],
                   done: dict[CellKey, list[int]]) -> list[str]:
    """K_c and the policy entropy at the first and last episode (IQM over seeds)."""
    keys = [k for k in estimates if "k_first" in estimates[k]]
    if not keys:
        return ["*(No finished training run yet.)*"]
    lines = table_head("env", "reward", "algorithm", "method", "seeds", "K_c first -> last",
                       "H first -> last", "H first - last")
    for key in sorted(keys, key=cell_order):
        algo, terrain, method, reward = key
        row = estimates[key]
        lines.append(f"| {terrain} | {reward or '-'} | {algo} | {label(method)} | "
                     f"{len(done.get(key, []))} | {fmt(row['k_first'], 0)} -> "
                     f"{fmt(row['k_last'], 0)} | {fmt(row['entropy_first'], 3)} -> "
                     f"{fmt(row['entropy_last'], 3)} | {fmt(row['entropy_drop'], 3)} |")
    return lines


def first_episode(flags: np.ndarray) -> int | None:
    """The 1-based number of the first episode where ``flags`` holds, or None."""
    hits = np.flatnonzero(flags)
    return int(hits[0]) + 1 if hits.size else None


def episode_range(episodes: list[int]) -> str:
    """``median [min, max] (n)`` of episode numbers; ``never`` when there are none."""
    if not episodes:
        return "never"
    return (f"{np.median(episodes):g} [{min(episodes)}, {max(episodes)}] "
            f"({len(episodes)})")


def onset_table(records: list[RunRecord]) -> list[str]:
    """Per CCE cell, when K_c first reaches T (an episode that is one trajectory, updated
    on at its end) against when the policy first reaches the goal in training: CCE reads a
    fall in entropy as confidence, whatever caused it."""
    cells = runs_per_cell(r for r in records if r.method == "cce"
                          and r.trajectory_lengths.size and r.max_episode_steps)
    if not cells:
        return ["*(No finished CCE run yet.)*"]
    lines = table_head("env", "reward", "algorithm", "seeds", "K_c first >= T at episode",
                       "first success at episode", "seeds with K_c >= T before any success")
    for key in sorted(cells, key=cell_order):
        algo, terrain, _, reward = key
        runs = cells[key]
        reach = [first_episode(r.trajectory_lengths >= r.max_episode_steps) for r in runs]
        success = [first_episode(r.successes == 1) for r in runs]
        # K_c is set at an episode's start, so reaching T in the episode of the first success
        # still came before it.
        before = sum(k is not None and (s is None or k <= s)
                     for k, s in zip(reach, success, strict=True))
        lines.append(f"| {terrain} | {reward or '-'} | {algo} | {len(runs)} | "
                     f"{episode_range([k for k in reach if k is not None])} | "
                     f"{episode_range([s for s in success if s is not None])} | "
                     f"{before} of {len(runs)} |")
    return lines


# -- figures ----------------------------------------------------------------------------
def curve_on_samples(runs: list[RunRecord], attribute: str, scale: float = 1.0,
                     points: int = 120) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Each run's smoothed per-episode ``attribute`` on a common samples-used grid, up to the
    most samples any run used, and the samples up to which every run was still training.

    A run whose episodes ran out earlier (successes end episodes early, so the seeds that
    learn are the thrifty ones) holds its final value beyond its end: dropping it instead
    would leave only the seeds that did not learn on the right of the curve."""
    usable = [r for r in runs if r.samples_used.size and not np.isnan(getattr(r, attribute)).all()]
    if not usable:
        return None
    start = max(float(r.samples_used[0]) for r in usable)
    end = max(float(r.samples_used[-1]) for r in usable)
    every_run_until = min(float(r.samples_used[-1]) for r in usable)
    grid = np.linspace(start, max(end, start), points)
    rows = []
    for run in usable:
        values = smoothed(scale * getattr(run, attribute))
        valid = ~np.isnan(values)
        rows.append(np.interp(grid, run.samples_used[valid], values[valid]))  # holds the ends
    return grid, np.stack(rows), every_run_until


def draw_curves(axis, runs: list[RunRecord], attribute: str, scale: float = 1.0,
                by_samples: bool = True, legend: bool = False, methods: list[str] | None = None
                ) -> bool:
    """Mean over seeds per method with a 95 % bootstrap band; False when nothing drawn. On
    the samples axis the curve is dashed where some seed's training had ended (it holds its
    final value there)."""
    drawn = False
    for method in rank({r.method for r in runs} if methods is None else methods, METHOD_ORDER):
        mine = [r for r in runs if r.method == method]
        if by_samples:
            curve = curve_on_samples(mine, attribute, scale)
            if curve is None:
                continue
            x, matrix, every_run_until = curve
            solid = int(np.searchsorted(x, every_run_until, side="right"))
        else:
            mine = [r for r in mine if not np.isnan(getattr(r, attribute)).all()]
            if not mine:
                continue
            length = min(getattr(r, attribute).size for r in mine)
            matrix = np.stack([scale * getattr(r, attribute)[:length] for r in mine])
            x = np.arange(1, length + 1)
            solid = x.size
        mean, low, high = mean_with_band(matrix)
        color = METHOD_COLOR.get(method)
        axis.plot(x[:solid], mean[:solid], color=color, lw=1.5,
                  label=f"{label(method)} (n={len(matrix)})")
        if solid < x.size:  # dashed from the last solid point on, so the two pieces join
            axis.plot(x[max(solid - 1, 0):], mean[max(solid - 1, 0):], color=color, lw=1.0,
                      ls="--")
        axis.fill_between(x, low, high, color=color, alpha=0.15, lw=0)
        drawn = True
    axis.grid(alpha=0.3)
    if legend and drawn:
        axis.legend(fontsize=7, loc="best")
    return drawn


def finish_panel(axis: plt.Axes, drawn: bool, xlabel: str | None) -> None:
    """A grid figure's panel: say so where no run is finished; x label on the bottom row."""
    if not drawn:
        axis.text(0.5, 0.5, "no finished run yet", ha="center", va="center",
                  transform=axis.transAxes, color="gray")
    if xlabel is not None:
        axis.set_xlabel(xlabel)
    axis.tick_params(labelsize=7)


def plot_training(records: list[RunRecord], reward: str, path: Path) -> bool:
    """Success rate and return over training, against samples used: one row per
    algorithm, for each terrain a success-rate and a return panel."""
    runs = [r for r in records if r.reward == reward and r.returns.size]
    algos = rank({r.algo for r in runs}, ALGO_ORDER)
    terrains = sorted({r.terrain for r in runs})
    if not runs:
        return False
    columns = [(t, value) for t in terrains for value in ("successes", "returns")]
    figure, axes = plt.subplots(len(algos), len(columns), squeeze=False,
                                figsize=(3.6 * len(columns), 2.7 * len(algos) + 0.6))
    for row, algo in enumerate(algos):
        for column, (terrain, value) in enumerate(columns):
            axis = axes[row, column]
            mine = [r for r in runs if (r.algo, r.terrain) == (algo, terrain)]
            drawn = draw_curves(axis, mine, value, 100.0 if value == "successes" else 1.0,
                                legend=value == "successes")
            what = "success rate %" if value == "successes" else "return"
            if value == "successes":  # one 0-100 scale in every row: an all-zero row reads 0 %
                axis.set_ylim(-3, 103)
            axis.set_title(f"{algo}, {terrain}: {what}", fontsize=9)
            finish_panel(axis, drawn, "training samples used" if row == len(algos) - 1
                         else None)
    figure.suptitle(f"Training on the Husky, {REWARD_LABEL[reward]}: trailing mean over "
                    f"{SMOOTH_EPISODES} episodes, mean over seeds, 95 % bootstrap band",
                    fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return True


def plot_schedule(records: list[RunRecord], path: Path) -> bool:
    """CCE's K_c per episode and every method's policy entropy, per algorithm and reward."""
    runs = [r for r in records if r.group == "husky" and r.returns.size]
    rows = sorted({(r.algo, r.reward) for r in runs if r.method == "cce"},
                  key=lambda c: cell_order((c[0], "", "", c[1])))
    if not rows:
        return False
    terrains = sorted({r.terrain for r in runs})
    columns = [(t, value) for t in terrains for value in ("trajectory_lengths", "entropies")]
    figure, axes = plt.subplots(len(rows), len(columns), squeeze=False,
                                figsize=(3.6 * len(columns), 2.5 * len(rows) + 0.6))
    for i, (algo, reward) in enumerate(rows):
        for j, (terrain, value) in enumerate(columns):
            axis = axes[i, j]
            mine = [r for r in runs if (r.algo, r.reward, r.terrain) == (algo, reward, terrain)]
            methods = ["cce"] if value == "trajectory_lengths" else None
            drawn = draw_curves(axis, mine, value, by_samples=False, methods=methods,
                                legend=value == "entropies")
            if drawn and value == "trajectory_lengths":
                axis.axhline(300, color="gray", ls="--", lw=0.8, label="the paper's final K_c")
                axis.axhline(400, color="black", ls=":", lw=0.8,
                             label="T = 400 (above: one trajectory per episode)")
                axis.legend(fontsize=6, loc="best")
            what = "CCE's K_c" if value == "trajectory_lengths" else "policy entropy H"
            axis.set_title(f"{algo} ({reward}), {terrain}: {what}", fontsize=8)
            finish_panel(axis, drawn, "episode" if i == len(rows) - 1 else None)
    figure.suptitle("CCE's schedule: K_c rises as the entropy falls (mean over seeds, 95 % "
                    "bootstrap band)", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return True


def plot_budget_saved(estimates: dict[CellKey, dict[str, Estimate]], path: Path) -> bool:
    """Budget saved (IQM, 95 % CI) per method; hatched: the part saved by successes."""
    keys = [k for k in estimates if k[3] is not None and "budget_saved" in estimates[k]
            and not math.isnan(estimates[k]["budget_saved"][0])]
    if not keys:
        return False
    panels = sorted({(k[0], k[3], k[1]) for k in keys},
                    key=lambda p: cell_order((p[0], p[2], "", p[1])))
    columns = min(4, len(panels))
    rows = math.ceil(len(panels) / columns)
    figure, axes = plt.subplots(rows, columns, squeeze=False,
                                figsize=(3.4 * columns, 2.9 * rows))
    for axis, (algo, reward, terrain) in zip(axes.flat, panels, strict=False):
        methods = rank({k[2] for k in keys if (k[0], k[3], k[1]) == (algo, reward, terrain)},
                       METHOD_ORDER)
        cells = [estimates[(algo, terrain, m, reward)] for m in methods]
        x = np.arange(len(methods))
        points = np.array([c["budget_saved"][0] for c in cells])
        errors = np.array([[c["budget_saved"][0] - c["budget_saved"][1] for c in cells],
                           [c["budget_saved"][2] - c["budget_saved"][0] for c in cells]])
        axis.bar(x, points, yerr=errors, capsize=3,
                 color=[METHOD_COLOR.get(m, "tab:gray") for m in methods])
        by_success = np.array([c["budget_saved_success"][0] for c in cells])
        if not np.isnan(by_success).all():
            axis.bar(x, np.nan_to_num(by_success), width=0.4, color="none", edgecolor="black",
                     hatch="//", label="of which by successful episodes")
            axis.legend(fontsize=6, loc="upper left")
        top = np.nanmax([c["budget_saved"][2] for c in cells])
        axis.set_ylim(0, 1.35 * top if top > 0 else 1.0)  # room for the legend
        axis.set_xticks(x, [label(m) for m in methods], rotation=25, ha="right", fontsize=7)
        axis.set_title(f"{algo} ({reward}), {terrain}", fontsize=8)
        axis.set_ylabel("% of budget saved", fontsize=8)
        axis.grid(alpha=0.3, axis="y")
    for axis in list(axes.flat)[len(panels):]:
        axis.set_visible(False)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return True


def plot_pointmaze(records: list[RunRecord], path: Path) -> bool:
    runs = [r for r in records if r.group == "pointmaze" and r.returns.size]
    if not runs:
        return False
    mazes = sorted({r.terrain for r in runs}, reverse=True)  # Medium, then Large
    figure, axes = plt.subplots(1, len(mazes), squeeze=False, figsize=(4.5 * len(mazes), 3.3))
    for axis, maze in zip(axes[0], mazes, strict=True):
        draw_curves(axis, [r for r in runs if r.terrain == maze], "returns", legend=True)
        axis.set_title(f"REINFORCE, {maze}", fontsize=9)
        axis.set_xlabel("training samples used")
        axis.set_ylabel(f"return (trailing mean, {SMOOTH_EPISODES} episodes)", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return True


def plot_test_paths(records: list[RunRecord], terrain: str, path: Path) -> bool:
    """Top-down paths of test trial 0 (same terrain, start and goal) per method: REINFORCE
    under the arrival reward where there is one, and the planner."""
    from cce_envs.plotting import plot_paths
    from cce_envs.terrain import flat_height_map, uneven_height_map

    candidates = [r for r in records if r.terrain == terrain and r.evaluation
                  and r.evaluation.get("episodes") and r.evaluation["episodes"][0].get("path")]
    learned = [r for r in candidates if r.algo != "ego-graph"]
    if not learned:
        return False
    algo, reward = min({(r.algo, r.reward) for r in learned},
                       key=lambda c: cell_order((c[0], "", "", c[1])))
    chosen_runs = [r for r in candidates if r.algo == "ego-graph"
                   or (r.algo, r.reward) == (algo, reward)]
    seed = min(r.seed for r in chosen_runs if r.algo != "ego-graph")
    chosen = {r.method: r for r in sorted(chosen_runs, key=lambda r: r.name) if r.seed == seed}
    methods = rank(chosen, METHOD_ORDER)
    trial = chosen[methods[0]].evaluation["episodes"][0]
    terrain_seed = trial.get("terrain_seed")
    height_map = flat_height_map() if terrain_seed is None else uneven_height_map(terrain_seed)
    figure = plt.figure(figsize=(5.5, 5.5))
    axis = figure.add_subplot()
    plot_paths(height_map, [chosen[m].evaluation["episodes"][0]["path"] for m in methods],
               goals=[trial["goal"]], labels=[label(m) for m in methods], ax=axis)
    # plot_paths draws three lines per path (path, start, end) in the default colour cycle:
    # give each method its colour of the other figures, then rebuild the legend.
    lines = axis.get_lines()
    for index, method in enumerate(methods):
        for line in lines[3 * index: 3 * index + 3]:
            line.set_color(METHOD_COLOR.get(method, "black"))
    axis.legend(loc="best", fontsize="small")
    axis.set_title(f"{terrain}: test trial 0 of seed {seed}, {algo} ({reward})"
                   + (f", terrain {terrain_seed}" if terrain_seed is not None else ""),
                   fontsize=9)
    figure.colorbar(axis.images[0], ax=axis, shrink=0.7, label="height (m)")
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return True


def draw_figures(records: list[RunRecord], estimates: dict[CellKey, dict[str, Estimate]],
                 figures: Path) -> dict[str, bool]:
    """Every figure, into ``figures``; stale figures of this script are deleted."""
    figures.mkdir(parents=True, exist_ok=True)
    written = {
        "training_arrival": plot_training(records, "arrival",
                                          figures / FIGURES["training_arrival"]),
        "training_paper": plot_training(records, "paper", figures / FIGURES["training_paper"]),
        "budget": plot_budget_saved(estimates, figures / FIGURES["budget"]),
        "schedule": plot_schedule(records, figures / FIGURES["schedule"]),
        "pointmaze": plot_pointmaze(records, figures / FIGURES["pointmaze"]),
    }
    for terrain in ("HuskyEven", "HuskyUneven"):
        written[f"paths_{terrain}"] = plot_test_paths(records, terrain,
                                                      figures / FIGURES[f"paths_{terrain}"])
    for key, name in FIGURES.items():
        if not written.get(key):
            (figures / name).unlink(missing_ok=True)
    for name in OLD_FIGURES:
        (figures / name).unlink(missing_ok=True)
    return written


# -- the page ---------------------------------------------------------------------------
DEVIATIONS = """\
- **Simulator.** PyBullet with the Clearpath Husky URDF from `pybullet_data` on procedural
  heightfields (2 m hills plus steep 1.5-2 m rocks, relief capped at 4 m), not the authors'
  Unity world; absolute numbers are not comparable, the comparison between methods is what
  is replicated. Ground friction 1.0 (Bullet's 0.5 lets the robot stall on rocks); wheel
  friction tuned so that `(v, omega)` is tracked (DESIGN.md).
- **Reward: the grid's main cells use the arrival reward.** The paper's reward, as written,
  pays more for parking at the half-way peak of `r_dist` facing the goal (~2 per step until
  T) than for arriving, since success ends the episode: scripted policies score about 211
  driving to the goal, 409 turning to face it and 778 driving half-way and stopping (even,
  20 seeds, `python examples/scripted_returns.py`). `reward="arrival"`
  (`cce/HuskyEvenArrival-v0`, `cce/HuskyUnevenArrival-v0`) keeps every per-step term and pays,
  at the step that reaches the goal, the goal's per-step reward `r_max` for the steps left to
  T (drive 1057, park 778): arriving, and arriving sooner, maximises the return. The
  paper's reward stays as a REINFORCE control (5 seeds; the `paper` cells). See
  `cce_envs.husky.HuskyNavigationEnv`.
- **Budget saved, split.** Every early end saves budget, a flip-over as much as an arrival:
  the tables give the share saved by successful episodes and by the others (flip-over,
  leaving the region) separately; they add up to the total per run.
- **Entropy sign and floor.** The paper's eq. 4 writes the Gaussian entropy with a leading
  minus; we use the differential entropy `0.5 log((2 pi e)^N det Sigma)`, so that K grows as
  the policy becomes confident, as the paper intends. REINFORCE and PPO measure it from 0
  (eq. 5 exactly, `--entropy-floor 0`); K_c is clipped to >= 1.
- **Policy head.** The network outputs a per-state mean and log-std (the paper's "mean and
  covariance", l.175), the log-std bounded to [-5, 2] and starting at 0.4, where the clipped
  Gaussian's entropy peaks, so H_c cannot rise above H_0 (the paper's remedy, l.192).
- **Which entropy.** The entropy that drives K_c is that of the *clipped* Gaussian the env
  actually receives (`clip(u, -1, 1)`: atoms at the bounds plus the density inside, closed
  form), averaged over a reservoir of 256 states seen so far (probe states, measured by the
  wrapper at every episode start). The paper does not say over which states; the authors'
  code uses a grid over the state bounds or the last state. SAC reports the tanh-Gaussian
  entropy (closed-form Gaussian part plus a sampled log-Jacobian), never below the entropy at
  its log-std clamp.
- **Heading observation.** The paper's `zeta_goal` is unsigned in [0, pi]; a memoryless
  policy cannot tell left from right with it, so we use the signed heading error in
  [-pi, pi].
- **REINFORCE estimator.** Discounted reward-to-go with a critic that bootstraps where K_c
  cuts a trajectory or T truncates it, not the paper's eq. 2 (average-reward, immediate
  reward only), which cannot credit a goal-only reward such as the arrival bonus, and at lr
  1e-4 moved K_c by < 10 steps in 150 episodes where reward-to-go moved it by 40-100.
- **No update on no signal.** While every reward a run has seen is one value (before the
  first success of a sparse task), REINFORCE and PPO skip the policy step and SAC takes no
  gradient step: every episode end is a boundary, and updates on signal-free trajectories
  collapsed the entropy before the goal was found. Advantages are scaled by a running std of
  the informative ones, never normalised per trajectory. (REINFORCE's defaults have since
  become unscaled advantages inside a KL trust region, `--norm-adv none --max-kl 0.01`; the
  grid's REINFORCE cells keep the update they began with, `--norm-adv running --max-kl 0`.)
- **PPO.** The rollout is exactly the trajectory between two boundaries ("PPO adaptively
  changes the size of its buffer"); minibatches of 64, so the work per sample does not depend
  on K; GAE bootstraps at cuts and truncations.
- **SAC.** Standard SAC on the paper's network (white noise, the entropy bonus in the critic
  targets, batch 256, lr 3e-4), with "adaptively change the size of the replay buffer"
  implemented as a capacity of 10 x K_c transitions (resized when K_c changes); 5 seeds (its
  runs cost ~40x a REINFORCE run), the paper 8-10.
- **K_c has no upper clip.** eq. 5 exactly (k_min 1, no k_max): once the entropy has fallen
  far enough K_c passes T = 400, and an episode is then a single trajectory (the paper
  reports K_c ending at 300 in every run, below T).
- **Max-entropy coefficient.** Not given in the paper; we use 0.01.
- **Ego-graph.** Our own implementation of the classical elevation-aware planner
  (`cce_envs.ego_graph`: constant-`(v, omega)` arcs scored by elevation gradient, slope and
  progress), with privileged access to the height map; not the authors' code.
- **Test protocol.** 100 trials per run with goals exactly 10 m away; on uneven terrain every
  trial is on its own held-out terrain (seeds 10000-10999; training draws from 0-9999, one
  terrain per training run, a new start and goal every episode), and the trials of
  evaluation seeds 10000 + s, s = 0..9, use the 1000 test terrains once each, so CIs over
  seeds include the variation across terrains. Deterministic policy mean.
- **Metrics.** PL is the 3-D distance driven over successful trials; EC is the Euclidean norm
  of the chassis' height changes between consecutive 0.1 s control steps (m), averaged over
  all trials; a flip is a tilt beyond 75 deg.
- **Statistics.** The paper reports one mean per method (100 trials of one policy, it seems);
  we train 10 seeds (SAC 5, the paper's reward 5) and report the IQM over seeds with 95 %
  bootstrap CIs, and a verdict only where the CIs separate.
- **PointMaze.** Episodes are not given in the paper; the grid runs 100 on Medium and 30 on
  Large (T 2000 / 10000), REINFORCE with lr 0.01, a 256-256 policy and reward-to-go (the
  reward is 1 at the goal only), CCE k0 100, alpha 50000 / 100000, 5 seeds. Everything else
  is the script's default (these cells ran after issue 8): a state-dependent std, unscaled
  advantages in a KL trust region of 0.01, normalised observations.
- **PointMaze's alpha.** The paper's alpha fits a policy whose entropy hardly moves: K_c
  going from 100 to 280 at alpha 50000 means H_c / H_0 fell from 1 to 0.9964. Ours falls
  by a tenth or more once the first success is learned from, so K_c passes T (K_c last, in
  the schedule table) and CCE then makes one update per episode, at the episode's end.
"""


def figure_block(written: dict[str, bool], key: str, relative: Path, caption: str) -> list[str]:
    if not written.get(key):
        return [f"*({caption}: no data yet.)*", ""]
    return [f"![{caption}]({(relative / FIGURES[key]).as_posix()})", "", f"*{caption}*", ""]


@dataclass
class Report:
    """Everything the page and the brief are made of."""

    profile: str
    records: list[RunRecord]
    failed: list[str]
    plan: dict[CellKey, list[int]] | None
    estimates: dict[CellKey, dict[str, Estimate]]
    verdict_lines: list[str]
    tally: dict[str, int]


def build_report(profile: str, results: Path) -> Report:
    runs_dir = results / profile / "runs"
    records, failed = load_runs(runs_dir) if runs_dir.is_dir() else ([], [])
    plan = planned_seeds(profile, results)
    estimates = cell_estimates(records)
    lines, tally = verdict_section(estimates, records, plan)
    return Report(profile, records, failed, plan, estimates, lines, tally)


def brief(report: Report, figure_path: str, page_path: str) -> str:
    """The "Results in brief" block (markdown, a handful of lines and the main figure)."""
    done, total, per_algo = progress_summary(report.plan, report.records)
    progress = ", ".join(f"{a} {d}/{p}" for a, (d, p) in
                         sorted(per_algo.items(), key=lambda item: algo_rank(item[0])))
    tally = report.tally
    lines = [f"**Results in brief** (generated by `python examples/report.py --profile "
             f"{report.profile} --brief`; details: [{page_path}]({page_path}))",
             "",
             f"- Grid `{report.profile}`: {done} of {total or '?'} runs done ({progress}); "
             f"IQM over seeds [95 % bootstrap CI]."
             + (f" {len(report.failed)} run(s) failed." if report.failed else ""),
             f"- The paper's claims, one verdict per claim and algorithm: "
             f"{tally['supported']} supported, {tally['contradicted']} contradicted, "
             f"{tally['not resolved']} not resolved, {tally['no data yet']} with no data yet."]
    est = report.estimates
    for reward in ("arrival", "paper"):
        parts = []
        for key in sorted((k for k in est if k[2] == "cce" and k[3] == reward
                           and "success_rate" in est[k]), key=cell_order):
            algo, terrain = key[0], key[1]
            baselines = {m: est[(algo, terrain, m, reward)]["success_rate"]
                         for m in HUSKY_BASELINES
                         if "success_rate" in est.get((algo, terrain, m, reward), {})}
            best = max(baselines, key=lambda m: baselines[m][0]) if baselines else None
            parts.append(f"{algo} {terrain.removeprefix('Husky').lower()} "
                         f"{fmt(est[key]['success_rate'], 0)}"
                         + (f" vs {label(best)} {fmt(baselines[best], 0)}" if best else ""))
        if parts:
            lines.append(f"- Test success rate %, {REWARD_LABEL[reward]}, CCE vs the best "
                         "fixed-length baseline: " + "; ".join(parts) + ".")
    planner = [f"{k[1].removeprefix('Husky').lower()} {fmt(est[k]['success_rate'], 0)}"
               for k in sorted(est) if k[0] == "ego-graph" and "success_rate" in est[k]]
    if planner:
        lines.append("- Ego-graph planner, test success rate %: " + "; ".join(planner) + ".")
    budget = [f"{k[0]} {k[1].removeprefix('Husky').lower()} ({k[3]}) "
              f"{fmt(est[k]['budget_saved'], 0)} (by successes "
              f"{fmt(est[k]['budget_saved_success'], 0)})"
              for k in sorted(est, key=cell_order)
              if k[2] == "cce" and k[3] is not None and "budget_saved" in est[k]]
    if budget:
        lines.append("- Budget saved by CCE %: " + "; ".join(budget) + ".")
    schedule = [f"{k[0]} {k[1].removeprefix('Husky').lower()} ({k[3]}) "
                f"{est[k]['k_first'][0]:.0f} -> {est[k]['k_last'][0]:.0f}"
                for k in sorted(est, key=cell_order)
                if k[2] == "cce" and k[3] is not None and "k_first" in est[k]]
    if schedule:
        lines.append("- CCE's K_c, first -> last episode (IQM): " + "; ".join(schedule) + ".")
    maze = []
    for key in sorted((k for k in est if k[1].startswith("PointMaze") and k[2] == "cce"
                       and "final_return" in est[k]), key=cell_order):
        baselines = {m: est[(key[0], key[1], m, None)]["final_return"]
                     for m in POINTMAZE_BASELINES
                     if "final_return" in est.get((key[0], key[1], m, None), {})}
        best = max(baselines, key=lambda m: baselines[m][0]) if baselines else None
        maze.append(f"{key[1].removeprefix('PointMaze')} {fmt(est[key]['final_return'], 2)}"
                    + (f" vs {label(best)} {fmt(baselines[best], 2)}" if best else ""))
    if maze:
        lines.append(f"- PointMaze (REINFORCE), return of the last {LAST_EPISODES} training "
                     "episodes, CCE vs the best baseline: " + "; ".join(maze) + ".")
    if not report.records:
        lines.append("- No run has finished yet: every verdict waits for data.")
    lines += ["", f"![Training curves, arrival reward]({figure_path})"]
    return "\n".join(lines)


def grid_wall_seconds(invocations: list[dict]) -> float:
    """The wall time the grid has run: the union of its invocations' intervals, so that
    grids started side by side on one machine are not counted twice."""
    timestamp_format = reproduce_module().TIMESTAMP_FORMAT
    intervals, unplaced = [], 0.0
    for invocation in invocations:
        wall = invocation.get("wall_seconds", 0.0)
        try:
            start = time.mktime(time.strptime(invocation["started"], timestamp_format))
        except (KeyError, TypeError, ValueError):
            unplaced += wall  # no start time logged: counted as if it ran alone
            continue
        intervals.append((start, start + wall))
    total, reach = 0.0, -math.inf
    for start, end in sorted(intervals):
        total += max(0.0, end - max(start, reach))
        reach = max(reach, end)
    return total + unplaced


def grid_progress(report: Report, invocations: list[dict[str, Any]]) -> list[str]:
    """The "Grid progress" section's lines: runs done of planned, wall time, failures, and
    the commands that continue the grid (or rerun a run, once it is complete)."""
    done_runs, total, per_algo = progress_summary(report.plan, report.records)
    progress = ", ".join(f"{a} {d} of {p}" for a, (d, p) in
                         sorted(per_algo.items(), key=lambda item: algo_rank(item[0])))
    complete = report.plan is not None and done_runs == total and not report.failed
    return [
        (f"- Runs done: {done_runs} of {total} planned ({progress})." if report.plan
         is not None else f"- Runs done: {done_runs} (profile `{report.profile}` is not one "
         "of reproduce.py's: planned runs unknown)."),
        (f"- Grid wall time{'' if complete else ' so far'}: "
         f"{grid_wall_seconds(invocations) / 3600:.2f} h over {len(invocations)} "
         "invocation(s)." if invocations else "- Grid wall time: not logged."),
        (f"- Failed (see their `error.txt`; rerunning the grid retries them): "
         f"{', '.join(report.failed)}." if report.failed else "- Failed runs: none."),
        ("- The grid is complete. To rerun a run, delete its folder under "
         f"`results/{report.profile}/runs/`, then:" if complete else
         "- To continue (the seeds still missing per cell are listed at the end of this page):"),
        "",
        "```bash",
        *continue_commands(report.profile),
        "```",
    ]


def write_page(report: Report, output: Path, grid_log: Path | None = None) -> Path:
    """docs/results.md, docs/results.json and docs/figures/ from a :class:`Report`."""
    output.mkdir(parents=True, exist_ok=True)
    figures = output / "figures"
    written = draw_figures(report.records, report.estimates, figures)
    relative = Path("figures")
    done = done_seeds(report.records)
    profile = report.profile
    invocations = (json.loads(grid_log.read_text())["invocations"]
                   if grid_log is not None and grid_log.exists() else [])
    figure_path = (relative / FIGURES[MAIN_FIGURE]).as_posix()
    page = [
        f"# Results: the `{profile}` profile",
        "",
        f"Generated by `python examples/report.py --profile {profile}` from the committed run "
        f"folders of `python examples/reproduce.py --profile {profile}` "
        f"(`results/{profile}/runs/`); do not edit by hand.",
        "",
        brief(report, figure_path, "results.md"),
        "",
        "## Grid progress",
        "",
        *grid_progress(report, invocations),
        "",
        "## Verdict per claim of the paper",
        "",
        f"Per claim, per algorithm and reward: **supported** (CCE's 95 % CI and the baseline's "
        f"do not overlap, in the paper's direction), **contradicted** (they do not overlap the "
        f"other way), **not resolved** (they overlap), **no data yet** (fewer than "
        f"{MIN_SEEDS} finished seeds in a cell). A claim of no difference (P2) is supported "
        f"only if the CIs overlap and allow no gap larger than {COMPARABLE_RETURN_MARGIN:g} "
        "in return (overlapping wide CIs do not show that two methods are alike). "
        "A claim against several baselines is "
        "supported only if it is supported against each, contradicted if contradicted against "
        "any. The paper's numbers are REINFORCE's; its text says the same holds for PPO and "
        "SAC.",
        "",
        *(report.verdict_lines or ["*(No claim has a cell in this profile.)*"]),
        "",
        "## Navigation on held-out terrain (paper Table I)",
        "",
        "IQM over seeds [95 % CI] of each run's 100 test trials. PL over successful trials only.",
        "",
        *navigation_table(report.estimates, done),
        "",
        *figure_block(written, "paths_HuskyEven", relative,
                      "HuskyEven: test trial 0 of one seed, per method, over the height map"),
        *figure_block(written, "paths_HuskyUneven", relative,
                      "HuskyUneven: test trial 0 of one seed, per method, over the height map"),
        "## Training (paper Figs. even/uneven training)",
        "",
        *figure_block(written, "training_arrival", relative,
                      "Training success rate and return against the samples used, arrival "
                      f"reward (trailing mean over {SMOOTH_EPISODES} episodes; mean over seeds, "
                      "95 % bootstrap band; dashed where a seed's episodes had run out and it "
                      "holds its final value)"),
        *figure_block(written, "training_paper", relative,
                      "The same under the paper's reward (the control)"),
        *training_table(report.estimates, done, pointmaze=False),
        "",
        *figure_block(written, "budget", relative,
                      "Share of the training sample budget saved (IQM, 95 % CI); hatched: the "
                      "part saved by episodes that reached the goal"),
        "## CCE's schedule: K_c and the policy entropy over training",
        "",
        *figure_block(written, "schedule", relative,
                      "CCE's K_c and every method's policy entropy per episode"),
        *schedule_table(report.estimates, done),
        "",
        "When K_c first reaches T (so that CCE updates once per episode, at its end) against "
        "when the policy first reaches the goal in training; median [min, max] episode over "
        "the seeds where it happened (how many):",
        "",
        *onset_table(report.records),
        "",
        "## PointMaze (paper Fig. PointMaze)",
        "",
        *training_table(report.estimates, done, pointmaze=True),
        "",
        *figure_block(written, "pointmaze", relative,
                      "PointMaze training return against the samples used (REINFORCE; dashed "
                      "where a seed's episodes had run out and it holds its final value)"),
        "## Deviations from the paper",
        "",
        DEVIATIONS,
        "## Runs done per cell",
        "",
        *progress_table(profile, report.plan, report.records),
        "",
    ]
    page_path = output / "results.md"
    page_path.write_text("\n".join(page))
    (output / "results.json").write_text(json.dumps(results_json(report.estimates), indent=1)
                                         + "\n")
    return page_path


def results_json(estimates: dict[CellKey, dict[str, Estimate]]) -> dict[str, dict[str, list]]:
    """``{"<algo> / <terrain> / <method>[ / <reward>]": {metric: [iqm, low, high, n]}}``;
    SR, flip rate and budget shares in %, a value that does not exist as null."""
    def clean(value: float) -> float | None:
        return None if math.isnan(value) else round(value, 6)

    return {cell_name(key): {metric: [clean(v) for v in estimate[:3]] + [int(estimate[3])]
                             for metric, estimate in estimates[key].items()}
            for key in sorted(estimates, key=cell_order)}


README_BRIEF_START = "<!-- results brief: generated by python examples/report.py --readme -->"
README_BRIEF_END = "<!-- end of results brief -->"


def replace_between_markers(path: Path, start: str, end: str, text: str) -> None:
    """Put ``text`` between the lines ``start`` and ``end`` of ``path`` (each there once)."""
    content = path.read_text()
    if content.count(start) != 1 or content.count(end) != 1:
        raise SystemExit(f"{path}: needs the lines {start!r} and {end!r} once each")
    head, rest = content.split(start)
    _, tail = rest.split(end)
    path.write_text(f"{head}{start}\n{text.strip()}\n{end}{tail}")


def replace_readme_brief(readme: Path, text: str) -> None:
    """Put ``text`` between the README's brief markers (both must be there, once)."""
    replace_between_markers(readme, README_BRIEF_START, README_BRIEF_END, text)


def readme_brief(report: Report, output: Path) -> str:
    """The brief, with the page and figure paths as the README (at the root) links them."""
    output = output.resolve()
    base = output.relative_to(ROOT) if output.is_relative_to(ROOT) else output
    return brief(report, (base / "figures" / FIGURES[MAIN_FIGURE]).as_posix(),
                 (base / "results.md").as_posix())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 2)[2])
    parser.add_argument("--profile", default="full",
                        help="the reproduce.py profile to report (default: full)")
    parser.add_argument("--results", type=Path, default=ROOT / "results",
                        help="where reproduce.py wrote its runs (results/<profile>/runs)")
    parser.add_argument("--output", type=Path, default=None,
                        help="folder for results.md and results.json (figures go to its "
                             "figures/); default: docs/ for the full profile, "
                             "docs/<profile>/ for the others")
    parser.add_argument("--brief", action="store_true",
                        help="print the 'Results in brief' block for the README and exit "
                             "(writes nothing)")
    parser.add_argument("--readme", type=Path, nargs="?", const=ROOT / "README.md",
                        default=None,
                        help="also replace the brief between the README's "
                             f"'{README_BRIEF_START}' and '{README_BRIEF_END}' lines")
    args = parser.parse_args(argv)
    if args.output is None:  # the full grid's page is docs/results.md; no profile overwrites it
        args.output = ROOT / "docs" if args.profile == "full" else ROOT / "docs" / args.profile
    runs_dir = args.results / args.profile / "runs"
    if not runs_dir.is_dir():  # a grid that has started has this folder, even if no run is done
        parser.error(f"no runs at {runs_dir}: run examples/reproduce.py --profile "
                     f"{args.profile} first")
    report = build_report(args.profile, args.results)
    if args.brief:
        print(readme_brief(report, args.output))
        return 0
    page = write_page(report, args.output, grid_log=args.results / args.profile / "grid.json")
    if args.readme is not None:
        replace_readme_brief(args.readme, readme_brief(report, args.output))
    done, total, _ = progress_summary(report.plan, report.records)
    print(f"wrote {page}, results.json and figures/ from {done} of {total or '?'} planned runs "
          f"({len(report.records)} finished)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
