"""Confidence-Controlled Exploration for Stable-Baselines3 (optional extra ``cce-rl[sb3]``).

Stable-Baselines3 collects a fixed number of steps per update (``n_steps``, ``train_freq``)
and declined variable-length rollouts upstream (DLR-RM/stable-baselines3 #1059, #1273). These
classes make its algorithms honour the boundary flag of ``cce_wrappers`` instead: one update
per trajectory, at every ``info[TRAJECTORY_BOUNDARY]``, with the entropy of the actions the
env receives pushed to the wrapper after every update (``report_entropy``).

- On-policy (:class:`CCEPPO`, :class:`CCEA2C`; :class:`CCEOnPolicyMixin`): the rollout is
  the trajectory, in a rollout buffer cut to it.
- Off-policy (:class:`CCESAC`, :class:`CCETD3`; :class:`CCEOffPolicyMixin`): transitions go
  to the replay buffer every step; ``gradient_steps x n`` gradient steps run at each boundary
  after an ``n``-step trajectory.
- Save and load (:meth:`CCEPPO.load`, the same for all four): ``model.save(path)`` also
  records the boundary wrapper's settings and ``H_0``, and ``CCEPPO.load(path,
  env=fresh_env)`` puts them back, with the latest entropy, so that ``learn`` goes on at the
  saved K and ``H_0``; without an env the model loads for ``predict``. Like SB3's, ``load``
  unpickles code from the zip: never load a file you do not trust.

The two ``collect_rollouts`` overrides are adapted from Stable-Baselines3 2.9.2
(``OnPolicyAlgorithm`` and ``OffPolicyAlgorithm``; MIT License, Copyright (c) 2019 Antonin
Raffin), changed only where marked ``# CCE:``: bit-identity with plain SB3 at a fixed K
(``tests/test_sb3.py``) needs the very operations of its loop in its order, and SB3 offers no
hook to end a rollout at a flag. Everything else is SB3's own code, called, not copied.

The env must carry a ``ConfidenceControlledExploration`` or ``FixedTrajectoryLength``
wrapper (checked; SB3 adds ``Monitor`` and ``DummyVecEnv`` around it). :class:`CCEPPO` and
:class:`CCEA2C` also train on several sub-envs, whose wrappers then span episodes
(``boundary_at_episode_end=False``): all step K_c times together and one update trains on
the N x K_c transitions, SB3's ``n_steps`` with a variable length. :class:`CCESAC` and
:class:`CCETD3` take one env. See docs/sb3.md.

Example:
    >>> import gymnasium as gym
    >>> from cce_sb3 import CCEPPO
    >>> from cce_wrappers import ConfidenceControlledExploration
    >>> env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=20, alpha=400)
    >>> model = CCEPPO("MlpPolicy", env, n_epochs=2, seed=0, device="cpu").learn(200)
    >>> model.cce_updates  # 200 steps = 10 trajectories of k0 = 20 (K_c moves at episode ends)
    10
"""

from cce_sb3.off_policy import CCESAC, CCETD3, CCEOffPolicyMixin
from cce_sb3.on_policy import CCEA2C, CCEPPO, CCEOnPolicyMixin, VariableLengthRolloutBuffer

__all__ = [
    "CCEA2C",
    "CCEPPO",
    "CCESAC",
    "CCETD3",
    "CCEOffPolicyMixin",
    "CCEOnPolicyMixin",
    "VariableLengthRolloutBuffer",
]
