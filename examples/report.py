"""Aggregate an experiment grid into tables, figures and ``docs/results.md``.

    python examples/report.py --profile quick [--output docs]

Statistics follow Agarwal et al. (2021) through ``rliable``: per method and terrain, the
interquartile mean (IQM) over seeds with a 95 % stratified-bootstrap confidence interval, for
success rate (SR), path length over successful test episodes (PL), elevation cost (EC), flip
rate and the share of the training sample budget saved. Learning curves show the mean over
seeds with a 95 % bootstrap band.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from rliable import library as rly
from rliable import metrics

from cce_wrappers.checkpoint import load_summary

ROOT = Path(__file__).resolve().parent.parent
BOOTSTRAP_REPS = 2000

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


@dataclass
class RunRecord:
    """What the report needs of one grid cell."""

    name: str
    group: str
    algo: str
    terrain: str  # short env name, e.g. HuskyUneven
    method: str
    seed: int
    returns: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trajectory_lengths: np.ndarray = field(default_factory=lambda: np.zeros(0))
    entropies: np.ndarray = field(default_factory=lambda: np.zeros(0))
    successes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    budget_saved: float = math.nan
    # The parts of budget_saved saved by successful and by failed episodes (summary.json
    # written before they existed: NaN, shown as n/a).
    budget_saved_success: float = math.nan
    budget_saved_failure: float = math.nan
    evaluation: dict | None = None


def load_training(record: RunRecord, summary: dict) -> None:
    """Per-episode curves from the training script's ``summary.json``
    (format: :mod:`cce_wrappers.checkpoint`)."""
    episodes = summary["per_episode"]
    record.returns = np.asarray(episodes["return"], dtype=float)
    record.trajectory_lengths = np.asarray(episodes["trajectory_length"], dtype=float)
    record.entropies = np.asarray(
        [math.nan if h is None else h for h in episodes["policy_entropy"]], dtype=float)
    record.successes = np.asarray(
        [math.nan if ok is None else float(ok) for ok in episodes["success"]], dtype=float)
    record.budget_saved = float(summary["budget_saved"])
    record.budget_saved_success = float(summary.get("budget_saved_success", math.nan))
    record.budget_saved_failure = float(summary.get("budget_saved_failure", math.nan))


def load_runs(runs_dir: Path) -> list[RunRecord]:
    records = []
    for folder in sorted(runs_dir.iterdir()):
        if not (folder / "done").exists():
            continue
        run = json.loads((folder / "run.json").read_text())
        record = RunRecord(name=run["name"], group=run["group"], algo=run["algo"],
                           terrain=run["env_id"].split("/")[-1].removesuffix("-v0"),
                           method=run["method"], seed=run["seed"])
        if (folder / "summary.json").exists():
            load_training(record, load_summary(folder))
        if (folder / "eval.json").exists():
            record.evaluation = json.loads((folder / "eval.json").read_text())
        records.append(record)
    return records


# -- statistics -------------------------------------------------------------------------
def interval_estimates(scores: np.ndarray, aggregate, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """rliable's stratified bootstrap of ``aggregate`` over ``scores`` (runs x tasks x ...):
    the point estimate and the (2, ...) 95 % interval."""
    with warnings.catch_warnings():
        # rliable 1.2 hands arch a RandomState through a deprecated argument; same result.
        warnings.filterwarnings("ignore", message="random_state is deprecated",
                                category=FutureWarning)
        point, interval = rly.get_interval_estimates(
            {"x": scores}, aggregate, reps=BOOTSTRAP_REPS,
            random_state=np.random.RandomState(seed))
    return point["x"], interval["x"]


def iqm_with_ci(values: list[float], seed: int = 0) -> tuple[float, float, float, int]:
    """IQM over runs and its 95 % stratified-bootstrap CI (one task); NaNs dropped."""
    scores = np.asarray([v for v in values if not math.isnan(v)], dtype=float)
    if scores.size == 0:
        return math.nan, math.nan, math.nan, 0
    if scores.size == 1:
        return float(scores[0]), float(scores[0]), float(scores[0]), 1
    point, interval = interval_estimates(
        scores[:, None], lambda x: np.array([metrics.aggregate_iqm(x)]), seed)
    return float(point[0]), float(interval[0, 0]), float(interval[1, 0]), int(scores.size)


def mean_curve_with_band(curves: list[np.ndarray], seed: int = 0
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs per episode, and a 95 % bootstrap band (runs resampled)."""
    length = min(len(c) for c in curves)
    matrix = np.stack([c[:length] for c in curves])  # (runs, episodes)
    if len(curves) == 1:
        return matrix[0], matrix[0], matrix[0]
    point, interval = interval_estimates(matrix[:, None, :], lambda x: np.mean(x, axis=0)[0],
                                         seed)
    return point, interval[0], interval[1]


