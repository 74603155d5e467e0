"""The results pages: ``docs/results.md`` (the answer, on one screen),
``docs/results-details.md`` (the appendix: every comparison, the claims' verdicts, the tables,
the grid's progress), ``docs/results.json`` and ``docs/figures/``, from an experiment grid's
committed run folders; and the README's results table, from ``results.json``.

What is missing is listed per cell (seeds done of seeds planned, from
:func:`cce_experiments.plan.build_runs`) with the commands that continue the grid. Text that
comes from the file system (run folder names, unreadable files) is escaped (:func:`inert`),
so that a folder's name cannot put markup or a link on the page.

Example:
    >>> continue_commands("quick")[0]
    'python examples/reproduce.py --profile quick   # finished runs are skipped'
    >>> inert("<img src=x onerror=alert(1)>[x](javascript:y)")
    '&lt;img src=x onerror=alert\\\\(1\\\\)&gt;\\\\[x\\\\]\\\\(javascript:y\\\\)'
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cce_experiments import formats
from cce_experiments.figures import FIGURES, draw_figures
from cce_experiments.paper import (
    ALPHA,
    EPISODES,
    HUSKY_FIXED_LENGTHS,
    HUSKY_K0,
    HUSKY_T,
    PAPER_CLAIM,
    PAPER_REFERENCE,
)
from cce_experiments.plan import cce_alpha
from cce_experiments.records import (
    ALGO_LABEL,
    FIXED_T,
    SUCCESS_LEVEL,
    SUCCESS_WINDOW,
    CellKey,
    RunRecord,
    algo_label,
    algo_rank,
    cell_censoring,
    cell_name,
    cell_order,
    cell_values,
    done_seeds,
    load_runs,
    method_label,
    planned_seeds,
)
from cce_experiments.stats import (
    BOOTSTRAP_RESAMPLES,
    CURVE_RESAMPLES,
    LAST_EPISODES,
    LEVEL,
    SMOOTH_EPISODES,
    Estimate,
    format_difference,
    format_estimate,
    format_thousands,
    holm,
    iqms_with_ci,
)
from cce_experiments.summary import (
    FAMILIES,
    README_END,
    README_START,
    REWARD,
    Notes,
    SummaryComparison,
    baselines_line,
    buffer_note,
    conclusion_line,
    family_sizes,
    fixed_t_line,
    planner_comparisons,
    planner_line,
    readme_table,
    schedule_note,
    seed_block_note,
    seed_block_table,
    short_terrain,
    summary_comparisons,
    summary_json,
    summary_legend,
    summary_table,
    table_one_line,
    verdict_word,
)
from cce_experiments.tables import (
    alpha_table,
    maze_learning_lines,
    navigation_table,
    onset_table,
    preregistered_cells_table,
    progress_summary,
    progress_table,
    replace_between_markers,
    sample_table,
    schedule_table,
    table_head,
    training_table,
)
from cce_experiments.verdicts import (
    COMPARABLE_RETURN_MARGIN,
    MIN_SEEDS,
    verdict_section,
)

PREREGISTRATION = "preregistration-round3.md"  # beside results.md in docs/
POINTMAZE_SELECTION = "pointmaze_selection.md"  # examples/select_pointmaze.py writes it there
DETAILS = "results-details.md"
DEVIATIONS = "deviations.md"  # static, beside the generated pages
ENVIRONMENTS = "environments.md"  # the Husky and its arrival reward (the docs site)
SUMMARY_LINES = 40  # the first screen: table, figure and conclusions within these lines


def continue_commands(profile: str) -> list[str]:
    return [f"python examples/reproduce.py --profile {profile}   # finished runs are skipped",
            f"python examples/reproduce.py --profile {profile} --backend ray   "
            "# the same on a Ray cluster",
            f"python examples/reproduce.py --profile {profile} --dry-run --workers 2   "
            "# what is left and its projected cost",
            f"python examples/report.py --profile {profile}   # then regenerate this page"]


_MARKDOWN_PUNCTUATION = re.compile(r"([\\`*_{}\[\]()#+\-.!|~])")


def inert(text: str) -> str:
    """``text`` from the file system as it reads, with nothing in it that markdown or HTML
    would act on: ``& < >`` as entities, markdown punctuation escaped with a backslash,
    control characters (a newline in a folder name) as ``\\xNN``."""
    text = "".join(ch if ch.isprintable() else f"\\x{ord(ch):02x}" for ch in text)
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return _MARKDOWN_PUNCTUATION.sub(r"\\\1", text)


def figure_block(written: dict[str, bool], key: str, caption: str) -> list[str]:
    if not written.get(key):
        return [f"*({caption}: no data yet.)*", ""]
    return [f"![{caption}](figures/{FIGURES[key]})", "", f"*{caption}*", ""]


@dataclass
class Report:
    """Everything the pages are made of."""

    profile: str
    runs_dir: Path
    records: list[RunRecord]
    failed: list[str]
    unreadable: list[str]  # "<path>: <why>" per result file that does not read back
    plan: dict[CellKey, list[int]] | None
    values: dict[CellKey, dict[str, list[float]]]
    estimates: dict[CellKey, dict[str, Estimate]]
    censoring: dict[CellKey, dict[str, list[bool]]]
    verdict_lines: list[str] = field(default_factory=list)
    comparison_tables: list[str] = field(default_factory=list)
    tally: dict[str, int] = field(default_factory=dict)  # claims, by the verdict's rule
    overlap_tally: dict[str, int] = field(default_factory=dict)  # by non-overlap of the CIs
    summary: list[SummaryComparison] = field(default_factory=list)
    planner: list[SummaryComparison] = field(default_factory=list)
    notes: Notes = field(default_factory=Notes)

    @property
    def censored(self) -> dict[CellKey, dict[str, int]]:
        return {key: {metric: sum(flags) for metric, flags in row.items()}
                for key, row in self.censoring.items()}


def build_report(profile: str, results: Path) -> Report:
    runs_dir = results / profile / "runs"
    records, failed, unreadable = load_runs(runs_dir) if runs_dir.is_dir() else ([], [], [])
    values = cell_values(records)
    estimates = {key: iqms_with_ci(row) for key, row in values.items()}
    censoring = cell_censoring(records)
    plan = planned_seeds(profile, results)
    lines, tables, tally, overlap_tally = verdict_section(estimates, values, records, plan,
                                                         censoring)
    summary = summary_comparisons(values, censoring)
    report = Report(profile, runs_dir, records, failed, unreadable, plan, values, estimates,
                    censoring, lines, tables, tally, overlap_tally, summary,
                    planner_comparisons(values))
    rows = {c.cce_key[:3] for c in summary}
    buffer_note(records, runs_dir, rows, report.notes)
    seed_block_note(records, rows, report.notes)
    schedule_note(records, runs_dir, rows, report.notes)
    return report


# -- docs/results.md: the answer ---------------------------------------------------------------
def method_lines(report: Report) -> list[str]:
    """The method in three lines, its numbers from the paper's settings and the runs."""
    seeds = {}
    for key, found in done_seeds(report.records).items():
        if key[3] == REWARD and key[2] == "cce":
            seeds.setdefault(key[0], set()).add(len(set(found)))
    counts = ", ".join(f"{algo_label(a)} {'/'.join(map(str, sorted(n)))}"
                       for a, n in sorted(seeds.items(), key=lambda item: algo_rank(item[0])))
    k0 = " / ".join(str(k) for k in HUSKY_K0.values())
    fixed = ", ".join(str(k) for k in HUSKY_FIXED_LENGTHS)
    return ["- **Method.** CCE sets the trajectory length K (the samples between two updates) "
            "from the policy's entropy, K_c = round(alpha - H_c / H_0 (alpha - k0)): short "
            "while the policy is uncertain, longer as it grows confident.",
            f"- **Here.** The paper's Husky navigation in PyBullet (not its Unity world; "
            f"[deviations]({DEVIATIONS})), the arrival reward, T = {HUSKY_T}, {EPISODES} episodes, "
            f"k0 {k0} (even / uneven), alpha {ALPHA}, against fixed K = {fixed}, "
            f"{HUSKY_FIXED_LENGTHS[-1]} + max entropy and {method_label(FIXED_T)}.",
            f"- **Runs.** Seeds per CCE cell: {counts}; 100 test trials per run on held-out "
            f"terrain; IQM over seeds with 95 % bootstrap CIs ({BOOTSTRAP_RESAMPLES:,} "
            f"resamples; [how to read]({DETAILS}#how-to-read-these-pages))."]


