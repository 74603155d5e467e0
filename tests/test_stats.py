"""The numbers behind the verdicts: the IQM difference and the probability of improvement
with their bootstrap CIs (against rliable itself), samples to the first success and to 80 %
(censoring included), and the verdict word each rule gives."""

from __future__ import annotations

import numpy as np
import pytest
from rliable import library as rly
from rliable import metrics

from cce_experiments import stats, verdicts
from cce_experiments.records import (
    RunRecord,
    first_window_episode,
    samples_first_success,
    samples_to_level,
)


def test_identical_constant_samples_differ_by_exactly_zero():
    comparison = stats.compare([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])
    assert comparison.difference == (0.0, 0.0, 0.0, 3)
    assert comparison.improvement == (0.5, 0.5, 0.5, 3)  # every pair a tie
    assert comparison.seeds == (3, 4)


def test_disjoint_samples_give_the_difference_its_sign():
    low, high = [1.0, 2.0, 3.0, 4.0], [11.0, 12.0, 13.0, 14.0]
    up = stats.compare(high, low)
    assert up.difference[0] == 10.0 and up.difference[1] > 0  # CI above 0
    assert up.improvement == (1.0, 1.0, 1.0, 4)  # every resample: every pair x > y
    down = stats.compare(low, high)
    assert down.difference[0] == -10.0 and down.difference[2] < 0
    assert down.improvement[:3] == (0.0, 0.0, 0.0)


def test_nans_are_dropped_and_an_empty_side_gives_none():
    assert stats.compare([1.0, float("nan"), 3.0], [1.0, 3.0]).seeds == (2, 2)
    assert stats.compare([float("nan")], [1.0]) is None


def test_probability_of_improvement_counts_pairs_and_half_ties():
    # Pairs (1,1) tie 0.5, (1,0) 1, (2,1) 1, (2,0) 1: 3.5 of 4.
    assert stats.probability_of_improvement([1.0, 2.0], [1.0, 0.0]) == 0.875
    # (0,1) 0, (0,1) 0, (3,1) 1, (3,1) 1, (1,1) 0.5, (1,1) 0.5: 3 of 6.
    assert stats.probability_of_improvement([0.0, 3.0, 1.0], [1.0, 1.0]) == 0.5
    assert stats.probability_of_improvement([5.0], [4.0, 6.0, 5.0]) == 0.5


@pytest.mark.parametrize(("x", "y"), [
    ([1.0, 2.0], [1.0, 0.0]),
    ([0.0, 3.0, 1.0], [1.0, 1.0]),
    ([0.1, 0.5, 0.5, 0.9, 0.3], [0.2, 0.5, 0.0, 0.4]),
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
])
def test_probability_of_improvement_is_rliables(x, y):
    ours = stats.probability_of_improvement(x, y)
    theirs = metrics.probability_of_improvement(np.array(x)[:, None], np.array(y)[:, None])
    assert ours == theirs


def test_bootstrap_intervals_are_rliables_to_the_last_bit():
    """Same seed, same resamples: our vectorised CIs are rliable's (its stratified
    independent bootstrap draws from numpy's global generator)."""
    x = np.array([0.1, 0.5, 0.5, 0.9, 0.3, 0.7])
    y = np.array([0.2, 0.5, 0.0, 0.4])
    ours = stats.compare(x, y, seed=7, reps=300)
    scores = {"p": [x[:, None], y[:, None]]}
    np.random.seed(7)  # noqa: NPY002 - rliable draws from numpy's global generator
    _, p_interval = rly.get_interval_estimates(
        scores, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]), reps=300)
    np.random.seed(7)  # noqa: NPY002 - rliable draws from numpy's global generator
    _, d_interval = rly.get_interval_estimates(
        scores, lambda a, b: np.array([metrics.aggregate_iqm(a) - metrics.aggregate_iqm(b)]),
        reps=300)
    assert ours.improvement[1:3] == (p_interval["p"][0, 0], p_interval["p"][1, 0])
    # IQMs over a flattened array (rliable) or per row (ours) round alike to ~1e-16.
    np.testing.assert_allclose(ours.difference[1:3], d_interval["p"][:, 0], rtol=0,
                               atol=1e-12)


def test_the_same_runs_give_the_same_intervals():
    first = stats.compare([1.0, 5.0, 2.0, 8.0], [3.0, 3.0, 4.0])
    assert stats.compare([1.0, 5.0, 2.0, 8.0], [3.0, 3.0, 4.0]) == first


