"""The answer on the results page's first screen, and the README's results table.

Per learner and terrain (and alpha where it was swept), CCE on the Husky under the arrival
reward against each of the paper's three baselines and fixed 400 (K = T): the test-SR
difference with its CI, P(CCE better) and the samples-to-80 % difference
(:class:`SummaryComparison`). CCE at the paper's alpha is *pre-registered*
(docs/preregistration-round3.md); CCE at another alpha is *exploratory* (registered as
descriptive: its comparisons are shown, never given a verdict).

Holm's correction runs over a family stated in advance: the pre-registered comparisons of
the table, one family per metric (:data:`FAMILIES`). Each comparison has its raw verdict (the
95 % CI excludes no difference) and its verdict after the correction (the Holm-adjusted
bootstrap p-value is below 0.05). On samples to 80 % the comparison rests on P(CCE faster)
with censored runs ranked last (:func:`cce_experiments.stats.compare`).

Example:
    >>> verdict_word(None), verdict_word(True), verdict_word(False)
    ('not resolved', 'CCE better', 'CCE worse')
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cce_experiments import formats
from cce_experiments.paper import (
    ALPHA,
    HUSKY_FIXED_LENGTHS,
    HUSKY_T,
    HUSKY_TERRAINS,
    PAPER_TABLE,
)
from cce_experiments.plan import PREREGISTERED_HUSKY_CELLS as PREREGISTERED_BLOCKS
from cce_experiments.plan import cce_alpha
from cce_experiments.records import (
    FIXED_T,
    HUSKY_BASELINES,
    CellKey,
    RunRecord,
    algo_label,
    algo_rank,
    method_label,
    split_env,
)
from cce_experiments.stats import (
    LEVEL,
    Comparison,
    Estimate,
    compare,
    format_difference,
    format_estimate,
    holm,
    iqm_with_ci,
    signed_thousands,
)
from cce_experiments.verdicts import MIN_SEEDS

REWARD = "arrival"  # the grid's main cells (the paper's reward is a REINFORCE control)
BASELINES = (*HUSKY_BASELINES, FIXED_T)  # the paper's three, and K = T
METRICS = ("success_rate", "samples_to_80")
#: Holm's families: the pre-registered comparisons of the summary table, one per metric.
FAMILIES = {"success_rate": "test SR", "samples_to_80": "samples to 80 %"}
PLANNER = "ego-graph"


def verdict_word(favours_cce: bool | None) -> str:
    """The word for a resolved comparison's direction, or ``not resolved`` (None)."""
    return {None: "not resolved", True: "CCE better", False: "CCE worse"}[favours_cce]


@dataclass(frozen=True)
class SummaryComparison:
    """One CCE cell against one baseline on one metric, with its verdicts. ``holm_p`` is the
    Holm-adjusted p-value within the metric's family, None for an exploratory comparison."""

    algo: str
    terrain: str
    method: str  # "cce" (the paper's alpha) or "cce-alpha<alpha>"
    baseline: str
    metric: str
    comparison: Comparison
    holm_p: float | None = None

    @property
    def preregistered(self) -> bool:
        return self.method == "cce"

    @property
    def raw(self) -> bool | None:
        """Resolved by the rule's 95 % CI: True (CCE better), False (worse), None (not)."""
        return self.comparison.favours_cce if self.comparison.resolved else None

    @property
    def after_holm(self) -> bool | None:
        """Resolved after Holm's correction; None where not, or not in a family."""
        if self.holm_p is None or self.holm_p >= LEVEL:
            return None
        return self.comparison.favours_cce

    @property
    def cce_key(self) -> CellKey:
        return (self.algo, self.terrain, self.method, REWARD)


