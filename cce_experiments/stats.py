"""Statistics of the report: interquartile means with bootstrap intervals, smoothing.

After Agarwal et al. (2021): per cell, the interquartile mean (IQM) over seeds with a 95 %
percentile-bootstrap confidence interval (seeds resampled: rliable's stratified bootstrap for
one task, vectorised in numpy; rliable itself took 0.4 s per interval here). Two methods are
compared by the 95 % CI of their IQM difference and rliable's probability of improvement
(:func:`compare`; the resamples are rliable's own, see :func:`independent_resamples`).

Example:
    >>> point, low, high, n = iqm_with_ci([1.0, 2.0, 3.0, 4.0])
    >>> point, n, low <= point <= high
    (2.5, 4, True)
    >>> fmt((2.5, 1.0, 4.0, 4), 1), fmt((2.5, 2.5, 2.5, 1), 1), fmt(NO_ESTIMATE, 1)
    ('2.5 [1.0, 4.0]', '2.5 (n=1)', 'n/a')
    >>> same = compare([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    >>> same.difference[:3], same.improvement[:3]
    ((0.0, 0.0, 0.0), (0.5, 0.5, 0.5))
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from rliable import metrics as rliable_metrics
from scipy.stats import trim_mean

BOOTSTRAP_REPS = 2000
CURVE_REPS = 500
SMOOTH_EPISODES = 10  # window of the learning curves
LAST_EPISODES = 10  # "final" training performance: the mean over the last 10 episodes

Estimate = tuple[float, float, float, int]  # IQM, CI low, CI high, seeds
NO_ESTIMATE: Estimate = (math.nan, math.nan, math.nan, 0)


# -- statistics -------------------------------------------------------------------------
def iqm_with_ci(values: Iterable[float], seed: int = 0,
                reps: int = BOOTSTRAP_REPS) -> Estimate:
    """IQM over runs and its 95 % percentile-bootstrap CI (runs resampled); NaNs dropped."""
    scores = np.asarray([v for v in values if v is not None and not math.isnan(v)],
                        dtype=float)
    if scores.size == 0:
        return NO_ESTIMATE
    if scores.size == 1:
        return float(scores[0]), float(scores[0]), float(scores[0]), 1
    rng = np.random.default_rng(seed)
    samples = scores[rng.integers(0, scores.size, size=(reps, scores.size))]
    low, high = np.percentile(trim_mean(samples, 0.25, axis=1), [2.5, 97.5])
    return float(trim_mean(scores, 0.25)), float(low), float(high), int(scores.size)


def mean_with_band(matrix: np.ndarray, seed: int = 0, reps: int = CURVE_REPS
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs (rows) per column and a 95 % bootstrap band (runs resampled)."""
    mean = matrix.mean(axis=0)
    if matrix.shape[0] == 1:
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    means = matrix[rng.integers(0, matrix.shape[0], size=(reps, matrix.shape[0]))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5], axis=0)
    return mean, low, high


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


def fmt(estimate: Estimate | None, decimals: int) -> str:
    """``IQM [low, high]`` of an estimate; ``(n=1)`` for one seed; ``n/a`` without value."""
    if estimate is None or math.isnan(estimate[0]):
        return "n/a"
    point, low, high, n = estimate
    if n < 2:
        return f"{point:.{decimals}f} (n=1)"
    return f"{point:.{decimals}f} [{low:.{decimals}f}, {high:.{decimals}f}]"


# -- comparisons of two methods (the third round's verdicts) ------------------------------
@dataclass(frozen=True)
class Comparison:
    """CCE against one baseline: the IQM difference (CCE - baseline) and rliable's
    probability of improvement P(CCE > baseline), each with its 95 % bootstrap CI."""

    difference: Estimate  # IQM(x) - IQM(y), CI low, CI high, seeds of x
    improvement: Estimate  # P(x > y), CI low, CI high, seeds of x
    seeds: tuple[int, int]  # seeds of x and of y


