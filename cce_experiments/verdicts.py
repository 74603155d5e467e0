"""The paper's claims, and the verdict the data gives on each.

A claim of the paper is *supported* when CCE's interval and the baseline's do not overlap in
the paper's direction, *contradicted* when they do not overlap the other way, and *not
resolved* when they overlap. A claim of no difference is *supported* only when the intervals
overlap and every difference they allow is within ``COMPARABLE_RETURN_MARGIN``. A cell with
fewer than ``MIN_SEEDS`` finished seeds has *no data yet*. A new claim goes into
:data:`CLAIMS`.

Example:
    >>> verdict((0.8, 0.7, 0.9, 5), (0.3, 0.2, 0.4, 5), higher_is_better=True)
    'supported: the 95 % CIs do not overlap'
    >>> sign_verdict((3.0, -1.0, 5.0, 5))
    'not resolved: the 95 % CI includes 0'
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cce_experiments.paper import HUSKY_K0, HUSKY_TERRAINS
from cce_experiments.records import (
    HUSKY_BASELINES,
    POINTMAZE_BASELINES,
    REWARD_LABEL,
    CellKey,
    RunRecord,
    cell_order,
    done_seeds,
    label,
)
from cce_experiments.stats import LAST_EPISODES, NO_ESTIMATE, Estimate, fmt

MIN_SEEDS = 3  # finished seeds a cell needs before a verdict rests on it
# PointMaze's training return is the fraction of episodes that reach the goal: a claim that
# CCE is comparable is supported only if the CIs rule out a gap of more than 20 points.
COMPARABLE_RETURN_MARGIN = 0.2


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
# The Husky terrains, their short names and CCE's k0 (the paper's settings).
TERRAINS = tuple((terrain, short, HUSKY_K0[terrain]) for terrain, short in HUSKY_TERRAINS.items())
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