METRICS = [  # (key in eval.json's metrics, header, scale, decimals)
    ("success_rate", "SR %", 100.0, 0),
    ("path_length", "PL m", 1.0, 2),
    ("elevation_cost", "EC", 1.0, 3),
    ("flip_rate", "flip %", 100.0, 0),
]


#: summary.json's budget shares: (RunRecord attribute, estimate key).
BUDGET_PARTS = [("budget_saved", "budget_saved"),
                ("budget_saved_success", "budget_saved_success"),
                ("budget_saved_failure", "budget_saved_failure")]
BUDGET_HEADER = "budget saved % | by successes % | by failures %"


def budget_estimates(runs: list[RunRecord]) -> dict[str, tuple[float, float, float, int]]:
    """IQM [95 % CI] over runs of the budget saved, in %, in all and by successes/failures."""
    return {key: iqm_with_ci([100.0 * getattr(r, attribute) for r in runs])
            for attribute, key in BUDGET_PARTS}


def fmt(estimate: tuple[float, float, float, int], decimals: int) -> str:
    """``IQM [low, high]`` of an :func:`iqm_with_ci` estimate."""
    point, low, high, n = estimate
    if math.isnan(point):
        return "n/a"
    text = f"{point:.{decimals}f} [{low:.{decimals}f}, {high:.{decimals}f}]"
    return text if n >= 2 else f"{point:.{decimals}f} (n={n})"


def method_rank(method: str) -> int:
    """Position of a method in tables and legends (unknown methods last)."""
    return METHOD_ORDER.index(method) if method in METHOD_ORDER else len(METHOD_ORDER)


def ordered(methods: set[str]) -> list[str]:
    return sorted(methods, key=method_rank)


def navigation_table(records: list[RunRecord]) -> tuple[str, dict]:
    """Markdown table of test metrics and budget saved; returns the estimates too."""
    cells: dict[tuple[str, str, str], list[RunRecord]] = defaultdict(list)
    for record in records:
        if record.group == "husky":
            cells[(record.algo if record.algo != "ego-graph" else "", record.terrain,
                   record.method)].append(record)
    estimates: dict[tuple[str, str, str], dict[str, tuple]] = {}
    lines = ["| algorithm | terrain | method | seeds | SR % | PL m | EC | flip % | "
             f"{BUDGET_HEADER} | paper SR / PL / EC |", "|" + "---|" * 12]
    algos = sorted({key[0] for key in cells if key[0]})
    for terrain in sorted({key[1] for key in cells}):
        for algo in algos:
            methods = {key[2] for key in cells if key[1] == terrain and key[0] in (algo, "")}
            for method in ordered(methods):
                runs = cells.get((algo, terrain, method)) or cells.get(("", terrain, method))
                # The planner is not trained: one row, whatever the number of algorithms.
                if not runs or (method == "ego-graph" and ("", terrain, method) in estimates):
                    continue
                row = {}
                for key, _, scale, _ in METRICS:
                    # None: undefined for this run (PL when no trial succeeded).
                    row[key] = iqm_with_ci([
                        math.nan if r.evaluation["metrics"][key] is None
                        else scale * r.evaluation["metrics"][key]
                        for r in runs if r.evaluation is not None])
                row.update(budget_estimates(runs))
                estimates[("" if method == "ego-graph" else algo, terrain, method)] = row
                # The reward variant (HuskyEvenArrival, ...) is compared with the paper too.
                paper = PAPER_TABLE.get((terrain.removesuffix("Arrival"), method)) \
                    if algo == "reinforce" else None
                paper_text = " / ".join("-" if v is None else str(v) for v in paper) \
                    if paper else ""
                metric_text = " | ".join(fmt(row[key], decimals)
                                         for key, _, _, decimals in METRICS)
                budget = " | ".join(fmt(row[key], 1) for _, key in BUDGET_PARTS) \
                    if method != "ego-graph" else "- | - | -"
                lines.append(f"| {algo if method != 'ego-graph' else '-'} | {terrain} | "
                             f"{METHOD_LABEL.get(method, method)} | {len(runs)} | "
                             f"{metric_text} | {budget} | {paper_text} |")
    return "\n".join(lines), estimates


