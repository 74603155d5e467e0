"""The paper's third experiment: a 5 x 5 gridworld with one goal, for tabular actor-critic.

The paper's appendix names "CCE with Actor-Critic (AC) in 2D gridworld" without describing it;
the authors' public code describes the task, and this env follows that description: a square
grid of ``size x size`` cells, the agent starts in the top-left cell at every episode, the goal
is the bottom-right cell, five actions (up, down, left, right, stay; a move into the border
leaves the agent where it is), reward 1 on the step that enters the goal, which ends the
episode, and 0 on every other step. Registered as ``cce/GridWorld5x5-v0`` with T = 200 steps.

The observation is the cell's index ``row * size + column`` (``Discrete(size * size)``), so a
tabular policy indexes it directly. ``info["is_success"]`` says whether the step reached the
goal. The shortest path takes ``2 * (size - 1)`` steps (8 on the 5 x 5 grid); a uniformly
random policy reaches the goal within 200 steps in 79 % of episodes (measured over 10,000:
``python -c "from cce_envs.gridworld import random_policy_success as r; print(r(10_000))"``).

Example:
    >>> import gymnasium as gym
    >>> import cce_envs
    >>> env = gym.make("cce/GridWorld5x5-v0")
    >>> env.reset(seed=0)
    (0, {'is_success': False})
    >>> env.step(GridWorldEnv.DOWN)[:3]
    (5, 0.0, False)
    >>> env.spec.max_episode_steps
    200
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["GridWorldEnv", "random_policy_success"]


class GridWorldEnv(gym.Env[int, int]):
    """A ``size x size`` grid: start at the top-left cell, reward 1 on entering the bottom-right.

    Actions: ``UP`` (0), ``DOWN`` (1), ``LEFT`` (2), ``RIGHT`` (3), ``STAY`` (4). A move off the
    grid leaves the agent in place. The episode terminates on reaching the goal; the time limit
    (200 when registered) truncates it otherwise.

    Args:
        size: cells per side, at least 2.
    """

    metadata = {"render_modes": []}

    UP, DOWN, LEFT, RIGHT, STAY = range(5)
    # (row, column) change of each action.
    _MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)])

    def __init__(self, size: int = 5) -> None:
        if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 2:
            raise ValueError(f"size must be an integer >= 2 (cells per side), got {size!r}")
        self.size = int(size)
        self.observation_space = spaces.Discrete(self.size * self.size)
        self.action_space = spaces.Discrete(len(self._MOVES))
        self.start = 0
        self.goal = self.size * self.size - 1
        self._cell = self.start

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._cell = self.start
        return self._cell, {"is_success": False}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an integer in [0, {self.action_space.n - 1}] "
                             f"(up, down, left, right, stay), got {action!r}")
        row, column = divmod(self._cell, self.size)
        move_row, move_column = self._MOVES[int(action)]
        row = min(max(row + int(move_row), 0), self.size - 1)
        column = min(max(column + int(move_column), 0), self.size - 1)
        self._cell = row * self.size + column
        success = self._cell == self.goal
        return self._cell, float(success), success, False, {"is_success": success}


def random_policy_success(episodes: int, seed: int = 0, env_id: str = "cce/GridWorld5x5-v0"
                          ) -> float:
    """The share of ``episodes`` in which uniformly random actions reach the goal."""
    env = gym.make(env_id)
    env.action_space.seed(seed)
    successes = 0
    for episode in range(episodes):
        env.reset(seed=seed if episode == 0 else None)
        while True:
            *_, terminated, truncated, info = env.step(env.action_space.sample())
            if terminated or truncated:
                successes += bool(info["is_success"])
                break
    env.close()
    return successes / episodes
