"""Boundary timing of the CCE and fixed-length wrappers, checked against an independent
simulation of the paper's Algorithm 1."""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import TimeLimit
from hypothesis import given, settings
from hypothesis import strategies as st

from cce_wrappers import (
    TRAJECTORY_BOUNDARY,
    ConfidenceControlledExploration,
    EntropyToLength,
    FixedTrajectoryLength,
    diagonal_gaussian_entropy,
)
from tests.scheduled_env import ScheduledEpisodeEnv


def paper_length(entropy: float, initial_entropy: float, k0: int, alpha: float) -> int:
    """Eq. 5 as printed, with the entropy ratio clipped to [0, 1] (K in [k0, alpha])."""
    ratio = min(max(entropy / initial_entropy, 0.0), 1.0)
    return round(alpha - ratio * (alpha - k0))


def algorithm_1_boundaries(
    lengths: list[int], steps: list[int], ended: list[bool]
) -> list[list[int]]:
    """Algorithm 1's loops: the steps (1-based, per episode) after which an update happens.

    Episode ``i`` runs ``steps[i]`` steps with length ``lengths[i]``; it updates after every
    full trajectory and, when the episode ended (goal or T; ``ended[i]``), after its last
    step. A learner that resets early ends its last, partial trajectory without an update.
    """
    updates = []
    for length, episode_steps, episode_ended in zip(lengths, steps, ended, strict=True):
        episode_updates, t = [], 0
        while t < episode_steps:
            k = 0
            while k < length and t < episode_steps:
                k, t = k + 1, t + 1
            if k == length or episode_ended:
                episode_updates.append(t)
        updates.append(episode_updates)
    return updates


episode_plan = st.lists(
    st.tuples(
        st.integers(1, 60),  # the step at which the env terminates (> T: truncated at T)
        st.integers(1, 60),  # the step at which the learner resets early (> end: never)
        st.floats(0.05, 3.0),  # entropy reported before this episode
        st.lists(st.tuples(st.integers(0, 59), st.floats(0.05, 3.0)), max_size=3),
    ),
    min_size=1,
    max_size=8,
)


@pytest.mark.filterwarnings("ignore::cce_wrappers.AbandonedTrajectoryWarning")  # resets early
@settings(max_examples=150, deadline=None)
@given(
    k0=st.integers(1, 20),
    alpha_gap=st.integers(0, 80),
    horizon=st.integers(1, 40),
    plan=episode_plan,
)
def test_boundaries_match_algorithm_1(k0, alpha_gap, horizon, plan):
    """Every K_c-th step of a trajectory and every episode end are flagged; K_c is set by
    the last entropy reported before the episode's first step (before its reset, or after
    it: a report at step 0), never later in the episode."""
    alpha = k0 + alpha_gap
    termination_steps = [p[0] for p in plan]
    env = ConfidenceControlledExploration(
        TimeLimit(ScheduledEpisodeEnv(termination_steps), max_episode_steps=horizon),
        k0=k0,
        alpha=alpha,
    )
    initial_entropy = None
    expected_lengths, actual_steps, ended, flagged = [], [], [], []
    for terminate_at, reset_at, entropy, mid_episode_reports in plan:
        if initial_entropy is None:
            initial_entropy = entropy
        env.report_entropy(entropy)
        expected_lengths.append(paper_length(entropy, initial_entropy, k0, alpha))
        _, info = env.reset()
        assert info["trajectory_length"] == expected_lengths[-1]  # the K known at reset
        natural_end = min(terminate_at, horizon)
        actual_steps.append(min(natural_end, reset_at))
        ended.append(reset_at >= natural_end)
        episode_flags = []
        for t in range(1, actual_steps[-1] + 1):
            for report_step, report in mid_episode_reports:
                if report_step == t - 1:
                    reported = env.report_entropy(report)
                    if t == 1:  # after reset, before the first step: sets this episode's K
                        expected_lengths[-1] = paper_length(report, initial_entropy, k0,
                                                            alpha)
                        assert reported == env.trajectory_length == expected_lengths[-1]
                    # later it must not change this episode's K
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            assert info["trajectory_length"] == expected_lengths[-1]
            assert type(info[TRAJECTORY_BOUNDARY]) is bool
            if info[TRAJECTORY_BOUNDARY]:
                episode_flags.append(t)
            assert (terminated or truncated) == (t == natural_end)
        flagged.append(episode_flags)
    expected = algorithm_1_boundaries(expected_lengths, actual_steps, ended)
    assert flagged == expected
    assert env.samples_used == sum(actual_steps)
    assert env.episodes_started == len(plan)
    assert env.trajectories_completed == sum(len(e) for e in expected)


