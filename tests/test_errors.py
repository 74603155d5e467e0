"""Bad input raises a ValueError/TypeError that names the parameter, the value and what is
allowed."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from cce_wrappers import (
    ConfidenceControlledExploration,
    EntropyToLength,
    FixedTrajectoryLength,
    GridProbeStates,
    ReservoirProbeStates,
    categorical_entropy,
    diagonal_gaussian_entropy,
    gaussian_entropy,
    tanh_gaussian_entropy,
)
from tests.scheduled_env import ScheduledEpisodeEnv


def cce(**kwargs) -> ConfidenceControlledExploration:
    arguments = {"k0": 10, "alpha": 100} | kwargs
    return ConfidenceControlledExploration(gym.make("ScheduledEpisode-v0"), **arguments)


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"k0": 0}, ValueError, r"k0 must be an integer number of steps >= 1, got 0"),
        ({"k0": -5}, ValueError, r"k0 .* got -5"),
        ({"k0": 2.5}, TypeError, r"k0 must be an integer .* got 2.5 \(float\)"),
        ({"k0": 10.0}, TypeError, r"k0 .* got 10.0 \(float\)"),
        ({"k0": True}, TypeError, r"k0 .* got True"),
        ({"alpha": 5}, ValueError, r"alpha must be >= k0 .* alpha=5 < k0=10"),
        ({"alpha": math.nan}, ValueError, r"alpha must be a finite real number, got nan"),
        ({"k_min": 1.5}, TypeError, r"k_min must be an integer .* got 1.5"),
        ({"k_max": "300"}, TypeError, r"k_max must be an integer .* got '300'"),
        ({"k_min": 20, "k_max": 15}, ValueError, r"k_min must be <= k_max, got k_min=20 > "
                                                 r"k_max=15"),
        ({"k_min": 20}, ValueError, r"k0=10 lies outside \[k_min, k_max\] = \[20, None\]"),
        ({"initial_entropy": 0.0}, ValueError, r"initial_entropy \(H_0\) must be above "
                                               r"entropy_floor=0.0, got 0.0"),
        ({"initial_entropy": -1.0, "entropy_floor": -0.5}, ValueError, r"got -1.0"),
        ({"initial_entropy": math.inf}, ValueError, r"initial_entropy must be a finite"),
        ({"entropy_floor": math.nan}, ValueError, r"entropy_floor must be a finite"),
        ({"update_length_at": "step"}, ValueError, r"update_length_at must be 'episode' or "
                                                   r"'trajectory', got 'step'"),
        ({"mapping": 3}, TypeError, r"mapping must be callable"),
        ({"mapping": lambda r, k0, a: k0 + r}, ValueError,
         r"monotonically non-increasing .* mapping\(0.00\)=10 < mapping\(0.01\)=10.01"),
        ({"mapping": lambda r, k0, a: math.nan}, ValueError, r"non-finite length"),
        ({"max_episode_steps": 0}, ValueError, r"max_episode_steps must be an integer"),
        ({"max_episode_steps": 49}, ValueError, r"max_episode_steps=49 disagrees with the "
                                                r"env's own limit spec.max_episode_steps=50"),
    ],
)
def test_bad_constructor_arguments(kwargs, error, message):
    with pytest.raises(error, match=message):
        cce(**kwargs)


@pytest.mark.parametrize("k", [0, 2.0, "3", None])
def test_bad_fixed_length(k):
    with pytest.raises((TypeError, ValueError), match=r"k must be an integer number of steps"):
        FixedTrajectoryLength(gym.make("ScheduledEpisode-v0"), k=k)


@pytest.mark.parametrize("entropy", [math.nan, math.inf, -math.inf, np.float32("nan")])
@pytest.mark.parametrize("wrapper", ["cce", "fixed"])
def test_non_finite_entropy_is_an_error(entropy, wrapper):
    env = cce() if wrapper == "cce" else FixedTrajectoryLength(
        gym.make("ScheduledEpisode-v0"), k=5)
    with pytest.raises(ValueError, match=r"entropy must be a finite real number, got "):
        env.report_entropy(entropy)


@pytest.mark.parametrize("entropy", ["high", [1.0, 2.0], True])
def test_non_scalar_entropy_is_an_error(entropy):
    with pytest.raises((TypeError, ValueError), match=r"entropy must be a"):
        cce().report_entropy(entropy)


def test_first_entropy_at_or_below_the_floor_is_an_error():
    env = cce()
    with pytest.raises(ValueError, match=r"the first reported entropy \(H_0\) must be above "
                                         r"entropy_floor=0.0, got -0.3"):
        env.report_entropy(-0.3)
    assert cce(entropy_floor=-1.0).report_entropy(-0.3) == 10


def test_custom_mapping_returning_nan_later_is_an_error():
    # The mapping only ever sees ratios in [0, 1] (clipped): the NaN sits between two points
    # of the construction check's grid, so that only the call at 0.555 meets it.
    schedule = EntropyToLength(10, 100, mapping=lambda r, k0, a: a - r * (a - k0)
                               if not 0.551 < r < 0.559 else math.nan, initial_entropy=1.0)
    with pytest.raises(ValueError, match=r"mapping returned a non-finite length nan"):
        schedule.length(0.555)


@pytest.mark.parametrize(
    ("probe", "message"),
    [
        (lambda obs: np.ones((len(obs), 2)), r"one entropy per state, shape \(4,\), but "
                                             r"returned shape \(4, 2\)"),
        (lambda obs: 1.0, r"returned shape \(\)"),
        (lambda obs: np.array([1.0, np.nan, 1.0, 1.0]), r"non-finite entropies"),
    ],
)
def test_bad_probe_output(probe, message):
    env = cce()
    env.set_entropy_probe(probe, states=np.zeros((4, 2)))
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0)


def test_bad_probe_arguments():
    env = cce()
    with pytest.raises(TypeError, match=r"probe must be callable"):
        env.set_entropy_probe(42)
    with pytest.raises(ValueError, match=r"states must be 'reservoir', 'grid'"):
        env.set_entropy_probe(lambda obs: obs[:, 0], states="everywhere")
    with pytest.raises(ValueError, match=r"at least one state"):
        env.set_entropy_probe(lambda obs: obs[:, 0], states=np.zeros((0, 2)))
    with pytest.raises(RuntimeError, match=r"no entropy probe is set"):
        env.measure_entropy()


def test_pushing_while_a_probe_measures_is_an_error():
    env = cce()
    env.set_entropy_probe(lambda obs: np.ones(len(obs)))
    with pytest.raises(RuntimeError, match=r"set_entropy_probe\(None\)"):
        env.report_entropy(1.0)
    env.set_entropy_probe(None)
    assert env.report_entropy(1.0) == 10


def test_grid_probe_needs_a_bounded_box():
    with pytest.raises(ValueError, match=r"bounded Box .* dimensions \[1, 3\] are "
                                         r"unbounded"):
        ConfidenceControlledExploration(gym.make("CartPole-v1"), k0=2, alpha=9) \
            .set_entropy_probe(lambda obs: np.ones(len(obs)), states="grid")
    with pytest.raises(TypeError, match=r"needs a Box observation space"):
        GridProbeStates(gym.spaces.Discrete(3))
    with pytest.raises(ValueError, match=r"more than max_states"):
        GridProbeStates(gym.spaces.Box(0.0, 1.0, shape=(12,)), points_per_dimension=5)
    with pytest.raises(ValueError, match=r"points_per_dimension must be an integer >= 1"):
        GridProbeStates(gym.spaces.Box(0.0, 1.0, shape=(2,)), points_per_dimension=0)


def test_reservoir_arguments_and_empty_reservoir():
    with pytest.raises(ValueError, match=r"capacity must be an integer >= 1, got 0"):
        ReservoirProbeStates(capacity=0)
    with pytest.raises(ValueError, match=r"the reservoir is empty"):
        ReservoirProbeStates().states()


def test_budget_saved_without_a_step_limit_is_an_error():
    env = FixedTrajectoryLength(ScheduledEpisodeEnv(), k=3)
    with pytest.raises(ValueError, match=r"budget_saved needs the episode step limit T, .* "
                                         r"pass max_episode_steps="):
        _ = env.budget_saved
    assert FixedTrajectoryLength(ScheduledEpisodeEnv(), k=3, max_episode_steps=7) \
        .budget_saved == 0.0


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: diagonal_gaussian_entropy(np.array([0.0, np.nan])), r"log_std must be finite"),
        (lambda: diagonal_gaussian_entropy(1.0), r"needs a last axis"),
        (lambda: gaussian_entropy(np.ones((2, 3))), r"shape \(\.\.\., N, N\), got \(2, 3\)"),
        (lambda: gaussian_entropy(-np.eye(2)), r"positive definite"),
        (lambda: tanh_gaussian_entropy(np.zeros(2), np.zeros(3)), r"must have one shape"),
        (lambda: tanh_gaussian_entropy(np.zeros(2), np.zeros(2), num_samples=0),
         r"num_samples must be an integer >= 1"),
        (lambda: tanh_gaussian_entropy(np.zeros(2), np.zeros(2), action_scale=0.0),
         r"action_scale must be finite and > 0"),
        (lambda: categorical_entropy(np.array([0.0, np.inf])), r"logits must be finite"),
    ],
)
def test_bad_entropy_helper_input(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# -- what a reservoir probe and a mapping may be given --------------------
class _SpaceEnv(gym.Env):
    """An env with a given observation space (its observations are samples of it)."""

    metadata = {"render_modes": []}
    action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,))

    def __init__(self, observation_space: gym.spaces.Space) -> None:
        self.observation_space = observation_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


@pytest.mark.parametrize("space", [
    gym.spaces.Dict({"position": gym.spaces.Box(-1.0, 1.0, shape=(2,)),
                     "goal": gym.spaces.Box(-1.0, 1.0, shape=(2,))}),
    gym.spaces.Tuple((gym.spaces.Box(-1.0, 1.0, shape=(2,)), gym.spaces.Discrete(3))),
    gym.spaces.Text(5),
])
@pytest.mark.parametrize("states", ["reservoir", ReservoirProbeStates(seed=1)])
def test_a_reservoir_on_an_observation_space_it_cannot_stack_is_refused(space, states):
    """A Dict observation used to reach the probe as a dtype=object array."""
    env = ConfidenceControlledExploration(_SpaceEnv(space), k0=2, alpha=9)
    with pytest.raises(TypeError, match=(
            rf"a reservoir of probe states stacks observations into one numeric array, but "
            rf"the observation space is {type(space).__name__}.*Allowed: Box, Discrete, "
            rf"MultiBinary, MultiDiscrete.*FlattenObservation")):
        env.set_entropy_probe(lambda obs: np.ones(len(obs)), states=states)


@pytest.mark.parametrize("space", [gym.spaces.Discrete(4), gym.spaces.MultiBinary(3),
                                   gym.spaces.MultiDiscrete([2, 3])])
def test_a_reservoir_on_other_array_spaces_reaches_the_probe_as_numbers(space):
    env = ConfidenceControlledExploration(_SpaceEnv(space), k0=2, alpha=9)
    batches = []
    env.set_entropy_probe(lambda obs: batches.append(obs) or np.ones(len(obs)))
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert batches[0].dtype.kind in "iu" and batches[0].shape == (1, *space.shape)


@pytest.mark.parametrize(("returned", "shown"), [
    ("long", r"'long' \(str\)"), ("100", r"'100' \(str\)"), (None, r"None \(NoneType\)"),
    (np.array([50.0, 60.0]), r"array\(\[50., 60.\]\) \(ndarray\)"), (True, r"True \(bool\)"),
])
def test_a_mapping_returning_a_non_number_is_refused_at_construction(returned, shown):
    def shouting(ratio, k0, alpha):
        return returned

    with pytest.raises(TypeError, match=(
            rf"mapping .*shouting must return one real number of steps \(a python or numpy "
            rf"int or float, or a 0-d array\), but shouting\(0.0, k0=10, alpha=100.0\) "
            rf"returned {shown}")):
        cce(mapping=shouting)


def test_a_mapping_returning_a_non_number_later_is_refused_when_it_happens():
    def patchy(ratio, k0, alpha):  # a number on the construction check's grid, not between
        return "?" if 0.551 < ratio < 0.559 else alpha - ratio * (alpha - k0)

    schedule = EntropyToLength(10, 100, mapping=patchy, initial_entropy=1.0)
    assert schedule.length(0.5) == 55
    with pytest.raises(TypeError, match=r"patchy\(0.555, k0=10, alpha=100.0\) returned '\?' "
                                        r"\(str\)"):
        schedule.length(0.555)


def test_a_numeric_string_is_not_an_entropy():
    with pytest.raises(TypeError, match=r"entropy must be a finite real number, got '2.5' "
                                        r"\(str\)"):
        cce().report_entropy("2.5")