def pointmaze_verdicts(records: list[RunRecord]) -> list[str]:
    """The paper's PointMaze claims: CCE learns better on Medium, no gain on Large."""
    lines = []
    for maze, claim in (("PointMazeMedium", "CCE reaches a higher return (paper: yes)"),
                        ("PointMazeLarge", "no gain from CCE (paper: comparable)")):
        runs = [r for r in records if r.group == "pointmaze" and r.terrain == maze]
        final = {m: iqm_with_ci([float(np.mean(r.returns[-10:])) for r in runs if r.method == m])
                 for m in {r.method for r in runs}}
        if "cce" not in final or len(final) < 2:
            continue
        best = max((m for m in final if m != "cce"), key=lambda m: final[m][0])
        result = verdict(final["cce"], final[best], higher_is_better=True)
        if maze == "PointMazeLarge":
            result = ("consistent with the paper's non-result" if result.startswith("not")
                      else f"differs from the paper's non-result: {result}")
        lines.append(f"- **{maze}: {claim}**, return of the last 10 episodes vs the best "
                     f"baseline ({METHOD_LABEL.get(best, best)}): {result}.")
    return lines


def training_table(records: list[RunRecord], group: str) -> str:
    """Per cell: final return, share of training episodes that succeeded, K_c first -> last."""
    cells: dict[tuple[str, str, str], list[RunRecord]] = defaultdict(list)
    for record in records:
        if record.group == group and record.returns.size:
            cells[(record.algo, record.terrain, record.method)].append(record)
    lines = ["| algorithm | env | method | seeds | episodes | return, last 10 episodes | "
             f"training episodes that succeeded % | K_c first -> last (mean) | {BUDGET_HEADER} |",
             "|" + "---|" * 11]
    for algo, terrain, method in sorted(cells, key=lambda k: (k[1], k[0], method_rank(k[2]))):
        runs = cells[(algo, terrain, method)]
        final = iqm_with_ci([float(np.mean(r.returns[-10:])) for r in runs])
        success = [float(np.nanmean(r.successes)) for r in runs
                   if r.successes.size and not np.isnan(r.successes).all()]
        success_text = f"{100 * np.mean(success):.1f}" if success else "n/a"
        first = np.mean([r.trajectory_lengths[0] for r in runs])
        last = np.mean([r.trajectory_lengths[-1] for r in runs])
        budget = budget_estimates(runs)
        lines.append(f"| {algo} | {terrain} | {METHOD_LABEL.get(method, method)} | {len(runs)} | "
                     f"{len(runs[0].returns)} | {fmt(final, 1)} | {success_text} | "
                     f"{first:.0f} -> {last:.0f} | "
                     f"{' | '.join(fmt(budget[key], 1) for _, key in BUDGET_PARTS)} |")
    return "\n".join(lines)


def verdict(cce: tuple, baseline: tuple, higher_is_better: bool) -> str:
    """Compare two (IQM, low, high, n) estimates by their 95 % CIs."""
    if math.isnan(cce[0]) or math.isnan(baseline[0]):
        return "not measurable (no value for one side)"
    better = cce[1] > baseline[2] if higher_is_better else cce[2] < baseline[1]
    worse = cce[2] < baseline[1] if higher_is_better else cce[1] > baseline[2]
    if better:
        return "holds (the 95 % CIs do not overlap)"
    if worse:
        return "contradicted (CCE is worse; the 95 % CIs do not overlap)"
    if cce[0] == baseline[0]:
        return "not supported: CCE and the baseline have the same IQM"
    leaning = (cce[0] > baseline[0]) == higher_is_better
    return ("not resolved: the CIs overlap; the IQM points "
            f"{'favour' if leaning else 'go against'} CCE")