def probability_of_improvement(x: Iterable[float], y: Iterable[float]) -> float:
    """P(X > Y) over every pair of a run of ``x`` and one of ``y``, ties counting one half:
    rliable's ``metrics.probability_of_improvement`` for one task (its Mann-Whitney U over
    the pairs), written out so that it vectorises over bootstrap resamples.

    >>> probability_of_improvement([1.0, 2.0], [1.0, 0.0])
    0.875
    """
    x, y = np.asarray(list(x), dtype=float), np.asarray(list(y), dtype=float)
    return float(_improvement(x[None, :], y[None, :])[0])


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Row-wise P(X > Y) of resamples ``x`` (reps, n) and ``y`` (reps, m)."""
    left, right = x[:, :, None], y[:, None, :]
    return ((left > right) + 0.5 * (left == right)).mean(axis=(1, 2))


@functools.lru_cache(maxsize=64)
def independent_resamples(n_x: int, n_y: int, seed: int, reps: int
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Indices of ``reps`` resamples of each side, drawn independently.

    The draws are those of rliable's ``StratifiedIndependentBootstrap`` (one task) when numpy's
    global generator is seeded with ``seed``: per resample, ``n_x`` indices of x, then ``n_y``
    of y, from a legacy ``RandomState``. So our intervals are rliable's to the last bit
    (tests/test_stats.py), without its ~0.3 s of Python per interval (there are hundreds).
    The indices depend on the two sizes only, so they are drawn once per pair of sizes
    (cached; the arrays are read-only).
    """
    state = np.random.RandomState(seed)
    index_x = np.empty((reps, n_x), dtype=int)
    index_y = np.empty((reps, n_y), dtype=int)
    for rep in range(reps):
        index_x[rep] = state.choice(n_x, n_x, replace=True)
        index_y[rep] = state.choice(n_y, n_y, replace=True)
    index_x.flags.writeable = index_y.flags.writeable = False
    return index_x, index_y


def _valid(values: Iterable[float | None]) -> np.ndarray:
    return np.asarray([v for v in values if v is not None and not math.isnan(v)], dtype=float)


def compare(x: Iterable[float | None], y: Iterable[float | None], seed: int = 0,
            reps: int = BOOTSTRAP_REPS) -> Comparison | None:
    """The IQM difference x - y and P(x > y), with 95 % percentile-bootstrap CIs from the
    same ``reps`` resamples (each side's runs resampled independently, ``seed`` fixed, so the
    page regenerates byte-identically); NaNs dropped; None when a side has no value."""
    x, y = _valid(x), _valid(y)
    if x.size == 0 or y.size == 0:
        return None
    index_x, index_y = independent_resamples(x.size, y.size, seed, reps)
    resampled_x, resampled_y = x[index_x], y[index_y]
    differences = (trim_mean(resampled_x, 0.25, axis=1)
                   - trim_mean(resampled_y, 0.25, axis=1))
    improvements = _improvement(resampled_x, resampled_y)
    d_low, d_high = np.percentile(differences, [2.5, 97.5])
    p_low, p_high = np.percentile(improvements, [2.5, 97.5])
    point = float(trim_mean(x, 0.25) - trim_mean(y, 0.25))
    # The point estimate is rliable's own (one call); its bootstrap is ours, on rliable's
    # resamples (independent_resamples).
    improvement = float(rliable_metrics.probability_of_improvement(x[:, None], y[:, None]))
    return Comparison((point, float(d_low), float(d_high), int(x.size)),
                      (improvement, float(p_low), float(p_high), int(x.size)),
                      (int(x.size), int(y.size)))


def fmt_signed(estimate: Estimate | None, decimals: int) -> str:
    """``+2.5 [-1.0, +4.0]``: a difference, its sign always written."""
    if estimate is None or math.isnan(estimate[0]):
        return "n/a"
    point, low, high = (_signed(v, decimals) for v in estimate[:3])
    return f"{point} [{low}, {high}]"


def _signed(value: float, decimals: int) -> str:
    # Rounded first, then + 0.0: a tiny negative difference prints as +0, never -0. A value
    # that rounds to 0 at `decimals` but not at one more keeps that digit, so a CI bound
    # shows which side of 0 it is on (whether a CI excludes 0 is the verdict).
    rounded = round(value, decimals) + 0.0
    finer = round(value, decimals + 1) + 0.0
    if rounded == 0 and finer != 0:
        return f"{finer:+.{decimals + 1}f}"
    return f"{rounded:+.{decimals}f}"
