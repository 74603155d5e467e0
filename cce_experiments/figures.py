"""The results figures (``docs/figures/``), drawn with matplotlib's Agg backend.

Learning curves are a trailing mean over ``SMOOTH_EPISODES`` episodes against the training
samples used (the paper's budget axis), averaged over seeds with a 95 % bootstrap band; a seed
whose episodes ran out on fewer samples holds its final value from there on, where the curve
is dashed. Importing this module selects the Agg backend (files, no display): the only module
of the package that touches matplotlib's state.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from cce_experiments.plan import cce_alpha
from cce_experiments.records import (
    ALGO_ORDER,
    FIXED_T,
    METHOD_ORDER,
    REWARD_LABEL,
    SUCCESS_LEVEL,
    SUCCESS_WINDOW,
    CellKey,
    RunRecord,
    algo_label,
    algo_rank,
    cell_order,
    censored_counts,
    in_order,
    method_label,
)
from cce_experiments.stats import SMOOTH_EPISODES, Estimate, mean_with_band, smoothed
from cce_experiments.summary import FAMILIES, PLANNER, SummaryComparison, short_terrain
from cce_experiments.tables import alpha_cells

DPI = 100


METHOD_COLOR = {"cce": "tab:orange", "fixed-200": "tab:blue", "fixed-300": "tab:green",
                "fixed-300-maxent": "tab:purple", "ego-graph": "tab:gray",
                "fixed-100": "tab:blue", "fixed-280": "tab:green",
                "fixed-280-maxent": "tab:purple", FIXED_T: "tab:red",
                "cce-alpha400": "tab:brown", "cce-alpha800": "tab:pink",
                "cce-alpha1600": "tab:olive"}


def is_alpha_variant(method: str) -> bool:
    """CCE at an alpha other than the paper's: drawn in the alpha figure only, so that the
    other figures keep the paper's methods (and fixed T) legible."""
    return cce_alpha(method) is not None and method != "cce"

# Every figure file this script writes; one not drawn this time is deleted (no stale figure).
FIGURES = {
    "summary": "summary_intervals.png",
    "training_arrival": "training_arrival.png",
    "training_paper": "training_paper_reward.png",
    "budget": "budget_saved.png",
    "schedule": "cce_schedule.png",
    "paths_HuskyEven": "paths_HuskyEven.png",
    "paths_HuskyUneven": "paths_HuskyUneven.png",
    "pointmaze": "pointmaze.png",
    "samples": "samples_to_80.png",
    "alpha": "cce_alpha.png",
}

