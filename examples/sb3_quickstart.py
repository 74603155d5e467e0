"""CCE with Stable-Baselines3 in a few lines: PPO on one env and on four, save and load, SAC.

    python examples/sb3_quickstart.py        # about 30 s on one core

Needs the ``sb3`` extra (``pip install -e ".[sb3]"``). The env is wrapped in
``ConfidenceControlledExploration``; ``CCEPPO``/``CCESAC`` update at every boundary it flags
and push the policy's entropy after each update, which sets the next K_c. The entropy floor
is the entropy of a Gaussian at log-std -5 (our scripts' default): SAC's squashed entropy
falls below 0 as it learns, and eq. 5 needs ``H_0`` above the floor.

1. PPO on one env, the paper's Algorithm 1: a boundary every K_c steps and at every episode
   end, K_c chosen at each episode start.
2. PPO on four envs whose trajectories span episodes (``boundary_at_episode_end=False``):
   all four step K_c times together and one update trains on the 4 x K_c transitions
   (Stable-Baselines3's ``n_steps``, with K_c from the latest entropy).
3. Save, then load with a fresh env: training goes on at the saved K_c and H_0.
4. SAC on one env: its gradient steps are held back to the boundaries.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.env_util import make_vec_env

from cce_sb3 import CCEPPO, CCESAC
from cce_wrappers import ConfidenceControlledExploration, diagonal_gaussian_entropy


def make_env(spanning: bool = False) -> ConfidenceControlledExploration:
    env = gym.make("Pendulum-v1")  # T = 200
    floor = float(diagonal_gaussian_entropy(np.full(env.action_space.shape, -5.0)))
    return ConfidenceControlledExploration(env, k0=20, alpha=400, entropy_floor=floor,
                                           boundary_at_episode_end=not spanning)


def initial_entropy(model: CCEPPO | CCESAC) -> float:
    return model.env.get_attr("schedule")[0].initial_entropy


def main(ppo_steps: int = 4_000, sac_steps: int = 1_000) -> None:
    torch.set_num_threads(1)
    ppo = CCEPPO("MlpPolicy", make_env(), seed=0, device="cpu").learn(ppo_steps)
    print(f"PPO, 1 env: {ppo.cce_updates} updates in {ppo.num_timesteps} steps, entropy "
          f"{ppo.last_entropy:.3f} (H_0 {initial_entropy(ppo):.3f}), next K_c "
          f"{ppo.next_trajectory_length}")

    envs = make_vec_env(lambda: make_env(spanning=True), n_envs=4)
    ppo4 = CCEPPO("MlpPolicy", envs, seed=0, device="cpu").learn(ppo_steps)
    print(f"PPO, 4 envs: {ppo4.cce_updates} updates in {ppo4.num_timesteps} steps, last "
          f"rollout {ppo4.last_rollout_size} steps x 4 envs, next K_c "
          f"{ppo4.next_trajectory_length}")

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "ppo.zip"
        ppo.save(path)
        # load() unpickles code from the zip, as Stable-Baselines3's does: only load files
        # you trust.
        loaded = CCEPPO.load(path, env=make_env(), device="cpu")
    print(f"PPO, loaded: H_0 {initial_entropy(loaded):.3f}, next K_c "
          f"{loaded.env.get_attr('next_trajectory_length')[0]}, updates {loaded.cce_updates}")
    loaded.learn(ppo_steps // 4, reset_num_timesteps=False)
    print(f"PPO, loaded and trained on: {loaded.cce_updates} updates, H_0 "
          f"{initial_entropy(loaded):.3f}, next K_c {loaded.next_trajectory_length}")

    sac = CCESAC("MlpPolicy", make_env(), seed=0, device="cpu", learning_starts=200,
                 batch_size=64, policy_kwargs={"net_arch": [64, 64]}).learn(sac_steps)
    print(f"SAC, 1 env: {sac.cce_updates} updates, {sac._n_updates} gradient steps in "
          f"{sac.num_timesteps} steps, entropy {sac.last_entropy:.3f} (H_0 "
          f"{initial_entropy(sac):.3f}), next K_c {sac.next_trajectory_length}")


if __name__ == "__main__":
    main()
