"""An env whose spaces and faults a test chooses, for the training scripts' error tests.

A point on a line starts at 0 and moves by ``0.1 * a`` (a in the action box, rescaled to
[-1, 1]); the observation is ``[x]`` repeated to ``observation_shape``; the reward is 0.
``fault`` makes one output non-finite: the reward (``"reward"``) or the observation
(``"observation"``) of step ``fault_step`` of episode ``fault_episode`` (both counted from
1), or the observation of that episode's reset (``"reset"``); ``fault_value`` is ``"nan"``,
``"inf"`` or ``"-inf"``. ``action_bound`` sets the action box to ``[-b, b]`` in float64
(1.7e308 is finite, but its width is not). The registered time limit is 25 steps.

Registered as ``FaultyEnv-v0`` on import: ``--env-id tests.faulty_env:FaultyEnv-v0``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class FaultyEnv(gym.Env):
    """See the module docstring."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, action_shape: list[int] | None = None,
                 observation_shape: list[int] | None = None, action_bound: float = 1.0,
                 fault: str | None = None, fault_episode: int = 1, fault_step: int = 3,
                 fault_value: str = "nan") -> None:
        self.observation_space = spaces.Box(-10.0, 10.0, shape=tuple(observation_shape or [1]),
                                            dtype=np.float32)
        self.action_space = spaces.Box(-action_bound, action_bound,
                                       shape=tuple(action_shape or [1]), dtype=np.float64)
        self.fault, self.fault_episode, self.fault_step = fault, fault_episode, fault_step
        self.fault_value = float(fault_value)
        self._x, self._episode, self._t = 0.0, 0, 0

    def _observation(self, faulty: bool) -> np.ndarray:
        obs = np.full(self.observation_space.shape, self._x, dtype=np.float32)
        if faulty:
            obs.flat[-1] = self.fault_value
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._x, self._t = 0.0, 0
        self._episode += 1
        faulty = self.fault == "reset" and self._episode == self.fault_episode
        return self._observation(faulty), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._t += 1
        move = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0]
                             / self.action_space.high.reshape(-1)[0], -1.0, 1.0))
        self._x = float(np.clip(self._x + 0.1 * move, -10.0, 10.0))
        here = self._episode == self.fault_episode and self._t == self.fault_step
        reward = self.fault_value if here and self.fault == "reward" else 0.0
        obs = self._observation(here and self.fault == "observation")
        return obs, reward, False, False, {"is_success": False}


gym.register(id="FaultyEnv-v0", entry_point=FaultyEnv, max_episode_steps=25)