@settings(max_examples=100, deadline=None)
@given(
    k0=st.integers(1, 10),
    alpha_gap=st.integers(0, 40),
    entropies=st.lists(st.floats(0.1, 2.0), min_size=1, max_size=30),
)
def test_trajectory_update_mode_applies_new_length_at_next_trajectory(k0, alpha_gap, entropies):
    """With update_length_at="trajectory", the K of each trajectory follows the last report
    made before that trajectory started."""
    alpha = k0 + alpha_gap
    env = ConfidenceControlledExploration(
        gym.make("ScheduledEpisode-v0", max_episode_steps=10_000), k0=k0, alpha=alpha,
        update_length_at="trajectory",
    )
    env.reset(seed=0)
    initial = entropies[0]
    for entropy in entropies:
        expected = paper_length(entropy, initial, k0, alpha)
        env.report_entropy(entropy)
        # The current trajectory keeps its K until its boundary.
        while True:
            info = env.step(env.action_space.sample())[4]
            if info[TRAJECTORY_BOUNDARY]:
                break
        assert env.trajectory_length == expected
        flags = [env.step(env.action_space.sample())[4] for _ in range(expected)]
        assert [f[TRAJECTORY_BOUNDARY] for f in flags] == [False] * (expected - 1) + [True]
        assert all(f["trajectory_length"] == expected for f in flags)


@settings(max_examples=200, deadline=None)
@given(
    k0=st.integers(1, 500),
    alpha_gap=st.integers(0, 5000),
    initial=st.floats(1e-3, 100.0),
    ratio=st.floats(0.0, 3.0),
)
def test_default_mapping_is_equation_5(k0, alpha_gap, initial, ratio):
    alpha = k0 + alpha_gap
    schedule = EntropyToLength(k0, alpha, initial_entropy=initial)
    entropy = ratio * initial
    assert schedule.length(entropy) == paper_length(entropy, initial, k0, alpha)


@settings(max_examples=100, deadline=None)
@given(
    k0=st.integers(1, 50),
    alpha_gap=st.integers(1, 500),
    entropies=st.lists(st.floats(0.01, 5.0), min_size=2, max_size=20),
)
def test_lower_entropy_never_gives_shorter_trajectories(k0, alpha_gap, entropies):
    schedule = EntropyToLength(k0, k0 + alpha_gap, initial_entropy=1.0)
    ordered = sorted(entropies)
    lengths = [schedule.length(h) for h in ordered]
    assert lengths == sorted(lengths, reverse=True)


# -- exact values from the paper ----------------------------------------------------------
def test_initial_entropy_gives_k0():
    assert EntropyToLength(180, 3200, initial_entropy=2.5).length(2.5) == 180
    assert EntropyToLength(200, 3200).length(-1.0 + 4.0) == 200  # first value becomes H_0


def test_paper_example_ratio_096_gives_301():
    # round(3200 - 0.96 * 3020) = round(300.8) = 301
    assert EntropyToLength(180, 3200, initial_entropy=1.0).length(0.96) == 301


def test_halves_round_to_even_like_python_and_numpy():
    # 30 - 0.5 * 27 = 16.5 -> 16 and 31 - 0.5 * 27 = 17.5 -> 18 (half to even).
    assert EntropyToLength(3, 30, initial_entropy=2.0).length(1.0) == 16
    assert EntropyToLength(4, 31, initial_entropy=2.0).length(1.0) == 18  # 17.5 -> 18


