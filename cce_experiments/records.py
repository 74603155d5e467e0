"""What the report knows of a finished run, and the runs grouped into cells.

Cells are named ``<algo> / <terrain> / <method>[ / <reward>]``: the terrain without the
reward suffix (``HuskyEven``, ``HuskyUneven``, ``PointMazeMedium``, ...) and, for every Husky
cell, ``arrival`` (``cce/Husky*Arrival-v0``, the full grid's main cells) or ``paper`` (the
paper's reward, ``cce/HuskyEven-v0`` and ``cce/HuskyUneven-v0``). The Ego-graph planner's
cells carry the reward of the env it was evaluated in; its test metrics do not depend on it.

Records are read only from the small files every run folder commits (``run.json``,
``summary.json``, ``eval.json``, ``done``: :mod:`cce_experiments.formats`), so the report
works on a fresh clone and on a grid that is still running.

Example:
    >>> split_env("cce/HuskyEvenArrival-v0"), split_env("cce/PointMazeLarge-v0")
    (('HuskyEven', 'arrival'), ('PointMazeLarge', None))
    >>> cell_name(("reinforce", "HuskyEven", "cce", "paper"))
    'reinforce / HuskyEven / cce / paper'
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cce_experiments import formats
from cce_experiments.paper import HUSKY_T, POINTMAZE_LEARNING_RATE
from cce_experiments.plan import (
    ALPHA_SWEEP,
    HUSKY_METHODS,
    POINTMAZE_METHODS,
    PROFILES,
    Run,
    build_runs,
    read_finished_run,
    run_of_record,
)
from cce_experiments.stats import (
    LAST_EPISODES,
    Estimate,
    first_valid,
    iqms_with_ci,
    last_mean,
    last_valid,
)

CellKey = tuple[str, str, str, str | None]  # algo, terrain, method, reward (None: PointMaze)


ALGO_ORDER = ["reinforce", "reinforce-defaults", "reinforce-no-trust-region", "ppo", "sac",
              "ego-graph"]
# Several REINFORCEs ran: the grid's first (the paper's lr 1e-4 and network; on PointMaze its
# lr 0.01, see algo_label), algos/reinforce.py at its own defaults, and on UMaze only the
# PointMaze candidate without a trust region; every table, figure and verdict line names which.
ALGO_LABEL = {"reinforce": "REINFORCE (paper lr 1e-4)",
              "reinforce-defaults": "REINFORCE (script defaults)",
              "reinforce-no-trust-region": "REINFORCE (paper lr 0.01, no trust region)",
              "ppo": "PPO", "sac": "SAC", "ego-graph": "Ego-graph (planner)"}

REWARD_LABEL = {"arrival": "arrival reward", "paper": "paper's reward", None: ""}

METHOD_ORDER = ["ego-graph", "fixed-300-maxent", "fixed-200", "fixed-300", "fixed-400",
                "fixed-100", "fixed-280", "fixed-280-maxent",
                *(f"cce-alpha{alpha}" for alpha in ALPHA_SWEEP), "cce"]

METHOD_LABEL = {"ego-graph": "Ego-graph (planner)", "fixed-300-maxent": "fixed 300 + max entropy",
                "fixed-200": "fixed 200", "fixed-300": "fixed 300",
                f"fixed-{HUSKY_T}": f"fixed {HUSKY_T} (K = T)", "fixed-100": "fixed 100",
                "fixed-280": "fixed 280", "fixed-280-maxent": "fixed 280 + max entropy",
                "cce": "CCE"}
METHOD_LABEL |= {f"cce-alpha{alpha}": f"CCE alpha {alpha}" for alpha in ALPHA_SWEEP}
# The baselines each claim of the paper is tested against: the grid's methods but CCE; and
# K = T, CCE's limit at the paper's alpha, where a learner has its cells.
HUSKY_BASELINES = tuple(method for method in HUSKY_METHODS if method != "cce")
FIXED_T = f"fixed-{HUSKY_T}"
POINTMAZE_BASELINES = tuple(method for method in POINTMAZE_METHODS if method != "cce")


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


def method_label(method: str) -> str:
    """What the pages call a method: ``fixed-300-maxent`` -> ``fixed 300 + max entropy``."""
    return METHOD_LABEL.get(method, method)


def algo_label(algo: str, terrain: str = "") -> str:
    """The learner's name on the page; PointMaze's REINFORCE ran at the paper's PointMaze
    learning rate, not its Husky one."""
    if algo == "reinforce" and terrain.startswith("PointMaze"):
        return f"REINFORCE (paper lr {POINTMAZE_LEARNING_RATE:g})"
    return ALGO_LABEL.get(algo, algo)


def in_order(items: Iterable[str], order: list[str]) -> list[str]:
    """``items`` sorted by their place in ``order``, the others after them, by name."""
    return sorted(items, key=lambda x: (order.index(x) if x in order else len(order), x))


def algo_rank(algo: str) -> int:
    return ALGO_ORDER.index(algo) if algo in ALGO_ORDER else len(ALGO_ORDER)


def cell_order(key: CellKey) -> tuple:
    """Arrival cells first, then the paper's reward, then PointMaze; by algorithm, terrain,
    method."""
    algo, terrain, method, reward = key
    method_rank = METHOD_ORDER.index(method) if method in METHOD_ORDER else len(METHOD_ORDER)
    return ({"arrival": 0, "paper": 1}.get(reward, 2), terrain.startswith("PointMaze"),
            algo_rank(algo), terrain, method_rank, method)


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
    budget: float = math.nan  # E x T, the training samples the run may use
    evaluation: dict | None = None

    @property
    def key(self) -> CellKey:
        return (self.algo, self.terrain, self.method, self.reward)


def load_training(record: RunRecord, summary: dict) -> None:
    """Per-episode curves of ``summary.json`` (format: :mod:`cce_experiments.formats`, whose
    reader has checked every value read here)."""
    episodes = summary["per_episode"]
    record.returns = np.asarray(episodes["return"], dtype=float)
    record.trajectory_lengths = np.asarray(episodes["trajectory_length"], dtype=float)
    record.entropies = np.asarray(
        [math.nan if h is None else h for h in episodes["policy_entropy"]], dtype=float)
    record.successes = np.asarray(
        [math.nan if ok is None else float(ok) for ok in episodes["success"]], dtype=float)
    samples = episodes.get("samples_used") or np.cumsum(episodes["length"]).tolist()
    record.samples_used = np.asarray(samples, dtype=float)
    record.budget_saved = float(summary.get("budget_saved", math.nan))
    record.budget_saved_success = float(summary.get("budget_saved_success", math.nan))
    record.budget_saved_failure = float(summary.get("budget_saved_failure", math.nan))
    steps = summary.get("args", {}).get("max_episode_steps")
    record.max_episode_steps = None if steps is None else int(steps)
    budget = summary.get("budget")
    if budget is None and steps is not None:
        budget = len(record.returns) * int(steps)
    record.budget = math.nan if budget is None else float(budget)


def planned_runs(runs_dir: Path) -> dict[str, Run] | None:
    """The plan's runs by name for ``<results>/<profile>/runs`` when ``profile`` is one of
    the grid's (None otherwise)."""
    profile = runs_dir.parent.name
    if profile not in PROFILES:
        return None
    return {run.name: run for run in build_runs(profile, runs_dir.parent.parent)}


