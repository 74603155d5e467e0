"""The "Beyond the paper" page: ``docs/beyond-the-paper.md`` and ``docs/figures/beyond/``.

It reports the round of ``python examples/reproduce.py --profile beyond-the-paper`` (its
pre-registration: docs/preregistration-beyond-the-paper.md) from the committed run folders of
``results/beyond-the-paper/runs`` and, for the Husky controls, the CCE cells of the committed
grid (``results/full/runs``, seeds 0-9). Every comparison of the round is registered here
(:func:`registered_comparisons`, 33 of them): CCE against each baseline of its env and
learner, on the env's primary outcome (the final deterministic evaluation, or the gridworld's
reward rate) and on its secondary one (samples to the published score, or to 80 % success,
or the gridworld's episodes to the goal). Each is :func:`cce_experiments.stats.compare`'s:
the IQM difference with its 95 % bootstrap CI and P(CCE better), censored runs ranked last;
Holm's correction runs over the 33 of each family, a comparison without data counting p = 1.

With no finished run the page says so and lists the planned cells; the first lines say in
plain words where CCE helped, hurt or made no resolved difference, against which baseline,
and whether CCE did better than random K.

Example:
    >>> len(registered_comparisons()), registered_comparisons()[0].baseline
    (33, 'fixed-128')
    >>> episodes_to_goal(np.array([30.0] * 12 + [10.0] * 10), shortest=8)  # (3 x 30 + 70) / 10
    (19, False)
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np

from cce_experiments import ROOT, formats
from cce_experiments.figures import DPI, curve_on_samples  # selects matplotlib's Agg backend
from cce_experiments.page import inert, link_from
from cce_experiments.plan import (
    BEYOND_CELLS,
    BEYOND_ENVS,
    BEYOND_LEARNERS,
    BEYOND_PROFILE,
    HUSKY_CONTROL_CELLS,
    RANDOM_METHOD,
    RESULTS,
    BeyondCells,
    BeyondEnv,
    Published,
    build_runs,
    short_env,
)
from cce_experiments.records import (
    SUCCESS_LEVEL,
    SUCCESS_WINDOW,
    RunRecord,
    algo_label,
    first_window_episode,
    load_runs,
    samples_to,
    samples_to_level,
)
from cce_experiments.stats import (
    CURVE_RESAMPLES,
    LEVEL,
    Comparison,
    compare,
    format_difference,
    format_estimate,
    format_thousands,
    holm,
    iqm_with_ci,
    iqms_with_ci,
)
from cce_experiments.tables import replace_between_markers

RUNS = RESULTS / BEYOND_PROFILE / "runs"
GRID_RUNS = RESULTS / "full" / "runs"  # the committed Husky cells the controls stand beside
PAGE = ROOT / "docs" / "beyond-the-paper.md"
FIGURES = ROOT / "docs" / "figures" / "beyond"
PREREGISTRATION = "preregistration-beyond-the-paper.md"
LAST_EPISODES = 50  # the gridworld's reward over the last 50 episodes
GRID_SEEDS = range(10)  # the committed CCE cells' seeds the controls are compared with
GRIDWORLD_SHORTEST_PATH = 8  # 2 (size - 1) on the 5 x 5 grid
HUSKY_ENVS = {short_env(cell.env_id): cell.env_id for cell in HUSKY_CONTROL_CELLS}


def method_label(method: str) -> str:
    """``fixed-128-maxent`` -> ``fixed 128 + entropy bonus``; ``random`` -> ``random K (MAC)``.

    >>> method_label("fixed-128-maxent"), method_label("cce-alpha400")
    ('fixed 128 + entropy bonus', 'CCE alpha 400')
    """
    if method == "cce":
        return "CCE"
    if method == RANDOM_METHOD:
        return "random K (MAC)"
    if method.startswith("cce-alpha"):
        return f"CCE alpha {method.removeprefix('cce-alpha')}"
    if method.endswith("-maxent"):
        return f"fixed {method.removeprefix('fixed-').removesuffix('-maxent')} + entropy bonus"
    return f"fixed {method.removeprefix('fixed-')}"


def learner_label(learner: str, husky: bool = False) -> str:
    """What the page calls a learner (on the Husky, the grid's names: its PPO is the
    paper's settings)."""
    if husky:
        return algo_label(learner)
    return {"sb3-ppo": "SB3 PPO (zoo settings)", "sb3-sac": "SB3 SAC (zoo settings)",
            "ppo": "our PPO", "ppo-8-envs": "our PPO, 8 envs", "sac": "our SAC",
            "ppo-cleanrl-settings": "our PPO, CleanRL's settings",
            "actor-critic": "tabular actor-critic"}.get(learner, algo_label(learner))


# -- the registered comparisons ---------------------------------------------------------------
@dataclass(frozen=True)
class Registered:
    """CCE's cell against a baseline's: one comparison of the round's family."""

    env: str  # a key of BEYOND_ENVS, or a Husky terrain (HuskyEvenArrival, ...)
    learner: str
    cce: str  # CCE's method
    baseline: str
    cce_from_grid: bool = False  # CCE's runs are the committed grid's (the Husky controls)

    @property
    def husky(self) -> bool:
        return self.env in HUSKY_ENVS

    @property
    def env_id(self) -> str:
        return HUSKY_ENVS[self.env] if self.husky else BEYOND_ENVS[self.env].env_id

    def name(self) -> str:
        return (f"{self.env} / {learner_label(self.learner, self.husky)}: "
                f"{method_label(self.cce)} vs "
                f"{method_label(self.baseline)}")


def registered_comparisons() -> list[Registered]:
    """The round's family, in the page's order: every method of a cell of
    :data:`~cce_experiments.plan.BEYOND_CELLS` against CCE in it; then the Husky controls
    against the grid's CCE cells (REINFORCE at the script's defaults: CCE at alpha 3200 and,
    on even terrain, at alpha 400 against fixed 180; CCE against random K on uneven terrain,
    and PPO's)."""
    family = [Registered(cell.env, cell.learner, "cce", method)
              for cell in BEYOND_CELLS if "cce" in cell.methods
              for method in cell.methods if method != "cce"]
    learner = "reinforce-defaults"
    family += [Registered("HuskyEvenArrival", learner, "cce", "fixed-180", True),
               Registered("HuskyEvenArrival", learner, "cce-alpha400", "fixed-180", True),
               Registered("HuskyUnevenArrival", learner, "cce", "fixed-180", True),
               Registered("HuskyUnevenArrival", learner, "cce", RANDOM_METHOD, True),
               Registered("HuskyUnevenArrival", "ppo", "cce", RANDOM_METHOD, True)]
    return family


# -- the outcomes of a run --------------------------------------------------------------------
def episode_lengths(record: RunRecord) -> np.ndarray:
    return np.diff(record.samples_used, prepend=0.0)


def reward_rate_last(record: RunRecord, episodes: int = LAST_EPISODES) -> float:
    """Reward per step over the last ``episodes`` episodes: the average reward that the
    actor-critic maximises (its goals reached over the steps they took)."""
    lengths = episode_lengths(record)[-episodes:]
    return float(np.nansum(record.returns[-episodes:]) / lengths.sum()) if lengths.size else \
        math.nan


def episodes_to_goal(lengths: np.ndarray, shortest: int = GRIDWORLD_SHORTEST_PATH,
                     window: int = SUCCESS_WINDOW) -> tuple[int, bool]:
    """Episodes (counted from 1) until the mean length of the trailing ``window`` episodes
    is at most twice the shortest path; the episodes run and True (censored) if never."""
    if lengths.size >= window:
        means = np.convolve(lengths, np.ones(window), mode="valid") / window
        hits = np.flatnonzero(means <= 2 * shortest + 1e-9)
        if hits.size:
            return int(hits[0]) + window, False
    return int(lengths.size), True


def samples_to_score(record: RunRecord, score: float) -> tuple[float, bool]:
    """Training samples up to the first episode at which the mean return of the trailing 10
    episodes reaches ``score``; the budget and True (censored) if it never does."""
    return samples_to(record, first_window_episode(record.returns, SUCCESS_WINDOW, score))


def evaluation_metric(record: RunRecord, key: str, scale: float = 1.0) -> float:
    metrics = (record.evaluation or {}).get("metrics", {})
    value = metrics.get(key)
    return math.nan if value is None else scale * float(value)


@dataclass(frozen=True)
class Outcome:
    """How one outcome is read from a run: its name, which way is better, and the value."""

    name: str
    higher_is_better: bool
    value: Callable[[RunRecord], tuple[float, bool]]  # (value, censored)
    decimals: int
    in_thousands: bool = False  # samples: differences written in thousands

    def difference(self, estimate: tuple[float, float, float, int]) -> str:
        return (format_thousands(estimate) if self.in_thousands
                else format_difference(estimate, self.decimals))


def published(registered: Registered) -> Published | None:
    if registered.husky:
        return None
    return BEYOND_ENVS[registered.env].published.get(BEYOND_LEARNERS[registered.learner].family)


def primary_outcome(registered: Registered) -> Outcome:
    if registered.husky:
        return Outcome("test SR %", True,
                       lambda r: (evaluation_metric(r, "success_rate", 100.0), False), 0)
    env = BEYOND_ENVS[registered.env]
    if env.metric == "reward_rate_last":
        return Outcome(f"reward per step, last {LAST_EPISODES} episodes", True,
                       lambda r: (reward_rate_last(r), False), 4)
    if env.metric == "success_rate":
        return Outcome("test success %", True,
                       lambda r: (evaluation_metric(r, "success_rate", 100.0), False), 0)
    return Outcome("test return", True, lambda r: (evaluation_metric(r, env.metric), False), 2)


def secondary_outcome(registered: Registered) -> Outcome:
    reference = published(registered)
    if reference is not None:
        return Outcome(f"samples to {reference.score:g}", False,
                       lambda r: samples_to_score(r, reference.score), 0, True)
    if not registered.husky and BEYOND_ENVS[registered.env].short == "GridWorld5x5":
        return Outcome(f"episodes to the goal (trailing {SUCCESS_WINDOW}: <= "
                       f"{2 * GRIDWORLD_SHORTEST_PATH} steps)", False,
                       lambda r: episodes_to_goal(episode_lengths(r)), 0)
    return Outcome(f"samples to {100 * SUCCESS_LEVEL:.0f} % success", False,
                   lambda r: samples_to_level(r), 0, True)


# -- the records --------------------------------------------------------------------------------
@dataclass
class Records:
    """The finished runs of the round and the committed grid's cells the controls use."""

    runs: list[RunRecord]
    grid: list[RunRecord]
    failed: list[str]
    unreadable: list[str]
    planned: int

    def cell(self, registered: Registered, method: str, from_grid: bool) -> list[RunRecord]:
        pool = self.grid if from_grid else self.runs
        wanted = [r for r in pool if (r.algo, env_of(r), r.method) == (
            registered.learner, registered.env, method)]
        if from_grid:
            wanted = [r for r in wanted if r.seed in GRID_SEEDS]
        return sorted(wanted, key=lambda r: r.seed)


def env_of(record: RunRecord) -> str:
    """The env part of a run's name (``<learner>__<env>__<method>__s<seed>``): the round's
    short names, the Husky's as the grid names them."""
    return record.name.split("__")[1]


def grid_cells_needed() -> set[tuple[str, str, str]]:
    return {(r.learner, r.env, r.cce) for r in registered_comparisons() if r.cce_from_grid}


def load_records(runs_dir: Path = RUNS, grid_runs_dir: Path = GRID_RUNS) -> Records:
    """The round's finished runs, and of the committed grid the CCE cells the Husky controls
    are compared with (only those folders are read)."""
    runs, failed, unreadable = (load_runs(runs_dir) if runs_dir.is_dir() else ([], [], []))
    grid: list[RunRecord] = []
    if grid_runs_dir.is_dir():
        needed = grid_cells_needed()
        plan = {run.name: run for run in build_runs(grid_runs_dir.parent.name,
                                                    grid_runs_dir.parent.parent)
                if (run.algo, run.name.split("__")[1], run.method) in needed
                and run.seed in GRID_SEEDS}
        grid = load_runs(grid_runs_dir, plan)[0]  # the other folders are left out unread
    return Records(runs, grid, failed, unreadable,
                   planned=len(build_runs(BEYOND_PROFILE, runs_dir.parent.parent)))


# -- the comparisons ----------------------------------------------------------------------------
@dataclass
class Result:
    """A registered comparison as computed: CCE's and the baseline's values, the comparison
    (None without data on both sides) and its Holm-adjusted p-value."""

    registered: Registered
    outcome: Outcome
    cce: list[float]
    baseline: list[float]
    comparison: Comparison | None
    holm_p: float = 1.0

    def verdict(self, adjusted: bool) -> str:
        """``better`` / ``worse`` (CCE's, resolved) or ``none`` (no difference resolved)."""
        c = self.comparison
        if c is None or c.favours_cce is None:
            return "none"
        resolved = self.holm_p < LEVEL if adjusted else c.resolved
        return ("better" if c.favours_cce else "worse") if resolved else "none"


def compute(records: Records, secondary: bool = False) -> list[Result]:
    """Every registered comparison on the primary (or secondary) outcome, Holm-adjusted over
    the whole family (missing comparisons count p = 1)."""
    results = []
    for registered in registered_comparisons():
        outcome = (secondary_outcome if secondary else primary_outcome)(registered)
        sides = []
        for method, from_grid in ((registered.cce, registered.cce_from_grid),
                                  (registered.baseline, False)):
            values = [outcome.value(record) for record in records.cell(registered, method,
                                                                          from_grid)]
            sides.append(values)
        cce, base = ([v for v, _ in side] for side in sides)
        censored = tuple([c for _, c in side] for side in sides) if secondary else None
        comparison = (compare(cce, base, outcome.higher_is_better, censored=censored)
                      if cce and base else None)
        results.append(Result(registered, outcome, cce, base, comparison))
    adjusted = holm([r.comparison.p_value if r.comparison else 1.0 for r in results])
    for result, p in zip(results, adjusted, strict=True):
        result.holm_p = p
    return results


def format_comparison(result: Result) -> str:
    """``+0.12 [-0.03, +0.30] · 0.71 · none``: the difference, P(CCE better) and the verdict
    after Holm (raw verdict when it differs)."""
    c = result.comparison
    if c is None:
        return "no runs yet"
    difference = result.outcome.difference(c.difference)
    holm_verdict, raw = result.verdict(adjusted=True), result.verdict(adjusted=False)
    verdict = f"**{holm_verdict}**" if holm_verdict != "none" else "none"
    if raw != holm_verdict:
        verdict += f" (raw: {raw})"
    censored = f" c{c.censored[0]}:{c.censored[1]}" if any(c.censored) else ""
    return f"{difference} · {c.improvement[0]:.2f} · {verdict}{censored}"


# -- the page -------------------------------------------------------------------------------------
def plain_words(primary: list[Result], done: int, planned: int,
                secondary: list[Result] | None = None) -> list[str]:
    """The first lines: where CCE helped, hurt or made no difference, the secondary outcome's
    resolved verdicts (its own Holm family), and random K."""
    helped = [r for r in primary if r.verdict(True) == "better"]
    hurt = [r for r in primary if r.verdict(True) == "worse"]
    with_data = [r for r in primary if r.comparison is not None]
    random_cells = [r for r in primary if r.registered.baseline == RANDOM_METHOD
                    and r.comparison is not None]
    lines = [f"**Status:** {done} of {planned} runs of the round finished"
             + ("; the verdicts are final when all are." if done < planned else ".")]
    if not with_data:
        return lines

    def names(items: list[Result]) -> str:
        return "; ".join(f"{r.registered.env}, "
                         f"{learner_label(r.registered.learner, r.registered.husky)}, against "
                         f"{method_label(r.registered.baseline)}" for r in items)

    lines += [
        f"- **Where CCE helped** (after Holm over the round's {len(primary)} comparisons): "
        + (names(helped) if helped else "nowhere") + ".",
        "- **Where CCE hurt:** " + (names(hurt) if hurt else "nowhere") + ".",
        f"- **No difference resolved** in {len(with_data) - len(helped) - len(hurt)} of the "
        f"{len(with_data)} comparisons with runs on both sides.",
    ]
    if secondary:
        fewer = [r for r in secondary if r.verdict(True) == "better"]
        more = [r for r in secondary if r.verdict(True) == "worse"]
        lines.append("- **The secondary outcome** (samples to the published score or to 80 % "
                     "success, episodes to the goal; its own Holm family): CCE better in "
                     + (f"{len(fewer)} ({names(fewer)})" if fewer else "none")
                     + ", worse in " + (f"{len(more)} ({names(more)})" if more else "none")
                     + ".")
    if random_cells:
        beat = [r for r in random_cells if r.verdict(True) == "better"]
        lost = [r for r in random_cells if r.verdict(True) == "worse"]
        line = (f"- **Random K against CCE:** CCE beat random K in {len(beat)} of "
                f"{len(random_cells)} cells and lost to it in {len(lost)}")
        if not beat:
            line += ("; no cell resolved CCE as better than random K, so the entropy signal "
                     "showed no effect of its own beyond varying K.")
        else:
            line += f" ({names(beat)}). " + random_k_caveat(beat, primary)
        lines.append(line)
    return lines


def random_k_caveat(beat: list[Result], primary: list[Result]) -> str:
    """What a win over random K does and does not show. MAC's lengths are short (K = 2^J,
    J ~ Geometric(1/2): half of them 2, a quarter 4), so CCE can beat them by being longer;
    the entropy signal shows an effect of its own only where CCE also beat the cell's fixed
    K, which no win has to have done."""
    def fixed_results(win: Result) -> list[Result]:
        return [r for r in primary if (r.registered.env, r.registered.learner, r.registered.cce)
                == (win.registered.env, win.registered.learner, win.registered.cce)
                and r.registered.baseline.startswith("fixed-")
                and not r.registered.baseline.endswith("-maxent")]

    also_fixed = [w for w in beat if any(r.verdict(True) == "better" for r in fixed_results(w))]
    not_fixed = [w for w in beat if fixed_results(w) and w not in also_fixed]
    no_fixed = [w for w in beat if not fixed_results(w)]
    parts = ["MAC's lengths are mostly short (K = 2^J, J ~ Geometric(1/2): half of them 2, a "
             "quarter 4), so a win over them can come from CCE's longer trajectories alone"]
    if not_fixed:
        parts.append(f"in {len(not_fixed)} of these cells CCE was not resolved above the "
                     "cell's fixed K, so there the win is over random K's lengths, not "
                     "evidence for the entropy signal")
    if no_fixed:
        parts.append(f"{len(no_fixed)} of them {'has' if len(no_fixed) == 1 else 'have'} no "
                     "fixed K in the round to tell the two apart")
    if also_fixed:
        parts.append(f"in {len(also_fixed)} CCE also beat the fixed K: there the entropy "
                     "signal did more than setting a longer K")
    return "; ".join(parts) + "."


def planned_cells_table() -> list[str]:
    lines = ["| env | learner | methods | seeds | budget | evaluation |",
             "|---|---|---|---|---|---|"]
    for cell in BEYOND_CELLS:
        env = BEYOND_ENVS[cell.env]
        flag, budget = cell.budget_flag()
        unit = "samples" if flag == "--total-timesteps" else "episodes"
        lines.append(f"| {env.short} | {learner_label(cell.learner)} | "
                     f"{', '.join(map(method_label, cell.methods))} | {len(cell.seeds)} | "
                     f"{budget:,} {unit} | "
                     f"{f'{env.eval_episodes} episodes' if env.eval_episodes else '-'} |")
    for cell in HUSKY_CONTROL_CELLS:
        lines.append(f"| {short_env(cell.env_id)} | {learner_label(cell.learner, True)} | "
                     f"{', '.join(map(method_label, cell.methods))} | {len(cell.seeds)} | "
                     "150 episodes | 100 test trials |")
    return lines


def published_score(reference: Published) -> str:
    """``88.3 ± 2.6 at 20,000 samples``."""
    spread = "" if reference.spread is None else f" ± {reference.spread:g}"
    return f"{reference.score:g}{spread} at {reference.samples:,} samples"


def published_text(reference: Published | None) -> str:
    if reference is None:
        return "none published"
    return f"{published_score(reference)} ({reference.source})"


def unlike_budget(registered: Registered, reference: Published | None) -> str:
    """``; ours at 500,000 samples: not like for like`` where the cell trains on another
    sample budget than the published score was reached at (DMC's cut), else ``""`` (and
    where nothing was published, or the comparison is a Husky control's)."""
    cell = registered_cell(registered)
    if reference is None or cell is None:
        return ""
    flag, budget = cell.budget_flag()
    if flag != "--total-timesteps" or budget == reference.samples:
        return ""
    return f"; ours at {budget:,} samples: not like for like"


def registered_cell(registered: Registered) -> BeyondCells | None:
    """The pre-registered block of a comparison's learner and env (None: a Husky control)."""
    return next((c for c in BEYOND_CELLS if (c.learner, c.env) == (registered.learner,
                                                                     registered.env)), None)


def fixed_baseline(registered: Registered) -> str | None:
    """The learner's usual fixed K of a cell (the baseline set beside the published number)."""
    cell = registered_cell(registered)
    if cell is None:
        return None
    return next((m for m in cell.methods if m.startswith("fixed-") and "maxent" not in m), None)


def comparison_table(primary: list[Result], secondary: list[Result]) -> list[str]:
    lines = ["| env | learner | comparison | outcome | CCE | baseline | CCE - baseline · "
             "P(CCE better) · verdict | secondary outcome: CCE - baseline · P · verdict |",
             "|---|---|---|---|---|---|---|---|"]
    for first, second in zip(primary, secondary, strict=True):
        registered = first.registered
        decimals = first.outcome.decimals
        lines.append(
            f"| {registered.env} | {learner_label(registered.learner, registered.husky)} | "
            f"{method_label(registered.cce)} vs {method_label(registered.baseline)} | "
            f"{first.outcome.name} | {format_estimate(iqm_with_ci(first.cce), decimals)} | "
            f"{format_estimate(iqm_with_ci(first.baseline), decimals)} | "
            f"{format_comparison(first)} | {second.outcome.name}: "
            f"{format_comparison(second)} |")
    return lines


@dataclass
class FixedScore:
    """Our usual fixed K's final scores for one env and learner of the round."""

    registered: Registered  # the cell's first registered comparison
    method: str
    outcome: Outcome
    values: list[float]


def fixed_scores(records: Records) -> list[FixedScore]:
    """Per env and learner of the round (not the Husky controls, which have no published
    number), in the page's order: the learner's usual fixed K and its runs' primary outcome."""
    scores, seen = [], set()
    for registered in registered_comparisons():
        if registered.husky or (registered.env, registered.learner) in seen:
            continue
        seen.add((registered.env, registered.learner))
        method = fixed_baseline(registered)
        outcome = primary_outcome(registered)
        scores.append(FixedScore(registered, method, outcome, [
            outcome.value(r)[0] for r in records.cell(registered, method, False)]))
    return scores


def sanity_table(records: Records) -> list[str]:
    """Our fixed-K baseline beside each published number."""
    lines = ["| env | learner | our fixed K | its final score (IQM [95 % CI], seeds) | "
             "published |", "|---|---|---|---|---|"]
    for score in fixed_scores(records):
        registered, outcome = score.registered, score.outcome
        reference = published(registered)
        lines.append(f"| {registered.env} | {learner_label(registered.learner)} | "
                     f"{method_label(score.method)} | "
                     f"{format_estimate(iqm_with_ci(score.values), outcome.decimals)} "
                     f"({outcome.name}) | {published_text(reference)}"
                     f"{unlike_budget(registered, reference)} |")
    return lines


def progress_table(records: Records) -> list[str]:
    """Runs done of planned per learner, env and method."""
    done = Counter(tuple(record.name.split("__")[:3]) for record in records.runs)
    planned = Counter(tuple(run.name.split("__")[:3]) for run in build_runs(BEYOND_PROFILE))
    lines = ["| learner | env | method | runs done of planned |", "|---|---|---|---|"]
    for (learner, env, method), count in planned.items():
        lines.append(f"| {learner_label(learner, env in HUSKY_ENVS)} | {env} | "
                     f"{method_label(method)} | "
                     f"{done[learner, env, method]} of {count} |")
    return lines


def page_lines(records: Records, figures: dict[str, str]) -> list[str]:
    primary, secondary = compute(records), compute(records, secondary=True)
    done = len(records.runs)
    lines = ["# Beyond the paper's tasks: does CCE help on benchmarks others wrote?", "",
             "Generated by `python examples/beyond_report.py` from the round's run folders, "
             "results/beyond-the-paper/runs, and the committed grid's CCE cells, results/full/"
             f"runs (the round is pre-registered: [its pre-registration]({PREREGISTRATION})).",
             "", *plain_words(primary, done, records.planned, secondary), ""]
    if done == 0:
        lines += ["No run of the round has finished yet. The planned cells (`python "
                  "examples/reproduce.py --profile beyond-the-paper --list` lists every run):",
                  "", *planned_cells_table(), ""]
    lines += ["## CCE against each baseline", "",
              f"Per env and learner, on the primary outcome and the secondary one: IQM over "
              f"seeds with 95 % bootstrap CIs; the difference CCE - baseline with its CI, "
              f"P(CCE better) (above 0.5: CCE better, also where lower is better) and the "
              f"verdict after Holm over the round's {len(primary)} comparisons of each "
              f"outcome (**better** / **worse**: CCE's, resolved; raw verdict in brackets "
              f"where it differs). cN:M: runs of CCE and of the baseline that never reached "
              f"the level (counted at the budget, ranked last).", "",
              *comparison_table(primary, secondary), "",
              "## Our fixed K beside the published numbers", "",
              "A sanity check, not a test: the learner's usual fixed K as we ran it, beside "
              "what its authors published for the env.", "", *sanity_table(records), ""]
    if figures:
        lines += ["## Learning curves", ""]
        for env, path in figures.items():
            lines += [f"![{env}: training return against samples, IQM over seeds with 95 % "
                      f"bootstrap bands]({path})", ""]
    lines += ["## Runs", "", *progress_table(records), ""]
    if records.failed:
        lines += ["Failed (error.txt, no done): " + ", ".join(
            inert(name) for name in records.failed) + ".", ""]
    if records.unreadable:
        lines += ["Left out (their files do not read back or name another run): "
                  + "; ".join(inert(problem) for problem in records.unreadable) + ".", ""]
    return lines


README_START = "<!-- beyond table: generated by python examples/beyond_report.py --readme -->"
README_END = "<!-- end of beyond table -->"


def readme_lines(records: Records, page: str = "docs/beyond-the-paper.md") -> list[str]:
    """The README's table of the round: one line per env, with its runs done, the verdicts
    after Holm (primary outcome) of its comparisons, the comparison closest to resolved
    (smallest raw p) and our usual fixed K beside the published number. ``page``: the
    page's path as the README links it."""
    primary, scores = compute(records), fixed_scores(records)
    planned = Counter(run.name.split("__")[1] for run in build_runs(BEYOND_PROFILE))
    done = Counter(env_of(record) for record in records.runs)
    lines = [f"Pre-registered ([the page]({page})); "
             f"{len(records.runs)} of {records.planned} runs finished, so the verdicts are "
             + ("final." if len(records.runs) == records.planned else "not final yet."), "",
             "| env | runs done | comparisons with runs | after Holm: CCE better · worse · "
             "no difference | closest to resolved: CCE - baseline [95 % CI] | our fixed K "
             "· published |", "|---|---|---|---|---|---|"]
    for env in [*BEYOND_ENVS, *HUSKY_ENVS]:
        results = [r for r in primary if r.registered.env == env]
        with_data = [r for r in results if r.comparison is not None]
        verdicts = [r.verdict(adjusted=True) for r in with_data]
        closest = "no runs on both sides yet"
        if with_data:
            best = min(with_data, key=lambda r: r.comparison.p_value)
            registered = best.registered
            closest = (f"{learner_label(registered.learner, registered.husky)}, "
                       f"{method_label(registered.cce)} vs {method_label(registered.baseline)}"
                       f": {best.outcome.difference(best.comparison.difference)} "
                       f"({best.outcome.name})")
        env_scores = [score for score in scores if score.registered.env == env]
        lines.append(f"| {env} | {done[env]} of {planned[env]} | "
                     f"{len(with_data)} of {len(results)} | {verdicts.count('better')} · "
                     f"{verdicts.count('worse')} · {verdicts.count('none')} | {closest} | "
                     f"{fixed_beside_published(env_scores)} |")
    beat = [r for r in primary if r.registered.baseline == RANDOM_METHOD
            and r.verdict(adjusted=True) == "better"]
    if beat:
        lines += ["", f"Where CCE beat random K (MAC): {random_k_caveat(beat, primary)}"]
    return lines


def fixed_beside_published(scores: list[FixedScore]) -> str:
    """``our PPO fixed 2048: 93.80 [93.13, 94.24]; published 88.3 ± 2.6`` for the first
    learner of an env's :func:`fixed_scores` with runs ("none published" where no one
    published one; "-" for the Husky controls)."""
    if not scores:
        return "-"
    for score in scores:
        if score.values:
            reference = published(score.registered)
            estimate = format_estimate(iqm_with_ci(score.values), score.outcome.decimals)
            return (f"{learner_label(score.registered.learner)} {method_label(score.method)}: "
                    f"{estimate}; " + ("none published" if reference is None else
                                       f"published {published_score(reference)}"
                                       f"{unlike_budget(score.registered, reference)}"))
    reference = published(scores[0].registered)
    return "none published" if reference is None else (
        f"no runs yet; published {published_score(reference)}"
        f"{unlike_budget(scores[0].registered, reference)}")


# -- figures ------------------------------------------------------------------------------------
def method_color(method: str, fixed_methods: list[str]) -> str:
    """CCE orange, as on the results pages; random K green; the fixed Ks blue, red, ...; an
    entropy bonus purple."""
    if method in ("cce", "cce-alpha400"):
        return "tab:orange" if method == "cce" else "tab:brown"
    if method == RANDOM_METHOD:
        return "tab:green"
    if method.endswith("-maxent"):
        return "tab:purple"
    return ("tab:blue", "tab:red", "tab:gray")[min(fixed_methods.index(method), 2)]


def draw_env_figure(env: str, records: list[RunRecord], path: Path) -> bool:
    """One panel per learner: the training return (the gridworld: episode length, the Husky:
    success rate) smoothed over 10 episodes, against samples, IQM over seeds with a 95 %
    bootstrap band per method."""
    if not records:
        return False
    learners = list(dict.fromkeys(r.algo for r in records))
    attribute, label = (("lengths", "episode length") if env == "GridWorld5x5" else
                        ("successes", "success rate") if env.startswith("Husky") else
                        ("returns", "return"))
    figure, axes = plt.subplots(1, len(learners), squeeze=False,
                                figsize=(4.2 * len(learners), 3.2))
    for axis, learner in zip(axes[0], learners, strict=True):
        mine = [r for r in records if r.algo == learner]
        methods = list(dict.fromkeys(r.method for r in mine))
        fixed = [m for m in methods if m.startswith("fixed-") and not m.endswith("-maxent")]
        for method in methods:
            runs = [SimpleNamespace(samples_used=r.samples_used, lengths=episode_lengths(r),
                                    returns=r.returns, successes=r.successes)
                    for r in mine if r.method == method]
            curve = curve_on_samples(runs, attribute)
            if curve is None:
                continue
            x, matrix, _ = curve
            row = {str(i): matrix[:, i] for i in range(matrix.shape[1])}
            estimates = iqms_with_ci(row, resamples=CURVE_RESAMPLES)
            middle, low, high = (np.array([estimates[str(i)][j] for i in range(len(x))])
                                 for j in range(3))
            color = method_color(method, fixed)
            axis.plot(x, middle, lw=1.4, color=color,
                      label=f"{method_label(method)} (n={len(runs)})")
            axis.fill_between(x, low, high, color=color, alpha=0.15, lw=0)
        reference = (None if env in HUSKY_ENVS else BEYOND_ENVS[env].published.get(
            BEYOND_LEARNERS[learner].family))
        if reference is not None:
            axis.axhline(reference.score, color="gray", ls=":", lw=1,
                         label=f"published {reference.score:g}")
        axis.set_title(f"{env}: {learner_label(learner, env in HUSKY_ENVS)}", fontsize=9)
        axis.set_xlabel("training samples")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
        axis.tick_params(labelsize=7)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return True


def draw_figures(records: Records, folder: Path, page_dir: Path) -> dict[str, str]:
    """One figure per env with finished runs; a figure of an env without runs is deleted."""
    drawn = {}
    for env in [*BEYOND_ENVS, *HUSKY_ENVS]:
        runs = [r for r in records.runs if env_of(r) == env]
        path = folder / f"{env}.png"
        if draw_env_figure(env, runs, path):
            drawn[env] = path.relative_to(page_dir).as_posix()
        elif path.exists():
            path.unlink()
    return drawn


def write_page(runs_dir: Path = RUNS, grid_runs_dir: Path = GRID_RUNS, page: Path = PAGE,
               figures: Path = FIGURES) -> tuple[Path, Records]:
    """Write the page (and its figures) from the runs; returns its path and the records."""
    records = load_records(runs_dir, grid_runs_dir)
    page.parent.mkdir(parents=True, exist_ok=True)
    drawn = draw_figures(records, figures, page.parent)
    formats.atomic_write(page, "\n".join(page_lines(records, drawn)))
    return page, records


def write_readme_table(readme: Path, records: Records, page: Path = PAGE) -> None:
    """Put :func:`readme_lines` between the README's beyond-table markers, linking to
    ``page`` (the page written, relative to the README where it can be)."""
    replace_between_markers(readme, README_START, README_END,
                            "\n".join(readme_lines(records, link_from(readme, page))))


__all__ = ["BeyondEnv", "Registered", "registered_comparisons", "write_page",
           "write_readme_table"]