def summary_comparisons(values: dict[CellKey, dict[str, list[float]]],
                        censoring: dict[CellKey, dict[str, list[bool]]]
                        ) -> list[SummaryComparison]:
    """Every CCE cell of the Husky's arrival reward with ``MIN_SEEDS`` tested seeds, against
    each baseline of :data:`BASELINES` with as many, on test SR and samples to 80 %; Holm's
    correction over the pre-registered ones of each metric."""
    def seeds(key: CellKey) -> int:
        return len(values.get(key, {}).get("success_rate", []))

    out = []
    for key in sorted((k for k in values if k[3] == REWARD and cce_alpha(k[2]) is not None
                       and seeds(k) >= MIN_SEEDS), key=row_order):
        algo, terrain, method, _ = key
        for baseline in BASELINES:
            base = (algo, terrain, baseline, REWARD)
            if seeds(base) < MIN_SEEDS:
                continue
            for metric in METRICS:
                if metric not in values[key] or metric not in values[base]:
                    continue
                flags = ((censoring[key][metric], censoring[base][metric])
                         if metric == "samples_to_80" else None)
                comparison = compare(values[key][metric], values[base][metric],
                                     metric == "success_rate", flags)
                if comparison is not None:
                    out.append(SummaryComparison(algo, terrain, method, baseline, metric,
                                                 comparison))
    return with_holm(out)


def with_holm(comparisons: list[SummaryComparison]) -> list[SummaryComparison]:
    """The comparisons with ``holm_p`` set within each metric's pre-registered family."""
    out = list(comparisons)
    for metric in FAMILIES:
        members = [i for i, c in enumerate(out) if c.metric == metric and c.preregistered]
        adjusted = holm([out[i].comparison.p_value for i in members])
        for index, p in zip(members, adjusted, strict=True):
            old = out[index]
            out[index] = SummaryComparison(old.algo, old.terrain, old.method, old.baseline,
                                           old.metric, old.comparison, p)
    return out


def row_order(key: CellKey) -> tuple:
    """Learner, terrain (even first), then alpha from small to the paper's."""
    return algo_rank(key[0]), key[1], cce_alpha(key[2]) or 0


def family_sizes(comparisons: list[SummaryComparison]) -> dict[str, int]:
    return {metric: sum(c.metric == metric and c.preregistered for c in comparisons)
            for metric in FAMILIES}


# -- the table ------------------------------------------------------------------------------
@dataclass
class Notes:
    """Footnotes to rows of the summary table: the marker per (learner, terrain, method) and
    the text per marker, in order."""

    markers: dict[tuple[str, str, str], list[str]] = field(default_factory=dict)
    texts: list[str] = field(default_factory=list)

    def add(self, rows: Iterable[tuple[str, str, str]], text: str) -> None:
        marker = "¹²³⁴⁵⁶⁷⁸⁹"[len(self.texts)]
        self.texts.append(f"{marker} {text}")
        for row in rows:
            self.markers.setdefault(row, []).append(marker)


def short_terrain(terrain: str) -> str:
    return HUSKY_TERRAINS.get(terrain, terrain)


def _marked(text: str, resolved: bool | None, after_holm: bool | None) -> str:
    return (f"**{text}**" if resolved is not None else text) + ("†" if after_holm is not None
                                                                else "")


def summary_cell(sr: SummaryComparison | None, samples: SummaryComparison | None) -> str:
    """``+1 [-14, +15] · 0.52 · +0.3k c1:0``: the SR difference with its CI, P(CCE better),
    the samples-to-80 % difference (its CI is in the figure and the appendix) and how many
    runs of each side are censored; resolved verdicts in bold, † after Holm."""
    if sr is None:
        return "-"
    text = (f"{_marked(format_difference(sr.comparison.difference, 0), sr.raw, sr.after_holm)}"
            f" · {sr.comparison.improvement[0]:.2f}")
    if samples is not None:
        cut, seeds = samples.comparison.censored, samples.comparison.seeds
        if cut == seeds:
            return text + " · never"
        thousands = f"{signed_thousands(samples.comparison.difference[0])}k"
        text += f" · {_marked(thousands, samples.raw, samples.after_holm)}"
        if any(cut):
            text += f" c{cut[0]}:{cut[1]}"
    return text


def summary_table(comparisons: list[SummaryComparison],
                  estimates: dict[CellKey, dict[str, Estimate]], notes: Notes) -> list[str]:
    """Table (a): a row per CCE cell, a column per baseline of :data:`BASELINES`."""
    if not comparisons:
        return ["*(No CCE cell and baseline with enough evaluated seeds yet.)*"]
    by_cell: dict[CellKey, dict[tuple[str, str], SummaryComparison]] = {}
    for item in comparisons:
        by_cell.setdefault(item.cce_key, {})[(item.baseline, item.metric)] = item
    lines = ["| (a) learner | terrain | alpha | status | CCE test SR % | "
             + " | ".join(f"vs {method_label(b)}" for b in BASELINES) + " |",
             "|" + "---|" * (5 + len(BASELINES))]
    for key, cells in by_cell.items():
        algo, terrain, method, _ = key
        marks = "".join(notes.markers.get((algo, terrain, method), []))
        status = "pre-registered" if method == "cce" else "exploratory"
        sr = estimates.get(key, {}).get("success_rate")
        lines.append(f"| {algo_label(algo, terrain)}{marks} | {short_terrain(terrain)} | "
                     f"{cce_alpha(method)} | {status} | {format_estimate(sr, 0)} | "
                     + " | ".join(summary_cell(cells.get((b, "success_rate")),
                                               cells.get((b, "samples_to_80")))
                                  for b in BASELINES) + " |")
    return lines