def load_runs(runs_dir: Path, plan: dict[str, Run] | None = None
              ) -> tuple[list[RunRecord], list[str], list[str]]:
    """The finished runs under ``runs_dir`` (a ``done`` marker), the names of the failed
    ones (an ``error.txt`` and no ``done``), and the finished ones left out, each as
    ``"<path>: <why>"``. Runs still going are none of these; hidden folders are not runs.

    A finished run is left out (never counted) when a file it must hold is missing or does
    not read back (a field of the wrong kind: ``budget_saved: null``, ``seed: "zero"``, a
    number beyond a float's range), or when its files name another run than its folder's:
    :func:`cce_experiments.plan.read_finished_run` checks them against ``plan`` (by default
    :func:`planned_runs`; a folder the plan does not name is left out too) or, for a profile
    the grid does not know, against the folder's own ``run.json``.
    """
    plan = planned_runs(runs_dir) if plan is None else plan
    records, failed, unreadable = [], [], []
    for folder in sorted(p for p in runs_dir.iterdir()
                         if p.is_dir() and not p.name.startswith(".")):
        if not formats.is_done(folder):
            if formats.has_error(folder):
                failed.append(folder.name)
            continue
        if plan is not None:
            run = plan.get(folder.name)
            if run is None:
                unreadable.append(f"{folder}: not a run of the {runs_dir.parent.name!r} "
                                  "profile's plan (no planned run has this name): a copy or a "
                                  "renamed run? Rename or remove it")
                continue
        else:
            try:
                run = run_of_record(formats.load_run_record(folder), folder)
            except (formats.UnreadableFileError, FileNotFoundError) as error:
                unreadable.append(str(error))
                continue
        finished = read_finished_run(run, folder)
        if finished.problems:
            unreadable.append("; ".join(f"{folder}/{problem}" for problem in finished.problems))
            continue
        terrain, reward = split_env(run.env_id)
        record = RunRecord(name=run.name, group=run.group, algo=run.algo, terrain=terrain,
                           reward=reward, method=run.method, seed=run.seed)
        if finished.summary is not None:
            load_training(record, finished.summary)
        if finished.evaluation is not None:
            record.evaluation = finished.evaluation
        records.append(record)
    return records, failed, unreadable

