"""Budget saved by successes vs failures, and the order of the wrappers and the time limit."""

from __future__ import annotations

import doctest
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.wrappers import RecordEpisodeStatistics, TimeLimit
from hypothesis import given, settings
from hypothesis import strategies as st

from cce_envs import evaluation
from cce_experiments.formats import build_summary
from cce_experiments.formats import episode_success as reexported_episode_success
from cce_wrappers import (
    TRAJECTORY_BOUNDARY,
    AbandonedTrajectoryWarning,
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    TrajectoryBoundaryWrapper,
    check_wrapper_order,
    outcomes,
    trajectory_boundaries,
    wrappers,
)
from cce_wrappers.outcomes import episode_success
from tests.scheduled_env import ScheduledEpisodeEnv


class OutcomeEnv(gym.Env):
    """Episode ``e`` terminates after ``plan[e][0]`` steps (``None``: never) and reports
    ``info["is_success"] = plan[e][1]`` at that step (``None``: no key at all)."""

    metadata: dict[str, Any] = {"render_modes": []}
    observation_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def __init__(self, plan: list[tuple[int | None, bool | None]]) -> None:
        self.plan, self._episode, self._steps = plan, -1, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._episode, self._steps = self._episode + 1, 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self._steps += 1
        length, success = self.plan[self._episode % len(self.plan)]
        terminated = length is not None and self._steps >= length
        info = {"is_success": success} if terminated and success is not None else {}
        return np.zeros(1, np.float32), 0.0, terminated, False, info


def wrap(kind: str, env: gym.Env, **kwargs: Any) -> TrajectoryBoundaryWrapper:
    if kind == "cce":
        return ConfidenceControlledExploration(env, k0=3, alpha=30, **kwargs)
    return FixedTrajectoryLength(env, k=3, **kwargs)


# ---------------------------------------------------------------- the split


@pytest.mark.parametrize("module", [outcomes, wrappers, evaluation])
def test_docstring_examples_run(module):
    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0


def test_episode_success_has_one_definition():
    assert reexported_episode_success is episode_success
    assert episode_success({"navigation": {"success": False}, "is_success": True}) is True


episodes = st.lists(
    st.tuples(
        st.integers(1, 30),                      # terminates at (beyond the horizon: truncated)
        st.sampled_from([True, False, None]),    # success reported at termination
        st.integers(0, 31),                      # the learner resets after this many steps
    ),
    min_size=1, max_size=8,
)


@pytest.mark.filterwarnings("ignore::cce_wrappers.AbandonedTrajectoryWarning")
@pytest.mark.filterwarnings("ignore::cce_wrappers.ConstantTrajectoryLengthWarning")  # T <= 3
@settings(max_examples=150, deadline=None)
@given(horizon=st.integers(1, 25), plan=episodes, kind=st.sampled_from(["cce", "fixed"]))
def test_budget_saved_splits_into_successes_and_the_rest(horizon, plan, kind):
    """The budget counts finished episodes only (ended, or abandoned by the next reset): the
    episode in progress saves nothing yet. At an episode's last step it is the paper's
    1 - samples_used / (episodes_started * T), what the scripts read there."""
    env = wrap(kind, TimeLimit(OutcomeEnv([(n, s) for n, s, _ in plan]), horizon),
               max_episode_steps=horizon)
    saved_success = saved_other = finished = 0
    abandoned_steps = None  # the steps of an episode the next reset abandons
    for terminate_at, success, reset_at in plan:
        env.reset()
        if abandoned_steps is not None:
            finished += 1
            saved_other += horizon - abandoned_steps
        natural_end = min(terminate_at, horizon)
        steps = min(natural_end, reset_at)
        for _ in range(steps):
            env.step(env.action_space.sample())
        abandoned_steps = None
        if steps < natural_end:  # still in progress: counted once the next reset abandons it
            abandoned_steps = steps
        elif steps == terminate_at <= horizon and success is True:
            finished += 1
            saved_success += horizon - steps
        else:  # failure, no success key, truncation at T (saves 0)
            finished += 1
            saved_other += horizon - steps
        budget = finished * horizon
        assert env.episodes_finished == finished
        assert env.budget_saved_by_success == pytest.approx(
            saved_success / budget if budget else 0.0, abs=1e-12)
        assert env.budget_saved_by_failure == pytest.approx(
            saved_other / budget if budget else 0.0, abs=1e-12)
        assert env.budget_saved_by_success + env.budget_saved_by_failure == pytest.approx(
            env.budget_saved, abs=1e-12)
        if abandoned_steps is None:  # at the episode's last step: the paper's formula
            assert env.budget_saved == pytest.approx(
                1 - env.samples_used / (env.episodes_started * horizon), abs=1e-12)
    assert env.episodes_succeeded == sum(
        1 for n, s, r in plan if s is True and n <= horizon and r >= n)


