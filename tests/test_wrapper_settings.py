"""The wrappers' settings: the warning when CCE cannot vary K, k0 and alpha from T, an exact
schedule at any finite alpha, a spec that serialises, the success key, and probe output
that is not numbers."""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.wrappers import TimeLimit
from hypothesis import given, settings
from hypothesis import strategies as st

from cce_wrappers import (
    TRAJECTORY_LENGTH,
    ConfidenceControlledExploration,
    ConstantTrajectoryLengthWarning,
    EntropyToLength,
    FixedTrajectoryLength,
    VectorConfidenceControlledExploration,
    episode_success,
    linear_mapping,
)
from tests.scheduled_env import ScheduledEpisodeEnv


def halving_mapping(ratio: float, k0: int, alpha: float) -> float:
    """A module-level mapping: env.spec records it by import path."""
    return alpha - (alpha - k0) * ratio ** 0.5


def constant_warnings(make) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        make()
    return [str(w.message) for w in caught if w.category is ConstantTrajectoryLengthWarning]


# -- the warning when K cannot vary ---------------------------------------------------------
@pytest.mark.parametrize(("k0", "warned"), [(199, False), (200, True), (500, True)])
def test_k0_at_or_above_t_warns_once_at_construction(k0, warned):
    messages = constant_warnings(lambda: ConfidenceControlledExploration(
        gym.make("Pendulum-v1"), k0=k0, alpha=1000).report_entropy(2.0))  # T = 200
    assert len(messages) == warned
    if warned:
        assert messages[0].startswith(f"CCE cannot vary K here: k0={k0} >= T=200, so every "
                                      "trajectory is a whole episode")
        assert "schedule_for_horizon(200) = (20, 400)" in messages[0]


def test_a_first_report_that_already_reaches_t_warns_once():
    def run() -> None:
        env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=20, alpha=400,
                                              initial_entropy=2.0)
        env.report_entropy(0.5)  # ratio 1/4: K_c = 305 >= T = 200
        env.report_entropy(0.1)
    messages = constant_warnings(run)
    assert messages == [messages[0]] and "the first entropy report gives K_c=305 >= T=200" in (
        messages[0])


def test_a_first_probe_measurement_that_reaches_t_warns_too():
    env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=20, alpha=400,
                                          initial_entropy=2.0)
    env.set_entropy_probe(lambda observations: np.full(len(observations), 0.2))
    with pytest.warns(ConstantTrajectoryLengthWarning, match=r"first entropy report gives "
                                                             r"K_c=362 >= T=200"):
        env.reset(seed=0)


@pytest.mark.parametrize("make", [
    lambda: ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=20, alpha=400)
    .report_entropy(1.0),  # the first report is H_0: K = k0 < T
    lambda: ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=500, alpha=1000,
                                            boundary_at_episode_end=False),  # rollouts span
    lambda: VectorConfidenceControlledExploration(gym.make_vec("Pendulum-v1", 2), k0=500,
                                                  alpha=1000),
    lambda: ConfidenceControlledExploration(ScheduledEpisodeEnv(), k0=500, alpha=1000),  # no T
    lambda: FixedTrajectoryLength(gym.make("Pendulum-v1"), k=500),  # constant on purpose
])
def test_no_warning_where_k_can_vary_or_a_constant_is_meant(make):
    assert constant_warnings(make) == []


# -- k0 and alpha from T -------------------------------------------------------------------
def test_k0_and_alpha_default_to_schedule_for_horizon_and_follow_a_rebuilt_t():
    env = ConfidenceControlledExploration(gym.make("Pendulum-v1"))
    assert (env.schedule.k0, env.schedule.alpha) == (20, 400)
    assert ConfidenceControlledExploration(gym.make("Pendulum-v1"), alpha=1000).schedule.alpha \
        == 1000
    assert env.spec.additional_wrappers[-1].kwargs["k0"] is None
    rebuilt = gym.make(env.spec, max_episode_steps=100)
    assert (rebuilt.schedule.k0, rebuilt.schedule.alpha) == (10, 200)
    with pytest.raises(ValueError, match=r"k0=None or alpha=None takes schedule_for_horizon\(T\), "
                                         r"but the env has no spec.max_episode_steps"):
        ConfidenceControlledExploration(ScheduledEpisodeEnv())


# -- an exact schedule at any finite alpha --------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(k0=st.integers(1, 10**6), alpha=st.floats(1e15, 1.7e308),
       ratio=st.floats(0.0, 1.0), initial=st.floats(1e-3, 1e3))
def test_k_is_exact_at_both_ends_and_monotone_for_huge_alpha(k0, alpha, ratio, initial):
    """alpha - r (alpha - k0) cancels above about 2**53 (alpha=1e300 gave a first K of 1):
    the first report gives k0, the floor gives round(alpha), and K stays in between."""
    schedule = EntropyToLength(k0, alpha, initial_entropy=initial)
    assert schedule.length(initial) == k0
    assert schedule.length(0.0) == round(alpha)
    between = schedule.length(ratio * initial)
    assert k0 <= between <= round(alpha)
    assert schedule.length(min(1.0, ratio + 0.25) * initial) <= between
    assert linear_mapping(1.0, k0, alpha) == k0 and linear_mapping(0.0, k0, alpha) == alpha


def test_alpha_1e300_starts_at_k0():
    env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=50, alpha=1e300)
    assert env.report_entropy(2.0) == 50
    assert env.report_entropy(0.0) == round(1e300)


