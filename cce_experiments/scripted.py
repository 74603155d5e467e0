"""Three scripted Husky policies, for comparing what the paper's reward and ``"arrival"`` pay.

The policies (``omega = clip(2 zeta_goal)`` steers towards the goal in all three):

- ``drive``: full speed to the goal (the straight-line driver);
- ``park``: the same until half-way (``d_goal <= 0.5``), then stop and keep facing the goal;
- ``turn``: never drive, only turn to face the goal and stand.

``examples/scripted_returns.py`` prints the table that docs/environments.md quotes.

Example:
    >>> import numpy as np
    >>> [POLICIES[name](np.array([0.4, 0.1])) for name in ("drive", "park", "turn")]
    [[1.0, 0.2], [0.0, 0.2], [0.0, 0.2]]
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np

import cce_envs  # noqa: F401  (registers the ids)

Policy = Callable[[np.ndarray], list[float]]


def steer(obs: np.ndarray) -> float:
    return float(np.clip(2.0 * obs[1], -1.0, 1.0))


POLICIES: dict[str, Policy] = {
    "drive": lambda obs: [1.0, steer(obs)],
    "park": lambda obs: [1.0 if obs[0] > 0.5 else 0.0, steer(obs)],
    "turn": lambda obs: [0.0, steer(obs)],
}


def episode_return(env: gym.Env, policy: Policy, seed: int) -> tuple[float, bool]:
    """Undiscounted return of one episode and whether it reached the goal."""
    obs, _ = env.reset(seed=seed)
    total, done, info = 0.0, False, {}
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        done = terminated or truncated
    return total, bool(info["navigation"]["success"])


def measure(terrain: str, reward: str, episodes: int) -> dict[str, list[tuple[float, bool]]]:
    env = gym.make(f"cce/Husky{terrain.capitalize()}-v0", reward=reward)
    try:
        return {name: [episode_return(env, policy, seed) for seed in range(episodes)]
                for name, policy in POLICIES.items()}
    finally:
        env.close()