def test_zero_entropy_gives_alpha():
    assert EntropyToLength(180, 3200, initial_entropy=1.0).length(0.0) == 3200


def test_entropy_outside_floor_to_initial_is_clipped_to_k0_and_alpha():
    # Eq. 5 unclipped gave -1330 here (then k_min, 1), and K = 50,000,100 for
    # H_c = -1e6 with k0 50, alpha 100; SAC's unbounded log-std took K_c below k0. The ratio
    # is clipped to [0, 1] now, so K_c stays in [k0, alpha].
    schedule = EntropyToLength(180, 3200, initial_entropy=1.0)
    assert schedule.length(1.5) == 180
    assert EntropyToLength(50, 100, initial_entropy=2.0).length(-1e6) == 100
    assert schedule.entropy_ratio(1.5) == 1.5  # the ratio itself is reported unclipped


def test_k_min_and_k_max_still_bound_a_custom_mapping():
    def steep(ratio: float, k0: int, alpha: float) -> float:
        return 10 * alpha * (1 - ratio)

    schedule = EntropyToLength(100, 500, mapping=steep, initial_entropy=1.0, k_min=1,
                               k_max=2000)
    assert schedule.length(1.0) == 1 and schedule.length(0.0) == 2000


@settings(max_examples=300, deadline=None)
@given(
    k0=st.integers(1, 1000),
    alpha_gap=st.floats(0.0, 1e4),
    floor=st.floats(-10.0, 10.0),
    initial_above_floor=st.floats(1e-6, 100.0),
    entropy=st.floats(allow_nan=False, allow_infinity=False),
)
def test_length_never_leaves_k0_to_alpha(k0, alpha_gap, floor, initial_above_floor, entropy):
    """For any finite entropy, k0 <= K_c <= alpha (alpha rounded: K is an integer)."""
    alpha = k0 + alpha_gap
    schedule = EntropyToLength(k0, alpha, entropy_floor=floor,
                               initial_entropy=floor + initial_above_floor)
    assert k0 <= schedule.length(entropy) <= round(alpha)


def test_k_max_clips_long_trajectories():
    assert EntropyToLength(180, 3200, initial_entropy=1.0, k_max=400).length(0.5) == 400


def test_entropy_floor_measures_the_ratio_above_it():
    # floor -2: H_0 = -1 -> 1 above the floor; H_c = -1.5 -> 0.5 above: ratio 0.5.
    schedule = EntropyToLength(100, 300, entropy_floor=-2.0, initial_entropy=-1.0)
    assert schedule.length(-1.5) == 200
    assert schedule.length(-2.0) == 300


def test_custom_monotone_mapping_is_used():
    def halving(ratio: float, k0: int, alpha: float) -> float:
        return alpha - (alpha - k0) * min(ratio, 1.0) ** 0.5

    schedule = EntropyToLength(100, 500, mapping=halving, initial_entropy=1.0)
    assert schedule.length(0.25) == 300


def test_pull_protocol_measures_at_every_episode_start():
    env = ConfidenceControlledExploration(
        gym.make("ScheduledEpisode-v0"), k0=10, alpha=110)
    log_stds = iter([0.0, -0.5, -1.0])
    probed_batches = []

    def probe(observations: np.ndarray) -> np.ndarray:
        probed_batches.append(observations.copy())
        log_std = next(log_stds)
        return np.full(len(observations), diagonal_gaussian_entropy(np.full(2, log_std)))

    env.set_entropy_probe(probe, states=np.zeros((4, 2), dtype=np.float32))
    h = [diagonal_gaussian_entropy(np.full(2, s)) for s in (0.0, -0.5, -1.0)]
    assert env.reset(seed=0)[1]["trajectory_length"] == 10
    assert env.reset()[1]["trajectory_length"] == paper_length(h[1], h[0], 10, 110)
    _, info = env.reset()
    assert info["trajectory_length"] == paper_length(h[2], h[0], 10, 110)
    assert info["policy_entropy"] == pytest.approx(h[2])
    assert [b.shape for b in probed_batches] == [(4, 2)] * 3


