"""Reading trajectory boundaries from vector-env ``infos``, in every autoreset mode.

Gymnasium's vector envs batch each info key into an array plus a ``_key`` mask of the
sub-envs that set it. Where the boundary flag ends up depends on the autoreset mode:

- ``NEXT_STEP`` (default) and ``DISABLED``: in ``infos[TRAJECTORY_BOUNDARY]``. The step
  after a done is a reset step whose info holds no flag, so it is masked out.
- ``SAME_STEP``: a done sub-env is reset within the same step; its last step's info moves
  to ``infos["final_info"]`` and the top level holds the reset info.

Learners push entropy to every sub-env with ``envs.unwrapped.call("report_entropy", h)``:
``call`` raises on a misspelled name (``set_attr`` would silently create an attribute),
and vector wrappers do not forward ``call``, hence ``.unwrapped``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from cce_wrappers.keys import TRAJECTORY_BOUNDARY

__all__ = ["trajectory_boundaries"]

_KEY = TRAJECTORY_BOUNDARY


def _flags(infos: dict[str, Any], num_envs: int) -> np.ndarray:
    if _KEY not in infos:
        return np.zeros(num_envs, dtype=bool)
    return np.asarray(infos[_KEY], dtype=bool) & np.asarray(infos[f"_{_KEY}"], dtype=bool)


def trajectory_boundaries(
    envs: VectorEnv, infos: dict[str, Any], autoreset_mode: AutoresetMode | str | None = None
) -> np.ndarray:
    """Per-sub-env boolean mask: True where a learner must update after this step.

    Args:
        envs: the vector env (its ``num_envs`` and ``metadata["autoreset_mode"]`` are read).
        infos: the ``infos`` that ``envs.step`` returned.
        autoreset_mode: override the mode read from ``envs.metadata``.

    Example:
        >>> import gymnasium as gym
        >>> from cce_wrappers import FixedTrajectoryLength, trajectory_boundaries
        >>> envs = gym.vector.SyncVectorEnv(
        ...     [lambda: FixedTrajectoryLength(gym.make("Pendulum-v1"), k=2)] * 3)
        >>> _ = envs.reset(seed=0)
        >>> masks = [trajectory_boundaries(envs, envs.step(envs.action_space.sample())[4])
        ...          for _ in range(2)]
        >>> [mask.tolist() for mask in masks]
        [[False, False, False], [True, True, True]]
    """
    mode = autoreset_mode if autoreset_mode is not None else envs.metadata.get("autoreset_mode")
    if mode is None:
        raise ValueError("the vector env's metadata has no 'autoreset_mode' (gymnasium < 1.1?): "
                         "pass autoreset_mode= explicitly")
    mode = AutoresetMode(mode)
    boundaries = _flags(infos, envs.num_envs)
    if mode == AutoresetMode.SAME_STEP and "final_info" in infos:
        finished = np.asarray(infos["_final_info"], dtype=bool)
        boundaries = np.where(finished, _flags(infos["final_info"], envs.num_envs), boundaries)
    return boundaries
