"""The keys the wrappers write into ``info``: defined once, used by every reader and writer.

===================== ========= ======================================================
constant              type      meaning
===================== ========= ======================================================
TRAJECTORY_BOUNDARY   ``bool``  True at the K-th step of a trajectory and at the last
                                step of an episode: the learner updates here
TRAJECTORY_LENGTH     ``int``   the K in force for the current trajectory
POLICY_ENTROPY        ``float`` the entropy that chose that K; absent until the first
                                report
===================== ========= ======================================================

Example:
    >>> from cce_wrappers import TRAJECTORY_BOUNDARY
    >>> TRAJECTORY_BOUNDARY
    'trajectory_boundary'
"""

from __future__ import annotations

__all__ = ["POLICY_ENTROPY", "TRAJECTORY_BOUNDARY", "TRAJECTORY_LENGTH"]

TRAJECTORY_BOUNDARY = "trajectory_boundary"
TRAJECTORY_LENGTH = "trajectory_length"
POLICY_ENTROPY = "policy_entropy"
