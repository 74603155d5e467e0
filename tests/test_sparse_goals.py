"""The learning suite's sparse goal envs (``cce_envs.sparse_goals``)."""

from __future__ import annotations

import doctest

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cce_envs
from cce_envs import sparse_goals
from cce_envs.sparse_goals import LineGoalEnv, PointGoalEnv, PointUMazeEnv

SUITE = {"cce/PointGoal-v0": 200, "cce/PointGoalAxis-v0": 200, "cce/LineGoal-v0": 100,
         "cce/PointMazeUMaze-v0": 300}


def run_episode(env: gym.Env, action: np.ndarray, limit: int = 1000) -> tuple[int, float, dict]:
    """Steps with a constant action until the episode ends: (steps, last reward, last info)."""
    for steps in range(1, limit + 1):
        _, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return steps, reward, info
    raise AssertionError(f"no episode end within {limit} steps")


def test_docstring_examples_run():
    assert doctest.testmod(sparse_goals).failed == 0


@pytest.mark.parametrize("env_id", sorted(SUITE))
def test_registered_with_its_time_limit_and_passes_check_env(env_id):
    assert env_id in cce_envs.ENV_IDS
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == SUITE[env_id]
    # No render check: the maze's would open a GLFW window (aborts without a display).
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", sorted(SUITE))
def test_zero_action_never_succeeds_and_truncates_at_T(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    assert info["is_success"] is False
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    steps, reward, info = run_episode(env, action)
    assert steps == SUITE[env_id] and reward == 0.0 and info["is_success"] is False
    env.close()


def test_point_goal_dynamics_are_exact():
    env = PointGoalEnv()
    obs, _ = env.reset(seed=0)
    assert obs.tolist() == [0.0, 0.0]
    obs, reward, terminated, truncated, info = env.step(np.array([1.0, 0.5]))
    assert obs.tolist() == pytest.approx([0.05, 0.025]) and reward == 0.0
    assert not terminated and not truncated and info == {"is_success": False}
    obs, *_ = env.step(np.array([-7.0, 3.0]))  # actions are clipped to [-1, 1]
    assert obs.tolist() == pytest.approx([0.0, 0.075])
    for _ in range(100):  # positions are clipped to the square
        obs, *_ = env.step(np.array([-1.0, -1.0]))
    assert obs.tolist() == [-2.0, -2.0]


def test_point_goal_straight_line_succeeds_with_reward_one():
    env = PointGoalEnv()
    env.reset(seed=0)
    steps, reward, info = run_episode(env, np.array([1.0, 1.0]))
    assert steps == 17 and reward == 1.0 and info["is_success"] is True
    assert np.linalg.norm(env._position - env.goal) < env.radius


def test_line_goal_dynamics_are_exact():
    env = LineGoalEnv()
    obs, _ = env.reset(seed=0)
    goal = env.goal
    assert abs(goal) == 1.0 and obs.tolist() == [goal]
    obs, reward, terminated, truncated, info = env.step(np.array([0.5]))
    assert obs.tolist() == pytest.approx([goal - 0.025]) and reward == 0.0
    assert not terminated and not truncated and info == {"is_success": False}
    obs, *_ = env.step(np.array([-9.0]))  # clipped to -1
    assert obs.tolist() == pytest.approx([goal + 0.025])
    away = np.array([-np.sign(goal)])
    for _ in range(100):  # x is clipped to [-2, 2]: the observation to goal +- 2
        obs, *_, info = env.step(away)
        assert not info["is_success"]
    assert obs.tolist() == pytest.approx([goal + 2 * np.sign(goal)])


def test_line_goal_needs_the_observation_and_succeeds_towards_the_goal():
    env = LineGoalEnv()
    sides = set()
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        sides.add(float(np.sign(obs[0])))
        steps, reward, info = run_episode(env, np.sign(obs))
        assert 17 <= steps <= 19 and reward == 1.0 and info["is_success"] is True
    assert sides == {-1.0, 1.0}


def test_line_goal_seeding_is_deterministic():
    def goals(seed: int) -> list[float]:
        env = LineGoalEnv()
        env.reset(seed=seed)
        sequence = [env.goal]
        for _ in range(30):
            env.reset()
            sequence.append(env.goal)
        return sequence

    assert goals(3) == goals(3)
    assert goals(3) != goals(4)


def test_umaze_start_goal_and_success():
    env = PointUMazeEnv()
    try:
        for seed in (0, 1):
            obs, info = env.reset(seed=seed)
            assert obs.tolist() == [*env.start, 0.0, 0.0] and info["is_success"] is False
        assert np.linalg.norm(np.subtract(env.goal, env.start)) == pytest.approx(2.0)
        assert env.maze_env.maze.maze_map[2][1] == 1  # the wall between the U's two ends
        gx, gy = env.goal
        env.maze_env.point_env.set_state(np.array([gx + 0.3, gy]), np.zeros(2))
        _, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        assert reward == 1.0 and terminated and not truncated
        assert info["is_success"] is True and info["success"] is True
    finally:
        env.close()


def test_umaze_seeding_is_deterministic():
    def trajectory(seed: int) -> np.ndarray:
        env = gym.make("cce/PointMazeUMaze-v0")
        env.reset(seed=seed)
        env.action_space.seed(seed)
        observations = [env.step(env.action_space.sample())[0] for _ in range(50)]
        env.close()
        return np.array(observations)

    assert np.array_equal(trajectory(5), trajectory(5))
    assert not np.array_equal(trajectory(5), trajectory(6))


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="radius"):
        LineGoalEnv(distance=0.1, radius=0.2)
    with pytest.raises(ValueError, match="step must be > 0"):
        LineGoalEnv(step=0.0)
    with pytest.raises(ValueError, match="half-diagonal"):
        PointGoalEnv(distance=5.0)
    with pytest.raises(ValueError, match="step must be > 0"):
        PointGoalEnv(step=-1.0)
    for env in (LineGoalEnv(), PointGoalEnv()):
        env.reset(seed=0)
        with pytest.raises(ValueError, match="finite"):
            env.step(np.full(env.action_space.shape, np.nan))
    maze = PointUMazeEnv()
    maze.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        maze.step(np.array([np.inf, 0.0]))
    maze.close()