def summary_legend(comparisons: list[SummaryComparison]) -> str:
    sizes = family_sizes(comparisons)
    return (f"(a) Husky, {REWARD} reward. Cells: SR difference IQM(CCE) - IQM(baseline), points "
            "[95 % CI] · P(CCE better) · samples-to-80 % difference, thousands (cN:M: runs "
            "censored, at the budget; never: all). **Bold**: resolved (samples: by P, censored "
            f"last); †: after Holm (families: {sizes['success_rate']} SR, "
            f"{sizes['samples_to_80']} samples).")


# -- footnotes: what the rows do not show ------------------------------------------------------
def buffer_note(records: list[RunRecord], runs_dir: Path, rows: set[tuple[str, str, str]],
                notes: Notes) -> None:
    """SAC's replay capacity follows K_c (``--buffer-trajectories`` x K_c transitions), so
    CCE's buffer outgrows the fixed baselines' by far: name it on SAC's rows."""
    sac = [r for r in records if r.algo == "sac" and r.reward == REWARD
           and r.trajectory_lengths.size]
    mine = sorted(row for row in rows if row[0] == "sac")
    if not sac or not mine:
        return
    factor = {r.name: formats.load_summary(runs_dir / r.name).get("args", {}).get(
        "buffer_trajectories") for r in sac}
    if None in factor.values() or len(set(factor.values())) != 1:
        return
    times = next(iter(factor.values()))
    capacity = {method: int(times * max(np.nanmax(r.trajectory_lengths) for r in sac
                                        if r.method == method))
                for method in ("cce", *HUSKY_BASELINES) if any(r.method == method for r in sac)}
    fixed = [f"{capacity[m]:,} for {method_label(m)}" for m in capacity if m != "cce"]
    top = max(np.nanmax(r.trajectory_lengths) for r in sac if r.method == "cce")
    notes.add(mine, f"SAC's replay holds {times} x K_c transitions: CCE's buffer reaches "
                    f"{capacity.get('cce', 0):,} (K_c up to {top:.0f}) against "
                    + ", ".join(fixed) + ", so SAC's CCE rows also compare buffer sizes.")


def seed_blocks(records: list[RunRecord]) -> list[tuple[str, str, int, int, list]]:
    """Cells whose seeds were extended by a later pre-registered block (PPO uneven, seeds
    10-19, run on another CPU model): per block, ``(learner, terrain, first seed of the late
    block, its last seed, [(method, IQM test SR of the early seeds, of the late ones)])``."""
    out = []
    for block in PREREGISTERED_BLOCKS:
        terrain, reward = split_env(block.env_id)
        first = min(block.seeds)
        if first == 0 or reward != REWARD:
            continue
        methods = []
        for method in (*block.methods, FIXED_T):
            runs = [r for r in records if r.key == (block.learner, terrain, method, reward)
                    and r.evaluation]
            early = iqm_with_ci(100 * r.evaluation["metrics"]["success_rate"] for r in runs
                                if r.seed < first)
            late = iqm_with_ci(100 * r.evaluation["metrics"]["success_rate"] for r in runs
                               if r.seed >= first)
            if early[3] and late[3]:
                methods.append((method, early, late))
        if methods:
            out.append((block.learner, terrain, first, max(block.seeds), methods))
    return out


