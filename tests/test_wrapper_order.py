"""The order of a wrapper stack: check_wrapper_order reads it from the stack itself, the
wrapper warns at a reset that abandons a trajectory, probes never run as a frozen copy in a
worker process, and trajectory_boundaries never reads all False from envs without a
boundary wrapper."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import FlattenObservation, NormalizeObservation, TimeLimit
from gymnasium.wrappers.vector import NormalizeObservation as VectorNormalizeObservation

from cce_wrappers import (
    TRAJECTORY_BOUNDARY,
    AbandonedTrajectoryWarning,
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    RandomTrajectoryLength,
    VectorConfidenceControlledExploration,
    VectorFixedTrajectoryLength,
    check_wrapper_order,
    trajectory_boundaries,
)
from tests.scheduled_env import ScheduledEpisodeEnv


def constant_probe(observations: np.ndarray) -> np.ndarray:
    return np.ones(len(observations))


def test_stacks_in_the_right_order_pass():
    check_wrapper_order(ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=5,
                                                       alpha=50))
    probed = ConfidenceControlledExploration(NormalizeObservation(gym.make("Pendulum-v1")),
                                             k0=5, alpha=50)
    probed.set_entropy_probe(constant_probe)
    check_wrapper_order(gym.wrappers.RecordEpisodeStatistics(probed))  # info only: fine
    check_wrapper_order(TimeLimit(probed, 200))  # as long as the limit inside: cannot fire
    envs = gym.make_vec("Pendulum-v1", 2, wrappers=[lambda env: FixedTrajectoryLength(env, 5)])
    check_wrapper_order(envs)
    check_wrapper_order(VectorFixedTrajectoryLength(gym.make_vec("Pendulum-v1", 2), k=5))


def test_no_boundary_wrapper_or_two_are_refused():
    with pytest.raises(ValueError, match=r"has no boundary wrapper, so no step is ever flagged"):
        check_wrapper_order(gym.make("Pendulum-v1"))
    twice = FixedTrajectoryLength(FixedTrajectoryLength(gym.make("Pendulum-v1"), k=3), k=5)
    with pytest.raises(ValueError, match=r"has 2 boundary wrappers \(FixedTrajectoryLength, "
                                         r"FixedTrajectoryLength\)"):
        check_wrapper_order(twice)
    with pytest.raises(ValueError, match=r"sub-env 1: .* has no boundary wrapper"):
        check_wrapper_order(SyncVectorEnv([
            lambda: FixedTrajectoryLength(gym.make("Pendulum-v1"), k=3),
            lambda: gym.make("Pendulum-v1")]))


def test_an_outer_time_limit_counts_against_every_limit_inside():
    # Nothing inside and no T: any outer limit can fire.
    with pytest.raises(ValueError, match=r"TimeLimit\(max_episode_steps=300\) wraps"):
        check_wrapper_order(TimeLimit(FixedTrajectoryLength(ScheduledEpisodeEnv(), k=3), 300))
    # T known, nothing inside: the wrapper ends episodes at T itself; a limit at T is fine.
    check_wrapper_order(TimeLimit(FixedTrajectoryLength(ScheduledEpisodeEnv(), k=3,
                                                        max_episode_steps=40), 40))
    with pytest.raises(ValueError, match=r"TimeLimit\(max_episode_steps=39\) wraps"):
        check_wrapper_order(TimeLimit(FixedTrajectoryLength(ScheduledEpisodeEnv(), k=3,
                                                            max_episode_steps=40), 39))


def test_normalisation_outside_a_probed_wrapper_is_refused_and_why():
    """The probe of a wrapper inside NormalizeObservation sees raw observations, while the
    policy acts on normalised ones: measured here, then refused by the order check."""
    seen = []
    env = ConfidenceControlledExploration(gym.make("MountainCarContinuous-v0"), k0=5, alpha=50)
    env.set_entropy_probe(lambda observations: seen.append(observations.copy())
                          or np.ones(len(observations)))
    outer = NormalizeObservation(env)
    outer.reset(seed=0)
    outer.action_space.seed(0)
    for _ in range(50):
        outer.step(outer.action_space.sample())
    policy_sees, _ = outer.reset()
    probe_sees = seen[-1][-1]  # the same reset's observation, as the reservoir got it
    stats = outer.obs_rms
    np.testing.assert_allclose(probe_sees, env.unwrapped.state)  # raw
    np.testing.assert_allclose(policy_sees, (probe_sees - stats.mean) / np.sqrt(
        stats.var + outer.epsilon), rtol=1e-5)  # the policy's: normalised, a scale of its own
    assert np.all(stats.var < 0.01)  # 50 steps of MountainCar: the scales differ 10-fold
    with pytest.raises(ValueError, match=(
            r"NormalizeObservation changes observations outside ConfidenceControlledExploration,"
            r" whose entropy probe then sees observations the policy never sees.*Put it inside: "
            r"ConfidenceControlledExploration\(NormalizeObservation\(env\), \.\.\.\)")):
        check_wrapper_order(outer)
    env.set_entropy_probe(None)
    check_wrapper_order(outer)  # pushed entropy comes from the learner's own states: fine


def test_any_wrapper_that_changes_the_observation_space_outside_a_probe_is_refused():
    inner = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=5, alpha=50)
    inner.set_entropy_probe(constant_probe)
    with pytest.raises(ValueError, match=r"FlattenObservation changes observations outside"):
        check_wrapper_order(FlattenObservation(inner))

    class Doubles(gym.Wrapper):  # not an ObservationWrapper, but a new space
        def __init__(self, env):
            super().__init__(env)
            self.observation_space = gym.spaces.Box(-2.0, 2.0, shape=(3,))

    with pytest.raises(ValueError, match=r"Doubles changes observations outside"):
        check_wrapper_order(Doubles(inner))


def test_vector_normalisation_outside_probed_wrappers_is_refused():
    envs = VectorConfidenceControlledExploration(gym.make_vec("Pendulum-v1", 2), k0=5, alpha=50)
    envs.set_entropy_probe(constant_probe)
    with pytest.raises(ValueError, match=r"NormalizeObservation changes observations outside "
                                         r"VectorConfidenceControlledExploration"):
        check_wrapper_order(VectorNormalizeObservation(envs))
    sub_envs = SyncVectorEnv([lambda: ConfidenceControlledExploration(
        gym.make("Pendulum-v1"), k0=5, alpha=50)] * 2)
    sub_envs.call("set_entropy_probe", constant_probe)  # Sync: the learner's process
    with pytest.raises(ValueError, match=r"NormalizeObservation changes observations outside "
                                         r"ConfidenceControlledExploration"):
        check_wrapper_order(VectorNormalizeObservation(sub_envs))


@pytest.mark.filterwarnings("ignore:.*ERROR:UserWarning")  # gymnasium reports worker errors
def test_async_sub_envs_are_checked_for_a_boundary_wrapper():
    envs = AsyncVectorEnv([lambda: gym.make("Pendulum-v1")] * 2)
    try:
        with pytest.raises(ValueError, match=r"a sub-env of .* has no boundary wrapper"):
            check_wrapper_order(envs)
    finally:
        envs.close()


# -- the warning at a reset that abandons a trajectory ------------------------------------
def test_an_early_reset_warns_once_under_algorithm_1_and_never_when_trajectories_span():
    env = FixedTrajectoryLength(gym.make("ScheduledEpisode-v0"), k=4)
    env.reset(seed=0)
    for _ in range(4):  # a boundary at step 4: a reset here abandons no step
        env.step(env.action_space.sample())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset()
    env.step(env.action_space.sample())
    with pytest.warns(AbandonedTrajectoryWarning, match=r"abandoned an episode 1 step into"):
        env.reset()
    env.step(env.action_space.sample())
    spanning = RandomTrajectoryLength(gym.make("ScheduledEpisode-v0"), seed=0,
                                      boundary_at_episode_end=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset()  # warned once already
        spanning.reset(seed=0)
        spanning.step(spanning.action_space.sample())
        spanning.reset()  # the trajectory goes on into the new episode


# -- probes and worker processes --------------------------------------------------------------
def cce_thunk() -> gym.Env:
    return ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=2, alpha=20)


@pytest.mark.filterwarnings("ignore:.*ERROR:UserWarning")  # gymnasium reports worker errors
def test_a_probe_sent_to_async_workers_is_refused_with_the_two_ways_that_work():
    envs = AsyncVectorEnv([cce_thunk] * 2)
    try:
        with pytest.raises(RuntimeError, match=(
                r"set_entropy_probe\(\) reached a worker process.*K would stay at k0. Push "
                r"instead, envs.unwrapped.call\('report_entropy', h\), or wrap the vector env in "
                r"VectorConfidenceControlledExploration")):
            envs.unwrapped.call("set_entropy_probe", constant_probe)
    finally:
        envs.close()  # gymnasium shuts a worker down after its error
    envs = AsyncVectorEnv([cce_thunk] * 2)
    try:
        assert envs.unwrapped.call("report_entropy", 1.0) == (2, 2)  # pushing works
    finally:
        envs.close()
    sync = SyncVectorEnv([cce_thunk] * 2)  # same process: the probe is the learner's own
    sync.call("set_entropy_probe", constant_probe)
    assert sync.reset(seed=0)[1]["policy_entropy"].tolist() == [1.0, 1.0]


# -- trajectory_boundaries never reads all False forever ---------------------------------------
@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_trajectory_boundaries_raises_on_sub_envs_without_a_boundary_wrapper(mode):
    envs = SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 2, autoreset_mode=mode)
    envs.reset(seed=0)
    infos = envs.step(envs.action_space.sample())[4]
    with pytest.raises(RuntimeError, match=r"sub-envs \[0, 1\] of 2 report no "
                                           r"'trajectory_length' in their info: they carry no "
                                           r"boundary wrapper"):
        trajectory_boundaries(envs, infos)


def test_a_next_step_reset_step_carries_no_flag_and_is_no_error():
    envs = SyncVectorEnv([lambda: FixedTrajectoryLength(TimeLimit(ScheduledEpisodeEnv([2]), 9),
                                                        k=5)] * 2)
    envs.reset(seed=0)
    masks = []
    for _ in range(3):
        infos = envs.step(envs.action_space.sample())[4]
        masks.append(trajectory_boundaries(envs, infos).tolist())
    assert TRAJECTORY_BOUNDARY not in infos  # both sub-envs took a reset step
    assert masks == [[False, False], [True, True], [False, False]]  # step 3: reset steps
