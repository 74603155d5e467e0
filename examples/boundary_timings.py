"""Wrap a real gymnasium env with CCE, train nothing, and print the boundary timings.

    python examples/boundary_timings.py [--env-id MountainCarContinuous-v0] [--episodes 6]
                                        [--spanning]

A stand-in "learner" with a Gaussian policy shrinks its log-std a little at every
trajectory boundary and reports the new entropy, so K_c grows from episode to episode
exactly as it would during training (paper Algorithm 1, eq. 5). With ``--spanning``
trajectories span episodes (``boundary_at_episode_end=False``): the boundaries come every
K_c steps counted over the run, and an episode's list may start mid-trajectory.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

from cce_wrappers import (
    POLICY_ENTROPY,
    TRAJECTORY_BOUNDARY,
    TRAJECTORY_LENGTH,
    ConfidenceControlledExploration,
    diagonal_gaussian_entropy,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="MountainCarContinuous-v0")
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--k0", type=int, default=100)
    parser.add_argument("--alpha", type=float, default=1000.0)
    parser.add_argument("--spanning", action="store_true",
                        help="trajectories span episodes (boundary_at_episode_end=False)")
    args = parser.parse_args()

    env = ConfidenceControlledExploration(gym.make(args.env_id), k0=args.k0, alpha=args.alpha,
                                          boundary_at_episode_end=not args.spanning)
    rng = np.random.default_rng(0)
    log_std = np.zeros(env.action_space.shape)
    env.report_entropy(diagonal_gaussian_entropy(log_std))  # H_0
    print(f"{env.spec.id}: k0={args.k0}, alpha={args.alpha}, T={env.max_episode_steps}")
    print(f"{'episode':>7} {'entropy':>8} {'K_c':>5} {'steps':>6}  boundaries (step of episode)")
    for episode in range(args.episodes):
        # A seeded reset starts a new trajectory, so a spanning run seeds its first only.
        _, info = env.reset(seed=None if args.spanning and episode else episode)
        boundaries, step, done = [], 0, False
        while not done:
            action = rng.normal(0.0, np.exp(log_std)).astype(env.action_space.dtype)
            _, _, terminated, truncated, info = env.step(action)
            step += 1
            done = terminated or truncated
            if info[TRAJECTORY_BOUNDARY]:
                boundaries.append(step)
                log_std -= 0.05  # the stand-in update: the policy grows more confident
                env.report_entropy(diagonal_gaussian_entropy(log_std))
        entropy = info.get(POLICY_ENTROPY, float("nan"))
        print(f"{episode:>7} {entropy:>8.3f} {info[TRAJECTORY_LENGTH]:>5} {step:>6}  "
              f"{boundaries}")
    print(f"samples used {env.samples_used} of {env.episodes_started * env.max_episode_steps}"
          f" -> budget saved {env.budget_saved:.1%}")


if __name__ == "__main__":
    main()
