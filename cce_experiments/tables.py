"""The markdown tables of the results page: test metrics (the paper's Table I), training,
CCE's schedule and its onset, and the runs done per cell; and the helper that puts generated
markdown between a file's marker lines (the README's generated blocks).

Example:
    >>> table_head("a", "b")
    ['| a | b |', '|---|---|']
    >>> seed_ranges([0, 1, 2, 5])
    's0-2, s5'
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from cce_experiments.paper import PAPER_TABLE
from cce_experiments.plan import (
    CHOSEN_POINTMAZE_CELLS,
    PREREGISTERED_HUSKY_CELLS,
    cce_alpha,
    short_env,
)
from cce_experiments.records import (
    EVAL_METRICS,
    FIXED_T,
    TRAIN_METRICS,
    CellKey,
    RunRecord,
    algo_label,
    cell_order,
    done_seeds,
    late_success,
    method_label,
    runs_per_cell,
    split_env,
)
from cce_experiments.stats import Estimate, compare, format_difference, format_estimate


def table_head(*columns: str) -> list[str]:
    """A markdown table's header row and its separator, one ``---`` per column."""
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]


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
        lines.append(f"| {algo_label(algo, terrain)} | {terrain} | {reward or '-'} | "
                     f"{method_label(method)} | {len(have)} / {planned} | "
                     f"{seed_ranges(missing) or '-'} |")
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
        metrics = " | ".join(format_estimate(row[m], d) for m, _, _, d in EVAL_METRICS)
        lines.append(f"| {reward} | {terrain} | {algo_label(algo, terrain)} | "
                     f"{method_label(method)} | "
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
        lines.append(f"| {terrain} | {reward or '-'} | {algo_label(algo, terrain)} | "
                     f"{method_label(method)} | {len(done.get(key, []))} | "
                     + " | ".join(format_estimate(row[m], 3 if pointmaze and m == "final_return"
                                      else decimals[m]) for m in names) + " |")
    return lines


# The pre-registered bar for PointMaze (docs/preregistration-round3.md): a learner "learns
# Medium" when, at fixed 100, its training success over the last 50 of its 100 episodes
# averages at least 50 % over the seeds.
MAZE_BAR_CELL = ("PointMazeMedium", "fixed-100")
MAZE_BAR_EPISODES = 50
MAZE_BAR_LEVEL = 0.5


def maze_learning_lines(records: list[RunRecord]) -> list[str]:
    """Per PointMaze learner: does it learn Medium at fixed 100, by the pre-registered bar?"""
    lines = []
    for key, runs in sorted(runs_per_cell(records).items(), key=lambda item: cell_order(item[0])):
        if key[1:3] != MAZE_BAR_CELL or not runs:
            continue
        rates = [late_success(r.successes, MAZE_BAR_EPISODES)
                 for r in sorted(runs, key=lambda r: r.seed)]
        mean = float(np.mean(rates))
        learns = "learns" if mean >= MAZE_BAR_LEVEL else "does not learn"
        lines.append(f"- {algo_label(key[0], key[1])}: training success over the last "
                     f"{MAZE_BAR_EPISODES} Medium episodes at fixed 100, per seed "
                     f"{', '.join(f'{r:.2f}' for r in rates)} (mean {mean:.2f}): **{learns} "
                     f"Medium** by the pre-registered bar (mean >= {MAZE_BAR_LEVEL:.2f}).")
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
        k_first, k_last, h_first, h_last, h_drop = (
            format_estimate(row[m], d) for m, d in (("k_first", 0), ("k_last", 0),
                                                    ("entropy_first", 3), ("entropy_last", 3),
                                                    ("entropy_drop", 3)))
        lines.append(f"| {terrain} | {reward or '-'} | {algo_label(algo, terrain)} | "
                     f"{method_label(method)} | {len(done.get(key, []))} | {k_first} -> {k_last} | "
                     f"{h_first} -> {h_last} | {h_drop} |")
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
    lines = table_head("env", "reward", "algorithm", "alpha", "seeds",
                       "K_c first >= T at episode", "first success at episode",
                       "seeds with K_c >= T before any success")
    for key in sorted(cells, key=cell_order):
        algo, terrain, method, reward = key
        runs = cells[key]
        reach = [first_episode(r.trajectory_lengths >= r.max_episode_steps) for r in runs]
        success = [first_episode(r.successes == 1) for r in runs]
        # K_c is set at an episode's start, so reaching T in the episode of the first success
        # still came before it.
        before = sum(k is not None and (s is None or k <= s)
                     for k, s in zip(reach, success, strict=True))
        lines.append(f"| {terrain} | {reward or '-'} | {algo_label(algo, terrain)} | "
                     f"{cce_alpha(method)} | {len(runs)} | "
                     f"{episode_range([k for k in reach if k is not None])} | "
                     f"{episode_range([s for s in success if s is not None])} | "
                     f"{before} of {len(runs)} |")
    return lines


def sample_table(estimates: dict[CellKey, dict[str, Estimate]],
                 censored: dict[CellKey, dict[str, int]], done: dict[CellKey, list[int]]
                 ) -> list[str]:
    """Samples to the first training success and to 80 % over 10 episodes per Husky cell
    (IQM [95 % CI]; a run that never got there counts as the budget, and how many did so)."""
    keys = [k for k in estimates if k[3] is not None and "samples_to_80" in estimates[k]]
    if not keys:
        return ["*(No finished training run yet.)*"]
    lines = table_head("env", "reward", "algorithm", "method", "seeds",
                       "samples to the first success", "censored", "samples to 80 %",
                       "censored")
    for key in sorted(keys, key=cell_order):
        algo, terrain, method, reward = key
        row, cut = estimates[key], censored.get(key, {})
        lines.append(f"| {terrain} | {reward} | {algo_label(algo, terrain)} | "
                     f"{method_label(method)} | "
                     f"{len(done.get(key, []))} | "
                     f"{format_estimate(row['samples_first_success'], 0)} | "
                     f"{cut.get('samples_first_success', 0)} | "
                     f"{format_estimate(row['samples_to_80'], 0)} | "
                     f"{cut.get('samples_to_80', 0)} |")
    return lines


def alpha_cells(keys: Iterable[CellKey]) -> list[tuple[str, str, str | None]]:
    """(learner, terrain, reward) of the cells that ran CCE at more than one alpha."""
    alphas: dict[tuple[str, str, str | None], set[int]] = defaultdict(set)
    for algo, terrain, method, reward in keys:
        if cce_alpha(method) is not None:
            alphas[(algo, terrain, reward)].add(cce_alpha(method))
    return sorted((c for c, a in alphas.items() if len(a) > 1),
                  key=lambda c: cell_order((c[0], c[1], "", c[2])))


def alpha_table(estimates: dict[CellKey, dict[str, Estimate]],
                values: dict[CellKey, dict[str, list[float]]], done: dict[CellKey, list[int]],
                plan: dict[CellKey, list[int]] | None, min_seeds: int) -> list[str]:
    """CCE per alpha (descriptive, no verdict): test SR, K_c, samples to 80 %, and the SR
    difference to fixed T with its CI and P(CCE better)."""
    combos = alpha_cells(set(done) | set(plan or {}))
    if not combos:
        return ["*(No cell runs CCE at several alphas.)*"]
    lines = table_head("learner", "env", "alpha", "seeds", "test SR %", "K_c first -> last",
                       "samples to 80 %", f"SR - {method_label(FIXED_T)}", "P(CCE better)")
    for algo, terrain, reward in combos:
        methods = sorted({k[2] for k in set(done) | set(plan or {})
                          if (k[0], k[1], k[3]) == (algo, terrain, reward)
                          and cce_alpha(k[2]) is not None}, key=cce_alpha)
        fixed = values.get((algo, terrain, FIXED_T, reward), {}).get("success_rate", [])
        for method in methods:
            key = (algo, terrain, method, reward)
            have = len(set(done.get(key, [])))
            want = len(set((plan or {}).get(key, []))) if plan else "?"
            row = estimates.get(key, {})
            if have < min_seeds:
                lines.append(f"| {algo_label(algo, terrain)} | {terrain} | {cce_alpha(method)} | "
                             f"{have} / {want} | no data yet | | | | |")
                continue
            mine = values.get(key, {}).get("success_rate", [])
            comparison = (compare(mine, fixed) if len(fixed) >= min_seeds and mine else None)
            lines.append(
                f"| {algo_label(algo, terrain)} | {terrain} | {cce_alpha(method)} | "
                f"{have} / {want} | "
                f"{format_estimate(row.get('success_rate'), 0)} | "
                f"{format_estimate(row.get('k_first'), 0)} -> "
                f"{format_estimate(row.get('k_last'), 0)} | "
                f"{format_estimate(row.get('samples_to_80'), 0)} | "
                + (f"{format_difference(comparison.difference, 0)} | "
                   f"{format_estimate(comparison.improvement, 2)} |" if comparison
                   else "no data yet | |"))
    return lines


def preregistered_cells_table(plan: dict[CellKey, list[int]] | None, records: list[RunRecord]
                              ) -> list[str]:
    """The cells registered in docs/preregistration-round3.md before they ran: seeds done of
    planned per cell."""
    done = done_seeds(records)
    lines = table_head("learner", "env", "method", "seeds", "done / planned", "missing")
    for cells in (*PREREGISTERED_HUSKY_CELLS, *CHOSEN_POINTMAZE_CELLS):
        terrain, reward = split_env(cells.env_id)
        for method in cells.methods:
            key = (cells.learner, terrain, method, reward)
            have = set(done.get(key, [])) & set(cells.seeds)
            missing = sorted(set(cells.seeds) - have)
            lines.append(f"| {algo_label(cells.learner, terrain)} | "
                         f"{short_env(cells.env_id)} | {method_label(method)} | "
                         f"{seed_ranges(cells.seeds)} | {len(have)} / {len(cells.seeds)} | "
                         f"{seed_ranges(missing) or '-'} |")
    return lines


def replace_between_markers(path: Path, start: str, end: str, text: str) -> None:
    """Put ``text`` between the lines ``start`` and ``end`` of ``path`` (each there once)."""
    content = path.read_text()
    if content.count(start) != 1 or content.count(end) != 1:
        raise SystemExit(f"{path}: needs the lines {start!r} and {end!r} once each")
    head, rest = content.split(start)
    _, tail = rest.split(end)
    path.write_text(f"{head}{start}\n{text.strip()}\n{end}{tail}")
