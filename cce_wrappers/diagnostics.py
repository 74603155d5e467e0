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

    Example (``T = 200``; with ``H_0`` given, a first entropy of a tenth of it gives
    ``K_c = 362``):
        >>> import warnings
        >>> import gymnasium as gym
        >>> from cce_wrappers import ConfidenceControlledExploration
        >>> env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=20, alpha=400,
        ...                                       initial_entropy=2.0)
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("always")
        ...     env.report_entropy(0.2)
        362
        >>> print(caught[0].message)  # doctest: +ELLIPSIS
        CCE cannot vary K here: the first entropy report gives K_c=362 >= T=200, so every ...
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

    Example (a ``TimeLimit`` of 5 steps outside a wrapper with ``K = 3``: steps 4 and 5 of
    every episode get no boundary):
        >>> import warnings
        >>> import gymnasium as gym
        >>> from cce_wrappers import FixedTrajectoryLength
        >>> env = gym.wrappers.TimeLimit(
        ...     FixedTrajectoryLength(gym.make("Pendulum-v1").unwrapped, k=3), 5)
        >>> _ = env.reset(seed=0)
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("always")
        ...     while not env.step(env.action_space.sample())[3]:
        ...         pass
        ...     _ = env.reset()
        >>> print(caught[0].message)  # doctest: +ELLIPSIS
        reset() abandoned an episode 2 steps into a trajectory, so those steps got no ...
    """
