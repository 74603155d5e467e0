"""A tiny deterministic env for boundary-timing tests: episode e terminates after a
scheduled number of steps (or runs until a TimeLimit truncates it)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ScheduledEpisodeEnv(gym.Env):
    """Episode ``e`` terminates after ``episode_lengths[e % len]`` steps (``None``: never);
    ``e`` counts from the last seeded reset.

    The observation is ``[steps taken this episode, episode index]`` as float32.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, episode_lengths: list[int | None] | None = None) -> None:
        self.episode_lengths = list(episode_lengths) if episode_lengths else [None]
        self.observation_space = spaces.Box(low=0.0, high=1e6, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(1,), dtype=np.float32)
        self._episode = -1
        self._steps = 0

    def _observation(self) -> np.ndarray:
        return np.array([self._steps, self._episode], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        # A seeded reset restarts the schedule, so reset(seed) is deterministic.
        self._episode = 0 if seed is not None else self._episode + 1
        self._steps = 0
        return self._observation(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._steps += 1
        length = self.episode_lengths[self._episode % len(self.episode_lengths)]
        terminated = length is not None and self._steps >= length
        return self._observation(), 0.0, bool(terminated), False, {}


gym.register(id="ScheduledEpisode-v0", entry_point=ScheduledEpisodeEnv, max_episode_steps=50)
