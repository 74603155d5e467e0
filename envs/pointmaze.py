"""PointMaze Medium and Large with a fixed start and goal, as in the CCE paper.

A thin env around gymnasium-robotics' ``PointMazeEnv`` (MuJoCo): the official
``MEDIUM_MAZE`` / ``LARGE_MAZE`` layouts with one reset cell and one goal cell, no position
noise, episodes that end on success (within 0.45 of the goal; sparse reward 1 there, else 0),
and the paper's flat observation ``[x, y, vx, vy]``.

gymnasium-robotics writes the maze's MuJoCo XML to the temp directory for every env and
never deletes it; this env deletes it as soon as MuJoCo has loaded it.

Example:
    >>> import gymnasium as gym
    >>> env = gym.make("cce_envs:cce/PointMazeMedium-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.tolist()  # the centre of the start cell, at rest
    [-2.5, 2.5, 0.0, 0.0]
    >>> env.unwrapped.goal
    (2.5, -2.5)
    >>> env.close()
"""

from __future__ import annotations

import contextlib
import math
import os
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["MAZE_CELLS", "SUCCESS_RADIUS", "PointMazeEnv"]

SUCCESS_RADIUS = 0.45
"""Distance to the goal that counts as reached (gymnasium-robotics' and the paper's)."""

MAZE_CELLS: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {
    "medium": ((1, 1), (6, 6)),
    "large": ((1, 1), (7, 9)),
    "umaze": ((1, 1), (3, 1)),  # not the paper's: the two ends of the U (learning suite)
}
"""``(start, goal)`` cells ``(row, column)`` per maze: opposite corners of the layout."""

# PointEnv clips the ball's speed to 5 before each physics step; one 0.01 s step of the
# largest force (100 N on 4.19 kg) adds 0.24 m/s, so 5.5 bounds the speed it reports.
_SPEED_BOUND = 5.5


def _gymnasium_robotics() -> tuple[Any, type]:
    """gymnasium-robotics' maze maps and PointMazeEnv, imported lazily (MuJoCo is slow to load)."""
    with open(os.devnull, "w") as quiet, contextlib.redirect_stderr(quiet):
        # Its import prints a notice about the Adroit envs to stderr.
        from gymnasium_robotics.envs.maze import maps
        from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv as RoboticsPointMaze
    return maps, RoboticsPointMaze


def _layout(maze: str) -> list[list[int | str]]:
    maps, _ = _gymnasium_robotics()
    layouts = {"medium": maps.MEDIUM_MAZE, "large": maps.LARGE_MAZE, "umaze": maps.U_MAZE}
    layout = [list(row) for row in layouts[maze]]
    (start_row, start_col), (goal_row, goal_col) = MAZE_CELLS[maze]
    layout[start_row][start_col] = maps.RESET
    layout[goal_row][goal_col] = maps.GOAL
    return layout


def _point_maze(layout: list[list[int | str]], render_mode: str | None) -> Any:
    """A gymnasium-robotics PointMazeEnv whose temporary XML file is already deleted."""
    _, RoboticsPointMaze = _gymnasium_robotics()
    inner = RoboticsPointMaze.__new__(RoboticsPointMaze)
    try:
        inner.__init__(maze_map=layout, continuing_task=False, render_mode=render_mode)
    finally:
        # The file is written before MuJoCo loads it: remove it even if loading failed.
        path = getattr(inner, "tmp_xml_file_path", None)
        if path is not None:
            with contextlib.suppress(FileNotFoundError):
                os.remove(path)
    # As a constructor argument this crashes (gymnasium-robotics passes it on to MujocoEnv).
    inner.position_noise_range = 0.0
    return inner


class PointMazeEnv(gym.Env[np.ndarray, np.ndarray]):
    """Navigate a point mass through a MuJoCo maze from a fixed start cell to a fixed goal cell.

    * **Action**: force ``(fx, fy)`` in ``[-1, 1]^2`` (gymnasium-robotics clips it).
    * **Observation**: ``[x, y, vx, vy]``, float32; positions within the maze's outer walls,
      speeds within +-5.5 (the ball's speed is clipped to 5).
    * **Reward**: 1 within ``SUCCESS_RADIUS`` (0.45) of the goal, else 0.
    * **Termination**: on reaching the goal; truncation by the registered time limit (the
      paper's T: 2000 steps for Medium, 10000 for Large).
    * **Info** at every step: ``"success"`` and ``"is_success"`` (the same bool; the second
      is the key ``cce_wrappers.episode_success`` reads), ``"position"`` ``(x, y)`` and
      ``"navigation"`` ``{"success": bool, "path_length": float}`` - the distance travelled
      so far, in maze units; at the last step these are the episode's values.

    Start and goal are the centres of the cells in :data:`MAZE_CELLS`, without noise, so every
    episode starts in the same state. The underlying gymnasium-robotics env is
    :attr:`maze_env`; :attr:`start` and :attr:`goal` are the xy centres of the two cells.

    Args:
        maze: ``"medium"`` or ``"large"`` (gymnasium-robotics' ``MEDIUM_MAZE``, ``LARGE_MAZE``),
            or ``"umaze"`` (``U_MAZE``; :mod:`cce_envs.sparse_goals` uses it).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (MuJoCo's renderer).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(self, maze: str = "medium", render_mode: str | None = None) -> None:
        if maze not in MAZE_CELLS:
            raise ValueError(f"maze must be one of {tuple(MAZE_CELLS)}, got {maze!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self.maze = maze
        self.render_mode = render_mode
        self.maze_env = _point_maze(_layout(maze), render_mode)
        geometry = self.maze_env.maze
        start_cell, goal_cell = MAZE_CELLS[maze]
        self.start = tuple(float(c) for c in geometry.cell_rowcol_to_xy(np.array(start_cell)))
        self.goal = tuple(float(c) for c in geometry.cell_rowcol_to_xy(np.array(goal_cell)))
        half_x = geometry.map_width * geometry.maze_size_scaling / 2
        half_y = geometry.map_length * geometry.maze_size_scaling / 2
        bound = np.array([half_x, half_y, _SPEED_BOUND, _SPEED_BOUND], dtype=np.float32)
        self.observation_space = spaces.Box(-bound, bound, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._path_length = 0.0
        self._position = self.start

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"PointMazeEnv takes no reset options, got {options!r}")
        obs, info = self.maze_env.reset(seed=seed)
        self._path_length = 0.0
        return self._observe(obs["observation"], bool(info["success"]))

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,) or not np.isfinite(action).all():
            raise ValueError(f"action must be 2 finite numbers, got {action!r}")
        obs, reward, terminated, truncated, info = self.maze_env.step(action)
        x0, y0 = self._position
        x, y = float(obs["observation"][0]), float(obs["observation"][1])
        self._path_length += math.hypot(x - x0, y - y0)
        observation, info = self._observe(obs["observation"], bool(info["success"]))
        return observation, float(reward), bool(terminated), bool(truncated), info

    def _observe(self, state: np.ndarray, success: bool) -> tuple[np.ndarray, dict[str, Any]]:
        self._position = (float(state[0]), float(state[1]))
        info = {
            "success": success,
            "is_success": success,  # the key cce_wrappers.episode_success reads
            "position": self._position,
            "navigation": {"success": success, "path_length": self._path_length},
        }
        return state.astype(np.float32), info

    def render(self) -> Any:
        return self.maze_env.render()

    def close(self) -> None:
        self.maze_env.close()
        super().close()