def seed_block_note(records: list[RunRecord], rows: set[tuple[str, str, str]],
                    notes: Notes) -> None:
    """Name the later block of seeds on the rows of its cells, with the largest gap."""
    for learner, terrain, first, last, methods in seed_blocks(records):
        mine = sorted(row for row in rows if row[:2] == (learner, terrain))
        if not mine:
            continue
        method, early, late = max(methods, key=lambda m: abs(m[1][0] - m[2][0]))
        notes.add(mine, f"{algo_label(learner)}, {short_terrain(terrain)}: seeds "
                        f"{first}-{last} were a later block, run on another CPU model (the "
                        "run files record none: grid.json logs each invocation's start, host "
                        "and CPU count). Test SR IQM by block, largest gap: "
                        f"{method_label(method)} "
                        f"{early[0]:.0f} (s0-{first - 1}) vs {late[0]:.0f} (s{first}-{last}).")


def seed_block_table(records: list[RunRecord]) -> list[str]:
    """Per block of seeds of :func:`seed_blocks`: each method's test SR, early and late."""
    lines = []
    for learner, terrain, first, last, methods in seed_blocks(records):
        lines += [f"{algo_label(learner)}, {short_terrain(terrain)} terrain: test SR % (IQM "
                  f"[95 % CI]) of seeds 0-{first - 1} and of seeds {first}-{last}, which ran "
                  "on another CPU model.", "",
                  "| method | seeds 0-" f"{first - 1} | seeds {first}-{last} |", "|---|---|---|",
                  *(f"| {method_label(m)} | {format_estimate(early, 0)} | "
                    f"{format_estimate(late, 0)} |"
                    for m, early, late in methods), ""]
    return lines


def schedule_note(records: list[RunRecord], runs_dir: Path, rows: set[tuple[str, str, str]],
                  notes: Notes) -> None:
    """At an alpha no larger than T, K_c never passes T and may hardly move: give, per such
    row, K_c's range and the updates a run makes beside the paper's fixed baselines'."""
    def updates(key: CellKey) -> list[int]:
        """Each finished run's update count (summary.json's ``updates``); empty if any run
        lacks one."""
        found = [formats.load_summary(runs_dir / r.name).get("updates") for r in records
                 if r.key == key and r.returns.size]
        return [] if None in found else found

    for algo, terrain, method in sorted(rows, key=lambda r: (algo_rank(r[0]), r[1],
                                                             cce_alpha(r[2]) or 0)):
        alpha = cce_alpha(method)
        runs = [r for r in records if r.key == (algo, terrain, method, REWARD)
                and r.trajectory_lengths.size]
        fixed = {m: updates((algo, terrain, m, REWARD)) for m in HUSKY_BASELINES}
        if not runs or alpha > HUSKY_T or not all(fixed.values()) or not updates(
                (algo, terrain, method, REWARD)):
            continue
        low = min(np.nanmin(r.trajectory_lengths) for r in runs)
        high = max(np.nanmax(r.trajectory_lengths) for r in runs)
        baselines = " / ".join(f"{iqm_with_ci(found)[0]:.0f}" for found in fixed.values())
        notes.add([(algo, terrain, method)],
                  f"{algo_label(algo, terrain)}, {short_terrain(terrain)}, alpha {alpha}: K_c "
                  f"stays in [{low:.0f}, {high:.0f}], and a run makes "
                  f"{iqm_with_ci(updates((algo, terrain, method, REWARD)))[0]:.0f} updates "
                  f"(IQM) against {baselines} for "
                  + " / ".join(method_label(m) for m in fixed) + ".")


# -- the conclusions, in plain words ------------------------------------------------------------
def _find(comparisons: list[SummaryComparison], algo: str, terrain: str, baseline: str,
          metric: str = "success_rate", method: str = "cce") -> SummaryComparison | None:
    return next((c for c in comparisons if (c.algo, c.terrain, c.method, c.baseline, c.metric)
                 == (algo, terrain, method, baseline, metric)), None)


def _sr(estimates: dict[CellKey, dict[str, Estimate]], key: CellKey) -> float:
    return estimates.get(key, {}).get("success_rate", (math.nan,))[0]


def _who(item: SummaryComparison) -> str:
    return (f"{algo_label(item.algo, item.terrain)}, {short_terrain(item.terrain)}, vs "
            f"{method_label(item.baseline)}")


def _tally(items: list[SummaryComparison], better: bool) -> tuple[int, int]:
    """How many are resolved CCE's way (or the other), by the raw CI and after Holm."""
    return sum(c.raw is better for c in items), sum(c.after_holm is better for c in items)


