"""How often careless driving flips the Husky on the uneven terrain.

Two policies, each for ``--episodes`` episodes, episode ``i`` on held-out terrain
``TEST_TERRAIN_SEEDS[i]`` with ``reset(seed=i)`` (so both policies face the same tasks):

* **straight line**: full speed, steering proportionally towards the goal
  (``omega = clip(2 zeta_goal)``), blind to the terrain;
* **random**: uniform random actions from the action space (seeded).

Prints, per policy, the fractions of episodes that ended flipped, successful, out of the
region or at the time limit, and the mean path length and elevation cost.

Usage::

    python benchmarks/flip_rates.py [--episodes 30]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from cce_envs import TEST_TERRAIN_SEEDS

Policy = Callable[[np.ndarray, gym.Env], np.ndarray]


def straight_line(obs: np.ndarray, env: gym.Env) -> np.ndarray:
    high = env.action_space.high
    return np.array([high[0], np.clip(2.0 * obs[1], -high[1], high[1])], dtype=np.float32)


def uniform_random(obs: np.ndarray, env: gym.Env) -> np.ndarray:
    return env.action_space.sample()


def run(policy: Policy, episodes: int) -> dict[str, float]:
    env = gym.make("cce_envs:cce/HuskyUneven-v0")
    env.action_space.seed(0)
    outcomes = []
    for i in range(episodes):
        obs, _ = env.reset(seed=i, options={"terrain_seed": TEST_TERRAIN_SEEDS[i]})
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy(obs, env))
        outcomes.append({**info["navigation"], "timeout": truncated and not terminated})
    env.close()
    summary = {
        key: float(np.mean([o[key] for o in outcomes]))
        for key in ("flipped", "success", "out_of_bounds", "timeout")
    }
    summary["path_length"] = float(np.mean([o["path_length"] for o in outcomes]))
    summary["elevation_cost"] = float(np.mean([o["elevation_cost"] for o in outcomes]))
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=30)
    args = parser.parse_args()
    print(
        f"{'policy':<15}{'flipped':>9}{'success':>9}{'left map':>10}{'timeout':>9}"
        f"{'PL (m)':>9}{'EC (m)':>9}   ({args.episodes} episodes, held-out terrains)"
    )
    for name, policy in (("straight line", straight_line), ("random", uniform_random)):
        s = run(policy, args.episodes)
        print(
            f"{name:<15}{s['flipped']:>9.2f}{s['success']:>9.2f}{s['out_of_bounds']:>10.2f}"
            f"{s['timeout']:>9.2f}{s['path_length']:>9.2f}{s['elevation_cost']:>9.3f}"
        )


if __name__ == "__main__":
    main()
