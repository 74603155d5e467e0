"""The vector wrappers: rollouts of K vector steps over all sub-envs (CleanRL's and SB3's
n_steps with a variable length), right in every autoreset mode with Sync and Async vector
envs, with samples and budget counted across sub-envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import TimeLimit
from hypothesis import given, settings
from hypothesis import strategies as st

import cce_envs  # noqa: F401  (registers cce/HuskyEven-v0)
from cce_wrappers import (
    POLICY_ENTROPY,
    TRAJECTORY_BOUNDARY,
    TRAJECTORY_LENGTH,
    FixedTrajectoryLength,
    VectorConfidenceControlledExploration,
    VectorFixedTrajectoryLength,
    VectorRandomTrajectoryLength,
    trajectory_boundaries,
)
from tests.scheduled_env import ScheduledEpisodeEnv
from tests.test_wrappers import lengths_after_reports, paper_length, spanning_boundaries


class SubEnvSimulation:
    """What one sub-env does at each vector step, computed from its schedule alone: which
    steps are transitions (under NEXT_STEP the step after an episode end is a reset step),
    where its episodes end, and how long they were."""

    def __init__(self, lengths: list[int | None], horizon: int, mode: AutoresetMode) -> None:
        self.lengths, self.horizon, self.mode = lengths, horizon, mode
        self.episode, self.steps, self.resetting = 0, 0, False
        self.samples, self.finished = 0, []

    def vector_step(self) -> bool:
        """One vector step; True if an episode ended at it."""
        if self.resetting:
            self.resetting = False
            return False
        self.samples += 1
        self.steps += 1
        length = self.lengths[self.episode % len(self.lengths)]
        if self.steps == min(length or self.horizon, self.horizon):
            self.finished.append(self.steps)
            self.episode, self.steps = self.episode + 1, 0
            self.resetting = self.mode == AutoresetMode.NEXT_STEP
            return True
        return False


def make_sub_env(lengths: list[int | None], horizon: int):
    def thunk() -> gym.Env:
        return TimeLimit(ScheduledEpisodeEnv(lengths), max_episode_steps=horizon)
    return thunk


def run_and_check(envs, schedules, horizon, mode, steps, reports, k_of_rollout_start):
    """Step ``envs`` and check boundaries, K in force, samples and episodes against the
    simulation; ``reports[vector_step]`` are pushed before that step."""
    simulations = [SubEnvSimulation(lengths, horizon, mode) for lengths in schedules]
    envs.reset(seed=0)
    flagged, lengths_in_force = [], []
    for t in range(steps):
        for entropy in reports.get(t, []):
            envs.report_entropy(entropy)
        *_, terminated, truncated, infos = envs.step(envs.action_space.sample())
        ended = [simulation.vector_step() for simulation in simulations]
        np.testing.assert_array_equal(terminated | truncated, ended)
        assert type(infos[TRAJECTORY_BOUNDARY]) is bool
        assert type(infos[TRAJECTORY_LENGTH]) is int
        assert f"_{TRAJECTORY_BOUNDARY}" not in infos
        lengths_in_force.append(infos[TRAJECTORY_LENGTH])
        if infos[TRAJECTORY_BOUNDARY]:
            flagged.append(t + 1)
        assert trajectory_boundaries(envs, infos).tolist() == [infos[TRAJECTORY_BOUNDARY]] * len(
            schedules)
        if mode == AutoresetMode.DISABLED and any(ended):
            envs.reset(options={"reset_mask": np.array(ended)})
    expected = spanning_boundaries(steps, k_of_rollout_start)
    assert flagged == expected
    starts = [0, *expected]
    for t, length in enumerate(lengths_in_force, start=1):
        assert length == k_of_rollout_start(max(s for s in starts if s < t))
    assert envs.trajectories_completed == len(expected)
    assert envs.samples_used == sum(s.samples for s in simulations)
    finished = [length for s in simulations for length in s.finished]
    assert envs.episodes_finished == len(finished)
    restarts = len(finished) if mode != AutoresetMode.NEXT_STEP else sum(
        len(s.finished) - s.resetting for s in simulations)
    assert envs.episodes_started == len(schedules) + restarts
    if finished:
        assert envs.budget_saved == pytest.approx(
            1 - sum(finished) / (len(finished) * horizon), abs=1e-12)


schedules_strategy = st.lists(st.lists(st.one_of(st.none(), st.integers(1, 12)), min_size=1,
                                       max_size=4), min_size=1, max_size=4)


@settings(max_examples=60, deadline=None)
@given(k=st.integers(1, 15), horizon=st.integers(1, 12), schedules=schedules_strategy,
       mode=st.sampled_from(list(AutoresetMode)), steps=st.integers(1, 60))
def test_fixed_rollouts_of_k_vector_steps_in_every_autoreset_mode(k, horizon, schedules, mode,
                                                                  steps):
    envs = VectorFixedTrajectoryLength(SyncVectorEnv(
        [make_sub_env(lengths, horizon) for lengths in schedules], autoreset_mode=mode), k=k,
        max_episode_steps=horizon)
    run_and_check(envs, schedules, horizon, mode, steps, {}, lambda start: k)


@settings(max_examples=60, deadline=None)
@given(k0=st.integers(1, 8), alpha_gap=st.integers(0, 30), horizon=st.integers(1, 12),
       schedules=schedules_strategy, mode=st.sampled_from(list(AutoresetMode)),
       steps=st.integers(1, 80),
       reports=st.lists(st.tuples(st.integers(0, 80), st.floats(0.05, 3.0)), max_size=10))
def test_cce_chooses_each_rollouts_k_from_the_last_report_before_its_first_step(
        k0, alpha_gap, horizon, schedules, mode, steps, reports):
    alpha = k0 + alpha_gap
    envs = VectorConfidenceControlledExploration(SyncVectorEnv(
        [make_sub_env(lengths, horizon) for lengths in schedules], autoreset_mode=mode),
        k0=k0, alpha=alpha, max_episode_steps=horizon)
    reports_at, k_of_rollout_start = lengths_after_reports(reports, k0, alpha)
    run_and_check(envs, schedules, horizon, mode, steps, reports_at, k_of_rollout_start)


SCHEDULES = [[3, None, 2], [5, 1], [None]]


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_async_vector_env_gives_the_same_rollouts_and_counts(mode):
    """A few examples only: worker processes are slow to start on a loaded 2-core machine."""
    envs = VectorConfidenceControlledExploration(AsyncVectorEnv(
        [make_sub_env(lengths, 4) for lengths in SCHEDULES], autoreset_mode=mode),
        k0=2, alpha=12, max_episode_steps=4)
    try:
        reports = {0: [2.0], 5: [1.0], 9: [0.5]}
        lengths = {0: 2, 2: 2, 4: 2, 6: 7, 13: 10}

        def k_of_rollout_start(start: int) -> int:
            return lengths[max(s for s in lengths if s <= start)]

        run_and_check(envs, SCHEDULES, 4, mode, 30, reports, k_of_rollout_start)
    finally:
        envs.close()


class Learner:
    """Its entropy falls with every update; its probe reads it, in the learner's process."""

    def __init__(self) -> None:
        self.updates = 0
        self.probed_batches: list[int] = []

    @property
    def entropy(self) -> float:
        return 2.0 * 0.8 ** self.updates

    def probe(self, observations: np.ndarray) -> np.ndarray:
        self.probed_batches.append(len(observations))
        return np.full(len(observations), self.entropy)