def claim_verdicts(estimates: dict) -> list[str]:
    """CCE against the best trajectory-length baseline per claim, and against Ego-graph."""
    lines = []
    claims = [("success_rate", True, "higher success rate"),
              ("path_length", False, "shorter paths"),
              ("elevation_cost", False, "lower elevation cost"),
              ("budget_saved", True, "more of the sample budget saved")]
    for (algo, terrain, method), row in sorted(estimates.items()):
        if method != "cce":
            continue
        for key, higher, claim in claims:
            if key == "elevation_cost" and "Uneven" not in terrain:
                continue
            if key == "elevation_cost" and row["success_rate"][0] == 0:
                # A robot that gets nowhere climbs nothing: no claim can rest on that.
                lines.append(f"- **{algo}, {terrain}: {claim}**: not meaningful, CCE's policies "
                             "reached no goal (a low EC here means the robot hardly moved).")
                continue
            baselines = {m: r[key] for (a, t, m), r in estimates.items()
                         if t == terrain and a == algo and m != "cce"
                         and not math.isnan(r[key][0])}
            if baselines:
                best = (max if higher else min)(baselines, key=lambda m: baselines[m][0])
                lines.append(f"- **{algo}, {terrain}: {claim}** vs the best trajectory-length "
                             f"baseline ({METHOD_LABEL.get(best, best)}): "
                             f"{verdict(row[key], baselines[best], higher)}.")
            planner = estimates.get(("", terrain, "ego-graph"))
            if planner is not None and key != "budget_saved" and "Uneven" in terrain:
                lines.append(f"- **{algo}, {terrain}: {claim}** vs the Ego-graph planner: "
                             f"{verdict(row[key], planner[key], higher)}.")
    return lines


# -- figures ----------------------------------------------------------------------------
def plot_learning_curves(records: list[RunRecord], group: str, path: Path,
                         value: str = "returns", ylabel: str = "episodic return") -> bool:
    panels = sorted({(r.algo, r.terrain) for r in records if r.group == group
                     and getattr(r, value).size})
    if not panels:
        return False
    figure, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.6), squeeze=False)
    for axis, (algo, terrain) in zip(axes[0], panels, strict=True):
        runs = [r for r in records if (r.algo, r.terrain) == (algo, terrain)
                and getattr(r, value).size]
        for method in ordered({r.method for r in runs}):
            curves = [getattr(r, value) for r in runs if r.method == method]
            if value == "entropies" and all(np.isnan(c).all() for c in curves):
                continue
            mean, low, high = mean_curve_with_band(curves)
            episodes = np.arange(1, len(mean) + 1)
            color = METHOD_COLOR.get(method)
            axis.plot(episodes, mean, color=color,
                      label=f"{METHOD_LABEL.get(method, method)} (n={len(curves)})")
            axis.fill_between(episodes, low, high, color=color, alpha=0.2)
        axis.set_title(f"{algo} - {terrain}")
        axis.set_xlabel("episode")
        axis.set_ylabel(ylabel)
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True


def plot_budget_saved(estimates: dict, path: Path) -> bool:
    rows = [(key, row["budget_saved"]) for key, row in sorted(estimates.items())
            if key[2] != "ego-graph" and not math.isnan(row["budget_saved"][0])]
    if not rows:
        return False
    groups = sorted({(a, t) for (a, t, _), _ in rows})
    figure, axes = plt.subplots(1, len(groups), figsize=(4.5 * len(groups), 3.4), squeeze=False)
    for axis, (algo, terrain) in zip(axes[0], groups, strict=True):
        cells = [(m, est) for (a, t, m), est in rows if (a, t) == (algo, terrain)]
        cells.sort(key=lambda c: method_rank(c[0]))
        x = np.arange(len(cells))
        points = np.array([est[0] for _, est in cells])
        errors = np.array([[est[0] - est[1] for _, est in cells],
                           [est[2] - est[0] for _, est in cells]])
        axis.bar(x, points, yerr=errors, capsize=4,
                 color=[METHOD_COLOR.get(m, "tab:gray") for m, _ in cells])
        by_success = [estimates[(algo, terrain, m)]["budget_saved_success"][0] for m, _ in cells]
        if not all(math.isnan(v) for v in by_success):
            axis.bar(x, np.nan_to_num(by_success), width=0.4, color="none", edgecolor="black",
                     hatch="//", label="of which by successful episodes (IQM)")
            axis.legend(fontsize=7, loc="upper left")
        axis.set_xticks(x, [METHOD_LABEL.get(m, m) for m, _ in cells], rotation=20,
                        ha="right", fontsize=8)
        axis.set_ylabel("% of sample budget saved (IQM, 95 % CI)")
        axis.set_title(f"{algo} - {terrain}")
        axis.grid(alpha=0.3, axis="y")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True