# -- sample efficiency ------------------------------------------------------------------------
SUCCESS_WINDOW = 10  # episodes of the trailing training success rate
SUCCESS_LEVEL = 0.8  # "learned": the trailing success rate first reaches 80 %


def late_success(successes: np.ndarray, episodes: int) -> float:
    """Share of the last ``episodes`` training episodes that reached the goal (an episode
    without a success flag counts as a failure; 0 for a run with no episode).

    >>> late_success(np.array([0.0, 1.0, 1.0, np.nan]), 3), late_success(np.zeros(0), 50)
    (0.6666666666666666, 0.0)
    """
    flags = np.nan_to_num(np.asarray(successes, dtype=float))[-episodes:]
    return float(flags.mean()) if flags.size else 0.0


def first_success_episode(successes: np.ndarray) -> int | None:
    """0-based index of the first episode that reached the goal, or None."""
    hits = np.flatnonzero(np.nan_to_num(successes) == 1)
    return int(hits[0]) if hits.size else None


def first_window_episode(successes: np.ndarray, window: int = SUCCESS_WINDOW,
                         level: float = SUCCESS_LEVEL) -> int | None:
    """0-based index of the first episode at which the success rate over the trailing
    ``window`` episodes (a full window: the first ``window - 1`` episodes cannot count)
    reaches ``level``, or None. An episode without a success flag counts as a failure."""
    flags = np.nan_to_num(np.asarray(successes, dtype=float))
    if flags.size < window:
        return None
    rates = np.convolve(flags, np.ones(window), mode="valid") / window
    # The window's mean of 0/1 flags is a multiple of 1/window: compare with a tolerance so
    # that 8 of 10 reaches 0.8 whatever the rounding of the sum.
    hits = np.flatnonzero(rates >= level - 1e-9)
    return int(hits[0]) + window - 1 if hits.size else None


def samples_to(record: RunRecord, episode: int | None) -> tuple[float, bool]:
    """Training samples used up to and including ``episode`` and False; the budget and True
    (censored: the least the run could have needed) when it never got there."""
    if episode is None:
        return record.budget, True
    return float(record.samples_used[episode]), False


def samples_first_success(record: RunRecord) -> tuple[float, bool]:
    return samples_to(record, first_success_episode(record.successes))


