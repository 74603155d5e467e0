"""CCE with Stable-Baselines3 in a few lines: PPO and SAC, one update per trajectory.

    python examples/sb3_quickstart.py        # about 30 s on one core

Needs the ``sb3`` extra (``pip install -e ".[sb3]"``). The env is wrapped in
``ConfidenceControlledExploration``; ``CCEPPO``/``CCESAC`` update at every boundary it flags
and push the policy's entropy after each update, which sets the next episode's K_c. The
entropy floor is the entropy of a Gaussian at log-std -5 (our scripts' default): SAC's
squashed entropy falls below 0 as it learns, and eq. 5 needs ``H_0`` above the floor.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from cce_sb3 import CCEPPO, CCESAC
from cce_wrappers import ConfidenceControlledExploration, diagonal_gaussian_entropy


def make_env() -> ConfidenceControlledExploration:
    env = gym.make("Pendulum-v1")  # T = 200
    floor = float(diagonal_gaussian_entropy(np.full(env.action_space.shape, -5.0)))
    return ConfidenceControlledExploration(env, k0=20, alpha=400, entropy_floor=floor)


def main() -> None:
    torch.set_num_threads(1)
    env = make_env()
    ppo = CCEPPO("MlpPolicy", env, seed=0, device="cpu").learn(total_timesteps=4_000)
    print(f"PPO: {ppo.cce_updates} updates in 4000 steps, entropy {ppo.last_entropy:.3f} "
          f"(H_0 {env.schedule.initial_entropy:.3f}), next K_c {ppo.next_trajectory_length}")

    env = make_env()
    sac = CCESAC("MlpPolicy", env, seed=0, device="cpu", learning_starts=200,
                 batch_size=64, policy_kwargs={"net_arch": [64, 64]})
    sac.learn(total_timesteps=1_000)
    print(f"SAC: {sac.cce_updates} updates, {sac._n_updates} gradient steps in 1000 steps, "
          f"entropy {sac.last_entropy:.3f} (H_0 {env.schedule.initial_entropy:.3f}), next K_c "
          f"{sac.next_trajectory_length}")


if __name__ == "__main__":
    main()
