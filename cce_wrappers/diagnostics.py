"""The warnings the wrappers give once, where a run would go on but not as the user meant.

Both are :class:`UserWarning` subclasses, so that a user who means it can silence exactly one
of them, e.g. ``warnings.simplefilter("ignore", AbandonedTrajectoryWarning)`` for a learner
that resets early on purpose, or turn one into an error (``"error"``) in a test.

Example:
    >>> import warnings
    >>> import gymnasium as gym
    >>> from cce_wrappers import ConfidenceControlledExploration, ConstantTrajectoryLengthWarning
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     _ = ConfidenceControlledExploration(gym.make("CartPole-v1"), k0=500, alpha=1000)
    >>> [type(w.message).__name__ for w in caught]
    ['ConstantTrajectoryLengthWarning']
"""

from __future__ import annotations

__all__ = ["AbandonedTrajectoryWarning", "ConstantTrajectoryLengthWarning"]


class ConstantTrajectoryLengthWarning(UserWarning):
    """CCE cannot vary K: every trajectory is a whole episode (one update per episode).

    Given once per wrapper, only when every episode end is a boundary (the default,
    ``boundary_at_episode_end=True``) and the step limit ``T`` is known, in one of two cases:

    - at construction, when ``k0 >= T``: every length the schedule gives is ``>= k0``, so no
      trajectory is cut before its episode ends;
    - at the first entropy report (pushed or measured), when the ``K_c`` it gives is already
      ``>= T``. Without ``initial_entropy`` that first report is ``H_0`` and gives ``k0``, so
      this is the first case again; with it, a first ``K_c >= T`` means that every lower
      entropy (K is non-increasing in the entropy, and a learning policy's entropy falls) gives
      ``K_c >= T`` too: K could only stay at ``T``.

    When trajectories span episodes (``boundary_at_episode_end=False``, and the vector
    wrappers), a K above ``T`` is a rollout over several episodes, so neither case warns.
    The fix: ``k0`` well below ``T``, e.g. ``schedule_for_horizon(T)``.
    """


class AbandonedTrajectoryWarning(UserWarning):
    """A ``reset`` abandoned an episode in mid-trajectory: its last steps got no boundary.

    Given once per wrapper, only when every episode end is a boundary (the default): the steps
    since the last boundary belong to no update, so a learner that updates on the flag drops
    them. The usual cause is a ``TimeLimit`` (or another wrapper that ends episodes) *outside*
    the boundary wrapper: it truncates episodes the wrapper never sees end. The fix is to put
    the limit inside (``gym.make(env_id, max_episode_steps=T)`` wrapped by the boundary
    wrapper; ``gym.make(env.spec)`` rebuilds a stack in that order), which
    :func:`~cce_wrappers.check_wrapper_order` checks. A learner that resets early on purpose
    may silence it.
    """