def samples_to_level(record: RunRecord) -> tuple[float, bool]:
    return samples_to(record, first_window_episode(record.successes))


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
    ("samples_first_success", "samples to the first success",
     lambda r: samples_first_success(r)[0], 0),
    ("samples_to_80", f"samples to {100 * SUCCESS_LEVEL:.0f} %",
     lambda r: samples_to_level(r)[0], 0),
]
# Metrics whose value can be censored at the budget: the function that says so per run. A
# censored run never got there; its value, the budget, is the least it could have needed.
CENSORED = {"samples_first_success": lambda r: samples_first_success(r)[1],
            "samples_to_80": lambda r: samples_to_level(r)[1]}
# Which way is better, for every metric that methods are compared on: a comparison's
# probability of improvement reads P(CCE better) in this direction.
HIGHER_IS_BETTER = {"success_rate": True, "path_length": False, "elevation_cost": False,
                    "flip_rate": False, "final_return": True, "final_training_success": True,
                    "budget_saved": True, "budget_saved_success": True,
                    "samples_first_success": False, "samples_to_80": False}


def runs_per_cell(records: Iterable[RunRecord]) -> dict[CellKey, list[RunRecord]]:
    """The runs grouped by cell, in the order given."""
    cells: dict[CellKey, list[RunRecord]] = defaultdict(list)
    for record in records:
        cells[record.key].append(record)
    return cells


def cell_values(records: list[RunRecord]) -> dict[CellKey, dict[str, list[float]]]:
    """Per cell, every metric's value per run, in the runs' order: the test metrics of
    ``eval.json`` (SR and flip rate in %) and the training metrics of ``summary.json``; a
    value that does not exist (PL without a successful trial) is NaN."""
    values: dict[CellKey, dict[str, list[float]]] = {}
    for key, runs in runs_per_cell(records).items():
        row: dict[str, list[float]] = {}
        evaluated = [r.evaluation["metrics"] for r in runs if r.evaluation]
        if evaluated:
            for metric, _, scale, _ in EVAL_METRICS:
                row[metric] = [math.nan if m.get(metric) is None else scale * m[metric]
                               for m in evaluated]
        trained = [r for r in runs if r.returns.size]
        if trained:
            for metric, _, function, _ in TRAIN_METRICS:
                row[metric] = [function(r) for r in trained]
        values[key] = row
    return values


def cell_censoring(records: list[RunRecord]) -> dict[CellKey, dict[str, list[bool]]]:
    """Per cell and censorable metric, for each run in :func:`cell_values`' order, whether it
    never got there (its value is then the budget)."""
    return {key: {metric: [bool(censored(r)) for r in runs if r.returns.size]
                  for metric, censored in CENSORED.items()}
            for key, runs in runs_per_cell(records).items()}


def censored_counts(records: list[RunRecord]) -> dict[CellKey, dict[str, int]]:
    """Per cell, how many runs each censored metric counts at the budget."""
    return {key: {metric: sum(flags) for metric, flags in row.items()}
            for key, row in cell_censoring(records).items()}


def cell_estimates(records: list[RunRecord]) -> dict[CellKey, dict[str, Estimate]]:
    """Per cell, every metric of :func:`cell_values` as ``(IQM, low, high, seeds)``."""
    return {key: iqms_with_ci(row) for key, row in cell_values(records).items()}


def done_seeds(records: list[RunRecord]) -> dict[CellKey, list[int]]:
    done: dict[CellKey, list[int]] = defaultdict(list)
    for record in records:
        done[record.key].append(record.seed)
    return done


def planned_seeds(profile: str, results: Path) -> dict[CellKey, list[int]] | None:
    """Seeds per cell that ``examples/reproduce.py --profile <profile>`` runs (None when the
    profile is not one of the grid's)."""
    if profile not in PROFILES:
        return None
    plan: dict[CellKey, list[int]] = defaultdict(list)
    for run in build_runs(profile, results):
        terrain, reward = split_env(run.env_id)
        plan[(run.algo, terrain, run.method, reward)].append(run.seed)
    return dict(plan)