def summary_page(report: Report, written: dict[str, bool]) -> list[str]:
    """docs/results.md: the claim, the method, table (a), figure (b), conclusions (c)."""
    notes = [f"- {text}" for text in (summary_legend(report.summary), *report.notes.texts)]
    conclusions = [
        table_one_line(report.summary, report.estimates, reinforce_learners()),
        baselines_line(report.summary),
        fixed_t_line(report.summary, report.values),
        planner_line(report.planner, report.estimates),
        conclusion_line(report.summary, report.records),
    ]
    figure = (f"![(b) IQM(CCE) - IQM(baseline) with 95 % CIs, every pre-registered comparison]"
              f"(figures/{FIGURES['summary']})" if written.get("summary")
              else "*(b): no pre-registered comparison has data yet.*")
    return [
        "# Results: does CCE reproduce?",
        f"**The paper's claim** ({PAPER_REFERENCE}): {PAPER_CLAIM}",
        "",
        *method_lines(report),
        "",
        *summary_table(report.summary, report.estimates, report.notes),
        "",
        *notes,
        "",
        figure,
        "",
        "**(c) What a user should conclude**",
        "",
        *[f"{i}. {line}" for i, line in enumerate(conclusions, start=1)],
        "",
        f"Everything else: [every comparison, the claims' verdicts, runs per cell, grid progress"
        f"]({DETAILS}); [deviations from the paper]({DEVIATIONS}); "
        f"[the pre-registration]({PREREGISTRATION}).",
        "",
        f"Generated by `python examples/report.py --profile {report.profile}` from the "
        f"committed runs (`results/{report.profile}/runs/`); do not edit by hand.",
        "",
    ]


