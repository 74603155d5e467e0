"""The keys the wrappers write into ``info``: defined once, used by every reader and writer.

===================== ========= ======================================================
constant              type      meaning
===================== ========= ======================================================
TRAJECTORY_BOUNDARY   ``bool``  True at the K-th step of a trajectory and, under
                                Algorithm 1 (the default), at the last step of an
                                episode: the learner updates here
TRAJECTORY_LENGTH     ``int``   the K in force for the current trajectory
POLICY_ENTROPY        ``float`` the entropy recorded for it; absent until the first
                                report
===================== ========= ======================================================

A single-env wrapper writes them into each step's ``info`` (``reset``'s gets the last two);
on the sub-envs of a vector env gymnasium batches them into arrays with ``_key`` masks
(read the flag with :func:`~cce_wrappers.trajectory_boundaries`). A vector wrapper writes
one plain python value per key into ``infos``, for all sub-envs at once.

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
