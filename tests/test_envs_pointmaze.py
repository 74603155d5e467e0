"""Specification of the PointMaze envs (``cce/PointMazeMedium-v0``, ``cce/PointMazeLarge-v0``)."""

from __future__ import annotations

import doctest
import math
import os
import tempfile

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cce_envs  # noqa: F401  (registers the ids)
from cce_envs import pointmaze
from cce_envs.pointmaze import MAZE_CELLS, SUCCESS_RADIUS, PointMazeEnv

MAZE_IDS = {"medium": "cce/PointMazeMedium-v0", "large": "cce/PointMazeLarge-v0"}


@pytest.fixture(params=sorted(MAZE_IDS))
def maze(request):
    env = PointMazeEnv(maze=request.param)
    yield env
    env.close()


def place_ball(env: PointMazeEnv, x: float, y: float) -> None:
    inner = env.maze_env.point_env
    inner.set_state(np.array([x, y]), np.zeros(2))


@pytest.mark.parametrize("env_id", sorted(MAZE_IDS.values()))
def test_check_env(env_id):
    env = gym.make(env_id)
    # Render check skipped: check_env would also build a "human" env, whose GLFW window
    # aborts the whole process on a machine without a display.
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_docstring_examples_run():
    assert doctest.testmod(pointmaze).failed == 0


def test_observation_is_the_papers_x_y_vx_vy(maze):
    obs, _ = maze.reset(seed=0)
    assert maze.observation_space.dtype == np.float32 and obs.shape == (4,)
    assert obs in maze.observation_space
    inner = maze.maze_env.point_env
    assert obs.tolist() == pytest.approx(
        np.concatenate([inner.data.qpos, inner.data.qvel]).tolist()
    )
    obs, *_ = maze.step(np.array([1.0, -1.0], dtype=np.float32))
    assert obs[2] > 0 and obs[3] < 0  # pushed right and down: the velocities follow


def test_start_and_goal_are_fixed_cell_centres_without_noise(maze):
    layout_cells = MAZE_CELLS[maze.maze]
    geometry = maze.maze_env.maze
    expected_start, expected_goal = (geometry.cell_rowcol_to_xy(np.array(c)) for c in layout_cells)
    for seed in (0, 1, 2):
        obs, _ = maze.reset(seed=seed)
        assert obs.tolist() == [*expected_start.tolist(), 0.0, 0.0]
        assert maze.maze_env.goal.tolist() == expected_goal.tolist()
        assert maze.goal == tuple(expected_goal.tolist())
    # Both cells are free and far apart: opposite corners.
    layout = maze.maze_env.maze.maze_map
    assert all(layout[r][c] != 1 for r, c in layout_cells)
    assert math.dist(maze.start, maze.goal) > 6


def test_reaching_the_goal_terminates_with_success_and_reward_one(maze):
    maze.reset(seed=0)
    gx, gy = maze.goal
    place_ball(maze, gx + 0.6, gy)  # outside the 0.45 radius
    _, reward, terminated, _, info = maze.step(np.zeros(2, dtype=np.float32))
    assert reward == 0.0 and not terminated and info["success"] is False
    place_ball(maze, gx + 0.3, gy)
    _, reward, terminated, truncated, info = maze.step(np.zeros(2, dtype=np.float32))
    assert SUCCESS_RADIUS == 0.45
    assert reward == 1.0 and terminated and not truncated
    assert info["success"] is True and info["navigation"]["success"] is True


def test_path_length_is_the_distance_travelled(maze):
    obs, info = maze.reset(seed=0)
    rng = np.random.default_rng(0)
    positions = [info["position"]]
    for _ in range(200):
        obs, *_, info = maze.step(rng.uniform(-1, 1, 2).astype(np.float32))
        positions.append(info["position"])
    assert np.allclose(info["position"], obs[:2], atol=1e-6)
    steps = np.diff(np.array(positions), axis=0)
    assert info["navigation"]["path_length"] == pytest.approx(np.linalg.norm(steps, axis=1).sum())
    assert info["navigation"]["path_length"] > 0.5


def test_time_limit_truncates_medium_at_2000_steps():
    env = gym.make(MAZE_IDS["medium"])
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        assert not terminated
        steps += 1
    assert steps == 2000 and "path_length" in info["navigation"]
    env.close()


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="maze must be one of"):
        PointMazeEnv(maze="huge")
    env = PointMazeEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="reset options"):
        env.reset(options={"goal_cell": (1, 1)})
    env.close()


def test_no_maze_xml_is_left_in_the_temp_dir(monkeypatch, tmp_path):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    # gymnasium-robotics itself leaves one file per env (the leak this env cleans up)...
    from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv as RoboticsPointMaze

    leaky = RoboticsPointMaze(maze_map=[[1, 1, 1], [1, 0, 1], [1, 1, 1]])
    leaky.close()
    assert len(os.listdir(tmp_path)) == 1
    for leftover in os.listdir(tmp_path):
        os.remove(tmp_path / leftover)
    # ... ours leaves none.
    for maze_name in ("medium", "large", "medium", "large", "medium"):
        env = gym.make(MAZE_IDS[maze_name])
        env.reset(seed=0)
        env.step(np.zeros(2, dtype=np.float32))
        env.close()
    assert os.listdir(tmp_path) == []