@settings(max_examples=100, deadline=None)
@given(
    k0=st.integers(1, 10),
    alpha_gap=st.integers(0, 200),
    update_length_at=st.sampled_from(["episode", "trajectory"]),
    pull=st.booleans(),
    # Per trajectory start: entropies the learner reaches by updates made after the start
    # (autoreset: after reset, before the first step); then one made after the first step.
    plan=st.lists(st.tuples(st.lists(st.floats(0.05, 3.0), max_size=2), st.floats(0.05, 3.0)),
                  min_size=1, max_size=12),
)
def test_the_length_in_force_follows_the_entropy_after_the_last_update(
        k0, alpha_gap, update_length_at, pull, plan):
    """An entropy that arrives after a trajectory's start but before its first
    step sets that trajectory's K (push: the report; pull: the probe, evaluated again at the
    first step); one that arrives after the first step never changes it."""
    alpha = k0 + alpha_gap
    env = ConfidenceControlledExploration(
        gym.make("ScheduledEpisode-v0", max_episode_steps=10_000), k0=k0, alpha=alpha,
        update_length_at=update_length_at)
    policy = {"entropy": 1.0}  # the learner's policy, as the probe reads it
    if pull:
        env.set_entropy_probe(lambda obs: np.full(len(obs), policy["entropy"]))

    def update(entropy: float) -> None:
        policy["entropy"] = entropy
        if not pull:
            env.report_entropy(entropy)

    update(1.0)  # H_0
    env.reset(seed=0)
    for before_first_step, after_first_step in plan:
        for entropy in before_first_step:
            update(entropy)
        info = env.step(env.action_space.sample())[4]
        assert info["policy_entropy"] == pytest.approx(policy["entropy"])
        # K from the entropy the wrapper measured: a probe's mean over its states can differ
        # from policy["entropy"] in the last bit, which decides a round() at a .5 tie.
        expected = paper_length(info["policy_entropy"], 1.0, k0, alpha)
        assert info["trajectory_length"] == expected
        update(after_first_step)  # after the first step: the next trajectory's business
        steps = 1
        while not info[TRAJECTORY_BOUNDARY]:
            info = env.step(env.action_space.sample())[4]
            assert info["trajectory_length"] == expected
            steps += 1
        assert steps == expected
        if update_length_at == "episode":
            env.reset()


@pytest.mark.filterwarnings("ignore::cce_wrappers.AbandonedTrajectoryWarning")  # resets early
def test_reset_info_carries_the_length_known_at_reset_and_steps_the_one_in_force():
    env = ConfidenceControlledExploration(gym.make("ScheduledEpisode-v0"), k0=10, alpha=110)
    policy = {"entropy": 2.0}
    probed = []
    env.set_entropy_probe(lambda obs: probed.append(len(obs)) or np.full(len(obs),
                                                                          policy["entropy"]))
    assert env.reset(seed=0)[1] == {"trajectory_length": 10, "policy_entropy": 2.0}
    policy["entropy"] = 1.0  # an update between reset and the first step (autoreset)
    assert env.trajectory_length == 10  # the probe is read at the first step, not before
    info = env.step(env.action_space.sample())[4]
    assert (info["trajectory_length"], info["policy_entropy"]) == (60, 1.0)
    policy["entropy"] = 0.5  # after the first step: no effect on this episode
    assert [env.step(env.action_space.sample())[4]["trajectory_length"]
            for _ in range(5)] == [60] * 5
    assert probed == [1, 1]  # once at reset, once at the first step
    assert env.reset()[1]["trajectory_length"] == 85


@pytest.mark.filterwarnings("ignore::cce_wrappers.AbandonedTrajectoryWarning")  # resets early
def test_reservoir_probe_sees_the_observations_passed_on():
    env = ConfidenceControlledExploration(gym.make("ScheduledEpisode-v0"), k0=5, alpha=50)
    seen = []
    env.set_entropy_probe(lambda obs: seen.append(obs.copy()) or np.ones(len(obs)))
    env.reset(seed=0)
    for _ in range(7):
        env.step(env.action_space.sample())
    env.reset()
    assert seen[0].tolist() == [[0.0, 0.0]]  # the first reset observation
    assert seen[1].tolist() == [[0.0, 0.0]]  # again at the first step, before it is taken
    assert sorted(seen[2][:, 0].tolist()) == [0, 0, 1, 2, 3, 4, 5, 6, 7]


