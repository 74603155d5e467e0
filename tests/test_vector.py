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
