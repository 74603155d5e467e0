"""A small sparse-reward goal-reaching env for the learning tests of ``algos/``.

A point on a line starts at 0; each episode the goal is drawn at ``-distance`` or
``+distance`` (a seeded coin flip), so the policy must read its observation to succeed.
Observation ``[goal - x]`` (float32); action ``a`` in ``[-1, 1]`` moves ``x += step * a``.
The reward is 1 on the step that enters the goal region ``|goal - x| < radius`` (the episode
then terminates) and 0 otherwise; the registered time limit is 25 steps. Every step's info
carries ``is_success`` (True only on the reaching step), so the last step of an episode
tells whether it succeeded. The initial policy of ``algos/`` (a clipped standard Gaussian)
succeeds in about 15 % of the episodes; moving at full speed towards the goal takes 6 steps.
Options for the scripts' tests: ``goal_dict=True`` observes a goal env's Dict,
``{"achieved_goal": [x], "desired_goal": [goal]}``; ``success_key`` renames the info key;
``actions="discrete"`` moves by ``step * (a - 1)`` for ``a`` in ``Discrete(3)`` (left,
stay, right), ``"multi_discrete"`` likewise from ``MultiDiscrete([3])``.

Registered as ``SparseGoal-v0`` on import; ``gym.make("tests.sparse_goal_env:SparseGoal-v0")``
imports it (with the repository root on ``sys.path``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class SparseGoalEnv(gym.Env):
    """Reach a goal on a line from a sparse reward; see the module docstring."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, distance: float = 0.6, radius: float = 0.1, step: float = 0.1,
                 goal_dict: bool = False, success_key: str = "is_success",
                 actions: str = "box") -> None:
        self.distance, self.radius, self.step_size = float(distance), float(radius), float(step)
        self.goal_dict, self.success_key, self.actions = goal_dict, success_key, actions
        bound = np.float32(2.0 * distance + 1.0)
        self.observation_space: spaces.Space = spaces.Box(-bound, bound, shape=(1,),
                                                          dtype=np.float32)
        if goal_dict:
            self.observation_space = spaces.Dict({"achieved_goal": self.observation_space,
                                                  "desired_goal": self.observation_space})
        self.action_space: spaces.Space = {
            "box": lambda: spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32),
            "discrete": lambda: spaces.Discrete(3),
            "multi_discrete": lambda: spaces.MultiDiscrete([3])}[actions]()
        self._x = 0.0
        self._goal = distance

    def _observation(self) -> Any:
        if self.goal_dict:
            return {"achieved_goal": np.array([self._x], dtype=np.float32),
                    "desired_goal": np.array([self._goal], dtype=np.float32)}
        return np.array([self._goal - self._x], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._x = 0.0
        self._goal = self.distance if self.np_random.random() < 0.5 else -self.distance
        return self._observation(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        move = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0)
                     if self.actions == "box" else np.asarray(action).reshape(-1)[0] - 1)
        self._x = float(np.clip(self._x + self.step_size * move,
                                -2.0 * self.distance, 2.0 * self.distance))
        reached = abs(self._goal - self._x) < self.radius
        return (self._observation(), float(reached), bool(reached), False,
                {self.success_key: reached})


gym.register(id="SparseGoal-v0", entry_point=SparseGoalEnv, max_episode_steps=25)