@pytest.mark.parametrize("vector_class", [SyncVectorEnv, AsyncVectorEnv])
def test_a_probe_measures_in_the_learners_process_over_all_sub_envs(vector_class):
    learner = Learner()
    envs = VectorConfidenceControlledExploration(
        vector_class([make_sub_env(lengths, 6) for lengths in SCHEDULES]), k0=2, alpha=40)
    try:
        envs.set_entropy_probe(learner.probe)
        _, infos = envs.reset(seed=0)
        assert (infos[TRAJECTORY_LENGTH], infos[POLICY_ENTROPY]) == (2, 2.0)
        rollout_lengths = []
        for _ in range(6):
            while True:
                infos = envs.step(envs.action_space.sample())[4]
                if infos[TRAJECTORY_BOUNDARY]:
                    break
            rollout_lengths.append(infos[TRAJECTORY_LENGTH])
            learner.updates += 1  # the update, after the boundary, before the next step
        expected = [2] + [paper_length(2.0 * 0.8 ** u, 2.0, 2, 40) for u in range(1, 6)]
        assert rollout_lengths == expected
        # Measured at each rollout's start and again at its first step, over a reservoir of
        # every sub-env's observations (3 at reset, 3 per step; at most 256).
        seen = [min(3 + 3 * sum(expected[:r]), 256) for r in range(7)]
        assert learner.probed_batches == [n for n in seen[:6] for _ in "at start, 1st step"[:2]
                                          ] + seen[6:]
    finally:
        envs.close()