def _preregistered(comparisons: list[SummaryComparison], metric: str,
                   baselines: tuple[str, ...]) -> list[SummaryComparison]:
    return [c for c in comparisons if c.preregistered and c.metric == metric
            and c.baseline in baselines]


def table_one_line(comparisons: list[SummaryComparison],
                   estimates: dict[CellKey, dict[str, Estimate]], reinforces: set[str]) -> str:
    """The paper's Table I (REINFORCE) against ours, on its strongest fixed baseline, for the
    REINFORCE that learns best here."""
    learners = sorted({c.algo for c in comparisons if c.algo in reinforces and c.preregistered},
                      key=lambda a: -np.nanmean([_sr(estimates, (a, t, "cce", REWARD))
                                                 for t in HUSKY_TERRAINS]))
    if not learners:
        return "No REINFORCE cell has the seeds for a Table I comparison yet."
    best, ours, paper, held = learners[0], [], [], []
    strongest = {t: max(HUSKY_BASELINES, key=lambda m, t=t: PAPER_TABLE[(t, m)][0])
                 for t in HUSKY_TERRAINS}
    for terrain, baseline in strongest.items():
        found = _find(comparisons, best, terrain, baseline)
        if found is not None:
            gain = PAPER_TABLE[(terrain, "cce")][0] - PAPER_TABLE[(terrain, baseline)][0]
            paper.append(f"{gain:+d} ({short_terrain(terrain)})")
            ours.append(format_difference(found.comparison.difference, 0))
            held.append(found.after_holm is True)
    names = " and ".join(sorted({method_label(b) for b in strongest.values()}))
    idle = [a for a in learners[1:] if all(
        _sr(estimates, k) == 0 for k in estimates if k[0] == a and k[3] == REWARD)]
    verdict = ("reproduces" if held and all(held) else
               "does not reproduce" if not any(held) else "reproduces in part")
    return (f"**Table I {verdict}.** The paper's REINFORCE gains {' and '.join(paper)} points "
            f"over {names}, its strongest baseline; here {algo_label(best)} gets "
            f"{' and '.join(ours)}"
            + "".join(f", and {algo_label(a)} reaches no test goal with any method"
                      for a in idle) + ".")


def baselines_line(comparisons: list[SummaryComparison]) -> str:
    """The paper's three baselines, every learner, pre-registered: test SR and samples."""
    sr = _preregistered(comparisons, "success_rate", HUSKY_BASELINES)
    samples = _preregistered(comparisons, "samples_to_80", HUSKY_BASELINES)
    (better, better_holm), (fewer, fewer_holm) = _tally(sr, True), _tally(samples, True)
    (worse_n, worse_holm), (more, more_holm) = _tally(sr, False), _tally(samples, False)
    resolved = [c for c in sr if c.raw is not None]
    named = ("; ".join(f"{_who(c)} {format_difference(c.comparison.difference, 0)}"
                       for c in resolved) if len(resolved) <= 2 else "in (a)")
    return (f"**Against the paper's three baselines** (pre-registered, {len({c.algo for c in sr})}"
            f" learners), CCE's test SR is better in {better} of {len(sr)} and worse in "
            f"{worse_n}" + (f" ({named})" if resolved else "")
            + f", {better_holm} and {worse_holm} after Holm; it needs fewer samples to 80 % in "
            f"{fewer} of {len(samples)} and more in {more}, {fewer_holm} and {more_holm} after "
            "Holm.")


def fixed_t_line(comparisons: list[SummaryComparison],
                 values: dict[CellKey, dict[str, list[float]]]) -> str:
    """CCE's resolved gains against K = T, beside what the paper's fixed K gain against it."""
    gains = [c for c in _preregistered(comparisons, "success_rate", (FIXED_T,)) if c.raw]
    if not gains:
        return f"**Against {method_label(FIXED_T)}** no pre-registered comparison shows CCE better."
    ours: dict[str, list[str]] = {}
    theirs, as_much = [], True
    for gain in gains:
        fixed = [found.difference[0] for found in (
            compare(values[(gain.algo, gain.terrain, m, REWARD)]["success_rate"],
                    values[(gain.algo, gain.terrain, FIXED_T, REWARD)]["success_rate"])
            for m in HUSKY_BASELINES) if found is not None]
        ours.setdefault(algo_label(gain.algo), []).append(
            f"{short_terrain(gain.terrain)} {format_difference(gain.comparison.difference, 0)}"
            + ("†" if gain.after_holm else ""))
        low, high = (f"{min(fixed):+.0f}", f"{max(fixed):+.0f}") if fixed else ("n/a", "n/a")
        theirs.append(low if low == high else f"{low} to {high}")
        as_much = as_much and bool(fixed) and max(fixed) >= round(gain.comparison.difference[0])
    short = method_label(FIXED_T).split(" (")[0]
    return (f"**CCE's resolved SR gains are against {method_label(FIXED_T)} only**: "
            + "; ".join(f"{who} {', '.join(found)}" for who, found in ours.items())
            + (f". The paper's fixed K gain as much over {short} there ({'; '.join(theirs)}): "
               "the gain is not CCE's own." if as_much else
               f". The paper's fixed K gain over {short} there: {'; '.join(theirs)}."))


