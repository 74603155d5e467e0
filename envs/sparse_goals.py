"""Small sparse-reward goal-reaching envs: the learning suite of ``examples/learning_suite.py``.

They exist to check that the learners of ``algos/`` learn from a reward that is zero almost
everywhere, on tasks that nobody tuned the learners' defaults for (the Husky and PointMaze are
the paper's tasks; these are not). Every env here terminates on success, reports
``info["is_success"]`` on every step, and pays reward 1 only on the step that reaches the goal.
T is chosen so that the initial policy of ``algos/`` (a standard Gaussian, clipped to the action
box) succeeds rarely; the rates below were measured with such actions (2e5 episodes for the
point envs, 3500 for the maze; ``python examples/learning_suite.py --random-policy N``
measures them again).

========================= ====================================== ===== ==================
id                        task                                   T     random success
========================= ====================================== ===== ==================
``cce/PointGoal-v0``      :class:`PointGoalEnv`: 2-D point to a  200   0.7 %
                          fixed goal 1.3 away, at 45 degrees
``cce/PointGoalAxis-v0``  the same, the goal on the x axis (no   200   0.6 % (3000
                          saturated action reaches it)                 episodes)
``cce/LineGoal-v0``       :class:`LineGoalEnv`: 1-D point to a   100   1.1 %
                          goal at +-1, side drawn per episode
``cce/PointMazeUMaze-v0`` :class:`PointUMazeEnv`: MuJoCo ball    300   0.3 %
                          from one end of a U-maze to the other
========================= ====================================== ===== ==================

Example:
    >>> import gymnasium as gym
    >>> env = gym.make("cce_envs:cce/PointGoal-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.tolist(), env.unwrapped.goal.round(3).tolist()
    ([0.0, 0.0], [0.919, 0.919])
    >>> env.spec.max_episode_steps
    200
    >>> env.close()
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cce_envs.pointmaze import PointMazeEnv

__all__ = ["LineGoalEnv", "PointGoalEnv", "PointUMazeEnv"]


class PointGoalEnv(gym.Env):
    """A point in the square ``[-bound, bound]^2`` that must reach a fixed goal.

    The point starts at the origin; the goal lies ``distance`` away at angle ``angle``
    (radians). The action ``a`` in ``[-1, 1]^2`` moves the point by ``step * a`` (then clipped
    to the square). The observation is the position ``(x, y)``. Reward 1 and termination on
    the first step within ``radius`` of the goal, else 0. Registered as ``cce/PointGoal-v0``
    with T = 200: a uniform random policy then succeeds in about 0.14 % of episodes, and a
    standard Gaussian clipped to the box (the initial policy of ``algos/``) in about 0.7 %;
    the straight line takes 17 steps at full speed (action (1, 1)).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, distance: float = 1.3, angle: float = math.pi / 4, radius: float = 0.15,
                 step: float = 0.05, bound: float = 2.0) -> None:
        if not 0 < radius < distance < bound * math.sqrt(2):
            raise ValueError(f"need 0 < radius ({radius}) < distance ({distance}) < the "
                             f"square's half-diagonal ({bound * math.sqrt(2):.3f})")
        if not step > 0:
            raise ValueError(f"step must be > 0, got {step}")
        self.radius, self.step_size, self.bound = float(radius), float(step), float(bound)
        self.goal = np.array([distance * math.cos(angle), distance * math.sin(angle)])
        if np.abs(self.goal).max() > bound:
            raise ValueError(f"the goal {self.goal.tolist()} lies outside the square of "
                             f"half-width {bound}")
        high = np.full(2, bound, dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._position = np.zeros(2)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._position = np.zeros(2)
        return self._position.astype(np.float32), {"is_success": False}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        move = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        if not np.all(np.isfinite(move)):
            raise ValueError(f"the action must be finite, got {action!r}")
        self._position = np.clip(self._position + self.step_size * move, -self.bound, self.bound)
        reached = bool(np.linalg.norm(self._position - self.goal) < self.radius)
        return (self._position.astype(np.float32), float(reached), reached, False,
                {"is_success": reached})


class LineGoalEnv(gym.Env):
    """A point on a line that must reach a goal drawn at ``-distance`` or ``+distance``.

    The point starts at ``x = 0``; at every reset the goal's side is a coin flip of the env's
    seeded generator, so a policy must read its observation to succeed more than half the
    time. The action ``a`` in ``[-1, 1]`` moves ``x`` by ``step * a`` (then clipped to
    ``[-2 distance, 2 distance]``). The observation is ``[goal - x]``. Reward 1 and
    termination on the first step with ``|goal - x| < radius``, else 0. Registered as
    ``cce/LineGoal-v0`` with T = 100: a uniform random policy then succeeds in about 0.16 %
    of episodes, a clipped standard Gaussian in about 1.1 %; full speed takes 18 steps.
    (``tests/sparse_goal_env.py`` is the same task made easy, for the learners' fast tests.)
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, distance: float = 1.0, radius: float = 0.1, step: float = 0.05) -> None:
        if not 0 < radius < distance:
            raise ValueError(f"need 0 < radius ({radius}) < distance ({distance})")
        if not step > 0:
            raise ValueError(f"step must be > 0, got {step}")
        self.distance, self.radius, self.step_size = float(distance), float(radius), float(step)
        high = np.full(1, 3 * self.distance, dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.position = 0.0
        self.goal = self.distance

    def _observation(self) -> np.ndarray:
        return np.array([self.goal - self.position], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.position = 0.0
        self.goal = self.distance if self.np_random.random() < 0.5 else -self.distance
        return self._observation(), {"is_success": False}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        move = float(np.clip(np.asarray(action, dtype=np.float64).reshape(1)[0], -1.0, 1.0))
        if not math.isfinite(move):
            raise ValueError(f"the action must be finite, got {action!r}")
        limit = 2 * self.distance
        self.position = min(max(self.position + self.step_size * move, -limit), limit)
        reached = abs(self.goal - self.position) < self.radius
        return self._observation(), float(reached), reached, False, {"is_success": reached}


class PointUMazeEnv(PointMazeEnv):
    """Sparse PointMaze UMaze: :class:`~cce_envs.pointmaze.PointMazeEnv` on ``U_MAZE``.

    gymnasium-robotics' U-shaped maze with the ball starting at one end of the U (cell
    ``(1, 1)``) and the goal at the other (``(3, 1)``): 2 units apart through the wall, about
    6 along the corridor. Everything else is ``PointMazeEnv``'s (force action in
    ``[-1, 1]^2``, observation ``[x, y, vx, vy]``, reward 1 and termination within 0.45 of
    the goal, no position noise); the info also carries ``"is_success"``. Registered as
    ``cce/PointMazeUMaze-v0`` with T = 300, gymnasium-robotics' own limit for this maze: a
    clipped standard Gaussian then succeeds in about 0.3 % of episodes (12 of 3500; of 1500,
    1.3 % at T = 350 and 2.5 % at T = 400). MuJoCo and gymnasium-robotics load on construction only.
    """

    def __init__(self, render_mode: str | None = None) -> None:
        super().__init__(maze="umaze", render_mode=render_mode)

    def _observe(self, state: np.ndarray, success: bool) -> tuple[np.ndarray, dict[str, Any]]:
        observation, info = super()._observe(state, success)
        return observation, {**info, "is_success": success}
