"""How an episode ended, read from the ``info`` of its last step.

One definition shared by the wrappers' sample accounting
(:attr:`~cce_wrappers.TrajectoryBoundaryWrapper.budget_saved_by_success`), the training
summaries (:mod:`cce_wrappers.checkpoint`) and the report. Imports nothing beyond the
standard library.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["episode_success"]


def episode_success(info: Mapping[str, Any]) -> bool | None:
    """Whether the episode that ended with this step's ``info`` reached its goal.

    Reads ``info["navigation"]["success"]`` (Husky), then ``info["is_success"]``, then
    ``info["success"]`` (PointMaze-style); returns ``None`` when the env reports none.

    Example:
        >>> import numpy as np
        >>> episode_success({"navigation": {"success": True, "flipped": False}})
        True
        >>> episode_success({"is_success": np.bool_(False)}), episode_success({})
        (False, None)
    """
    navigation = info.get("navigation")
    if isinstance(navigation, Mapping) and "success" in navigation:
        return bool(navigation["success"])
    for key in ("is_success", "success"):
        if key in info:
            return bool(info[key])
    return None