def reinforce_learners() -> set[str]:
    """The learners of the grid that run algos/reinforce.py (the paper's Table I is its)."""
    return {algo for algo, name in ALGO_LABEL.items() if name.startswith("REINFORCE")}


# -- docs/results-details.md: the appendix -------------------------------------------------
def reading_guide(report: Report) -> list[str]:
    sizes = family_sizes(report.summary)
    return [
        "## How to read these pages",
        "",
        f"- **IQM and CI.** Per cell, the interquartile mean over seeds (the mean of the middle "
        f"half) with a 95 % percentile-bootstrap CI: the seeds resampled {BOOTSTRAP_RESAMPLES:,} "
        "times (a fixed seed; the values sorted first, so the order of the runs cannot move a "
        "bound).",
        "- **A comparison** of CCE with a baseline (same learner and terrain): IQM(CCE) - "
        "IQM(baseline) with the 95 % CI of the difference, each side's seeds resampled "
        "independently (rliable's stratified bootstrap), and P(CCE better), the probability "
        "that a run of CCE beats a run of the baseline (ties count one half), with its CI. "
        "P(CCE better) is oriented: above 0.5 means CCE is better, also where lower is better "
        "(samples, path length, elevation cost).",
        "- **Raw verdict**: the CI of the difference excludes 0 (the pre-registered rule). "
        f"**After Holm**: the two-sided bootstrap p-value (twice the share of resamples on the "
        f"far side of 0), Holm-adjusted within its family, is below {LEVEL:g}. The families, "
        f"fixed before looking: the pre-registered comparisons of the summary table, one per "
        f"metric ({sizes['success_rate']} on test SR, {sizes['samples_to_80']} on samples to "
        f"{100 * SUCCESS_LEVEL:.0f} %).",
        f"- **Censored runs.** Samples to {100 * SUCCESS_LEVEL:.0f} % counts the training "
        f"samples until the success rate over the trailing {SUCCESS_WINDOW} episodes first "
        "reaches it; a run that never does is censored. It counts as the budget in an IQM (the "
        "least it could have needed: a bound, shown beside its number of censored runs) and "
        "ranks last, tied with the other censored runs, in P(CCE faster); a samples comparison's "
        "verdict rests on P (its CI excludes 0.5), so the value given to a censored run favours "
        "neither side.",
        "- **Pre-registered or exploratory.** CCE at the paper's alpha against the paper's "
        f"three baselines and {method_label(FIXED_T)} tests the paper's claims, by the rule of "
        f"[the pre-registration]({PREREGISTRATION}), which was written after the first grid's "
        "runs and before the cells it adds. CCE at other alphas was registered as descriptive: "
        "exploratory, no verdict.",
        "",
    ]