def planner_line(planner: list[SummaryComparison], estimates: dict[CellKey, dict[str, Estimate]]
                 ) -> str:
    """The Ego-graph planner against every CCE learner that learns, and the best fixed K."""
    learning = [c for c in planner if _sr(estimates, c.cce_key) > 0]
    if not learning:
        return "**The Ego-graph planner** has no comparison with a CCE learner that learns yet."
    terrain = learning[0].terrain
    planner_sr = _sr(estimates, (PLANNER, terrain, PLANNER, REWARD))
    gaps = [-c.comparison.difference[0] for c in learning]
    fixed = [k for k in estimates if k[1:] == (terrain, k[2], REWARD)
             and k[2] in BASELINES and not math.isnan(_sr(estimates, k))]
    best = max(fixed, key=lambda k: _sr(estimates, k))
    above = planner_sr - _sr(estimates, best)
    word = "beats" if min(gaps) > 0 else "trails" if max(gaps) < 0 else "is within"
    spread = (f"{min(gaps):.0f} to {max(gaps):.0f}" if word == "beats"
              else f"{-max(gaps):.0f} to {-min(gaps):.0f}" if word == "trails"
              else f"{min(gaps):+.0f} to {max(gaps):+.0f}")
    return (f"**On {short_terrain(terrain)} terrain the Ego-graph planner** "
            f"({planner_sr:.0f} %) {word} every CCE learner that learns by {spread} points, and "
            f"the best fixed-K learner ({algo_label(best[0])} {method_label(best[2])}, "
            f"{_sr(estimates, best):.0f} %) {'beats it' if above < 0 else 'trails it'} by "
            f"{abs(above):.0f}.")


def planner_comparisons(values: dict[CellKey, dict[str, list[float]]]
                        ) -> list[SummaryComparison]:
    """Each learner's CCE (the paper's alpha) against the Ego-graph planner on the terrain of
    the paper's claim (uneven), test SR."""
    out = []
    for key in sorted((k for k in values if k[3] == REWARD and k[2] == "cce"
                       and k[1] == "HuskyUneven"), key=row_order):
        planner = (PLANNER, key[1], PLANNER, REWARD)
        if min(len(values[key].get("success_rate", [])),
               len(values.get(planner, {}).get("success_rate", []))) < MIN_SEEDS:
            continue
        comparison = compare(values[key]["success_rate"], values[planner]["success_rate"])
        out.append(SummaryComparison(*key[:3], PLANNER, "success_rate", comparison))
    return out


def conclusion_line(comparisons: list[SummaryComparison], records: list[RunRecord]) -> str:
    """What CCE's schedule became at the paper's alpha, and what a user should take away."""
    cce = [r for r in records if r.method == "cce" and r.reward == REWARD
           and r.trajectory_lengths.size and r.max_episode_steps]
    passed = {algo: (sum(bool(np.nanmax(r.trajectory_lengths) > r.max_episode_steps)
                         for r in cce if r.algo == algo), sum(r.algo == algo for r in cce))
              for algo in sorted({r.algo for r in cce}, key=algo_rank)}
    found = [f"{k} of {n} {algo_label(a)}" for a, (k, n) in passed.items() if k]
    schedule = (", ".join(found[:-1]) + (" and " if len(found) > 1 else "") + found[-1]
                if found else "none of the")
    gains = [c for c in comparisons if c.preregistered and c.baseline in HUSKY_BASELINES
             and c.after_holm is True]
    fixed = f"{min(HUSKY_FIXED_LENGTHS)}-{max(HUSKY_FIXED_LENGTHS)}"
    advice = (f"here CCE at the paper's settings is no reason to expect more successes or "
              f"fewer samples than a fixed K of {fixed}." if not gains else
              f"CCE beats a fixed K of {fixed} after Holm in {len(gains)} comparisons (table (a),"
              " †); elsewhere it does not.")
    return (f"**What to conclude.** At alpha {ALPHA}, K_c passes T = {HUSKY_T} (CCE then "
            f"updates once per episode, as K = T) in {schedule} runs; {advice}")