def test_samples_episodes_and_budget_are_counted_across_sub_envs():
    # T = 4, 8 vector steps (r: a reset step under NEXT_STEP, no sample). Sub-env 0: 3 steps
    # (success), r, 4 steps (truncated). Sub-env 1: 2 (failure), r, 2, r, 2.
    class Outcome(ScheduledEpisodeEnv):
        def step(self, action):
            observation, reward, terminated, truncated, info = super().step(action)
            if terminated:
                info["success"] = self._steps == 3  # gymnasium-robotics' Maze key
            return observation, reward, terminated, truncated, info

    envs = VectorFixedTrajectoryLength(SyncVectorEnv(
        [lambda: TimeLimit(Outcome([3, None]), 4), lambda: TimeLimit(Outcome([2]), 4)]), k=100,
        max_episode_steps=4)
    envs.reset(seed=0)
    for _ in range(8):
        envs.step(envs.action_space.sample())
    assert envs.samples_used == 7 + 6
    assert envs.episodes_finished == 2 + 3
    assert envs.episodes_started == 2 + 1 + 2
    assert envs.episodes_succeeded == 1
    budget = 5 * 4
    assert envs.budget_saved == pytest.approx(1 - (3 + 4 + 2 + 2 + 2) / budget)
    assert envs.budget_saved_by_success == pytest.approx((4 - 3) / budget)
    assert envs.budget_saved_by_failure == pytest.approx((0 + 2 + 2 + 2) / budget)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_success_is_read_where_the_autoreset_mode_puts_the_last_info(mode):
    class Succeeds(ScheduledEpisodeEnv):
        def step(self, action):
            observation, reward, terminated, truncated, _ = super().step(action)
            return observation, reward, terminated, truncated, {"reached": bool(terminated)}

    envs = VectorFixedTrajectoryLength(SyncVectorEnv(
        [lambda: TimeLimit(Succeeds([2]), 5)] * 2, autoreset_mode=mode), k=3,
        success_key="reached")
    envs.reset(seed=0)
    for _ in range(4):
        envs.step(envs.action_space.sample())
    # Episodes of 2 steps: SAME_STEP ends two per sub-env in 4 steps (the reset happens in
    # the step); NEXT_STEP spends the third step resetting.
    finished = 2 * (2 if mode == AutoresetMode.SAME_STEP else 1)
    assert (envs.episodes_finished, envs.episodes_succeeded) == (finished, finished)


def test_random_vector_lengths_are_seeded_by_reset():
    def lengths(seed: int) -> list[int]:
        envs = VectorRandomTrajectoryLength(
            SyncVectorEnv([make_sub_env([None], 64)] * 2), max_length=64)
        envs.reset(seed=seed)
        drawn = [envs.step(envs.action_space.sample())[4][TRAJECTORY_LENGTH]
                 for _ in range(300)]
        return drawn

    first = lengths(3)
    assert first == lengths(3) != lengths(4)
    assert set(first) <= {2, 4, 8, 16, 32, 64}


def test_bad_input_is_refused_with_what_is_allowed():
    wrapped_sub_envs = SyncVectorEnv([lambda: FixedTrajectoryLength(gym.make("Pendulum-v1"),
                                                                    k=3)] * 2)
    envs = VectorFixedTrajectoryLength(wrapped_sub_envs, k=3)
    with pytest.raises(RuntimeError, match=r"carry a boundary wrapper of their own.*not both"):
        envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"k must be an integer number of steps >= 1, got 0"):
        VectorFixedTrajectoryLength(gym.make_vec("Pendulum-v1", 2), k=0)
    with pytest.raises(ValueError, match=r"max_episode_steps=50 disagrees with the sub-envs' "
                                         r"spec.max_episode_steps=\[200\]"):
        VectorFixedTrajectoryLength(gym.make_vec("Pendulum-v1", 2), k=3, max_episode_steps=50)
    cce = VectorConfidenceControlledExploration(gym.make_vec("Pendulum-v1", 2), k0=3, alpha=9)
    with pytest.raises(ValueError, match=r"entropy must be a finite real number, got nan"):
        cce.report_entropy(float("nan"))
    cce.set_entropy_probe(lambda observations: np.array(["high"] * len(observations)))
    with pytest.raises(TypeError, match=r"the entropy probe <lambda> must return numbers"):
        cce.reset(seed=0)
    with pytest.raises(ValueError, match=r"k0 and alpha bound the 'uniform' distribution"):
        VectorRandomTrajectoryLength(gym.make_vec("Pendulum-v1", 2), k0=3)


def test_k0_and_alpha_default_to_the_projects_rule_from_the_sub_envs_t():
    envs = VectorConfidenceControlledExploration(gym.make_vec("Pendulum-v1", 2))
    assert (envs.schedule.k0, envs.schedule.alpha) == (20, 400)
    assert envs.initial_entropy is None
    envs.initial_entropy = 1.5  # restoring a saved run's H_0
    assert envs.report_entropy(0.75) == paper_length(0.75, 1.5, 20, 400)


def test_a_husky_async_vector_env_trains_through_the_wrapper():
    """Two Husky sub-envs in worker processes, 400 vector steps (about 2 s): the rollouts of
    K_c steps follow the pushed entropy, and every sample is counted (NEXT_STEP: a sub-env's
    reset step after an episode end is no sample)."""
    envs = VectorConfidenceControlledExploration(
        gym.make_vec("cce/HuskyEven-v0", num_envs=2, vectorization_mode="async"), k0=40,
        alpha=800)
    try:
        envs.reset(seed=0)
        entropy, rollouts = 2.0, []
        envs.report_entropy(entropy)
        for _ in range(400):
            infos = envs.step(envs.action_space.sample())[4]
            if infos[TRAJECTORY_BOUNDARY]:
                rollouts.append(infos[TRAJECTORY_LENGTH])
                entropy *= 0.9
                envs.report_entropy(entropy)
        assert rollouts == [40, paper_length(1.8, 2.0, 40, 800),
                            paper_length(1.62, 2.0, 40, 800)]
        assert envs.samples_used == 2 * 400 - (envs.episodes_started - 2)
        assert envs.max_episode_steps == 400
    finally:
        envs.close()