def test_grid_probe_spans_the_observation_box():
    base = gym.make("MountainCarContinuous-v0")
    env = ConfidenceControlledExploration(base, k0=5, alpha=50)
    batches = []
    env.set_entropy_probe(lambda obs: batches.append(obs) or np.ones(len(obs)), states="grid")
    env.reset(seed=0)
    grid = batches[0]
    assert grid.shape == (25, 2)
    np.testing.assert_allclose(grid.min(axis=0), base.observation_space.low)
    np.testing.assert_allclose(grid.max(axis=0), base.observation_space.high)


@pytest.mark.filterwarnings("ignore::cce_wrappers.AbandonedTrajectoryWarning")  # resets early
def test_fixed_length_ignores_entropy_for_the_length_but_records_it():
    env = FixedTrajectoryLength(gym.make("ScheduledEpisode-v0"), k=3)
    env.reset(seed=0)
    assert "policy_entropy" not in env.step(env.action_space.sample())[4]
    assert env.report_entropy(0.1) == 3
    assert "policy_entropy" not in env.step(env.action_space.sample())[4]  # next episode's
    _, info = env.reset()
    assert info == {"trajectory_length": 3, "policy_entropy": 0.1}
    env.report_entropy(0.2)  # before the first step: this episode's, as CCE's K would be
    assert env.step(env.action_space.sample())[4]["policy_entropy"] == 0.2
    env.reset()
    flags = [env.step(env.action_space.sample())[4][TRAJECTORY_BOUNDARY] for _ in range(7)]
    assert flags == [False, False, True, False, False, True, False]


def test_budget_saved_follows_the_paper():
    # 3 episodes of T=50: goal after 10, 20 and 50 (truncated) steps.
    env = FixedTrajectoryLength(
        TimeLimit(ScheduledEpisodeEnv([10, 20, None]), max_episode_steps=50),
        k=7, max_episode_steps=50)
    for _ in range(3):
        env.reset()
        while not any(env.step(env.action_space.sample())[2:4]):
            pass
    assert env.samples_used == 80
    assert env.budget_saved == pytest.approx(1 - 80 / 150)
    assert gym.make("ScheduledEpisode-v0").spec.max_episode_steps == 50
    assert FixedTrajectoryLength(gym.make("ScheduledEpisode-v0"), k=2).max_episode_steps == 50


def test_the_unwrapped_env_and_the_spaces_are_untouched():
    base = gym.make("Pendulum-v1")
    env = ConfidenceControlledExploration(base, k0=3, alpha=30)
    assert env.unwrapped is base.unwrapped
    assert env.observation_space == base.observation_space
    assert env.action_space == base.action_space


# check_env advises checking the unwrapped env (here the wrapper is the point) and comments
# on the classic envs' own spaces; its failures are assertions, which still fail the test.
@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("env_id", ["Pendulum-v1", "MountainCarContinuous-v0", "CartPole-v1",
                                    "ScheduledEpisode-v0"])
@pytest.mark.parametrize("entropy", ["none", "pushed", "probed"])
def test_check_env_passes_on_wrapped_envs(env_id, entropy):
    for env in (ConfidenceControlledExploration(gym.make(env_id).unwrapped, k0=2, alpha=20),
                FixedTrajectoryLength(gym.make(env_id).unwrapped, k=2)):
        if entropy == "pushed":
            env.report_entropy(1.0)
        elif entropy == "probed":  # evaluated at every reset and every first step
            # Constant: a reservoir's mean depends on all it has seen, which reset(seed)
            # does not rewind, so a state-dependent probe would differ between seeded runs.
            env.set_entropy_probe(lambda obs: np.ones(len(obs)))
        check_env(env, skip_render_check=True)


