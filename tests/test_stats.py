"""The numbers behind the verdicts: the IQM difference and the probability of improvement
with their bootstrap CIs (against the exact resample distribution and rliable), 50,000
resamples, P(CCE better) oriented for every metric, Holm's correction, censored runs ranked
last, samples to the first success and to 80 %, and the verdict word each rule gives."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from rliable import library as rly
from rliable import metrics
from scipy.stats import trim_mean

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


def test_the_bootstrap_draws_the_resample_distribution():
    """Three runs a side: 27 x 27 equally likely pairs of resamples, enumerated. Each value the
    IQM difference can take is drawn with its exact probability, within 5 standard errors of
    the 50,000 resamples."""
    x, y = np.array([0.0, 1.0, 5.0]), np.array([2.0, 3.0, 7.0])
    exact: dict[float, float] = {}
    for ix in itertools.product(range(3), repeat=3):
        for iy in itertools.product(range(3), repeat=3):
            key = round(float(trim_mean(x[list(ix)], 0.25) - trim_mean(y[list(iy)], 0.25)), 6)
            exact[key] = exact.get(key, 0.0) + 1 / 729
    differences = np.round(stats.resampled_iqms(np.sort(x), 1)
                           - stats.resampled_iqms(np.sort(y), 2), 6)
    values, counts = np.unique(differences, return_counts=True)
    drawn = dict(zip(values.tolist(), (counts / differences.size).tolist(), strict=True))
    assert set(drawn) <= set(exact)
    for value, probability in exact.items():
        error = math.sqrt(probability * (1 - probability) / differences.size)
        assert abs(drawn.get(value, 0.0) - probability) <= 5 * error + 1e-12


def test_intervals_agree_with_rliables_bootstrap():
    """The same statistics and the same kind of resampling as rliable's stratified independent
    bootstrap: its 2,000-resample CIs and ours (50,000) agree to within its own noise."""
    x = np.array([0.1, 0.5, 0.5, 0.9, 0.3, 0.7, 0.2, 0.8])
    y = np.array([0.2, 0.5, 0.0, 0.4, 0.1, 0.3])
    ours = stats.compare(x, y)
    scores = {"p": [x[:, None], y[:, None]]}
    np.random.seed(7)  # noqa: NPY002 - rliable draws from numpy's global generator
    _, p_interval = rly.get_interval_estimates(
        scores, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]), reps=2000)
    np.random.seed(7)  # noqa: NPY002 - rliable draws from numpy's global generator
    _, d_interval = rly.get_interval_estimates(
        scores, lambda a, b: np.array([metrics.aggregate_iqm(a) - metrics.aggregate_iqm(b)]),
        reps=2000)
    np.testing.assert_allclose(ours.improvement[1:3], p_interval["p"][:, 0], atol=0.04)
    np.testing.assert_allclose(ours.difference[1:3], d_interval["p"][:, 0], atol=0.04)


def test_at_least_50000_resamples_and_the_order_of_the_runs_does_not_matter():
    assert stats.BOOTSTRAP_RESAMPLES >= 50_000
    comparison = stats.compare([1.0, 5.0, 2.0, 8.0, 4.0], [3.0, 3.0, 4.0, 6.0])
    assert comparison.resamples == stats.BOOTSTRAP_RESAMPLES
    assert stats.resample_counts(5, 1).shape == (stats.BOOTSTRAP_RESAMPLES, 5)
    assert (stats.resample_counts(5, 1).sum(axis=1) == 5).all()  # 5 draws per resample
    assert stats.compare([8.0, 4.0, 1.0, 2.0, 5.0], [6.0, 3.0, 4.0, 3.0]) == comparison
    assert stats.iqm_with_ci([3.0, 1.0, 2.0, 9.0]) == stats.iqm_with_ci([9.0, 2.0, 1.0, 3.0])
    row = {"a": [3.0, 1.0, 2.0, 9.0], "b": [1.0, 1.0], "c": [], "d": [4.0, 0.5, 2.0, 2.5]}
    assert stats.iqms_with_ci(row) == {m: stats.iqm_with_ci(v) for m, v in row.items()}


def test_p_of_improvement_above_one_half_means_cce_is_better_for_every_metric():
    # Higher is better (test SR): CCE's runs are higher.
    assert stats.compare([80.0, 90.0, 85.0], [40.0, 50.0, 45.0]).improvement[0] == 1.0
    # Lower is better (samples, path length, elevation cost): CCE's runs are lower, and P
    # still says CCE is better; the difference keeps the metric's sign.
    fewer = stats.compare([1000.0, 1200.0, 900.0], [3000.0, 2500.0, 2800.0],
                          higher_is_better=False)
    assert fewer.improvement[0] == 1.0 and fewer.improvement[1] > 0.5
    assert fewer.difference[0] < 0 and fewer.favours_cce is True
    more = stats.compare([3000.0, 2500.0, 2800.0], [1000.0, 1200.0, 900.0],
                         higher_is_better=False)
    assert more.improvement[0] == 0.0 and more.favours_cce is False
    mixed = stats.compare([1.0, 4.0], [2.0, 3.0], higher_is_better=False)
    assert mixed.improvement[0] == 0.5  # (1 < 2) + (1 < 3) of 4 pairs: one half


def test_holm_adjusts_as_the_step_down_procedure():
    # Sorted: 0.005 x 4 = 0.02, 0.01 x 3 = 0.03, 0.03 x 2 = 0.06, 0.04 x 1 = 0.04 -> 0.06.
    assert stats.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert stats.holm([0.5, 0.9]) == [1.0, 1.0]  # capped at 1
    assert stats.holm([0.02]) == [0.02]  # a family of one: no correction
    assert stats.holm([]) == []


def test_p_value_follows_the_interval():
    clear = stats.compare([10.0, 11.0, 12.0, 13.0], [1.0, 2.0, 3.0, 4.0])
    assert clear.difference[1] > 0 and clear.difference_p < stats.LEVEL and clear.resolved
    overlap = stats.compare([1.0, 5.0, 9.0], [2.0, 4.0, 8.0])
    assert overlap.difference[1] < 0 < overlap.difference[2]
    assert overlap.difference_p >= stats.LEVEL and not overlap.resolved


def test_censored_runs_rank_last_whatever_value_they_are_given():
    """A run that never reached 80 % counts as the budget in the IQM (the least it could have
    needed). The comparison rests on P(CCE faster), censored runs ranked last: giving the
    censored run any larger value changes the IQM difference, never P or its verdict."""
    cce = [4000.0, 4500.0, 5000.0, 5200.0, 60_000.0]
    flags = ([False, False, False, False, True], [False] * 5)
    baseline = [5500.0, 6000.0, 6500.0, 7000.0, 7500.0]
    at_budget = stats.compare(cce, baseline, False, flags)
    longer = stats.compare([*cce[:4], 10 ** 9], baseline, False, flags)
    assert at_budget.rank_rule and at_budget.censored == (1, 0)
    assert at_budget.improvement == longer.improvement
    assert at_budget.p_value == longer.p_value == at_budget.improvement_p
    assert at_budget.difference != longer.difference
    assert at_budget.improvement[0] == pytest.approx(20 / 25)  # the censored run loses 5 pairs
    # Two censored runs tie with each other, whatever their values.
    both = stats.compare([60_000.0], [59_000.0], False, ([True], [True]))
    assert both.improvement[0] == 0.5
    # Without flags a value at the budget is a value: the difference rule.
    assert not stats.compare(cce, baseline, False).rank_rule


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