# -- results.json and the README ------------------------------------------------------------------
def _clean(values: Iterable[float]) -> list[float | None]:
    return [None if math.isnan(v) else round(float(v), 6) for v in values]


def summary_json(comparisons: list[SummaryComparison], planner: list[SummaryComparison]
                 ) -> dict[str, Any]:
    """The summary's comparisons as results.json holds them (``summary``)."""
    def entry(item: SummaryComparison) -> dict[str, Any]:
        comparison = item.comparison
        return {"learner": item.algo, "terrain": item.terrain, "method": item.method,
                "alpha": cce_alpha(item.method), "baseline": item.baseline,
                "metric": item.metric, "preregistered": item.preregistered,
                "difference": _clean(comparison.difference[:3]),
                "p_cce_better": _clean(comparison.improvement[:3]),
                "seeds": list(comparison.seeds), "censored": list(comparison.censored),
                "rule": "rank" if comparison.rank_rule else "difference",
                "p_value": comparison.p_value, "holm_p": item.holm_p,
                "verdict": verdict_word(item.raw),
                "verdict_after_holm": (verdict_word(item.after_holm)
                                       if item.holm_p is not None else None)}

    sizes = family_sizes(comparisons)
    return {"reward": REWARD, "resamples": comparisons[0].comparison.resamples if comparisons
            else None,
            "families": {metric: {"name": name, "size": sizes[metric],
                                  "members": "the pre-registered comparisons of this metric"}
                         for metric, name in FAMILIES.items()},
            "comparisons": [entry(c) for c in comparisons],
            "planner": [entry(c) for c in planner]}


README_START = "<!-- results table: generated by python examples/report.py --readme -->"
README_END = "<!-- end of results table -->"


def readme_table(results: dict[str, Any], page: str) -> str:
    """The README's results table (at most 15 lines), from results.json: per learner and
    terrain, CCE's test SR and its difference to the best of the paper's three baselines
    (by IQM) with the verdict after Holm's correction; and the Ego-graph planner's SR.
    ``page``: the results page's path as the README links it."""
    cells = results["cells"]
    summary = results["summary"]

    def sr(algo: str, terrain: str, method: str) -> list | None:
        return cells.get(f"{algo} / {terrain} / {method} / {REWARD}", {}).get("success_rate")

    def estimate(found: list) -> str:
        return format_estimate(tuple(math.nan if v is None else v for v in found), 0)

    lines = [f"| learner | terrain | CCE test SR % | best of the paper's baselines | CCE - it, "
             f"points [95 % CI] | after Holm ([details]({page})) |", "|---|---|---|---|---|---|"]
    for entry in summary["comparisons"]:
        if not (entry["preregistered"] and entry["metric"] == "success_rate"):
            continue
        algo, terrain = entry["learner"], entry["terrain"]
        scores = {m: sr(algo, terrain, m) for m in HUSKY_BASELINES if sr(algo, terrain, m)}
        best = max(scores, key=lambda m: (scores[m][0], -BASELINES.index(m))) if scores else None
        if entry["baseline"] != best:
            continue
        difference = format_difference((*entry["difference"], 0), 0)
        lines.append(f"| {algo_label(algo, terrain)} | {short_terrain(terrain)} | "
                     f"{estimate(sr(algo, terrain, 'cce'))} | {method_label(best)} "
                     f"{estimate(scores[best])} | {difference} | "
                     f"{entry['verdict_after_holm']} |")
    lines += [f"| {algo_label(PLANNER)}: no learning | {short_terrain(t)} | planner: "
              f"{estimate(sr(PLANNER, t, PLANNER))} | | | |"
              for t in HUSKY_TERRAINS if sr(PLANNER, t, PLANNER)]
    return "\n".join(lines[:15])