def test_wrappers_pickle_with_their_state():
    env = ConfidenceControlledExploration(gym.make("ScheduledEpisode-v0"), k0=3, alpha=30)
    env.report_entropy(2.0)
    env.report_entropy(1.0)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    clone = pickle.loads(pickle.dumps(env))
    assert clone.trajectory_length == env.trajectory_length == 16
    assert clone.samples_used == 1
    assert clone.schedule.initial_entropy == 2.0
    flags = [clone.step(clone.action_space.sample())[4][TRAJECTORY_BOUNDARY]
             for _ in range(15)]
    assert flags == [False] * 14 + [True]
    fixed = pickle.loads(pickle.dumps(FixedTrajectoryLength(gym.make("CartPole-v1"), k=4)))
    assert fixed.trajectory_length == 4


def test_spec_records_constructor_arguments():
    env = ConfidenceControlledExploration(gym.make("CartPole-v1"), k0=3, alpha=30, k_max=25)
    assert env.spec.additional_wrappers[-1].kwargs["k_max"] == 25
    assert FixedTrajectoryLength(gym.make("CartPole-v1"), k=4).spec.additional_wrappers[
        -1].kwargs["k"] == 4


# -- trajectories that span episodes (boundary_at_episode_end=False) ---------------------
def spanning_boundaries(total_steps: int, length_at) -> list[int]:
    """The steps (1-based, counted over the whole run) that end a trajectory when
    trajectories span episodes: each starts after the previous one's last step and runs
    ``length_at(start)`` steps, ``start`` being the steps taken before its first one."""
    boundaries, start = [], 0
    while start + length_at(start) <= total_steps:
        start += length_at(start)
        boundaries.append(start)
    return boundaries


def lengths_after_reports(reports: list[tuple[int, float]], k0: int, alpha: float):
    """The reports grouped by the step count before which they are made, and the K of a
    trajectory that starts after ``start`` steps: eq. 5 of the last report made by then (the
    first report is H_0), k0 before any."""
    reports_at: dict[int, list[float]] = {}
    for step, entropy in sorted(reports, key=lambda r: r[0]):
        reports_at.setdefault(step, []).append(entropy)
    initial = reports_at[min(reports_at)][0] if reports_at else None

    def length_at(start: int) -> int:
        made = [h for step in sorted(reports_at) if step <= start for h in reports_at[step]]
        return paper_length(made[-1], initial, k0, alpha) if made else k0

    return reports_at, length_at


@settings(max_examples=150, deadline=None)
@given(
    k0=st.integers(1, 12),
    alpha_gap=st.integers(0, 60),
    horizon=st.integers(1, 30),
    plan=st.lists(st.tuples(st.integers(1, 40), st.integers(1, 40)), min_size=1, max_size=8),
    reports=st.lists(st.tuples(st.integers(0, 150), st.floats(0.05, 3.0)), max_size=12),
)
def test_spanning_boundaries_come_every_k_steps_across_episodes(k0, alpha_gap, horizon, plan,
                                                                 reports):
    """With boundary_at_episode_end=False a boundary comes exactly every K steps counted over
    the whole run, through episode ends and (unseeded) resets; each trajectory's K comes from
    the last entropy reported before its first step."""
    alpha = k0 + alpha_gap
    env = ConfidenceControlledExploration(
        TimeLimit(ScheduledEpisodeEnv([p[0] for p in plan]), max_episode_steps=horizon),
        k0=k0, alpha=alpha, boundary_at_episode_end=False)
    reports_at, length_at = lengths_after_reports(reports, k0, alpha)
    flagged, lengths_in_force, total, episode_lengths = [], [], 0, []
    env.reset(seed=0)
    for episode, (terminate_at, reset_at) in enumerate(plan):
        if episode:
            env.reset()
        natural_end = min(terminate_at, horizon)
        steps = min(natural_end, reset_at)
        for t in range(1, steps + 1):
            for entropy in reports_at.get(total, []):
                env.report_entropy(entropy)
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            total += 1
            assert (terminated or truncated) == (t == natural_end)
            assert type(info[TRAJECTORY_BOUNDARY]) is bool
            lengths_in_force.append(info["trajectory_length"])
            if info[TRAJECTORY_BOUNDARY]:
                flagged.append(total)
        episode_lengths.append(steps)
    expected = spanning_boundaries(total, length_at)
    assert flagged == expected
    starts = [0, *expected]
    for step, length in enumerate(lengths_in_force, start=1):  # the K of the step's trajectory
        start = max(s for s in starts if s < step)
        assert length == length_at(start)
    assert env.samples_used == total and env.episodes_started == len(plan)
    assert env.trajectories_completed == len(expected)