def test_an_unfinished_episode_saves_nothing_yet():
    # T = 10: a success after 4 steps, then 3 steps of an episode in progress. Counting the
    # unfinished episode's 7 steps not taken as saved gave 1 - 7 / 20 = 65 %.
    env = FixedTrajectoryLength(TimeLimit(OutcomeEnv([(4, True), (None, None)]), 10), k=3,
                                max_episode_steps=10)
    env.reset(seed=0)
    while not env.step(env.action_space.sample())[2]:
        pass
    assert env.budget_saved == pytest.approx(0.6)
    env.reset()
    for _ in range(3):
        env.step(env.action_space.sample())
        assert env.budget_saved == pytest.approx(0.6)
        assert env.budget_saved_by_success == pytest.approx(0.6)
    assert (env.episodes_started, env.episodes_finished, env.samples_used) == (2, 1, 7)


def test_a_flip_at_step_50_saves_budget_only_as_a_failure():
    # T = 400, one arrival at step 100, one flip-over at step 50.
    env = FixedTrajectoryLength(TimeLimit(OutcomeEnv([(100, True), (50, False)]), 400), k=25,
                                max_episode_steps=400)
    for _ in range(2):
        env.reset()
        while not any(env.step(env.action_space.sample())[2:4]):
            pass
    assert env.budget_saved == pytest.approx(1 - 150 / 800)
    assert env.budget_saved_by_success == pytest.approx(300 / 800)
    assert env.budget_saved_by_failure == pytest.approx(350 / 800)


def test_the_split_needs_the_step_limit_like_budget_saved():
    env = FixedTrajectoryLength(ScheduledEpisodeEnv(), k=3)
    with pytest.raises(ValueError, match=r"budget_saved needs the episode step limit T"):
        _ = env.budget_saved_by_success
    with pytest.raises(ValueError, match=r"budget_saved needs the episode step limit T"):
        _ = env.budget_saved_by_failure


def test_summary_reports_the_split_from_the_episode_lists():
    # T = 10, three episodes: success after 4 steps, failure after 2, truncated at 10.
    per_episode = {"return": [1.0, 0.0, 0.0], "length": [4, 2, 10],
                   "success": [True, False, False], "trajectory_length": [3, 3, 3],
                   "policy_entropy": [None, None, None], "samples_used": [4, 6, 16]}
    summary = build_summary(
        algo="reinforce", args={"env_id": "x", "trajectory": "fixed", "seed": 0,
                                "run_name": "r", "max_episode_steps": 10},
        per_episode=per_episode, samples_used=16, budget=30, updates=6, trajectories=6,
        wall_time_s=1.0, initial_entropy=None, entropy_floor=None)
    assert summary["budget_saved"] == pytest.approx(14 / 30)
    assert summary["budget_saved_success"] == pytest.approx(6 / 30)
    assert summary["budget_saved_failure"] == pytest.approx(8 / 30)


# ---------------------------------------------------------------- wrapper order


@pytest.mark.parametrize("kind", ["cce", "fixed"])
@pytest.mark.parametrize("between", [False, True])
def test_a_time_limit_outside_the_wrapper_is_refused_by_the_order_check(kind, between):
    inner = wrap(kind, ScheduledEpisodeEnv())
    env = TimeLimit(RecordEpisodeStatistics(inner) if between else inner, 20)
    name = type(inner).__name__
    with pytest.raises(ValueError, match=(
            rf"a TimeLimit\(max_episode_steps=20\) wraps this {name}: its truncations never "
            rf"reach {name}.*Put the limit inside: {name}\(gym.wrappers.TimeLimit\(env, 20\)")):
        check_wrapper_order(env)


