"""The paper's settings, each written once: Patel et al., "Confidence-Controlled Exploration:
Efficient Sparse-Reward Policy Learning for Robot Navigation" (arXiv 2306.06192), Table II of
its appendix (hyper-parameters), §III (eq. 5) and §IV (the Husky and PointMaze experiments,
Table I).

The training scripts' defaults are chosen to work on a user's own env, so the grid
(:mod:`cce_experiments.grid`) passes these explicitly; the report (:mod:`.verdicts`,
:mod:`.tables`) and the learning suite (:mod:`.suite`) read them from here. T is the
registered time limit of the env ids (``cce_envs``, the bottom layer, defines it).

Example:
    >>> HUSKY_K0["HuskyUneven"], ALPHA, HUSKY_T, EPISODES, EPISODES * HUSKY_T
    (200, 3200, 400, 150, 60000)
    >>> LEARNING_RATE["ppo"], NETWORK, ACTIVATION
    (0.0005, (64, 128, 512, 128, 64), 'relu')
    >>> POINTMAZE_T["cce/PointMazeLarge-v0"], POINTMAZE_ALPHA["cce/PointMazeLarge-v0"]
    (10000, 100000)
"""

from __future__ import annotations

import gymnasium as gym

import cce_envs  # noqa: F401 - registers the ids whose time limits are the paper's T

__all__ = [
    "ACTIVATION",
    "ALPHA",
    "EPISODES",
    "GRIDWORLD_ALPHA",
    "GRIDWORLD_EPISODES",
    "GRIDWORLD_K0",
    "HUSKY_FIXED_LENGTHS",
    "HUSKY_K0",
    "HUSKY_T",
    "HUSKY_TERRAINS",
    "LEARNING_RATE",
    "NETWORK",
    "PAPER_CLAIM",
    "PAPER_REFERENCE",
    "PAPER_TABLE",
    "POINTMAZE_ALPHA",
    "POINTMAZE_FIXED_LENGTHS",
    "POINTMAZE_K0",
    "POINTMAZE_LEARNING_RATE",
    "POINTMAZE_NETWORK",
    "POINTMAZE_SEEDS",
    "POINTMAZE_T",
]

# -- the Husky ------------------------------------------------------------------------------
#: CCE's k0 per terrain (the terrain is the env id without ``cce/``, ``Arrival`` and ``-v0``).
HUSKY_K0 = {"HuskyEven": 180, "HuskyUneven": 200}
#: The terrains, and the short name the report gives them.
HUSKY_TERRAINS = {"HuskyEven": "even", "HuskyUneven": "uneven"}
#: CCE's alpha (eq. 5): K_c = round(alpha - H_c / H_0 * (alpha - k0)).
ALPHA = 3200
#: T, the episode step limit: the registered time limit of every Husky id.
HUSKY_T: int = gym.spec("cce/HuskyEven-v0").max_episode_steps
#: E, the training episodes (budget E * T = 6.0e4 samples).
EPISODES = 150
#: Learning rate per algorithm.
LEARNING_RATE = {"reinforce": 1e-4, "ppo": 5e-4, "sac": 3e-4}
#: Hidden layers of actor and value networks, and their activation.
NETWORK = (64, 128, 512, 128, 64)
ACTIVATION = "relu"
#: The fixed-length baselines: fixed short, fixed long (and fixed long + max entropy).
HUSKY_FIXED_LENGTHS = (200, 300)

# -- PointMaze ------------------------------------------------------------------------------
POINTMAZE_K0 = 100
POINTMAZE_ALPHA = {"cce/PointMazeMedium-v0": 50_000, "cce/PointMazeLarge-v0": 100_000}
#: T per maze: the registered time limits (2000 Medium, 10000 Large).
POINTMAZE_T: dict[str, int] = {env_id: gym.spec(env_id).max_episode_steps
                               for env_id in POINTMAZE_ALPHA}
POINTMAZE_LEARNING_RATE = 0.01
POINTMAZE_NETWORK = (256, 256)
POINTMAZE_FIXED_LENGTHS = (100, 280)
POINTMAZE_SEEDS = 5  # "5 trials"

# -- the actor-critic gridworld ----------------------------------------------------------------
# The appendix names "CCE with Actor-Critic (AC) in 2D gridworld" and gives no settings; these
# are the authors' public code's, as its description gives them (T = 200: the registered
# limit of cce/GridWorld5x5-v0). The episode count is the round's (docs/beyond-the-paper.md).
GRIDWORLD_K0 = 4
GRIDWORLD_ALPHA = 20
GRIDWORLD_EPISODES = 350

# -- the headline table -----------------------------------------------------------------------
#: The paper's Table I (REINFORCE, 100 simulated trials): SR %, PL m, EC.
PAPER_TABLE = {
    ("HuskyEven", "fixed-300-maxent"): (58, 22.47, None),
    ("HuskyEven", "fixed-200"): (32, 25.58, None),
    ("HuskyEven", "fixed-300"): (65, 18.75, None),
    ("HuskyEven", "cce"): (84, 11.62, None),
    ("HuskyUneven", "ego-graph"): (54, 20.36, 2.189),
    ("HuskyUneven", "fixed-300-maxent"): (28, 41.32, 3.163),
    ("HuskyUneven", "fixed-200"): (8, 9.25, 3.116),
    ("HuskyUneven", "fixed-300"): (31, 32.44, 2.236),
    ("HuskyUneven", "cce"): (72, 16.28, 1.985),
}

# -- the claim the replication tests ----------------------------------------------------------
#: How the results page names the paper.
PAPER_REFERENCE = "Patel et al., arXiv 2306.06192"
#: The paper's central claim, in its abstract's words.
PAPER_CLAIM = ('CCE "improves sample efficiency in RL-based robotic navigation without modifying '
               'the reward function", with "an 18% higher success rate, 20-38% shorter paths, '
               'and 9.32% lower elevation costs" than fixed-length and max-entropy baselines.')
