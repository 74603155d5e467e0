"""Statistics of the report: interquartile means with bootstrap intervals, smoothing.

After Agarwal et al. (2021): per cell, the interquartile mean (IQM) over seeds with a 95 %
percentile-bootstrap confidence interval (seeds resampled: rliable's stratified bootstrap for
one task, vectorised in numpy; rliable itself took 0.4 s per interval here).

Example:
    >>> point, low, high, n = iqm_with_ci([1.0, 2.0, 3.0, 4.0])
    >>> point, n, low <= point <= high
    (2.5, 4, True)
    >>> fmt((2.5, 1.0, 4.0, 4), 1), fmt((2.5, 2.5, 2.5, 1), 1), fmt(NO_ESTIMATE, 1)
    ('2.5 [1.0, 4.0]', '2.5 (n=1)', 'n/a')
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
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