@pytest.mark.parametrize("kind", ["cce", "fixed"])
def test_the_reset_after_an_outer_truncation_warns_once_and_counts_the_episode(kind):
    """Without the order check the run goes on: the reset that follows each outer
    truncation abandons the episode mid-trajectory (its last steps get no boundary); the
    wrapper warns once, naming the cause and the fix, and counts the episode as finished."""
    inner = wrap(kind, ScheduledEpisodeEnv(), max_episode_steps=50)
    env = TimeLimit(inner, 20)
    env.reset(seed=0)
    with pytest.warns(AbandonedTrajectoryWarning, match=(
            r"reset\(\) abandoned an episode 2 steps into a trajectory.*a TimeLimit .*outside "
            rf"this {type(inner).__name__}.*Put the limit inside")) as caught:
        for _ in range(3):
            while not env.step(env.action_space.sample())[3]:
                pass
            env.reset()
    assert len(caught) == 1
    assert inner.trajectories_completed == 3 * 6  # 20 steps: 6 boundaries of 3, 2 lost
    assert (inner.episodes_finished, inner.samples_used) == (3, 60)
    assert inner.budget_saved == pytest.approx(1 - 60 / 150)


def test_an_outer_time_limit_that_cannot_fire_is_allowed():
    # The registered limit inside (50) always truncates first.
    env = TimeLimit(FixedTrajectoryLength(gym.make("ScheduledEpisode-v0"), k=7), 60)
    check_wrapper_order(env)
    env.reset(seed=0)
    steps = 0
    while True:
        steps += 1
        *_, truncated, info = env.step(env.action_space.sample())
        if truncated:
            break
    assert steps == 50 and info[TRAJECTORY_BOUNDARY] is True


def test_gym_make_of_the_spec_puts_the_time_limit_inside():
    wrong = TimeLimit(FixedTrajectoryLength(ScheduledEpisodeEnv(), k=7), 30)
    with pytest.raises(ValueError, match=r"TimeLimit\(max_episode_steps=30\) wraps"):
        check_wrapper_order(wrong)
    env = gym.make(FixedTrajectoryLength(gym.make("ScheduledEpisode-v0"), k=7,).spec,
                   max_episode_steps=30)
    assert isinstance(env, FixedTrajectoryLength) and env.max_episode_steps == 30
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample()) for _ in range(30)]
    assert flags[-1][3] is True and flags[-1][4][TRAJECTORY_BOUNDARY] is True
    assert [t for t, step in enumerate(flags, 1) if step[4][TRAJECTORY_BOUNDARY]] == [
        7, 14, 21, 28, 30]


def test_vector_construction_puts_the_time_limit_inside():
    envs = gym.make_vec("ScheduledEpisode-v0", num_envs=2, vectorization_mode="sync",
                        wrappers=[lambda env: FixedTrajectoryLength(env, k=7)])
    envs.reset(seed=0)
    for _ in range(50):
        *_, truncated, infos = envs.step(envs.action_space.sample())
    assert truncated.all() and trajectory_boundaries(envs, infos).all()
    envs.close()


@pytest.mark.parametrize("kind", ["cce", "fixed"])
def test_without_a_limit_inside_the_t_th_step_is_a_boundary_and_the_next_raises(kind):
    env = wrap(kind, ScheduledEpisodeEnv(), max_episode_steps=8)
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[4][TRAJECTORY_BOUNDARY] for _ in range(8)]
    assert flags == [False, False, True, False, False, True, False, True]
    with pytest.raises(RuntimeError, match=r"step 9 of an episode, past the step limit T=8 of "
                                           r"the sample budget: nothing inside this wrapper "
                                           r"ends episodes at T"):
        env.step(env.action_space.sample())
    env.reset()  # a new episode may run to T again
    assert sum(env.step(env.action_space.sample())[4][TRAJECTORY_BOUNDARY]
               for _ in range(8)) == 3