@pytest.mark.parametrize("k", [1, 3, 7])
def test_fixed_spanning_rollouts_are_n_steps_rollouts(k):
    """FixedTrajectoryLength(k, boundary_at_episode_end=False) flags every k-th step of the
    run, as a CleanRL or SB3 rollout of n_steps = k does; Algorithm 1 also flags episode ends."""
    lengths = [4, 9, 2, 5]
    spanning = FixedTrajectoryLength(gym.make("ScheduledEpisode-v0").unwrapped, k=k,
                                     boundary_at_episode_end=False)
    spanning.unwrapped.episode_lengths = lengths
    algorithm_1 = FixedTrajectoryLength(ScheduledEpisodeEnv(lengths), k=k)
    flags = {spanning: [], algorithm_1: []}
    for env, seen in flags.items():
        env.reset(seed=0)
        for _ in range(sum(lengths)):
            _, _, terminated, _, info = env.step(env.action_space.sample())
            seen.append(info[TRAJECTORY_BOUNDARY])
            if terminated:
                env.reset()
    run = np.arange(1, sum(lengths) + 1)
    assert [int(t) for t in run[flags[spanning]]] == list(range(k, sum(lengths) + 1, k))
    episode_ends = set(np.cumsum(lengths).tolist())
    assert {int(t) for t in run[flags[algorithm_1]]} >= episode_ends


def test_spanning_reset_with_a_seed_starts_a_new_trajectory():
    env = FixedTrajectoryLength(gym.make("ScheduledEpisode-v0"), k=4,
                                boundary_at_episode_end=False)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.reset()  # unseeded (autoreset): the trajectory goes on
    assert [env.step(env.action_space.sample())[4][TRAJECTORY_BOUNDARY]
            for _ in range(3)] == [False, False, True]
    env.step(env.action_space.sample())
    env.reset(seed=1)  # seeded: the run restarts, and the count with it
    assert [env.step(env.action_space.sample())[4][TRAJECTORY_BOUNDARY]
            for _ in range(4)] == [False, False, False, True]


def test_spanning_k_follows_a_report_made_after_the_boundary_and_before_the_first_step():
    """SAME_STEP autoreset: a boundary that is also an episode end is followed by the reset,
    then the update; the report after it sets the K of the trajectory that starts next."""
    env = ConfidenceControlledExploration(gym.make("ScheduledEpisode-v0", max_episode_steps=3),
                                          k0=3, alpha=103, boundary_at_episode_end=False)
    env.report_entropy(1.0)
    env.reset(seed=0)
    assert [env.step(env.action_space.sample())[4][TRAJECTORY_BOUNDARY]
            for _ in range(3)] == [False, False, True]
    assert env.reset()[1]["trajectory_length"] == 3  # the K known at reset
    assert env.report_entropy(0.5) == 53 == env.next_trajectory_length
    info = env.step(env.action_space.sample())[4]
    assert info["trajectory_length"] == 53 and info["policy_entropy"] == 0.5
    assert env.report_entropy(0.0) == 103  # after the first step: the next trajectory's K
    lengths = []
    for _ in range(52):
        *_, truncated, info = env.step(env.action_space.sample())
        lengths.append(info["trajectory_length"])
        if truncated:
            env.reset()
    assert lengths == [53] * 52 and info[TRAJECTORY_BOUNDARY]
    assert env.step(env.action_space.sample())[4]["trajectory_length"] == 103


