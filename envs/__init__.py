"""Environments of the CCE paper, registered with Gymnasium on import.

=============================== ============================================== ===========
id                              environment                                    time limit
=============================== ============================================== ===========
``cce/HuskyEven-v0``            :class:`~cce_envs.husky.HuskyNavigationEnv`,   400
                                ``terrain="even"``
``cce/HuskyUneven-v0``          :class:`~cce_envs.husky.HuskyNavigationEnv`,   400
                                ``terrain="uneven"``
``cce/HuskyEvenArrival-v0``     the same, ``terrain="even"``,                  400
                                ``reward="arrival"`` (arriving pays: not the
                                paper's reward: docs/environments.md)
``cce/HuskyUnevenArrival-v0``   the same, ``terrain="uneven"``,                400
                                ``reward="arrival"``
``cce/PointMazeMedium-v0``      :class:`~cce_envs.pointmaze.PointMazeEnv`,     2000
                                ``maze="medium"``
``cce/PointMazeLarge-v0``       :class:`~cce_envs.pointmaze.PointMazeEnv`,     10000
                                ``maze="large"``
``cce/PointGoal-v0``            :class:`~cce_envs.sparse_goals.PointGoalEnv`   200
                                (the learning suite, not the paper's)
``cce/PointGoalAxis-v0``        :class:`~cce_envs.sparse_goals.PointGoalEnv`,  200
                                ``angle=0`` (the learning suite)
``cce/LineGoal-v0``             :class:`~cce_envs.sparse_goals.LineGoalEnv`    100
                                (the learning suite)
``cce/PointMazeUMaze-v0``       :class:`~cce_envs.sparse_goals.PointUMazeEnv`  300
                                (the learning suite)
``cce/GridWorld5x5-v0``         :class:`~cce_envs.gridworld.GridWorldEnv`      200
                                (the paper's actor-critic gridworld)
``cce/DoorKey5x5Flat-v0``       MiniGrid's ``MiniGrid-DoorKey-5x5-v0`` in its  250
                                ``FlatObsWrapper``, as the SB3 zoo trains it
                                (:func:`~cce_envs.external.minigrid_flat`)
=============================== ============================================== ===========

The time limits are the paper's T (the learning suite's envs and DoorKey are not the paper's).
The Husky ids count their arrival bonus to the time limit they are made with:
``gym.make("cce/HuskyEvenArrival-v0", max_episode_steps=50)`` counts to 50 (their specs list
:class:`~cce_envs.husky.TimeLimitHorizon`, which ``gym.make`` applies outside the
``TimeLimit``).
``gym.make("cce_envs:cce/HuskyEven-v0")`` imports this package first, so no explicit import
is needed. Importing it loads neither PyBullet nor MuJoCo: the entry points are strings.

Example:
    >>> import gymnasium as gym
    >>> import cce_envs
    >>> gym.spec("cce/HuskyUneven-v0").max_episode_steps
    400
"""

from gymnasium.envs.registration import WrapperSpec, register, registry

from cce_envs.terrain import TEST_TERRAIN_SEEDS, TRAIN_TERRAIN_SEEDS, is_test_terrain_seed

__all__ = ["ENV_IDS", "HUSKY_T", "TEST_TERRAIN_SEEDS", "TRAIN_TERRAIN_SEEDS",
           "is_test_terrain_seed"]

#: The paper's T on the Husky: the registered time limit of every Husky id (the one place it
#: is written; ``cce_envs.husky.PAPER_HORIZON`` and ``cce_experiments.paper`` read it).
HUSKY_T = 400

_ENVS = {
    "cce/HuskyEven-v0": ("cce_envs.husky:HuskyNavigationEnv", {"terrain": "even"}, HUSKY_T),
    "cce/HuskyUneven-v0": ("cce_envs.husky:HuskyNavigationEnv", {"terrain": "uneven"}, HUSKY_T),
    "cce/HuskyEvenArrival-v0": (
        "cce_envs.husky:HuskyNavigationEnv", {"terrain": "even", "reward": "arrival"}, HUSKY_T
    ),
    "cce/HuskyUnevenArrival-v0": (
        "cce_envs.husky:HuskyNavigationEnv", {"terrain": "uneven", "reward": "arrival"}, HUSKY_T
    ),
    "cce/PointMazeMedium-v0": ("cce_envs.pointmaze:PointMazeEnv", {"maze": "medium"}, 2000),
    "cce/PointMazeLarge-v0": ("cce_envs.pointmaze:PointMazeEnv", {"maze": "large"}, 10_000),
    "cce/PointGoal-v0": ("cce_envs.sparse_goals:PointGoalEnv", {}, 200),
    # The goal on the x axis: no saturated action reaches it, the y-action must stay near 0.
    "cce/PointGoalAxis-v0": ("cce_envs.sparse_goals:PointGoalEnv", {"angle": 0.0}, 200),
    "cce/LineGoal-v0": ("cce_envs.sparse_goals:LineGoalEnv", {}, 100),
    "cce/PointMazeUMaze-v0": ("cce_envs.sparse_goals:PointUMazeEnv", {}, 300),
    "cce/GridWorld5x5-v0": ("cce_envs.gridworld:GridWorldEnv", {"size": 5}, 200),
    "cce/DoorKey5x5Flat-v0": ("cce_envs.external:minigrid_flat", {}, 250),
}
ENV_IDS = tuple(_ENVS)
"""The ids registered by this package."""

# The Husky learns its time limit from this wrapper, which gym.make applies right outside the
# TimeLimit: the env is built before the TimeLimit, and its own spec says max_episode_steps=None,
# so without it reward="arrival" would count its bonus to 400 whatever max_episode_steps is.
_HORIZON_FROM_TIME_LIMIT = WrapperSpec(
    name="TimeLimitHorizon", entry_point="cce_envs.husky:TimeLimitHorizon", kwargs={}
)

for _id, (_entry_point, _kwargs, _steps) in _ENVS.items():
    if _id not in registry:  # re-importing (e.g. importlib.reload) must not warn
        _wrappers = (_HORIZON_FROM_TIME_LIMIT,) if _entry_point.startswith("cce_envs.husky:") \
            else ()
        register(id=_id, entry_point=_entry_point, kwargs=_kwargs, max_episode_steps=_steps,
                 additional_wrappers=_wrappers)
