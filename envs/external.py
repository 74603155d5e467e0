"""Envs others wrote, as the round "beyond the paper" runs them (docs/beyond-the-paper.md).

The SB3 zoo trains MiniGrid's ``MiniGrid-DoorKey-5x5-v0`` inside MiniGrid's own
``FlatObsWrapper`` (its ``env_wrapper``), which turns the ``Dict`` observation (the 7 x 7 x 3
view, the direction and the mission text) into one ``uint8`` vector of 2835 entries.
``cce/DoorKey5x5Flat-v0`` is that env so wrapped, registered with its own step limit (250, the
10 * 5 * 5 steps at which MiniGrid truncates an episode itself), so that the training scripts,
whose networks take a flat observation, and ``examples/sb3_train.py`` train on the very
observations of the zoo's published agent. It needs the ``beyond`` extra (``minigrid``).

Example:
    >>> import gymnasium as gym
    >>> import cce_envs
    >>> env = gym.make("cce/DoorKey5x5Flat-v0")
    >>> env.observation_space.shape, int(env.action_space.n), env.spec.max_episode_steps
    ((2835,), 7, 250)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

__all__ = ["minigrid_flat"]


def minigrid_flat(minigrid_id: str = "MiniGrid-DoorKey-5x5-v0", **kwargs: Any) -> gym.Env:
    """MiniGrid's ``minigrid_id`` (made with ``kwargs``) in ``minigrid.wrappers.FlatObsWrapper``."""
    import minigrid  # noqa: F401  (registers the MiniGrid ids)
    from minigrid.wrappers import FlatObsWrapper

    return FlatObsWrapper(gym.make(minigrid_id, **kwargs))
