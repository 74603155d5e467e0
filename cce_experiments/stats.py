"""Statistics of the report: interquartile means with bootstrap intervals, comparisons of two
methods, Holm's correction, and the smoothing of learning curves.

After Agarwal et al. (2021, rliable): per cell, the interquartile mean (IQM) over seeds with
a 95 % percentile-bootstrap CI, the seeds resampled :data:`BOOTSTRAP_RESAMPLES` times. Two
methods are compared by :func:`compare`: the IQM difference and the probability of
improvement, each with its CI from the same resamples (each side's runs resampled
independently: rliable's stratified independent bootstrap for one task), and two-sided
bootstrap p-values for Holm's correction (:func:`holm`).

Every statistic is a function of the values as a multiset: they are sorted before resampling,
so the order in which the runs are listed cannot move a bound. The resamples of a sample size
are drawn once (numpy's PCG64, a fixed seed, so a page regenerates byte-identically) and kept
as counts per sorted value; an IQM of a resample is then a weighted sum and a probability of
improvement a bilinear form, which makes 50,000 resamples cost a few milliseconds. The products
are ``np.einsum``'s single loops rather than ``@``: numpy's BLAS products start threads, and on
a loaded 2-core machine they ran several times slower.

Example:
    >>> point, low, high, n = iqm_with_ci([1.0, 2.0, 3.0, 4.0])
    >>> point, n, low <= point <= high
    (2.5, 4, True)
    >>> format_estimate((2.5, 1.0, 4.0, 4), 1), format_estimate((2.5, 2.5, 2.5, 1), 1)
    ('2.5 [1.0, 4.0]', '2.5 (n=1)')
    >>> same = compare([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    >>> same.difference[:3], same.improvement[:3], same.difference_p
    ((0.0, 0.0, 0.0), (0.5, 0.5, 0.5), 1.0)
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import trim_mean

BOOTSTRAP_RESAMPLES = 50_000  # every CI and p-value of the tables and the verdicts
CURVE_RESAMPLES = 500  # the learning curves' bands: a picture, no verdict rests on them
LEVEL = 0.05  # two-sided: 95 % CIs; a Holm-adjusted p below it resolves a comparison
SMOOTH_EPISODES = 10  # window of the learning curves
LAST_EPISODES = 10  # "final" training performance: the mean over the last 10 episodes
TRIM = 0.25  # the IQM: the mean of the middle half (scipy's trim_mean, rliable's IQM)

Estimate = tuple[float, float, float, int]  # IQM, CI low, CI high, seeds
NO_ESTIMATE: Estimate = (math.nan, math.nan, math.nan, 0)
_PERCENTILES = (100 * LEVEL / 2, 100 * (1 - LEVEL / 2))


# -- resamples ------------------------------------------------------------------------------
@functools.lru_cache(maxsize=256)
def resample_counts(n: int, stream: int, seed: int = 0,
                    resamples: int = BOOTSTRAP_RESAMPLES) -> np.ndarray:
    """``(resamples, n)``: how often each of ``n`` values is drawn in each resample (n draws
    with replacement). ``stream`` separates independent draws of one size (the two sides of a
    comparison); cached and read-only."""
    rng = np.random.default_rng([seed, stream, n])
    draws = rng.integers(0, n, size=(resamples, n)) + n * np.arange(resamples)[:, None]
    counts = np.bincount(draws.ravel(), minlength=resamples * n).reshape(resamples, n)
    counts = counts.astype(float)  # float, for the matrix products (exact: small integers)
    counts.flags.writeable = False
    return counts


@functools.lru_cache(maxsize=256)
def iqm_weights(n: int, stream: int, seed: int = 0,
                resamples: int = BOOTSTRAP_RESAMPLES) -> np.ndarray:
    """``(resamples, n)``: per resample of :func:`resample_counts`, the weight of each of ``n``
    *sorted* values in the resample's IQM (``weights @ sorted_values``). A value drawn c times
    fills c places of the sorted resample; the IQM averages places ``cut .. n - cut - 1``,
    ``cut = int(TRIM * n)``, as ``scipy.stats.trim_mean`` does."""
    counts = resample_counts(n, stream, seed, resamples)
    cut = int(TRIM * n)
    end = np.cumsum(counts, axis=1)
    start = end - counts
    inside = np.clip(np.minimum(end, n - cut) - np.maximum(start, cut), 0.0, None)
    weights = inside / (n - 2 * cut)
    weights.flags.writeable = False
    return weights


def _valid(values: Iterable[float | None]) -> np.ndarray:
    return np.asarray([v for v in values if v is not None and not math.isnan(v)], dtype=float)


def _interval(samples: np.ndarray) -> tuple[float, float]:
    """The 2.5th and 97.5th percentiles of bootstrap samples (numpy's linear rule), from one
    partial sort."""
    positions = [q / 100 * (samples.size - 1) for q in _PERCENTILES]
    below = [math.floor(p) for p in positions]
    above = [min(b + 1, samples.size - 1) for b in below]
    ordered = np.partition(samples, sorted({*below, *above}))
    low, high = (float(ordered[b] + (ordered[a] - ordered[b]) * (p - b))
                 for p, b, a in zip(positions, below, above, strict=True))
    return low, high


def iqm_with_ci(values: Iterable[float | None], seed: int = 0,
                resamples: int = BOOTSTRAP_RESAMPLES) -> Estimate:
    """IQM over runs and its 95 % percentile-bootstrap CI (runs resampled); NaNs dropped."""
    return iqms_with_ci({"values": values}, seed, resamples)["values"]


def iqms_with_ci(row: dict[str, Iterable[float | None]], seed: int = 0,
                 resamples: int = BOOTSTRAP_RESAMPLES) -> dict[str, Estimate]:
    """:func:`iqm_with_ci` of every metric of a cell at once: metrics with as many values
    share one pass over the resamples (a cell has a dozen metrics of the same seeds)."""
    out: dict[str, Estimate] = {}
    by_size: dict[int, list[tuple[str, np.ndarray]]] = {}
    for metric, values in row.items():
        scores = np.sort(_valid(values))
        if scores.size == 0:
            out[metric] = NO_ESTIMATE
        elif scores[0] == scores[-1]:  # one run, or all equal: every resample is the point
            point = float(trim_mean(scores, TRIM))
            out[metric] = (point, point, point, int(scores.size))
        else:
            by_size.setdefault(scores.size, []).append((metric, scores))
    for size, group in by_size.items():
        columns = np.stack([scores for _, scores in group], axis=1)
        samples = np.round(np.einsum("rn,nk->rk", iqm_weights(size, 0, seed, resamples),
                                     columns), 9)
        for index, (metric, scores) in enumerate(group):
            out[metric] = (float(trim_mean(scores, TRIM)), *_interval(samples[:, index]),
                           size)
    return {metric: out[metric] for metric in row}


def resampled_iqms(sorted_values: np.ndarray, stream: int, seed: int = 0,
                   resamples: int = BOOTSTRAP_RESAMPLES) -> np.ndarray:
    """The IQM of each resample of ``sorted_values``, rounded to 1e-9 so that resamples of
    equal values, whose weighted sums can differ in the last bit, compare as equal."""
    weights = iqm_weights(sorted_values.size, stream, seed, resamples)
    return np.round(np.einsum("rn,n->r", weights, sorted_values), 9)


def mean_with_band(matrix: np.ndarray, seed: int = 0, resamples: int = CURVE_RESAMPLES
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs (rows) per column and a 95 % bootstrap band (runs resampled)."""
    mean = matrix.mean(axis=0)
    if matrix.shape[0] == 1:
        return mean, mean, mean
    counts = resample_counts(matrix.shape[0], 0, seed, resamples)
    means = np.einsum("rn,nt->rt", counts, matrix) / matrix.shape[0]
    low, high = np.percentile(means, _PERCENTILES, axis=0)
    return mean, low, high


# -- comparisons of two methods --------------------------------------------------------------
@dataclass(frozen=True)
class Comparison:
    """CCE (x) against one baseline (y), oriented so that CCE being better reads one way for
    every metric: the IQM difference x - y (its sign as the metric has it) with its 95 % CI,
    and the probability of improvement P(CCE better) (above 0.5: CCE better, also where lower
    is better) with its CI, from the same resamples.

    ``difference_p`` and ``improvement_p`` are two-sided bootstrap p-values (twice the share
    of resamples on the less likely side of 0, or of 0.5). ``rank_rule``: the metric can be
    censored, and the comparison rests on the probability of improvement with censored runs
    ranked last (:func:`compare`); ``censored``: how many runs of each side are."""

    difference: Estimate  # IQM(x) - IQM(y), CI low, CI high, seeds of x
    improvement: Estimate  # P(CCE better), CI low, CI high, seeds of x
    seeds: tuple[int, int]  # seeds of x and of y
    difference_p: float
    improvement_p: float
    higher_is_better: bool = True
    rank_rule: bool = False
    censored: tuple[int, int] = (0, 0)
    resamples: int = BOOTSTRAP_RESAMPLES

    @property
    def p_value(self) -> float:
        """The p-value of the comparison's rule: the rank statistic's where runs can be
        censored, the difference's otherwise."""
        return self.improvement_p if self.rank_rule else self.difference_p

    @property
    def favours_cce(self) -> bool | None:
        """True when the rule's point estimate says CCE is better, False when worse, None on
        a tie."""
        if self.rank_rule:
            lead = self.improvement[0] - 0.5
        else:
            lead = self.difference[0] if self.higher_is_better else -self.difference[0]
        return None if lead == 0 else bool(lead > 0)

    @property
    def resolved(self) -> bool:
        """The rule's 95 % CI excludes no difference (0, or 0.5 for the rank statistic)."""
        low, high = (self.improvement[1:3] if self.rank_rule else self.difference[1:3])
        middle = 0.5 if self.rank_rule else 0.0
        return low > middle or high < middle


def _pair_wins(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``(n, m)``: 1 where x_i beats y_j (is larger), 1/2 on a tie, 0 otherwise."""
    left, right = x[:, None], y[None, :]
    return (left > right) + 0.5 * (left == right)


def probability_of_improvement(x: Iterable[float], y: Iterable[float]) -> float:
    """P(X > Y) over every pair of a run of ``x`` and one of ``y``, ties counting one half:
    rliable's ``metrics.probability_of_improvement`` for one task (its Mann-Whitney U over the
    pairs divided by their number).

    >>> probability_of_improvement([1.0, 2.0], [1.0, 0.0])
    0.875
    """
    x, y = np.asarray(list(x), dtype=float), np.asarray(list(y), dtype=float)
    return float(_pair_wins(x, y).mean())


def _interval_and_p(samples: np.ndarray, middle: float) -> tuple[float, float, float]:
    """The 95 % percentile interval of bootstrap samples, and the two-sided p-value of
    ``middle``: twice the share of samples on its less likely side (each side counting the
    samples equal to it), capped at 1, so below LEVEL when the interval excludes ``middle``
    (up to the interval's interpolation)."""
    at_most = int(np.count_nonzero(samples <= middle))
    at_least = int(np.count_nonzero(samples >= middle))
    return (*_interval(samples), min(1.0, 2.0 * min(at_most, at_least) / samples.size))


def _sorted_side(values: Iterable[float | None], censored: Sequence[bool] | None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The side's values without NaNs, sorted (censored runs after uncensored ones of the same
    value), and their censoring flags."""
    values = list(values)
    flags = [False] * len(values) if censored is None else [bool(c) for c in censored]
    if len(flags) != len(values):
        raise ValueError(f"{len(values)} values but {len(flags)} censoring flags")
    kept = [(float(v), c) for v, c in zip(values, flags, strict=True)
            if v is not None and not math.isnan(v)]
    kept.sort()
    return (np.asarray([v for v, _ in kept], dtype=float),
            np.asarray([c for _, c in kept], dtype=bool))


def compare(x: Iterable[float | None], y: Iterable[float | None], higher_is_better: bool = True,
            censored: tuple[Sequence[bool], Sequence[bool]] | None = None, seed: int = 0,
            resamples: int = BOOTSTRAP_RESAMPLES) -> Comparison | None:
    """CCE's runs ``x`` against a baseline's ``y`` (:class:`Comparison`); NaNs dropped, None
    when a side has no value.

    ``higher_is_better`` orients the probability of improvement: P(CCE better) is P(X > Y)
    where higher is better and P(X < Y) where lower is (samples, path length, elevation
    cost). ``censored`` (a flag per value of x and of y) marks runs that never got there: the
    value is the budget, the least they could have needed. The IQM difference counts them at
    it; the probability of improvement ranks them last, tied with each other, which is what
    is known of them, and the comparison then rests on it (``rank_rule``), so that the value
    given to a censored run favours neither side.

    >>> compare([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], higher_is_better=False).improvement[0]
    1.0
    """
    x_side = _sorted_side(x, censored[0] if censored else None)
    y_side = _sorted_side(y, censored[1] if censored else None)
    if x_side[0].size == 0 or y_side[0].size == 0:
        return None
    # The page compares many pairs of cells more than once (a claim, the summary, a table):
    # each distinct pair is computed once.
    return _compare_sorted(*(tuple(a.tolist()) for a in (*x_side, *y_side)), higher_is_better,
                           censored is not None, seed, resamples)


@functools.lru_cache(maxsize=4096)
def _compare_sorted(x: tuple[float, ...], x_flags: tuple[bool, ...], y: tuple[float, ...],
                    y_flags: tuple[bool, ...], higher_is_better: bool, rank_rule: bool,
                    seed: int, resamples: int) -> Comparison:
    x_values, x_censored = np.asarray(x), np.asarray(x_flags, dtype=bool)
    y_values, y_censored = np.asarray(y), np.asarray(y_flags, dtype=bool)
    n, m = x_values.size, y_values.size
    differences = (resampled_iqms(x_values, 1, seed, resamples)
                   - resampled_iqms(y_values, 2, seed, resamples))
    point = float(trim_mean(x_values, TRIM) - trim_mean(y_values, TRIM))
    # Oriented ranks: CCE better is "larger"; a censored run is the worst value there is.
    sign = 1.0 if higher_is_better else -1.0
    x_ranked = np.where(x_censored, -np.inf, sign * x_values)
    y_ranked = np.where(y_censored, -np.inf, sign * y_values)
    wins = _pair_wins(x_ranked, y_ranked)
    # Per resample, the sum over pairs of wins weighted by how often each run was drawn: exact
    # (integers and halves), so the share is rliable's for the same resample.
    x_counts = resample_counts(n, 1, seed, resamples)
    y_counts = resample_counts(m, 2, seed, resamples)
    pairs = np.einsum("rb,rb->r", np.einsum("ra,ab->rb", x_counts, wins), y_counts)
    improvements = pairs / (n * m)
    improvement = float(wins.mean())
    d_low, d_high, difference_p = _interval_and_p(differences, 0.0)
    p_low, p_high, improvement_p = _interval_and_p(improvements, 0.5)
    return Comparison(
        difference=(point, d_low, d_high, n),
        improvement=(improvement, p_low, p_high, n),
        seeds=(n, m),
        difference_p=difference_p,
        improvement_p=improvement_p,
        higher_is_better=higher_is_better,
        rank_rule=rank_rule,
        censored=(int(x_censored.sum()), int(y_censored.sum())),
        resamples=resamples)


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given: the i-th smallest of m times
    (m - i + 1), never below the one before it, capped at 1. A comparison is resolved after
    the correction when its adjusted p is below LEVEL; the chance that any of the m
    comparisons is resolved wrongly is then at most LEVEL (Holm 1979).

    >>> holm([0.01, 0.04, 0.03, 0.005]) == [0.03, 0.06, 0.06, 0.02]
    True
    """
    order = sorted(range(len(p_values)), key=lambda i: p_values[i])
    adjusted = [1.0] * len(p_values)
    running = 0.0
    for rank, index in enumerate(order):
        running = max(running, min(1.0, (len(p_values) - rank) * p_values[index]))
        adjusted[index] = running
    return [round(p, 12) for p in adjusted]


# -- smoothing --------------------------------------------------------------------------------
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


# -- formatting --------------------------------------------------------------------------------
def format_estimate(estimate: Estimate | None, decimals: int) -> str:
    """``IQM [low, high]`` of an estimate; ``(n=1)`` for one seed; ``n/a`` without value."""
    if estimate is None or math.isnan(estimate[0]):
        return "n/a"
    point, low, high, n = estimate
    if n < 2:
        return f"{point:.{decimals}f} (n=1)"
    return f"{point:.{decimals}f} [{low:.{decimals}f}, {high:.{decimals}f}]"


def format_difference(estimate: Estimate | None, decimals: int) -> str:
    """``+2.5 [-1.0, +4.0]``: a difference and its CI, each sign always written.

    >>> format_difference((-20.1, -47.2, -0.2, 20), 0)
    '-20 [-47, -0.2]'
    """
    if estimate is None or math.isnan(estimate[0]):
        return "n/a"
    point, low, high = (signed_number(v, decimals) for v in estimate[:3])
    return f"{point} [{low}, {high}]"


def format_thousands(estimate: Estimate | None) -> str:
    """A difference in samples, in thousands: ``-8.6 [-14, +1.6]k`` (two significant digits,
    so that a table of them stays narrow).

    >>> format_thousands((-8630.0, -14300.0, 1649.0, 10))
    '-8.6 [-14, +1.6]k'
    """
    if estimate is None or math.isnan(estimate[0]):
        return "n/a"
    return "{} [{}, {}]k".format(*(signed_thousands(v) for v in estimate[:3]))


def signed_thousands(value: float) -> str:
    """``-8630`` -> ``-8.6``, ``-14300`` -> ``-14``: samples in thousands, signed."""
    thousands = value / 1000
    if abs(thousands) >= 10:
        return f"{round(thousands) + 0:+d}"
    return f"{round(thousands, 1) + 0.0:+.1f}"


def signed_number(value: float, decimals: int) -> str:
    """``value`` with its sign, rounded to ``decimals``: a tiny negative value prints as +0,
    never -0; one that rounds to 0 at ``decimals`` but not at one more keeps that digit, so a
    CI bound shows which side of 0 it is on (whether a CI excludes 0 is a verdict).

    >>> signed_number(-0.0001, 0), signed_number(0.3, 0), signed_number(-31.4, 0)
    ('+0', '+0.3', '-31')
    """
    rounded = round(value, decimals) + 0.0
    finer = round(value, decimals + 1) + 0.0
    if rounded == 0 and finer != 0:
        return f"{finer:+.{decimals + 1}f}"
    return f"{rounded:+.{decimals}f}"