def comparison_rows(items: list[SummaryComparison]) -> list[str]:
    lines = table_head("learner", "terrain", "alpha", "status", "baseline", "metric",
                       "CCE - baseline [95 % CI]", "P(CCE better) [95 % CI]", "censored",
                       "p", "Holm p", "verdict", "after Holm")
    for item in items:
        comparison = item.comparison
        difference = (format_difference(comparison.difference, 0) if item.metric != "samples_to_80"
                      else format_thousands(comparison.difference))
        lines.append(
            f"| {algo_label(item.algo, item.terrain)} | {short_terrain(item.terrain)} | "
            f"{cce_alpha(item.method)} | "
            f"{'pre-registered' if item.preregistered else 'exploratory'} | "
            f"{method_label(item.baseline)} | {FAMILIES.get(item.metric, item.metric)} | "
            f"{difference} "
            f"| {format_estimate(comparison.improvement, 2)} | "
            f"{comparison.censored[0]} vs {comparison.censored[1]} | "
            f"{format_p(comparison.p_value)} | "
            f"{'-' if item.holm_p is None else format_p(item.holm_p)} | "
            f"{verdict_word(item.raw) if item.preregistered else '(descriptive)'} | "
            f"{verdict_word(item.after_holm) if item.holm_p is not None else '-'} |")
    return lines


def format_p(p: float) -> str:
    """A bootstrap p-value: four decimals, or ``< 0.0001`` (50,000 resamples resolve no
    finer).

    >>> format_p(0.02352), format_p(0.0)
    ('0.0235', '< 0.0001')
    """
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def wider_family_line(report: Report) -> str:
    """Holm over every test-SR comparison of the summary, exploratory ones included."""
    items = [c for c in report.summary if c.metric == "success_rate"]
    if not items:
        return ""
    adjusted = holm([c.comparison.p_value for c in items])
    survivors = [f"{algo_label(c.algo, c.terrain)}, {short_terrain(c.terrain)}, alpha "
                 f"{cce_alpha(c.method)}, vs "
                 f"{method_label(c.baseline)} {format_difference(c.comparison.difference, 0)}"
                 for c, p in zip(items, adjusted, strict=True) if p < LEVEL]
    return (f"Over all {len(items)} test-SR comparisons of the table, the alpha sweep included "
            "(a wider family than the pre-registered one), Holm's correction leaves: "
            + ("; ".join(survivors) if survivors else "none") + ".")


def grid_wall_seconds(invocations: list[dict]) -> float:
    """The wall time the grid has run: the union of its invocations' intervals, so that
    grids started side by side on one machine are not counted twice."""
    intervals, unplaced = [], 0.0
    for invocation in invocations:
        wall = invocation.get("wall_seconds", 0.0)
        try:
            start = time.mktime(time.strptime(invocation["started"], formats.TIMESTAMP_FORMAT))
        except (KeyError, TypeError, ValueError):
            unplaced += wall  # no start time logged: counted as if it ran alone
            continue
        intervals.append((start, start + wall))
    total, reach = 0.0, -math.inf
    for start, end in sorted(intervals):
        total += max(0.0, end - max(start, reach))
        reach = max(reach, end)
    return total + unplaced


