"""The paper's claims, and the verdict the data gives on each.

The verdict of a comparison (CCE against one baseline, same learner and terrain) is the
pre-registered rule (docs/preregistration-round3.md): the 95 % bootstrap CI of IQM(CCE) -
IQM(baseline), each method's seeds resampled independently. *Supported* when it excludes 0 in
the paper's direction, *contradicted* when it excludes 0 the other way, *not resolved*
otherwise. Where runs can be censored (samples to 80 %: a run that never got there counts as
the budget), the verdict rests instead on the probability of improvement with censored runs
ranked last (its CI excludes 0.5), so that the value given to a censored run favours neither
side (:func:`cce_experiments.stats.compare`); the pre-registered rule's word is kept beside
it. Each comparison also gives P(CCE better) with its CI (above 0.5: CCE better, whichever way
the metric is better) and the verdict of the rule used before the pre-registration (the two
IQM CIs do not overlap), so that the rules can be compared. A claim against several baselines
is supported when every comparison is, contradicted when any is. A claim of no difference is
supported when the difference's CI lies within ``COMPARABLE_RETURN_MARGIN`` of 0. A claim that
a per-run change is positive (K1, K2) is supported when the change's CI is above 0. A cell with
fewer than ``MIN_SEEDS`` finished seeds has *no data yet*. A new claim goes into
:data:`CLAIMS`.

Example:
    >>> verdict((0.8, 0.7, 0.9, 5), (0.3, 0.2, 0.4, 5), higher_is_better=True)
    'supported: the 95 % CIs do not overlap'
    >>> difference_verdict((0.5, 0.2, 0.7, 5), higher_is_better=True)
    'supported: the CI of the difference is above 0'
    >>> sign_verdict((3.0, -1.0, 5.0, 5))
    'not resolved: the 95 % CI includes 0'
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from cce_experiments.paper import HUSKY_K0, HUSKY_TERRAINS
from cce_experiments.records import (
    CENSORED,
    FIXED_T,
    HUSKY_BASELINES,
    POINTMAZE_BASELINES,
    REWARD_LABEL,
    CellKey,
    RunRecord,
    algo_label,
    cell_order,
    done_seeds,
    method_label,
)
from cce_experiments.stats import (
    LAST_EPISODES,
    NO_ESTIMATE,
    Comparison,
    Estimate,
    compare,
    format_difference,
    format_estimate,
)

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


def interval_verdict(estimate: Estimate, middle: float, subject: str, missing: str) -> str:
    """``supported`` when the estimate's CI lies above ``middle``, ``contradicted`` below it,
    ``not resolved`` across it (or ``missing``, without a value)."""
    if math.isnan(estimate[0]):
        return f"not resolved: {missing}"
    if estimate[1] > middle:
        return f"supported: {subject} is above {middle:g}"
    if estimate[2] < middle:
        return f"contradicted: {subject} is below {middle:g}"
    return f"not resolved: {subject} includes {middle:g}"


def sign_verdict(estimate: Estimate) -> str:
    """For a claim that a per-run change is positive: its CI above 0, below 0, or across."""
    return interval_verdict(estimate, 0.0, "the 95 % CI", "no value")


def difference_verdict(difference: Estimate, higher_is_better: bool) -> str:
    """The pre-registered rule: the 95 % CI of IQM(CCE) - IQM(baseline) excludes 0 in the
    claimed direction (``supported``), the other way (``contradicted``), or includes it."""
    if math.isnan(difference[0]):
        return "not resolved: no value for one side"
    above, below = difference[1] > 0, difference[2] < 0
    if above or below:
        side = "above" if above else "below"
        word = "supported" if above == higher_is_better else "contradicted"
        return f"{word}: the CI of the difference is {side} 0"
    return "not resolved: the CI of the difference includes 0"


def comparable_difference_verdict(difference: Estimate, margin: float) -> str:
    """For a claim of *no* difference: contradicted when the difference's CI excludes 0,
    supported when it lies within ``margin`` of 0 (a wide CI around 0 shows nothing)."""
    if math.isnan(difference[0]):
        return "not resolved: no value for one side"
    if difference[1] > 0 or difference[2] < 0:
        return "contradicted: the CI of the difference excludes 0"
    widest = max(-difference[1], difference[2])
    if widest <= margin:
        return f"supported: the CI of the difference is within {margin:g} of 0"
    return f"not resolved: the CI of the difference allows {widest:g} > {margin:g}"


def combine(words: list[str]) -> str:
    """A claim against several baselines: contradicted when any comparison is, supported
    when every one is; when what is left undecided is a baseline still to be run, no data
    yet."""
    if "contradicted" in words:
        return "contradicted"
    if words and all(w == "supported" for w in words):
        return "supported"
    if words and all(w in ("supported", "no data yet") for w in words):
        return "no data yet"
    return "not resolved"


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
    # Also against fixed T (K = T, CCE's limit at the paper's alpha), where the learner has
    # fixed-T cells: for every claim against the fixed-length baselines, not for one against a
    # single named baseline.
    with_fixed_t: bool = True

CLAIMS = [
    Claim("T1-even", "Table I", "CCE has a higher test success rate than fixed 200, fixed 300 "
          "and fixed 300 + max entropy on even terrain", "HuskyEven", "success_rate", 0,
          paper="SR 84 % vs 32 / 65 / 58 %"),
    Claim("T1-uneven", "Table I", "CCE has a higher test success rate than the fixed-length "
          "baselines on uneven terrain", "HuskyUneven", "success_rate", 0,
          paper="SR 72 % vs 8 / 31 / 28 %"),
    Claim("T2", "Table I", "CCE has a higher test success rate than the Ego-graph planner on "
          "uneven terrain", "HuskyUneven", "success_rate", 0, baselines=("ego-graph",),
          paper="SR 72 % vs 54 %", with_fixed_t=False),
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
          paper="caption, no number", with_fixed_t=False)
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
          paper="premise of eq. 5, no number", with_fixed_t=False)
    for terrain, short, _ in TERRAINS]

CLAIMS += [
    Claim("P1", "Fig. PointMaze (fig:pointmaze)", "CCE attains higher training performance "
          f"than fixed 100, fixed 280 and fixed 280 + max entropy on PointMaze-Medium (return "
          f"of the last {LAST_EPISODES} episodes)", "PointMazeMedium", "final_return", 3,
          baselines=POINTMAZE_BASELINES, paper="curves, 5 trials", with_fixed_t=False),
    Claim("P2", "Fig. PointMaze (fig:pointmaze)", "CCE performs comparably to the baselines on "
          f"PointMaze-Large (return of the last {LAST_EPISODES} episodes)", "PointMazeLarge",
          "final_return", 3, kind="comparable", margin=COMPARABLE_RETURN_MARGIN,
          baselines=POINTMAZE_BASELINES,
          paper="curves, 5 trials", with_fixed_t=False),
]

CLAIMS += [
    Claim(f"S-{short}", "Sec. IV text", "CCE learns with fewer samples than "
          f"every fixed-length baseline ({short} terrain; training samples until the success "
          "rate over the trailing 10 episodes first reaches 80 %; a run that never gets there "
          "is censored: it counts as the budget in the IQM and ranks last in P)",
          terrain, "samples_to_80", 0, higher_is_better=False,
          paper="\"similar or better reward returns with significantly fewer samples\", "
                "no number")
    for terrain, short, _ in TERRAINS]


VERDICT_WORDS = ("supported", "contradicted", "not resolved", "no data yet")


def rank_verdict(improvement: Estimate) -> str:
    """Where runs can be censored: the 95 % CI of P(CCE better), censored runs ranked last,
    above 0.5 (``supported``), below it (``contradicted``), or across."""
    return interval_verdict(improvement, 0.5, "the CI of P(CCE better)",
                            "no value for one side")


@dataclass
class Outcome:
    """One claim for one learner (and reward): the verdict (the pre-registered rule, or the
    rank rule where runs can be censored) and the non-overlap rule's, its line, and one table
    row per comparison."""

    word: str
    overlap_word: str
    line: str
    rows: list[str] = field(default_factory=list)


def comparison_row(who: str, baseline: str, cce: Estimate, base: Estimate,
                   comparison: Comparison | None, word: str, overlap_word: str,
                   decimals: int) -> str:
    """``| learner | baseline | CCE | baseline | CCE - baseline | P(CCE better) | verdict |
    non-overlap rule |``."""
    difference = format_difference(comparison.difference if comparison else None, decimals)
    improvement = format_estimate(comparison.improvement if comparison else None, 2)
    if comparison and comparison.rank_rule:
        difference += f" ({comparison.censored[0]} vs {comparison.censored[1]} censored)"
    return (f"| {who} | {method_label(baseline)} | {format_estimate(cce, decimals)} | "
            f"{format_estimate(base, decimals)} | {difference} | {improvement} | {word} | "
            f"{overlap_word} |")


def claim_baselines(claim: Claim, algo: str, reward: str | None,
                    keys: set[CellKey]) -> tuple[str, ...]:
    """The claim's baselines, and fixed T where the plan or the data has that cell (a learner
    without fixed-T cells, SAC, is not waiting for one)."""
    extra = (FIXED_T,) if (claim.with_fixed_t and FIXED_T not in claim.baselines
                           and (algo, claim.terrain, FIXED_T, reward) in keys) else ()
    return (*claim.baselines, *extra)


def claim_outcomes(claim: Claim, estimates: dict[CellKey, dict[str, Estimate]],
                   values: dict[CellKey, dict[str, list[float]]], records: list[RunRecord],
                   plan: dict[CellKey, list[int]] | None,
                   censoring: dict[CellKey, dict[str, list[bool]]] | None = None
                   ) -> list[Outcome]:
    """One :class:`Outcome` per learner and reward that the plan or the data has for the
    claim's terrain (``censoring``: :func:`cce_experiments.records.cell_censoring`, needed for
    the claims on samples)."""
    censoring = censoring or {}
    done = done_seeds(records)
    known = set(plan or {}) | set(done)
    combos = {(k[0], k[3]) for k in known if k[1] == claim.terrain and k[2] == "cce"}
    out = []

    def counts(key: CellKey) -> tuple[int, str]:
        have = len(set(done.get(key, [])))
        return have, (str(len(set(plan[key]))) if plan and key in plan else "?")

    def planner_key(reward: str | None) -> CellKey | None:
        candidates = [k for k in known if k[0] == "ego-graph" and k[1] == claim.terrain]
        same = [k for k in candidates if k[3] == reward]
        return (same or sorted(candidates, key=str) or [None])[0]

    def single(word: str, text: str) -> Outcome:  # one verdict under both rules
        return Outcome(word, word, f"  - {who}: **{word}**{text}")

    for algo, reward in sorted(combos, key=lambda c: cell_order((c[0], "", "", c[1]))):
        who = algo_label(algo, claim.terrain) + (f", {REWARD_LABEL[reward]}" if reward else "")
        cce_key = (algo, claim.terrain, "cce", reward)
        keys: dict[str, CellKey | None] = {"cce": cce_key}
        for baseline in claim_baselines(claim, algo, reward, known):
            keys[baseline] = (planner_key(reward) if baseline == "ego-graph"
                              else (algo, claim.terrain, baseline, reward))
        missing = {m for m, k in keys.items() if k is None or counts(k)[0] < MIN_SEEDS}
        if "cce" in missing or len(missing) == len(keys):
            seeds_text = ", ".join(f"{method_label(m)} {counts(k)[0]}/{counts(k)[1]}"
                                   for m, k in keys.items() if k is not None)
            out.append(single("no data yet", f" (seeds done/planned: {seeds_text}; a verdict "
                                             f"needs {MIN_SEEDS})"))
            continue
        cce = estimates.get(cce_key, {}).get(claim.metric, NO_ESTIMATE)
        if cce[3] < MIN_SEEDS:
            out.append(single("not resolved", f": {claim.metric} is defined for {cce[3]} of "
                              f"CCE's {counts(cce_key)[0]} runs (PL needs a successful test "
                              "trial)"))
            continue
        if (claim.metric == "elevation_cost" and "success_rate" in estimates.get(cce_key, {})
                and estimates[cce_key]["success_rate"][0] == 0):
            out.append(single("not resolved", ": CCE's policies reached no goal, and a robot "
                              "that hardly moves climbs nothing "
                              f"(EC {format_estimate(cce, claim.decimals)})"))
            continue
        cce_text = f"CCE {format_estimate(cce, claim.decimals)}"
        if claim.kind == "positive":
            word_text = sign_verdict(cce)
            row = estimates[cce_key]
            extra = {"k_rise": f" (K_c {format_estimate(row.get('k_first'), 0)} -> "
                               f"{format_estimate(row.get('k_last'), 0)})",
                     "entropy_drop": f" (H {format_estimate(row.get('entropy_first'), 3)} -> "
                                     f"{format_estimate(row.get('entropy_last'), 3)})"
                     }.get(claim.metric, "")
            word = word_text.split(":")[0]
            out.append(single(word, f"{word_text[len(word):]}; {cce_text}{extra}"))
            continue
        parts, words, overlap_words, rows = [], [], [], []
        censorable = claim.metric in CENSORED
        for method, key in keys.items():
            if method == "cce":
                continue
            if method in missing:
                have, want = counts(key) if key else (0, "?")
                parts.append(f"{method_label(method)}: no data yet ({have}/{want} seeds)")
                words.append("no data yet")
                overlap_words.append("no data yet")
                continue
            base = estimates.get(key, {}).get(claim.metric, NO_ESTIMATE)
            flags = ((censoring.get(cce_key, {}).get(claim.metric, []),
                      censoring.get(key, {}).get(claim.metric, [])) if censorable else None)
            comparison = compare(values.get(cce_key, {}).get(claim.metric, []),
                                 values.get(key, {}).get(claim.metric, []),
                                 claim.higher_is_better, flags)
            usable = comparison is not None and base[3] >= MIN_SEEDS
            if claim.kind == "comparable":
                overlap = comparable_verdict(cce, base, claim.margin)
                rule = (comparable_difference_verdict(comparison.difference, claim.margin)
                        if usable else None)
            else:
                overlap = verdict(cce, base, claim.higher_is_better)
                rule = (rank_verdict(comparison.improvement) if usable and censorable
                        else difference_verdict(comparison.difference, claim.higher_is_better)
                        if usable else None)
            if rule is None:  # e.g. PL of a baseline whose runs hardly ever reach the goal
                rule = f"not resolved: {claim.metric} is defined for {base[3]} of its runs"
            words.append(rule.split(":")[0])
            overlap_words.append(overlap.split(":")[0])
            difference = comparison.difference if comparison else None
            part = f"{method_label(method)} {format_difference(difference, claim.decimals)}"
            if censorable and comparison:
                by_difference = difference_verdict(comparison.difference, claim.higher_is_better)
                part += (f", P(CCE faster) {format_estimate(comparison.improvement, 2)} "
                         f"({comparison.censored[0]} vs {comparison.censored[1]} censored; "
                         f"by the difference: {by_difference.split(':')[0]})")
            parts.append(part)
            rows.append(comparison_row(who, method, cce, base, comparison, words[-1],
                                       overlap_words[-1], claim.decimals))
        word, overlap_word = combine(words), combine(overlap_words)
        rule_name = "; by P(CCE faster), censored runs ranked last" if censorable else ""
        out.append(Outcome(word, overlap_word,
                           f"  - {who}: **{word}**{rule_name} (non-overlap rule: "
                           f"{overlap_word}); {cce_text}; CCE - baseline: " + ", ".join(parts),
                           rows))
    return out


def claim_lines(claim: Claim, estimates: dict[CellKey, dict[str, Estimate]],
                records: list[RunRecord], plan: dict[CellKey, list[int]] | None,
                values: dict[CellKey, dict[str, list[float]]] | None = None
                ) -> list[tuple[str, str]]:
    """``(verdict word, line)`` per learner and reward."""
    return [(o.word, o.line) for o in claim_outcomes(claim, estimates, values or {}, records,
                                                     plan)]


COMPARISON_HEAD = ["| learner | baseline | CCE | baseline | CCE - baseline | "
                   "P(CCE better) | verdict | non-overlap rule |",
                   "|---|---|---|---|---|---|---|---|"]


def verdict_section(estimates: dict[CellKey, dict[str, Estimate]],
                    values: dict[CellKey, dict[str, list[float]]], records: list[RunRecord],
                    plan: dict[CellKey, list[int]] | None,
                    censoring: dict[CellKey, dict[str, list[bool]]] | None = None
                    ) -> tuple[list[str], list[str], dict[str, int], dict[str, int]]:
    """The claims, one verdict line per learner (and reward) each; every comparison as a
    table per claim; and the tallies under the verdict's rule and the non-overlap rule."""
    lines, tables = [], []
    tally, overlap_tally = dict.fromkeys(VERDICT_WORDS, 0), dict.fromkeys(VERDICT_WORDS, 0)
    for claim in CLAIMS:
        outcomes = claim_outcomes(claim, estimates, values, records, plan, censoring)
        if not outcomes:
            continue
        lines.append(f"- **{claim.ident}: {claim.text}.** {claim.source}; paper: {claim.paper}.")
        rows = []
        for outcome in outcomes:
            tally[outcome.word] += 1
            overlap_tally[outcome.overlap_word] += 1
            lines.append(outcome.line)
            rows += outcome.rows
        if rows:
            tables += [f"**{claim.ident}** ({claim.metric}; "
                       f"{'higher' if claim.higher_is_better else 'lower'} is better)", "",
                       *COMPARISON_HEAD, *rows, ""]
    return lines, tables, tally, overlap_tally