def plot_test_paths(records: list[RunRecord], terrain: str, path: Path) -> bool:
    """Top-down paths of one test trial (same terrain, start and goal) for each method."""
    from cce_envs.plotting import plot_paths
    from cce_envs.terrain import flat_height_map, uneven_height_map

    candidates = [r for r in records if r.terrain == terrain and r.evaluation
                  and r.evaluation.get("episodes") and r.evaluation["episodes"][0].get("path")]
    if not candidates:
        return False
    seed = min(r.seed for r in candidates)
    chosen: dict[str, RunRecord] = {}
    for record in sorted(candidates, key=lambda r: (r.algo != "reinforce", r.algo)):
        if record.seed == seed and record.method not in chosen:
            chosen[record.method] = record
    methods = ordered(set(chosen))
    trial = chosen[methods[0]].evaluation["episodes"][0]
    terrain_seed = trial.get("terrain_seed")
    height_map = flat_height_map() if terrain_seed is None else uneven_height_map(terrain_seed)
    figure = plt.figure(figsize=(6, 6))
    axis = figure.add_subplot()
    plot_paths(height_map, [chosen[m].evaluation["episodes"][0]["path"] for m in methods],
               goals=[trial["goal"]], labels=[METHOD_LABEL.get(m, m) for m in methods], ax=axis)
    # plot_paths draws three lines per path (path, start marker, end marker) in the default
    # cycle: give each method its colour of the other figures, then rebuild the legend.
    lines = axis.get_lines()
    for index, method in enumerate(methods):
        for line in lines[3 * index: 3 * index + 3]:
            line.set_color(METHOD_COLOR.get(method, "black"))
    axis.legend(loc="best", fontsize="small")
    axis.set_title(f"{terrain}: test trial 0 of seed {seed}"
                   + (f" (terrain {terrain_seed})" if terrain_seed is not None else ""))
    figure.colorbar(axis.images[0], ax=axis, shrink=0.7, label="height (m)")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True