def learner_progress(per_algo: dict[str, tuple[int, int]]) -> str:
    return ", ".join(f"{algo_label(a)} {d} of {p}" for a, (d, p) in
                     sorted(per_algo.items(), key=lambda item: algo_rank(item[0])))


def grid_progress(report: Report, invocations: list[dict[str, Any]]) -> list[str]:
    """The "Grid progress" section's lines: runs done of planned, wall time, failures, and
    the commands that continue the grid (or rerun a run, once it is complete)."""
    done_runs, total, per_algo = progress_summary(report.plan, report.records)
    complete = (report.plan is not None and done_runs == total and not report.failed
                and not report.unreadable)
    unreadable = ([f"- Unreadable result files (their runs are left out of these pages; "
                   f"rerunning the grid redoes them): "
                   f"{'; '.join(inert(u) for u in report.unreadable)}."]
                  if report.unreadable else [])
    return [
        (f"- Runs done: {done_runs} of {total} planned ({learner_progress(per_algo)})."
         if report.plan is not None else f"- Runs done: {done_runs} (profile "
         f"`{inert(report.profile)}` is not one of reproduce.py's: planned runs unknown)."),
        (f"- Grid wall time{'' if complete else ' so far'}: "
         f"{grid_wall_seconds(invocations) / 3600:.2f} h over {len(invocations)} "
         "invocation(s)." if invocations else "- Grid wall time: not logged."),
        (f"- Failed (see their `error.txt`; rerunning the grid retries them): "
         f"{', '.join(inert(name) for name in report.failed)}." if report.failed
         else "- Failed runs: none."),
        *unreadable,
        ("- The grid is complete. To rerun a run, delete its folder under "
         f"`results/{report.profile}/runs/`, then:" if complete else
         "- To continue (the seeds still missing per cell are listed at the end of this page):"),
        "",
        "```bash",
        *continue_commands(report.profile),
        "```",
    ]


