"""The boundary mask read from vector ``infos`` is right in every autoreset mode, for Sync
and Async vector envs, with entropy pushed through ``envs.unwrapped.call``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import TimeLimit

from cce_wrappers import ConfidenceControlledExploration, trajectory_boundaries
from tests.scheduled_env import ScheduledEpisodeEnv

# Sub-env i terminates after these steps in turn; T = 9 truncates the None episodes.
EPISODE_LENGTHS = [[4, None, 7], [11, 2, 5], [None, 3]]


def make_env(lengths: list[int | None]):
    def thunk() -> gym.Env:
        return ConfidenceControlledExploration(
            TimeLimit(ScheduledEpisodeEnv(lengths), max_episode_steps=9), k0=2, alpha=8)
    return thunk


@pytest.mark.parametrize("vector_class", [SyncVectorEnv, AsyncVectorEnv])
@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_boundary_mask_matches_the_sub_envs_own_count(vector_class, mode):
    envs = vector_class([make_env(lengths) for lengths in EPISODE_LENGTHS],
                        autoreset_mode=mode)
    try:
        envs.reset(seed=0)
        completed = np.array(envs.unwrapped.call("trajectories_completed"))
        entropies = np.linspace(2.0, 0.5, 60)
        lengths_seen = set()
        flagged = 0
        for entropy in entropies:
            next_lengths = envs.unwrapped.call("report_entropy", float(entropy))
            assert len(set(next_lengths)) == 1
            _, _, terminated, truncated, infos = envs.step(envs.action_space.sample())
            mask = trajectory_boundaries(envs, infos)
            now = np.array(envs.unwrapped.call("trajectories_completed"))
            np.testing.assert_array_equal(mask, now > completed)
            assert mask.dtype == np.bool_ and mask.shape == (3,)
            completed = now
            flagged += int(mask.sum())
            lengths_seen.update(envs.unwrapped.call("trajectory_length"))
            if mode == AutoresetMode.DISABLED and np.any(terminated | truncated):
                envs.reset(options={"reset_mask": terminated | truncated})
        assert flagged > 30
        assert len(lengths_seen) > 2  # the pushed entropy changed K between episodes
    finally:
        envs.close()


def test_mode_can_be_given_explicitly_and_unknown_modes_raise():
    envs = SyncVectorEnv([make_env([3])], autoreset_mode=AutoresetMode.SAME_STEP)
    envs.reset(seed=0)
    infos = envs.step(envs.action_space.sample())[4]
    assert trajectory_boundaries(envs, infos, autoreset_mode="SameStep").tolist() == [False]
    with pytest.raises(ValueError, match="AutoresetMode"):
        trajectory_boundaries(envs, infos, autoreset_mode="sometimes")


def test_misspelled_push_raises_instead_of_silently_setting_an_attribute():
    envs = SyncVectorEnv([make_env([3])])
    with pytest.raises(AttributeError):
        envs.unwrapped.call("report_entropi", 1.0)


K0, ALPHA = 2, 1000


def eq5(entropy: float, initial_entropy: float) -> int:
    return round(ALPHA - entropy / initial_entropy * (ALPHA - K0))


def cce_env(lengths: list[int | None]):
    def thunk() -> gym.Env:
        return ConfidenceControlledExploration(
            TimeLimit(ScheduledEpisodeEnv(lengths), max_episode_steps=9), k0=K0, alpha=ALPHA)
    return thunk


class Learner:
    """Updates once per flagged sub-env; its entropy falls with every update, so that each
    update changes K_c (alpha 1000): a K one update old is caught."""

    def __init__(self) -> None:
        self.updates = 0

    @property
    def entropy(self) -> float:
        return 2.0 * 0.995 ** self.updates

    def probe(self, observations: np.ndarray) -> np.ndarray:
        return np.full(len(observations), self.entropy)


@pytest.mark.parametrize(("vector_class", "protocol"), [
    (SyncVectorEnv, "push"), (AsyncVectorEnv, "push"), (SyncVectorEnv, "pull")])
@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_every_episode_starts_with_the_k_of_the_entropy_after_the_last_update(
        vector_class, protocol, mode):
    """Under SAME_STEP a sub-env is reset inside the step that ends it, before the
    learner's update; under NEXT_STEP other sub-envs' updates fall between its reset and its
    first step. Either way the K in force at an episode's first step must come from the
    entropy after the last update (the probe sees it, or the push after it re-chooses K)."""
    learner = Learner()
    envs = vector_class([cce_env(lengths) for lengths in EPISODE_LENGTHS], autoreset_mode=mode)
    try:
        if protocol == "pull":
            envs.unwrapped.call("set_entropy_probe", learner.probe)
        envs.reset(seed=0)
        if protocol == "push":
            envs.unwrapped.call("report_entropy", learner.entropy)  # H_0, before any step
        h0 = learner.entropy
        done = np.zeros(envs.num_envs, dtype=bool)  # NEXT_STEP: this step resets those
        updates_at_reset = np.zeros(envs.num_envs, dtype=int)
        first_steps = stale_before = 0
        for _ in range(120):
            updates_before = learner.updates
            observations, _, terminated, truncated, infos = envs.step(envs.action_space.sample())
            for i in range(envs.num_envs):
                if mode == AutoresetMode.NEXT_STEP and done[i]:  # a reset step, not a step
                    updates_at_reset[i] = updates_before
                    continue
                step_info, observation = infos, observations[i]
                if mode == AutoresetMode.SAME_STEP and (terminated[i] or truncated[i]):
                    step_info, observation = infos["final_info"], infos["final_obs"][i]
                    updates_at_reset[i] = updates_before  # reset inside this very step
                if observation[0] == 1:  # the episode's first step
                    first_steps += 1
                    stale_before += updates_before > updates_at_reset[i]
                    assert step_info["trajectory_length"][i] == eq5(learner.entropy, h0)
            learner.updates += int(trajectory_boundaries(envs, infos).sum())
            if protocol == "push":
                envs.unwrapped.call("report_entropy", learner.entropy)
            done = terminated | truncated
            if mode == AutoresetMode.DISABLED and np.any(done):
                updates_at_reset[done] = learner.updates
                envs.reset(options={"reset_mask": done})
        assert first_steps > 25
        if mode != AutoresetMode.DISABLED:  # updates fell between a reset and its first step
            assert stale_before > 5
    finally:
        envs.close()