OLD_FIGURES = ("learning_curves.png", "trajectory_length.png", "policy_entropy.png",
               "pointmaze_learning_curves.png")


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
    for method in in_order({r.method for r in runs} if methods is None else methods, METHOD_ORDER):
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
                  label=f"{method_label(method)} (n={len(matrix)})")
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
    runs = [r for r in records if r.reward == reward and r.returns.size
            and not is_alpha_variant(r.method)]
    algos = in_order({r.algo for r in runs}, ALGO_ORDER)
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
            axis.set_title(f"{algo_label(algo, terrain)}, {terrain}: {what}", fontsize=9)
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
    runs = [r for r in records if r.group == "husky" and r.returns.size
            and not is_alpha_variant(r.method)]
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
            axis.set_title(f"{algo_label(algo, terrain)} ({reward}), {terrain}: {what}", fontsize=8)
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
            and not math.isnan(estimates[k]["budget_saved"][0]) and not is_alpha_variant(k[2])]
    if not keys:
        return False
    panels = sorted({(k[0], k[3], k[1]) for k in keys},
                    key=lambda p: cell_order((p[0], p[2], "", p[1])))
    columns = min(4, len(panels))
    rows = math.ceil(len(panels) / columns)
    figure, axes = plt.subplots(rows, columns, squeeze=False,
                                figsize=(3.4 * columns, 2.9 * rows))
    for axis, (algo, reward, terrain) in zip(axes.flat, panels, strict=False):
        methods = in_order({k[2] for k in keys if (k[0], k[3], k[1]) == (algo, reward, terrain)},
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
        axis.set_xticks(x, [method_label(m) for m in methods], rotation=25, ha="right", fontsize=7)
        axis.set_title(f"{algo_label(algo, terrain)} ({reward}), {terrain}", fontsize=8)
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
    learners = sorted({r.algo for r in runs}, key=algo_rank)  # one row each
    figure, axes = plt.subplots(len(learners), len(mazes), squeeze=False,
                                figsize=(4.5 * len(mazes), 3.3 * len(learners)))
    for row, learner in zip(axes, learners, strict=True):
        for axis, maze in zip(row, mazes, strict=True):
            cell = [r for r in runs if r.terrain == maze and r.algo == learner]
            if not cell:
                axis.set_axis_off()
                continue
            draw_curves(axis, cell, "returns", legend=True)
            axis.set_title(f"{algo_label(learner, maze)}, {maze}", fontsize=9)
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
    methods = in_order(chosen, METHOD_ORDER)
    trial = chosen[methods[0]].evaluation["episodes"][0]
    terrain_seed = trial.get("terrain_seed")
    height_map = flat_height_map() if terrain_seed is None else uneven_height_map(terrain_seed)
    figure = plt.figure(figsize=(5.5, 5.5))
    axis = figure.add_subplot()
    plot_paths(height_map, [chosen[m].evaluation["episodes"][0]["path"] for m in methods],
               goals=[trial["goal"]], labels=[method_label(m) for m in methods], ax=axis)
    # plot_paths draws three lines per path (path, start, end) in the default colour cycle:
    # give each method its colour of the other figures, then rebuild the legend.
    lines = axis.get_lines()
    for index, method in enumerate(methods):
        for line in lines[3 * index: 3 * index + 3]:
            line.set_color(METHOD_COLOR.get(method, "black"))
    axis.legend(loc="best", fontsize="small")
    axis.set_title(f"{terrain}: test trial 0 of seed {seed}, {algo_label(algo, terrain)} ({reward})"
                   + (f", terrain {terrain_seed}" if terrain_seed is not None else ""),
                   fontsize=9)
    figure.colorbar(axis.images[0], ax=axis, shrink=0.7, label="height (m)")
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return True


def plot_sample_intervals(estimates: dict[CellKey, dict[str, Estimate]], budget: float,
                          path: Path, censored: dict[CellKey, dict[str, int]] | None = None,
                          reward: str = "arrival") -> bool:
    """rliable's interval estimates of the samples to 80 %: per learner and terrain a panel,
    per method a row with a dot at the IQM and a bar over the 95 % CI (its label: seeds,
    and how many of them are censored at the budget)."""
    keys = [k for k in estimates if k[3] == reward and "samples_to_80" in estimates[k]]
    if not keys:
        return False
    algos = in_order({k[0] for k in keys}, ALGO_ORDER)
    terrains = sorted({k[1] for k in keys})
    height = max(len({k[2] for k in keys if k[0] == a}) for a in algos)
    figure, axes = plt.subplots(len(algos), len(terrains), squeeze=False, sharex=True,
                                figsize=(5.4 * len(terrains), 0.32 * height * len(algos)
                                         + 0.9 * len(algos) + 0.4))
    for i, algo in enumerate(algos):
        for j, terrain in enumerate(terrains):
            axis = axes[i, j]
            methods = in_order({k[2] for k in keys if k[:2] == (algo, terrain)}, METHOD_ORDER)
            for row, method in enumerate(methods):
                point, low, high, _ = estimates[(algo, terrain, method, reward)]["samples_to_80"]
                color = METHOD_COLOR.get(method, "tab:gray")
                axis.plot([low, high], [row, row], color=color, lw=4, alpha=0.5,
                          solid_capstyle="butt")
                axis.plot([point], [row], "o", color=color, ms=5)
            names = []
            for method in methods:
                key = (algo, terrain, method, reward)
                cut = (censored or {}).get(key, {}).get("samples_to_80", 0)
                names.append(f"{method_label(method)} (n={estimates[key]['samples_to_80'][3]}"
                             + (f", {cut} at budget)" if cut else ")"))
            axis.set_yticks(range(len(methods)), names, fontsize=7)
            axis.set_ylim(-0.7, max(len(methods), 1) - 0.3)
            if math.isfinite(budget):
                axis.axvline(budget, color="black", ls=":", lw=0.8)
            axis.set_title(f"{algo_label(algo, terrain)}, {terrain}", fontsize=8)
            axis.grid(alpha=0.3, axis="x")
            axis.tick_params(axis="x", labelsize=7)
            if not methods:
                axis.text(0.5, 0.5, "no finished run yet", ha="center", va="center",
                          transform=axis.transAxes, color="gray")
            if i == len(algos) - 1:
                axis.set_xlabel("training samples", fontsize=8)
    figure.suptitle(f"Samples until the training success rate over {SUCCESS_WINDOW} episodes "
                    f"first reaches {100 * SUCCESS_LEVEL:.0f} % ({REWARD_LABEL[reward]})\nIQM "
                    "and 95 % CI; dotted: the budget, where a run that never got there counts",
                    fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return True


def plot_alpha(records: list[RunRecord], estimates: dict[CellKey, dict[str, Estimate]],
               path: Path) -> bool:
    """Per learner and terrain with CCE at several alphas: K_c over training per alpha
    (mean over seeds), and test SR against alpha with the fixed lengths as reference lines
    (their IQM, and their CI as a band)."""
    combos = [c for c in alpha_cells({r.key for r in records})
              if any(r.key[:2] == c[:2] and r.reward == c[2] for r in records)]
    if not combos:
        return False
    figure, axes = plt.subplots(len(combos), 2, squeeze=False,
                                figsize=(10.0, 3.2 * len(combos) + 0.5))
    for i, (algo, terrain, reward) in enumerate(combos):
        mine = [r for r in records if (r.algo, r.terrain, r.reward) == (algo, terrain, reward)
                and r.returns.size]
        methods = sorted({r.method for r in mine if cce_alpha(r.method) is not None},
                         key=cce_alpha)
        axis = axes[i, 0]
        drawn = draw_curves(axis, mine, "trajectory_lengths", by_samples=False,
                            methods=methods, legend=False)
        for line in axis.get_lines():  # name the curves by alpha
            method = next((m for m in methods
                           if line.get_label().startswith(method_label(m) + " ")),
                          None)
            if method is not None:
                line.set_label(f"alpha {cce_alpha(method)}"
                               + line.get_label()[len(method_label(method)):])
        if drawn:
            axis.axhline(400, color="black", ls=":", lw=0.8, label="T = 400")
            axis.legend(fontsize=6, loc="best")
        axis.set_title(f"{algo_label(algo, terrain)}, {terrain}: CCE's K_c per alpha", fontsize=8)
        finish_panel(axis, drawn, "episode")
        axis = axes[i, 1]
        alphas = [(cce_alpha(m), estimates.get((algo, terrain, m, reward), {}).get(
            "success_rate")) for m in methods]
        alphas = [(a, e) for a, e in alphas if e is not None]
        for method in ("fixed-200", "fixed-300", FIXED_T):
            fixed = estimates.get((algo, terrain, method, reward), {}).get("success_rate")
            if fixed is None:
                continue
            color = METHOD_COLOR.get(method)
            axis.axhline(fixed[0], color=color, lw=1.0,
                         label=f"{method_label(method)} (n={fixed[3]})")
            axis.axhspan(fixed[1], fixed[2], color=color, alpha=0.12, lw=0)
        if alphas:
            x = np.array([a for a, _ in alphas], dtype=float)
            point = np.array([e[0] for _, e in alphas])
            errors = np.array([[e[0] - e[1] for _, e in alphas], [e[2] - e[0] for _, e in alphas]])
            axis.errorbar(x, point, yerr=errors, color=METHOD_COLOR["cce"], marker="o", lw=1.5,
                          capsize=3, label="CCE (IQM, 95 % CI)")
            axis.set_xscale("log", base=2)
            axis.set_xticks(x, [f"{a:.0f}" for a in x])
        axis.set_ylim(-3, 103)
        axis.set_xlabel("alpha", fontsize=8)
        axis.set_ylabel("test SR %", fontsize=8)
        axis.set_title(f"{algo_label(algo, terrain)}, {terrain}: test SR against alpha", fontsize=8)
        axis.grid(alpha=0.3)
        axis.tick_params(labelsize=7)
        axis.legend(fontsize=6, loc="best")
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return True


def plot_summary_intervals(comparisons: list[SummaryComparison],
                           planner: list[SummaryComparison], path: Path) -> bool:
    """rliable's interval estimates of IQM(CCE) - IQM(baseline), for every pre-registered
    comparison of the summary (and CCE against the Ego-graph planner on test SR): a panel per
    metric and terrain, a row per learner and baseline, a dot at the difference and a bar over
    its 95 % CI; filled where the comparison is resolved after Holm's correction."""
    mine = [c for c in (*comparisons, *planner) if c.preregistered]
    if not mine:
        return False
    terrains = sorted({c.terrain for c in mine})
    metrics = [m for m in FAMILIES if any(c.metric == m for c in mine)]
    rows = {(metric, terrain): [c for c in mine if (c.metric, c.terrain) == (metric, terrain)]
            for metric in metrics for terrain in terrains}
    tallest = max(len(found) for found in rows.values())
    figure, axes = plt.subplots(len(metrics), len(terrains), squeeze=False,
                                figsize=(6.2 * len(terrains), len(metrics)
                                         * (0.24 * tallest + 0.9) + 0.6))
    for (metric, terrain), axis in zip(rows, axes.flat, strict=True):
        found = rows[(metric, terrain)]
        scale = 1.0 if metric == "success_rate" else 1000.0
        for row, item in enumerate(found):
            point, low, high, _ = item.comparison.difference
            color = METHOD_COLOR.get(item.baseline, "tab:gray")
            axis.plot([low / scale, high / scale], [row, row], color=color, lw=4, alpha=0.45,
                      solid_capstyle="butt")
            resolved = item.after_holm is not None or (item.baseline == PLANNER
                                                      and item.raw is not None)
            axis.plot([point / scale], [row], "o", ms=5, color=color,
                      markerfacecolor=color if resolved else "white")
        axis.axvline(0.0, color="black", lw=0.8)
        axis.set_yticks(range(len(found)), [
            f"{algo_label(c.algo, c.terrain)} vs {method_label(c.baseline)}"
            + (f" ({c.comparison.censored[0]} vs {c.comparison.censored[1]} censored)"
               if any(c.comparison.censored) else "") for c in found], fontsize=7)
        axis.set_ylim(len(found) - 0.4, -0.6)  # the first comparison on top
        unit = ("test SR, points" if metric == "success_rate"
                else "samples to 80 %, thousands (censored at the budget)")
        axis.set_xlabel(f"IQM(CCE) - IQM(baseline), {unit}", fontsize=8)
        axis.set_title(f"{FAMILIES[metric]}, {short_terrain(terrain)} terrain", fontsize=9)
        axis.grid(alpha=0.3, axis="x")
        axis.tick_params(axis="x", labelsize=7)
    figure.suptitle("CCE minus each baseline, Husky, arrival reward: IQM difference and 95 % "
                    "bootstrap CI\nfilled: resolved after Holm's correction (the planner: by "
                    "its CI); right of 0 is better for SR, left of 0 for samples", fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return True


def husky_budget(records: list[RunRecord]) -> float:
    """The Husky runs' budget E x T (the largest logged, NaN without one)."""
    budgets = [r.budget for r in records if r.group == "husky" and math.isfinite(r.budget)]
    return max(budgets) if budgets else math.nan


def draw_figures(records: list[RunRecord], estimates: dict[CellKey, dict[str, Estimate]],
                 figures: Path, summary: list[SummaryComparison] | None = None,
                 planner: list[SummaryComparison] | None = None) -> dict[str, bool]:
    """Every figure, into ``figures``; stale figures of this script are deleted."""
    figures.mkdir(parents=True, exist_ok=True)
    written = {
        "summary": plot_summary_intervals(summary or [], planner or [],
                                          figures / FIGURES["summary"]),
        "training_arrival": plot_training(records, "arrival",
                                          figures / FIGURES["training_arrival"]),
        "training_paper": plot_training(records, "paper", figures / FIGURES["training_paper"]),
        "budget": plot_budget_saved(estimates, figures / FIGURES["budget"]),
        "schedule": plot_schedule(records, figures / FIGURES["schedule"]),
        "pointmaze": plot_pointmaze(records, figures / FIGURES["pointmaze"]),
        "samples": plot_sample_intervals(estimates, husky_budget(records),
                                         figures / FIGURES["samples"],
                                         censored_counts(records)),
        "alpha": plot_alpha(records, estimates, figures / FIGURES["alpha"]),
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