def test_the_mapping_of_committed_runs_is_unchanged_where_alpha_is_exact():
    # Eq. 5 as written (alpha - r (alpha - k0)) is kept bit for bit wherever alpha - k0 is
    # exact: a .5 tie rounds exactly as before (16.5 -> 16).
    assert EntropyToLength(3, 30, initial_entropy=2.0).length(1.0) == 16
    rng = np.random.default_rng(0)
    for k0, alpha, r in zip(rng.integers(1, 500, 1000), rng.integers(500, 5000, 1000),
                            rng.random(1000), strict=True):
        assert linear_mapping(float(r), int(k0), float(alpha)) == float(
            alpha - float(r) * (alpha - k0))


def test_the_ratio_survives_entropies_near_the_float_limit():
    schedule = EntropyToLength(10, 100, entropy_floor=-1e308, initial_entropy=1e308)
    assert schedule.length(1e308) == 10 and schedule.length(0.0) == 55


# -- a spec that serialises ------------------------------------------------------------------
@pytest.mark.parametrize("mapping", [None, linear_mapping, halving_mapping,
                                     "tests.test_wrapper_settings:halving_mapping"])
def test_spec_to_json_works_and_rebuilds_the_stack(mapping):
    env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=5, alpha=50,
                                          mapping=mapping, success_key="goal")
    recorded = env.spec.additional_wrappers[-1].kwargs["mapping"]
    assert recorded == (None if mapping in (None, linear_mapping)
                        else "tests.test_wrapper_settings:halving_mapping")
    rebuilt = gym.make(EnvSpec.from_json(env.spec.to_json()))
    assert isinstance(rebuilt, ConfidenceControlledExploration)
    assert rebuilt.schedule.mapping is (linear_mapping if mapping in (None, linear_mapping)
                                        else halving_mapping)
    assert rebuilt.success_key == ("goal",)
    json.loads(env.spec.to_json())


def test_a_lambda_mapping_works_but_cannot_be_serialised():
    env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=5, alpha=50,
                                          mapping=lambda r, k0, a: a - r * (a - k0))
    assert env.report_entropy(1.0) == 5
    with pytest.raises(TypeError, match=r"not JSON serializable"):
        env.spec.to_json()
    with pytest.raises(ValueError, match=r"mapping 'nowhere:f' does not name an importable "
                                         r"function 'module:function'"):
        ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=5, alpha=50,
                                        mapping="nowhere:f")
    with pytest.raises(TypeError, match=r"mapping must be callable \(ratio, k0, alpha\) -> "
                                        r"length, an import path"):
        ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=5, alpha=50, mapping=3)


def test_fixed_and_spanning_specs_serialise():
    for env in (FixedTrajectoryLength(gym.make("CartPole-v1"), k=4, boundary_at_episode_end=False),
                ConfidenceControlledExploration(gym.make("CartPole-v1"), k0=4, alpha=40)):
        assert isinstance(gym.make(EnvSpec.from_json(env.spec.to_json())), type(env))


# -- the success key -------------------------------------------------------------------------
class ReportsSuccessAs(gym.Env):
    """Episodes of 4 steps; the last step's info carries ``{key: True}``."""

    observation_space = gym.spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def __init__(self, key: str) -> None:
        self.key, self._steps = key, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._steps = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self._steps += 1
        done = self._steps == 4
        return np.zeros(1, np.float32), 0.0, done, False, {self.key: True} if done else {}


@pytest.mark.parametrize(("reported", "success_key", "counted"), [
    ("is_success", None, True), ("success", None, True),  # gymnasium-robotics' Maze key
    ("reached", None, False), ("reached", "reached", True), ("success", "is_success", False),
    ("reached", ("is_success", "reached"), True),
])
def test_success_key_decides_what_counts_as_a_success(reported, success_key, counted):
    env = FixedTrajectoryLength(TimeLimit(ReportsSuccessAs(reported), 10), k=3,
                                max_episode_steps=10, success_key=success_key)
    env.reset(seed=0)
    for _ in range(4):
        env.step(env.action_space.sample())
    assert env.episodes_succeeded == int(counted)
    assert env.budget_saved_by_success == pytest.approx(0.6 if counted else 0.0)
    assert env.budget_saved_by_failure == pytest.approx(0.0 if counted else 0.6)


def test_episode_success_reads_is_success_first_then_success():
    assert episode_success({"is_success": False, "success": True}) is False
    assert episode_success({"success": 1}) is True
    assert episode_success({"done": True}) is None
    assert episode_success({"done": True}, success_key=["x", "done"]) is True
    with pytest.raises(TypeError, match=r"success_key must be an info key"):
        episode_success({}, success_key=[""])
    with pytest.raises(TypeError, match=r"success_key must be an info key"):
        FixedTrajectoryLength(gym.make("CartPole-v1"), k=3, success_key=3)


# -- probe output that is not numbers ------------------------------------------------------
@pytest.mark.parametrize("returned", [["low"] * 4, np.array(["1.0"] * 4), [None] * 4,
                                      np.ones(4, dtype=bool), {"entropy": 1.0}])
def test_a_probe_returning_anything_but_numbers_is_named(returned):
    def my_probe(observations: np.ndarray):
        return returned

    env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=2, alpha=9)
    env.set_entropy_probe(my_probe, states=np.zeros((4, 3)))
    with pytest.raises(TypeError, match=r"the entropy probe my_probe must return numbers"):
        env.reset(seed=0)


def test_initial_entropy_can_be_restored_once():
    env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=20, alpha=400)
    assert env.initial_entropy is None
    env.initial_entropy = 2.0  # a saved run's H_0, before its last entropy is reported
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a restored run's K may be at T: no warning
        assert env.report_entropy(1.0) == 210
    env.initial_entropy = 2.0  # the same value: nothing changes
    with pytest.raises(ValueError, match=r"H_0 is already 2.0 and anchors every length"):
        env.initial_entropy = 1.0
    assert env.reset(seed=0)[1][TRAJECTORY_LENGTH] == 210