def details_page(report: Report, written: dict[str, bool], invocations: list[dict[str, Any]]
                 ) -> list[str]:
    """docs/results-details.md: everything the summary rests on."""
    done = done_seeds(report.records)
    profile = report.profile
    tally, overlap = report.tally, report.overlap_tally or dict.fromkeys(report.tally, 0)
    return [
        f"# Results in detail: the `{inert(profile)}` profile",
        "",
        f"The appendix of [the results](results.md). Generated by `python examples/report.py "
        f"--profile {profile}` from the committed run folders of `python examples/reproduce.py "
        f"--profile {profile}` (`results/{profile}/runs/`); do not edit by hand.",
        "",
        *reading_guide(report),
        "## Every comparison of the summary",
        "",
        "The summary table's comparisons one by one (Husky, arrival reward); samples "
        "differences in thousands. Holm's families: the pre-registered rows, one per metric. "
        "p: the rule's two-sided bootstrap p-value (the difference's; on samples, P's).",
        "",
        *(comparison_rows(report.summary) if report.summary
          else ["*(No comparison has data yet.)*"]),
        "",
        wider_family_line(report),
        "",
        "CCE against the Ego-graph planner (the paper's claim T2, uneven terrain):",
        "",
        *(comparison_rows(report.planner) if report.planner else ["*(No data yet.)*"]),
        "",
        *seed_block_table(report.records),
        "## Grid progress",
        "",
        *grid_progress(report, invocations),
        "",
        "## Verdict per claim of the paper",
        "",
        "Per claim, per learner and reward: **supported** when the 95 % CI of IQM(CCE) - "
        "IQM(baseline) excludes 0 in the paper's direction, **contradicted** when it excludes "
        "0 the other way, **not resolved** when it includes 0, **no data yet** with fewer than "
        f"{MIN_SEEDS} finished seeds in a cell; on samples, the CI of P(CCE faster) against "
        "0.5 instead (censored runs ranked last). A claim against several baselines is "
        "supported when every comparison is, contradicted when any is. A claim of no "
        f"difference (P2) is supported when the difference's CI lies within "
        f"{COMPARABLE_RETURN_MARGIN:g} of 0 (in return); K1 and K2 (a per-run change) when the "
        "change's CI is above 0. \"non-overlap rule\": the rule used before the "
        "pre-registration (the two IQM CIs do not overlap), kept for comparison. Raw verdicts: "
        "the claims are many; the corrected ones are the summary's. The paper's numbers are "
        "REINFORCE's; its text says the same holds for PPO and SAC.",
        "",
        f"Tally, one verdict per claim and learner: {tally.get('supported', 0)} supported, "
        f"{tally.get('contradicted', 0)} contradicted, {tally.get('not resolved', 0)} not "
        f"resolved, {tally.get('no data yet', 0)} with no data yet; by the non-overlap rule: "
        f"{overlap.get('supported', 0)} / {overlap.get('contradicted', 0)} / "
        f"{overlap.get('not resolved', 0)} / {overlap.get('no data yet', 0)}.",
        "",
        *(report.verdict_lines or ["*(No claim has a cell in this profile.)*"]),
        "",
        "## Sample efficiency",
        "",
        f"Per run: training samples used up to and including the first episode that reached "
        f"the goal, and up to the first episode at which the success rate over the trailing "
        f"{SUCCESS_WINDOW} training episodes reaches {100 * SUCCESS_LEVEL:.0f} % (a full "
        "window). A run that never gets there is censored (\"censored\" counts those runs): "
        "its value is the budget E x T in the IQMs below, a bound.",
        "",
        *figure_block(written, "samples",
                      f"Samples to {100 * SUCCESS_LEVEL:.0f} % ({REWARD} reward): IQM and 95 % "
                      "CI per method, learner and terrain"),
        *sample_table(report.estimates, report.censored, done),
        "",
        "## CCE's alpha (exploratory)",
        "",
        "CCE at alpha 400, 800, 1600 and the paper's 3200 (K_c = round(alpha - H_c / H_0 "
        "(alpha - k0))). No claim rests on these (registered as descriptive); the SR "
        f"difference to {method_label(FIXED_T)} is IQM(CCE) - IQM(fixed) [95 % CI], in points.",
        "",
        *figure_block(written, "alpha",
                      "Left: CCE's K_c per episode per alpha (mean over seeds, 95 % band). "
                      "Right: test SR against alpha (IQM, 95 % CI), the fixed lengths as "
                      "reference lines (IQM; band: 95 % CI)"),
        *alpha_table(report.estimates, report.values, done, report.plan, MIN_SEEDS),
        "",
        "## Navigation on held-out terrain (paper Table I)",
        "",
        "IQM over seeds [95 % CI] of each run's 100 test trials. PL over successful trials only.",
        "",
        *navigation_table(report.estimates, done),
        "",
        *figure_block(written, "paths_HuskyEven",
                      "HuskyEven: test trial 0 of one seed, per method, over the height map"),
        *figure_block(written, "paths_HuskyUneven",
                      "HuskyUneven: test trial 0 of one seed, per method, over the height map"),
        "## Training (paper Figs. even/uneven training)",
        "",
        *figure_block(written, "training_arrival",
                      "Training success rate and return against the samples used, arrival "
                      f"reward (trailing mean over {SMOOTH_EPISODES} episodes; mean over seeds, "
                      f"95 % bootstrap band of {CURVE_RESAMPLES} resamples; dashed where a "
                      "seed's episodes had run out and it holds its final value)"),
        *figure_block(written, "training_paper",
                      "The same under the paper's reward (the control)"),
        *training_table(report.estimates, done, pointmaze=False),
        "",
        *figure_block(written, "budget",
                      "Share of the training sample budget saved (IQM, 95 % CI); hatched: the "
                      "part saved by episodes that reached the goal"),
        "## CCE's schedule: K_c and the policy entropy over training",
        "",
        *figure_block(written, "schedule",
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
        "Two REINFORCEs: the grid's, at the paper's PointMaze lr 0.01 and 256-256 network on "
        "the script's trust region, and the script's defaults, the setting chosen on UMaze by "
        "the pre-registered rule, never on Medium or Large "
        f"([{POINTMAZE_SELECTION}]({POINTMAZE_SELECTION})). Training return: the share of "
        f"the last {LAST_EPISODES} episodes that reached the goal.",
        "",
        *maze_learning_lines(report.records),
        "",
        *training_table(report.estimates, done, pointmaze=True),
        "",
        *figure_block(written, "pointmaze",
                      "PointMaze training return against the samples used (REINFORCE; dashed "
                      "where a seed's episodes had run out and it holds its final value)"),
        "## Pre-registered cells",
        "",
        f"Cells, outcomes and tests written before any of these runs started: "
        f"[{PREREGISTRATION}]({PREREGISTRATION}). Seeds done of planned per cell:",
        "",
        *preregistered_cells_table(report.plan, report.records),
        "",
        "## Every comparison of the claims",
        "",
        "Per claim and comparison: CCE and the baseline (IQM [95 % CI]), CCE - baseline (IQM "
        "difference [95 % CI]), P(CCE better) [95 % CI], the verdict and the non-overlap "
        "rule's. Raw: no correction for multiple comparisons.",
        "",
        *(report.comparison_tables or ["*(No comparison has data yet.)*", ""]),
        "## Runs done per cell",
        "",
        *progress_table(profile, report.plan, report.records),
        "",
    ]


# -- writing ----------------------------------------------------------------------------------
def results_json(report: Report) -> dict[str, Any]:
    """``cells``: ``{"<algo> / <terrain> / <method>[ / <reward>]": {metric: [iqm, low, high,
    n]}}`` (SR, flip rate and budget shares in %, a value that does not exist as null);
    ``summary``: the summary table's comparisons, their verdicts and Holm's families."""
    def clean(value: float) -> float | None:
        return None if math.isnan(value) else round(value, 6)

    cells = {cell_name(key): {metric: [clean(v) for v in estimate[:3]] + [int(estimate[3])]
                              for metric, estimate in report.estimates[key].items()}
             for key in sorted(report.estimates, key=cell_order)}
    return {"cells": cells, "summary": summary_json(report.summary, report.planner)}


def write_page(report: Report, output: Path, grid_log: Path | None = None) -> Path:
    """docs/results.md, results-details.md, results.json and figures/ from a :class:`Report`."""
    output.mkdir(parents=True, exist_ok=True)
    written = draw_figures(report.records, report.estimates, output / "figures",
                           report.summary, report.planner)
    try:
        invocations = formats.load_grid_log(grid_log)
    except formats.UnreadableFileError as error:  # the pages go on without the wall time
        report.unreadable.append(str(error))
        invocations = []
    page_path = output / "results.md"
    details = details_page(report, written, invocations)
    formats.atomic_write(page_path, "\n".join(summary_page(report, written)))
    formats.atomic_write(output / DETAILS, "\n".join(details))
    formats.atomic_write(output / "results.json", json.dumps(results_json(report), indent=1) + "\n")
    return page_path


def link_from(readme: Path, page: Path) -> str:
    """How ``readme`` links to ``page``: relative where the page is under the README's folder,
    the absolute path otherwise."""
    page, folder = page.resolve(), readme.resolve().parent
    return (page.relative_to(folder) if page.is_relative_to(folder) else page).as_posix()


def replace_readme_table(readme: Path, results_json_path: Path) -> None:
    """Put the results table (:func:`cce_experiments.summary.readme_table`, from
    ``results_json_path``) between the README's markers (both must be there, once)."""
    link = link_from(readme, results_json_path.with_name("results.md"))
    table = readme_table(json.loads(results_json_path.read_text()), link)
    replace_between_markers(readme, README_START, README_END, table)

