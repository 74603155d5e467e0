"""The paper's actor-critic gridworld: dynamics, reward, termination, the registered limit."""

from __future__ import annotations

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import cce_envs  # noqa: F401  (registers cce/GridWorld5x5-v0)
from cce_envs.gridworld import GridWorldEnv

UP, DOWN, LEFT, RIGHT, STAY = (GridWorldEnv.UP, GridWorldEnv.DOWN, GridWorldEnv.LEFT,
                               GridWorldEnv.RIGHT, GridWorldEnv.STAY)


def test_passes_gymnasiums_env_checker():
    check_env(GridWorldEnv(), skip_render_check=True)


def test_the_shortest_path_takes_eight_steps_and_pays_one_at_the_goal_only():
    env = gym.make("cce/GridWorld5x5-v0")
    obs, _ = env.reset(seed=0)
    assert obs == 0
    rewards, cells = [], []
    for action in [DOWN] * 4 + [RIGHT] * 4:
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        cells.append(obs)
    assert cells == [5, 10, 15, 20, 21, 22, 23, 24]
    assert rewards == [0.0] * 7 + [1.0]
    assert terminated and not truncated and info["is_success"] is True


def test_moves_off_the_grid_and_stay_leave_the_agent_in_place():
    env = GridWorldEnv()
    env.reset(seed=0)
    for action in (UP, LEFT, STAY):
        obs, reward, terminated, _, info = env.step(action)
        assert (obs, reward, terminated, info["is_success"]) == (0, 0.0, False, False)


def test_the_registered_limit_truncates_at_200_steps():
    env = gym.make("cce/GridWorld5x5-v0")
    env.reset(seed=0)
    for step in range(1, 201):
        _, _, terminated, truncated, _ = env.step(STAY)
        assert not terminated
        assert truncated == (step == 200)


@pytest.mark.parametrize("size", [1, 0, 2.5, True, "5"])
def test_a_bad_size_is_refused(size):
    with pytest.raises(ValueError, match="size must be an integer >= 2"):
        GridWorldEnv(size=size)


@pytest.mark.parametrize("action", [5, -1, 1.5])
def test_a_bad_action_is_refused(action):
    env = GridWorldEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be an integer in \[0, 4\]"):
        env.step(action)