# -- the page ---------------------------------------------------------------------------
DEVIATIONS = """\
- **Simulator.** PyBullet with the Clearpath Husky URDF from `pybullet_data` on procedural
  heightfields (2 m hills plus steep 1.5-2 m rocks, relief capped at 4 m), not the authors'
  Unity world; absolute numbers are not comparable, the comparison between methods is what
  is replicated. Ground friction 1.0 (Bullet's 0.5 lets the robot stall on rocks).
- **Reward as written favours stopping short.** With the paper's reward, success ends the
  episode while the half-way peak of `r_dist` plus `r_head` pays about 2 per step: scripted
  policies score about 230 driving to the goal, 415 turning to face it, 790 driving half-way
  and stopping (3 episodes each). We kept the reward exactly; this is the main reason learned
  policies rarely reach the goal in our runs. The labelled variant `reward="arrival"`
  (`cce/HuskyEvenArrival-v0`, `cce/HuskyUnevenArrival-v0`) adds, at success, the goal's
  per-step reward for the steps left to T, so that arriving pays
  (`python examples/scripted_returns.py`).
- **Budget saved, split.** Every early end saves budget, a flip-over as much as an arrival:
  the tables give the share saved by successful episodes and by the others (flip-over,
  leaving the region) separately; they add up to the total per run.
- **Entropy sign.** The paper's eq. 4 writes the Gaussian entropy with a leading minus; we
  use the differential entropy `0.5 log((2 pi e)^N det Sigma)` (positive for a wide policy),
  so that K grows as the policy becomes confident, as the paper intends.
- **Heading observation.** The paper's `zeta_goal` is unsigned in [0, pi]; a memoryless
  policy cannot tell left from right with it, so we use the signed heading error in
  [-pi, pi].
- **Estimator.** REINFORCE uses the paper's eq. 2 (immediate reward, EMA reward baseline,
  `1/(K-1)`), chosen over reward-to-go by measurement on the Husky (README).
- **Max-entropy coefficient.** Not given in the paper; we use 0.01.
- **SAC buffer.** "Adaptively change the size of the replay buffer" is implemented as a
  capacity of `--buffer-trajectories` x K_c (resized when K_c changes); SAC is in the `full`
  profile only.
- **Test protocol.** 100 trials per run with goals exactly 10 m away; on uneven terrain every
  trial is on its own held-out terrain (seeds 10000-10999; training draws from 0-9999, one
  terrain per training run, a new start and goal every episode), and the trials of
  evaluation seeds 10000 + s, s = 0..9, use the 1000 test terrains once each, so CIs over
  seeds include the variation across terrains. Deterministic policy mean.
- **Metrics.** PL is the 3-D distance driven over successful trials; EC is the Euclidean norm
  of the chassis' height changes between consecutive 0.1 s control steps (m), averaged over
  all trials; a flip is a tilt beyond 75 deg.
- **PointMaze episodes.** Not given in the paper; the profile runs 100 episodes on Medium and
  30 on Large (T 2000 / 10000).
"""


