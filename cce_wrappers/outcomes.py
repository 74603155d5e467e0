"""How an episode ended, read from the ``info`` of its last step, and the budget it saved.

An env whose episodes can reach a goal puts a bool in its ``info``: ``info["is_success"]``
(the Stable-Baselines3 convention, and gymnasium-robotics' goal envs) or ``info["success"]``
(gymnasium-robotics' Maze envs, e.g. PointMaze). Both are read by default, ``is_success``
first; the wrappers take ``success_key=`` for any other key. This module knows no env's own
info layout. One definition shared by the wrappers' sample accounting
(:attr:`~cce_wrappers.TrajectoryBoundaryWrapper.budget_saved_by_success`), the training
summaries (:mod:`cce_experiments.formats`) and the report. Imports nothing beyond the
standard library.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

__all__ = ["DEFAULT_SUCCESS_KEYS", "budget_saved_by_success", "episode_success"]

#: The info keys read for an episode's success when no ``success_key`` is given, in order.
DEFAULT_SUCCESS_KEYS: tuple[str, ...] = ("is_success", "success")

#: One info key, or several read in order (the first one present counts).
SuccessKey = str | Sequence[str]


def success_keys(success_key: SuccessKey | None) -> tuple[str, ...]:
    """``success_key`` as a tuple of keys (``None``: :data:`DEFAULT_SUCCESS_KEYS`)."""
    if success_key is None:
        return DEFAULT_SUCCESS_KEYS
    keys = (success_key,) if isinstance(success_key, str) else (
        tuple(success_key) if isinstance(success_key, Sequence) else ())
    if not keys or not all(isinstance(key, str) and key for key in keys):
        raise TypeError(f"success_key must be an info key (a non-empty str) or a sequence of "
                        f"them, read in order, got {success_key!r}")
    return keys


def episode_success(info: Mapping[str, Any],
                    success_key: SuccessKey | None = None) -> bool | None:
    """Whether the episode that ended with this step's ``info`` reached its goal.

    Reads the first of ``success_key`` present in ``info`` (default
    :data:`DEFAULT_SUCCESS_KEYS`: ``"is_success"``, then ``"success"``); returns ``None``
    when the env reports none of them.

    Example:
        >>> import numpy as np
        >>> episode_success({"is_success": np.bool_(True)}), episode_success({"is_success": 0})
        (True, False)
        >>> episode_success({"success": True})  # gymnasium-robotics' Maze envs
        True
        >>> print(episode_success({"goal_reached": True}))  # no key it reads
        None
        >>> episode_success({"goal_reached": True}, success_key="goal_reached")
        True
    """
    for key in (DEFAULT_SUCCESS_KEYS if success_key is None else success_keys(success_key)):
        if key in info:
            return bool(info[key])
    return None


def budget_saved_by_success(lengths: Iterable[int], successes: Iterable[bool | None],
                            horizon: int, budget: int) -> float:
    """The share of the sample budget that successful episodes saved.

    ``sum(T - length) / budget`` over the episodes whose success is true (``T``:
    ``horizon``, the episode step limit); 0.0 for an empty budget. The rest of
    ``1 - samples_used / budget`` was saved by the other early ends (failures, and every end of
    an env that reports no success).

    Example (T = 10, budget 30: a success after 4 steps, a failure after 2, a truncation):
        >>> budget_saved_by_success([4, 2, 10], [True, False, None], horizon=10, budget=30)
        0.2
    """
    if not budget:
        return 0.0
    return sum(horizon - int(length) for length, success in zip(lengths, successes, strict=True)
               if success) / budget
