"""Per-step cost of the CCE wrappers next to gymnasium's TimeLimit and
RecordEpisodeStatistics, on a do-nothing env, measured interleaved in one run.

    python benchmarks/wrapper_overhead.py [--steps 20000] [--rounds 15]

Each round times every stack for ``--steps`` steps in turn; a stack's cost is its fastest
round minus the bare env's fastest (so the do-nothing env's own cost cancels). The minimum,
as ``timeit`` advises, because other processes only ever add time on a shared machine.
Target: our wrappers cost no more than RecordEpisodeStatistics.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import RecordEpisodeStatistics, TimeLimit

from cce_wrappers import ConfidenceControlledExploration, FixedTrajectoryLength


class DoNothingEnv(gym.Env):
    """Returns the same observation forever; a fresh info dict each step, as real envs do."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._observation = np.zeros(2, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._observation, {}

    def step(self, action):
        return self._observation, 0.0, False, False, {}


def cce_with_entropy() -> gym.Env:
    env = ConfidenceControlledExploration(DoNothingEnv(), k0=180, alpha=3200)
    env.report_entropy(2.0)
    return env


STACKS: dict[str, Callable[[], gym.Env]] = {
    "bare env": DoNothingEnv,
    "TimeLimit": lambda: TimeLimit(DoNothingEnv(), max_episode_steps=10**9),
    "RecordEpisodeStatistics": lambda: RecordEpisodeStatistics(DoNothingEnv()),
    "FixedTrajectoryLength": lambda: FixedTrajectoryLength(DoNothingEnv(), k=300),
    "ConfidenceControlledExploration": cce_with_entropy,
}


def time_steps(env: gym.Env, steps: int, action: np.ndarray) -> float:
    """Seconds per step over ``steps`` steps."""
    step = env.step
    start = time.perf_counter()
    for _ in range(steps):
        step(action)
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="steps per stack per round")
    parser.add_argument("--rounds", type=int, default=15, help="interleaved rounds")
    args = parser.parse_args()
    envs = {name: make() for name, make in STACKS.items()}
    for env in envs.values():
        env.reset(seed=0)
    action = np.zeros(2, dtype=np.float32)
    samples: dict[str, list[float]] = {name: [] for name in envs}
    for _ in range(args.rounds):
        for name, env in envs.items():
            samples[name].append(time_steps(env, args.steps, action))
    fastest = {name: min(values) for name, values in samples.items()}
    bare = fastest["bare env"]
    print(f"{'stack':<34}{'us/step':>10}{'overhead us':>14}")
    for name, seconds in fastest.items():
        print(f"{name:<34}{seconds * 1e6:>10.3f}{(seconds - bare) * 1e6:>14.3f}")
    reference = fastest["RecordEpisodeStatistics"] - bare
    for name in ("FixedTrajectoryLength", "ConfidenceControlledExploration"):
        ratio = (fastest[name] - bare) / reference
        print(f"ratio {name} / RecordEpisodeStatistics overhead: {ratio:.2f} "
              f"({'meets' if ratio <= 1.0 else 'misses'} the <= 1.0 target)")


if __name__ == "__main__":
    main()