def unfinished_runs(profile: str, results: Path, records: list[RunRecord]) -> list[str]:
    """Runs that ``examples/reproduce.py --profile <profile>`` plans but that did not finish."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import reproduce

    if profile not in reproduce.PROFILES:
        return []
    finished = {record.name for record in records}
    return sorted(run.name for run in reproduce.build_runs(profile, results)
                  if run.name not in finished)


def write_page(profile: str, records: list[RunRecord], output: Path, figures: Path,
               grid_log: Path, extra_deviations: str = "") -> Path:
    table, estimates = navigation_table(records)
    written = {}
    written["learning_curves"] = plot_learning_curves(records, "husky",
                                                      figures / "learning_curves.png")
    written["budget_saved"] = plot_budget_saved(estimates, figures / "budget_saved.png")
    written["trajectory_length"] = plot_learning_curves(
        [r for r in records if r.method == "cce"], "husky", figures / "trajectory_length.png",
        value="trajectory_lengths", ylabel="K_c (trajectory length)")
    written["entropy"] = plot_learning_curves(
        [r for r in records if r.method == "cce"], "husky", figures / "policy_entropy.png",
        value="entropies", ylabel="policy entropy H_c")
    terrains = sorted({r.terrain for r in records if r.group == "husky"})
    for terrain in terrains:
        written[f"paths_{terrain}"] = plot_test_paths(records, terrain,
                                                      figures / f"paths_{terrain}.png")
    written["pointmaze"] = plot_learning_curves(records, "pointmaze",
                                                figures / "pointmaze_learning_curves.png")
    invocations = json.loads(grid_log.read_text())["invocations"] if grid_log.exists() else []
    wall = sum(i["wall_seconds"] for i in invocations)
    seeds = sorted({r.seed for r in records})
    machines = ", ".join(sorted({f"{i['workers']} workers on {i['cpus']} cores"
                                 for i in invocations}))
    stopped = sum(1 for i in invocations if not i.get("finished"))
    if stopped:
        machines += f"; {stopped} invocation(s) stopped before the end"
    missing = unfinished_runs(profile, grid_log.parent.parent, records)
    relative = Path("figures") if figures.parent == output else figures

    def figure_line(key: str, filename: str, caption: str) -> str:
        return f"![{caption}]({relative / filename})\n\n*{caption}*\n" if written.get(key) \
            else f"*({caption}: no data in this profile.)*\n"

    pointmaze = [r for r in records if r.group == "pointmaze"]
    pointmaze_lines = []
    for terrain in sorted({r.terrain for r in pointmaze}):
        for method in ordered({r.method for r in pointmaze if r.terrain == terrain}):
            runs = [r for r in pointmaze if r.terrain == terrain and r.method == method]
            final = iqm_with_ci([float(np.mean(r.returns[-10:])) for r in runs])
            budget = budget_estimates(runs)
            pointmaze_lines.append(
                f"| {terrain} | {METHOD_LABEL.get(method, method)} | {len(runs)} | "
                f"{len(runs[0].returns)} | {fmt(final, 3)} | "
                f"{' | '.join(fmt(budget[key], 1) for _, key in BUDGET_PARTS)} |")
    page = [
        f"# Results: the `{profile}` profile",
        "",
        "Generated by `python examples/report.py --profile " + profile + "` from the runs of "
        "`python examples/reproduce.py --profile " + profile + "`; do not edit by hand.",
        "",
        f"- Runs: {len(records)}; seeds {seeds[0]}-{seeds[-1]} (training seed s, test "
        "episodes drawn with seed 10000 + s, the same for every method)." if seeds else "",
        f"- Grid wall time: {wall / 60:.1f} min over {len(invocations)} invocation(s) "
        f"({machines})." if invocations else "- Grid wall time: not logged.",
        (f"- Not finished ({len(missing)} of the profile's runs; rerun the grid to complete "
         f"them, finished runs are skipped): {', '.join(missing)}." if missing else
         "- Every run of the profile finished."),
        "- Statistics: IQM over seeds [95 % stratified-bootstrap CI] (rliable, "
        f"{BOOTSTRAP_REPS} replications). PL is over successful test episodes only.",
        "",
        "## Navigation on held-out terrain (paper Table I)",
        "",
        table,
        "",
        "## Verdict per claim",
        "",
        *claim_verdicts(estimates),
        *pointmaze_verdicts(records),
        "",
        "## Training",
        "",
        training_table(records, "husky"),
        "",
        figure_line("learning_curves", "learning_curves.png",
                    "Learning curves: episodic return, mean over seeds, 95 % bootstrap band"),
        figure_line("budget_saved", "budget_saved.png",
                    "Share of the training sample budget saved (IQM, 95 % CI)"),
        figure_line("trajectory_length", "trajectory_length.png",
                    "CCE trajectory length K_c over training"),
        figure_line("entropy", "policy_entropy.png", "CCE policy entropy H_c over training"),
        "## Test paths",
        "",
        *[figure_line(f"paths_{t}", f"paths_{t}.png",
                      f"{t}: one test episode per method over the height map")
          for t in terrains],
        "## PointMaze (paper Fig. 5)",
        "",
    ]
    if pointmaze_lines:
        page += ["| maze | method | seeds | episodes | mean return of the last 10 episodes | "
                 f"{BUDGET_HEADER} |", "|" + "---|" * 8, *pointmaze_lines, "",
                 training_table(records, "pointmaze"), ""]
    page += [figure_line("pointmaze", "pointmaze_learning_curves.png",
                         "PointMaze learning curves (REINFORCE)"),
             "## Deviations from the paper", "", DEVIATIONS + extra_deviations]
    output.mkdir(parents=True, exist_ok=True)
    page_path = output / "results.md"
    page_path.write_text("\n".join(page) + "\n")
    (output / "results.json").write_text(json.dumps(
        {" / ".join(key): {k: list(v) for k, v in row.items()} for key, row in estimates.items()},
        indent=2))
    return page_path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="quick")
    parser.add_argument("--results", type=Path, default=ROOT / "results",
                        help="where reproduce.py wrote its runs")
    parser.add_argument("--output", type=Path, default=ROOT / "docs",
                        help="folder for results.md (figures go to its figures/)")
    args = parser.parse_args(argv)
    runs_dir = args.results / args.profile / "runs"
    if not runs_dir.is_dir():
        parser.error(f"no runs at {runs_dir}: run examples/reproduce.py --profile "
                     f"{args.profile} first")
    records = load_runs(runs_dir)
    if not records:
        parser.error(f"no finished run under {runs_dir}")
    figures = args.output / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    page = write_page(args.profile, records, args.output, figures,
                      grid_log=args.results / args.profile / "grid.json")
    print(f"wrote {page} and figures in {figures} from {len(records)} runs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
