"""How an episode ended, read from the ``info`` of its last step, and the budget it saved.

The one documented key is ``info["is_success"]`` (the gymnasium-robotics and
Stable-Baselines3 convention): an env whose episodes can reach a goal puts a bool there. This
module knows no env's own info layout. One definition shared by the wrappers' sample
accounting (:attr:`~cce_wrappers.TrajectoryBoundaryWrapper.budget_saved_by_success`), the
training summaries (:mod:`cce_experiments.formats`) and the report. Imports nothing beyond the
standard library.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["budget_saved_by_success", "episode_success"]


def episode_success(info: Mapping[str, Any]) -> bool | None:
    """Whether the episode that ended with this step's ``info`` reached its goal.

    Reads ``info["is_success"]``; returns ``None`` when the env reports none.

    Example:
        >>> import numpy as np
        >>> episode_success({"is_success": np.bool_(True)}), episode_success({"is_success": 0})
        (True, False)
        >>> print(episode_success({"success": True}))  # no other key counts
        None
    """
    if "is_success" in info:
        return bool(info["is_success"])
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