def test_spanning_budget_is_still_counted_per_episode():
    env = FixedTrajectoryLength(TimeLimit(ScheduledEpisodeEnv([10, 20, None]), 50), k=7,
                                max_episode_steps=50, boundary_at_episode_end=False)
    for _ in range(3):
        env.reset()
        while not any(env.step(env.action_space.sample())[2:4]):
            pass
    assert (env.samples_used, env.episodes_started) == (80, 3)
    assert env.budget_saved == pytest.approx(1 - 80 / 150)
    assert env.trajectories_completed == 80 // 7


def test_spanning_without_a_limit_inside_steps_past_t_still_raise():
    env = FixedTrajectoryLength(ScheduledEpisodeEnv(), k=3, max_episode_steps=8,
                                boundary_at_episode_end=False)
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[4][TRAJECTORY_BOUNDARY] for _ in range(8)]
    assert flags == [False, False, True, False, False, True, False, False]  # T: no boundary
    with pytest.raises(RuntimeError, match=r"step 9 of an episode, past the step limit T=8"):
        env.step(env.action_space.sample())
    env.reset()  # the trajectory (steps 7, 8) goes on into the new episode
    assert env.step(env.action_space.sample())[4][TRAJECTORY_BOUNDARY] is True


def test_spanning_mode_chooses_k_per_trajectory_and_refuses_per_episode():
    env = ConfidenceControlledExploration(gym.make("CartPole-v1"), k0=3, alpha=30,
                                          boundary_at_episode_end=False)
    assert env.update_length_at == "trajectory"
    with pytest.raises(ValueError, match=r"update_length_at='episode' needs "
                                         r"boundary_at_episode_end=True"):
        ConfidenceControlledExploration(gym.make("CartPole-v1"), k0=3, alpha=30,
                                        update_length_at="episode",
                                        boundary_at_episode_end=False)
    with pytest.raises(TypeError, match=r"boundary_at_episode_end must be True"):
        FixedTrajectoryLength(gym.make("CartPole-v1"), k=3, boundary_at_episode_end="no")


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("env_id", ["Pendulum-v1", "CartPole-v1", "ScheduledEpisode-v0"])
@pytest.mark.parametrize("entropy", ["none", "pushed", "probed"])
def test_check_env_passes_when_trajectories_span_episodes(env_id, entropy):
    for env in (ConfidenceControlledExploration(gym.make(env_id).unwrapped, k0=2, alpha=20,
                                                boundary_at_episode_end=False),
                FixedTrajectoryLength(gym.make(env_id).unwrapped, k=2,
                                      boundary_at_episode_end=False)):
        if entropy == "pushed":
            env.report_entropy(1.0)
        elif entropy == "probed":
            env.set_entropy_probe(lambda obs: np.ones(len(obs)))
        check_env(env, skip_render_check=True)


def test_spec_records_the_mode_and_rebuilds_it():
    env = FixedTrajectoryLength(gym.make("ScheduledEpisode-v0"), k=4,
                                boundary_at_episode_end=False)
    assert env.spec.additional_wrappers[-1].kwargs["boundary_at_episode_end"] is False
    rebuilt = gym.make(env.spec)
    assert isinstance(rebuilt, FixedTrajectoryLength)
    assert rebuilt.boundary_at_episode_end is False
    cce = ConfidenceControlledExploration(gym.make("ScheduledEpisode-v0"), k0=2, alpha=9)
    assert cce.spec.additional_wrappers[-1].kwargs["update_length_at"] == "episode"


def test_the_boundary_timings_example_shows_spanning_trajectories():
    """examples/boundary_timings.py --spanning: boundaries every K_c steps of the run, so an
    episode's first boundary can come before its K_c-th step."""
    result = subprocess.run(
        [sys.executable, "examples/boundary_timings.py", "--episodes", "2", "--spanning"],
        capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1], timeout=300)
    assert result.returncode == 0, result.stderr
    rows = [line.split(None, 4) for line in result.stdout.splitlines()[2:4]]
    first_boundaries = [int(row[4].strip("[]").split(",")[0]) for row in rows]
    assert first_boundaries[0] == 100  # k0
    assert first_boundaries[1] < int(rows[1][2])  # mid-trajectory at the episode's start