def test_signed_format_never_writes_minus_zero_and_keeps_a_bound_s_side_of_zero():
    assert stats.fmt_signed((-0.0001, -0.04, 0.0002, 3), 0) == "+0 [+0, +0]"
    # A resolved CI whose bound rounds to 0 still shows that it excludes 0.
    assert stats.fmt_signed((-20.1, -47.2, -0.2, 20), 0) == "-20 [-47, -0.2]"
    assert stats.fmt_signed((5.0, 0.3, 29.4, 10), 0) == "+5 [+0.3, +29]"
    assert stats.fmt_signed((-31.4, -66.0, 3.2, 10), 0) == "-31 [-66, +3]"
    assert stats.fmt_signed(None, 0) == "n/a"


# -- samples to the first success and to 80 % ---------------------------------------------
def record(successes: list[int], lengths: list[int], budget: float) -> RunRecord:
    run = RunRecord(name="r", group="husky", algo="ppo", terrain="HuskyEven",
                    reward="arrival", method="cce", seed=0)
    run.successes = np.asarray(successes, dtype=float)
    run.samples_used = np.cumsum(lengths).astype(float)
    run.budget = budget
    return run


def test_samples_to_the_first_success_and_to_80_percent():
    successes = [0, 0, 1, 0, 1, 1, 1, 1, 1, 1, 1, 1]
    lengths = [400 if not ok else 100 for ok in successes]  # a success ends an episode early
    run = record(successes, lengths, budget=4800.0)
    # The first success is episode 3 (index 2): 400 + 400 + 100 samples, itself included.
    assert samples_first_success(run) == (900.0, False)
    # Episodes 1-10 hold 7 successes, episodes 2-11 hold 8: 80 % at index 10, after
    # 400 + 400 + 100 + 400 + 7 x 100 samples.
    assert first_window_episode(run.successes) == 10
    assert samples_to_level(run) == (2000.0, False)


def test_a_run_that_never_gets_there_is_censored_at_the_budget():
    never = record([0] * 12, [400] * 12, budget=4800.0)
    assert samples_first_success(never) == (4800.0, True)
    assert samples_to_level(never) == (4800.0, True)
    # 7 of every 10: it never reaches 80 % (one success is not enough either).
    seventy = record([1, 1, 1, 1, 1, 1, 1, 0, 0, 0] * 2, [100] * 20, budget=8000.0)
    assert samples_first_success(seventy) == (100.0, False)
    assert samples_to_level(seventy) == (8000.0, True)
    # Fewer episodes than the window: never a full window.
    short = record([1] * 9, [100] * 9, budget=3600.0)
    assert samples_to_level(short) == (3600.0, True)


def test_the_window_counts_from_its_first_full_episode():
    # 8 successes in the first 10 episodes: reached at the 10th episode (index 9), not
    # earlier, although episodes 1-8 alone are 100 %.
    assert first_window_episode(np.array([1, 1, 1, 1, 1, 1, 1, 1, 0, 0], float)) == 9
    assert first_window_episode(np.array([np.nan] * 2 + [1] * 8, float)) == 9  # no flag: fail


# -- the verdict word follows the rule -------------------------------------------------------
def test_difference_verdict_follows_the_ci_of_the_difference():
    assert verdicts.difference_verdict((5.0, 1.0, 9.0, 5), True).startswith("supported")
    assert verdicts.difference_verdict((5.0, 1.0, 9.0, 5), False).startswith("contradicted")
    assert verdicts.difference_verdict((-5.0, -9.0, -1.0, 5), False).startswith("supported")
    assert verdicts.difference_verdict((-5.0, -9.0, -1.0, 5), True).startswith("contradicted")
    assert verdicts.difference_verdict((5.0, -1.0, 9.0, 5), True).startswith("not resolved")
    assert verdicts.difference_verdict((0.0, 0.0, 0.0, 5), True).startswith("not resolved")
    assert verdicts.difference_verdict((5.0, 0.0, 9.0, 5), True).startswith("not resolved")


def test_comparable_difference_verdict():
    assert verdicts.comparable_difference_verdict((0.0, -0.1, 0.15, 5), 0.2).startswith(
        "supported")
    assert verdicts.comparable_difference_verdict((0.0, -0.5, 0.15, 5), 0.2) == (
        "not resolved: the CI of the difference allows 0.5 > 0.2")
    assert verdicts.comparable_difference_verdict((0.3, 0.1, 0.5, 5), 0.2).startswith(
        "contradicted")


def test_several_baselines_combine_as_pre_registered():
    assert verdicts.combine(["supported", "supported"]) == "supported"
    assert verdicts.combine(["supported", "not resolved"]) == "not resolved"
    assert verdicts.combine(["supported", "contradicted", "no data yet"]) == "contradicted"
    assert verdicts.combine(["supported", "no data yet"]) == "no data yet"
    assert verdicts.combine(["not resolved", "no data yet"]) == "not resolved"
