"""CCE for Stable-Baselines3's on-policy algorithms (PPO, A2C): one rollout per trajectory.

A rollout is exactly the transitions between two trajectory boundaries: collection stops at
the first step whose ``info[TRAJECTORY_BOUNDARY]`` is True, the rollout buffer is cut to
those transitions, and ``train()`` runs on them (paper: "PPO adaptively changes the size of
its buffer" with K_c). With several sub-envs, in the mode where trajectories span episodes,
the rollout is K_c steps of every sub-env (:class:`CCEOnPolicyMixin`). Everything else is
Stable-Baselines3's own code path, so at a fixed length K the parameters are bit-identical to
plain SB3 with ``n_steps=K``, at one env or several (tests/test_sb3.py,
tests/test_sb3_vector.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv

from cce_sb3._common import (
    CCEMixin,
    boundary_flag,
    check_observation_space,
    flat_box_bounds,
)
from cce_wrappers.entropy import clipped_gaussian_entropy, tanh_gaussian_entropy
from cce_wrappers.keys import TRAJECTORY_LENGTH

__all__ = ["CCEA2C", "CCEPPO", "CCEOnPolicyMixin", "VariableLengthRolloutBuffer"]

_ARRAYS = ("observations", "actions", "rewards", "returns", "episode_starts", "values",
           "log_probs", "advantages")


class VariableLengthRolloutBuffer(RolloutBuffer):
    """A ``RolloutBuffer`` that grows as needed and is cut to the transitions collected.

    ``buffer_size`` is only the initial capacity: :meth:`add` doubles the arrays when they
    are full (the capacity is kept for later rollouts), and :meth:`cut` ends the rollout at
    the transitions added, after which SB3's ``compute_returns_and_advantage`` and ``get``
    see a buffer of exactly that size.

    Example:
        >>> import numpy as np, torch as th
        >>> from gymnasium import spaces
        >>> box = spaces.Box(-1.0, 1.0, (2,))
        >>> buffer = VariableLengthRolloutBuffer(2, box, box, device="cpu")
        >>> for _ in range(3):  # one more than the initial capacity
        ...     buffer.add(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1), np.zeros(1),
        ...                th.zeros(1), th.zeros(1))
        >>> buffer.cut()
        >>> buffer.buffer_size, buffer.full, buffer.rewards.shape
        (3, True, (3, 1))
    """

    def __init__(self, buffer_size: int, *args: Any, **kwargs: Any) -> None:
        self.capacity = buffer_size
        super().__init__(buffer_size, *args, **kwargs)

    def reset(self) -> None:
        self.buffer_size = self.capacity
        super().reset()

    def add(self, *args: Any, **kwargs: Any) -> None:
        if self.pos == self.buffer_size:
            self._grow()
        super().add(*args, **kwargs)

    def _grow(self) -> None:
        size = 2 * self.buffer_size
        for name in _ARRAYS:
            old = getattr(self, name)
            new = np.zeros((size, *old.shape[1:]), dtype=old.dtype)
            new[: self.buffer_size] = old
            setattr(self, name, new)
        self.buffer_size = self.capacity = size
        self.full = False

    def cut(self) -> None:
        """End the rollout here: the buffer becomes exactly the transitions added."""
        if self.pos == 0:
            raise RuntimeError("cannot cut an empty rollout buffer")
        for name in _ARRAYS:
            setattr(self, name, getattr(self, name)[: self.pos])
        self.buffer_size = self.pos
        self.full = True


class CCEOnPolicyMixin(CCEMixin):
    """Makes an SB3 on-policy algorithm update once per trajectory, at every boundary flag.

    Mix in before the algorithm (``class CCEPPO(CCEOnPolicyMixin, PPO)``). Per rollout:

    - **Length.** Collection stops at the first flagged step; the buffer is cut to it.
    - **Bootstrapping** is SB3's own: at a cut the last transition bootstraps from
      ``V(s_next)`` (``compute_returns_and_advantage`` with ``dones=False``); at a truncation
      SB3 adds ``gamma * V(terminal_observation)`` to the reward; at a termination there is
      none.
    - **Entropy.** After every ``train()`` the entropy of the actions the env receives
      (:meth:`policy_entropy`) is averaged over the probe states (a seeded reservoir of up to
      ``probe_states`` observations the policy acted on) and pushed with ``report_entropy``.
      Before the first update, while a CCE wrapper has no ``H_0`` yet, the initial policy's
      entropy over the first rollout's states is reported as ``H_0``.

    Probe states are observations as the policy saw them (after ``VecNormalize``, if any,
    with the statistics of the time), of every sub-env.

    **Several envs** (``n_envs > 1``) take SB3's own ``n_steps`` semantics with a variable
    length: every sub-env's wrapper must span episodes (``boundary_at_episode_end=False``, the
    same settings in all; checked), the entropy is pushed to all of them, so one K_c holds
    for all; the N sub-envs step K_c times together, and one update trains on the N x K_c
    transitions, each sub-env bootstrapped at the cut, with episodes ending inside the
    rollout and autoresetting as in SB3. Sub-envs whose flags disagree at a step raise
    ``RuntimeError``. The default mode (the paper's Algorithm 1, a boundary at every episode
    end) is refused with several envs: there a boundary is one sub-env's episode end, at a
    step of its own, and a cut there would end the other sub-envs' trajectories short.

    Attributes set for inspection: ``cce_updates`` (updates made), ``last_entropy`` (the last
    estimate reported), ``next_trajectory_length`` (the wrapper's answer to it),
    ``last_rollout_size``. The logger gets ``cce/*`` keys.
    """

    rollout_buffer: VariableLengthRolloutBuffer
    _cce_parallel = True

    def policy_entropy(self, observations: np.ndarray) -> np.ndarray:
        """Per-state entropy of the actions the env receives, shape ``(n,)``.

        Box actions: SB3 clips the Gaussian sample to the box, so this is the clipped
        Gaussian's entropy (``cce_wrappers.clipped_gaussian_entropy``, in env units: it falls
        when the mean saturates, whatever the std); with ``squash_output`` (gSDE) the
        tanh-Gaussian's, scaled to the box. A box of any shape counts as its flattened
        dimensions, as SB3's distributions hold it, and the entropy is their sum. Discrete,
        MultiDiscrete and MultiBinary spaces: the exact (joint) entropy of the distribution.
        Override for other policies.
        """
        with th.no_grad():
            distribution = self.policy.get_distribution(obs_as_tensor(observations, self.device))
        if not isinstance(self.action_space, spaces.Box):
            return distribution.entropy().cpu().numpy()
        normal = distribution.distribution  # the Gaussian before the clip or the squash
        mean = normal.loc.cpu().numpy()
        log_std = np.broadcast_to(normal.scale.log().cpu().numpy(), mean.shape)
        low, high = flat_box_bounds(self.action_space)
        if self.policy.squash_output:
            return tanh_gaussian_entropy(mean, log_std, action_scale=(high - low) / 2)
        return clipped_gaussian_entropy(mean, log_std, low=low, high=high)

    def train(self) -> None:
        self._cce_train(super().train)

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """SB3 2.9.2's ``OnPolicyAlgorithm.collect_rollouts``, stopped at the first boundary.

        ``n_rollout_steps`` is ignored: the boundary wrapper sets the length. Changes from
        SB3's loop are marked ``# CCE:``.
        """
        assert self._last_obs is not None, "No previous observation was provided"
        self.policy.set_training_mode(False)

        n_steps = 0
        rollout_buffer.reset()
        if self.use_sde:
            self.policy.reset_noise(env.num_envs)

        callback.on_rollout_start()

        at_boundary = False
        while not at_boundary:  # CCE: not `n_steps < n_rollout_steps`
            if self.use_sde and self.sde_sample_freq > 0 and n_steps % self.sde_sample_freq == 0:
                self.policy.reset_noise(env.num_envs)

            with th.no_grad():
                obs_tensor = obs_as_tensor(self._last_obs, self.device)
                actions, values, log_probs = self.policy(obs_tensor)
            actions = actions.cpu().numpy()

            clipped_actions = actions
            if isinstance(self.action_space, spaces.Box):
                if self.policy.squash_output:
                    clipped_actions = self.policy.unscale_action(clipped_actions)
                else:
                    clipped_actions = np.clip(actions, self.action_space.low,
                                              self.action_space.high)

            new_obs, rewards, dones, infos = env.step(clipped_actions)
            self.num_timesteps += env.num_envs

            callback.update_locals(locals())
            if not callback.on_step():
                return False

            self._update_info_buffer(infos, dones)
            n_steps += 1

            if isinstance(self.action_space, spaces.Discrete):
                actions = actions.reshape(-1, 1)

            # Truncation: bootstrap with the value of the true last observation (SB3 #633).
            for idx, done in enumerate(dones):
                if (
                    done
                    and infos[idx].get("terminal_observation") is not None
                    and infos[idx].get("TimeLimit.truncated", False)
                ):
                    terminal_obs = self.policy.obs_to_tensor(infos[idx]["terminal_observation"])[0]
                    with th.no_grad():
                        terminal_value = self.policy.predict_values(terminal_obs)[0]
                    rewards[idx] += self.gamma * terminal_value

            self._cce.observe(self._last_obs)  # CCE: probe states are the states acted on
            rollout_buffer.add(
                self._last_obs, actions, rewards, self._last_episode_starts, values, log_probs,
            )
            self._last_obs = new_obs
            self._last_episode_starts = dones
            at_boundary = boundary_flag(infos)  # CCE

        rollout_buffer.cut()  # CCE: the rollout is this trajectory
        self.last_rollout_size = n_steps
        self.logger.record("cce/rollout_size", n_steps)
        self.logger.record("cce/trajectory_length", infos[0].get(TRAJECTORY_LENGTH))

        with th.no_grad():
            # A cut (no done) bootstraps from V(s_next); after a done SB3 masks it out.
            values = self.policy.predict_values(obs_as_tensor(new_obs, self.device))

        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)

        callback.update_locals(locals())
        callback.on_rollout_end()
        return True


def _on_policy_kwargs(learner: str, env: Any, kwargs: dict[str, Any], capacity: int
                      ) -> dict[str, Any]:
    # Before SB3 builds its buffer, which would fail on a Dict space less clearly.
    check_observation_space(getattr(env, "observation_space", None), learner)
    if "n_steps" in kwargs:
        raise TypeError(
            f"{learner} takes no n_steps: its rollouts are the trajectories the boundary "
            "wrapper flags (wrap the env in FixedTrajectoryLength(env, k) for a fixed length)"
        )
    buffer_class = kwargs.get("rollout_buffer_class")
    if buffer_class is None:
        kwargs["rollout_buffer_class"] = VariableLengthRolloutBuffer
    elif not issubclass(buffer_class, VariableLengthRolloutBuffer):
        raise TypeError(f"{learner} needs a rollout_buffer_class derived from "
                        f"VariableLengthRolloutBuffer, got {buffer_class!r}")
    # The initial capacity only; the buffer grows to the longest trajectory.
    return {"n_steps": capacity, **kwargs}


class CCEPPO(CCEOnPolicyMixin, PPO):
    """SB3's PPO with one update (``n_epochs`` of minibatches) per CCE trajectory.

    Takes PPO's keyword arguments except ``n_steps``, plus ``probe_states`` (reservoir
    capacity, default 256) and ``probe_seed``. One change of default: ``normalize_advantage``
    is False. Every episode end is a boundary (in the default mode), so PPO meets many short
    or reward-free trajectories; per-minibatch normalisation turns a 2-step rollout's
    advantages into +-1 and an all-zero-reward rollout's critic noise into unit-scale
    gradients (measured in this project: PPO with normalised advantages on all-zero rewards
    collapsed its entropy from 2.84 to 1.45 before it ever reached a sparse goal). Pass True
    to get SB3's; the comparisons with plain SB3 pass the same value to both.

    Example:
        >>> import gymnasium as gym
        >>> from cce_sb3 import CCEPPO
        >>> from cce_wrappers import ConfidenceControlledExploration
        >>> env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=50, alpha=400)
        >>> model = CCEPPO("MlpPolicy", env, n_epochs=1, seed=0, device="cpu")
        >>> _ = model.learn(total_timesteps=100)
        >>> model.cce_updates, model.last_rollout_size  # two trajectories of k0 = 50 steps
        (2, 50)

    Four envs whose trajectories span episodes: each rollout is K steps of all four.

        >>> from stable_baselines3.common.env_util import make_vec_env
        >>> from cce_wrappers import FixedTrajectoryLength
        >>> envs = make_vec_env(lambda: FixedTrajectoryLength(
        ...     gym.make("Pendulum-v1"), k=50, boundary_at_episode_end=False), n_envs=4)
        >>> model = CCEPPO("MlpPolicy", envs, n_epochs=1, seed=0, device="cpu").learn(400)
        >>> model.cce_updates, model.rollout_buffer.rewards.shape  # 2 rollouts of 50 x 4
        (2, (50, 4))
    """

    def __init__(
        self,
        policy: str | type,
        env: Any,
        *,
        normalize_advantage: bool = False,
        probe_states: int = 256,
        probe_seed: int = 0,
        **kwargs: Any,
    ) -> None:
        kwargs = _on_policy_kwargs(type(self).__name__, env, kwargs, kwargs.get("batch_size", 64))
        super().__init__(policy, env, normalize_advantage=normalize_advantage, **kwargs)
        self._cce_init(probe_states, probe_seed)


class CCEA2C(CCEOnPolicyMixin, A2C):
    """SB3's A2C with one gradient step per CCE trajectory (A2C's own default
    ``normalize_advantage=False`` is kept). Takes A2C's keyword arguments except ``n_steps``,
    plus ``probe_states`` and ``probe_seed``.

    Example:
        >>> import gymnasium as gym
        >>> from cce_sb3 import CCEA2C
        >>> from cce_wrappers import FixedTrajectoryLength
        >>> model = CCEA2C("MlpPolicy", FixedTrajectoryLength(gym.make("Pendulum-v1"), k=40),
        ...                seed=0, device="cpu").learn(total_timesteps=200)
        >>> model.cce_updates  # 200 steps = 5 trajectories of 40
        5
    """

    def __init__(
        self,
        policy: str | type,
        env: Any,
        *,
        probe_states: int = 256,
        probe_seed: int = 0,
        **kwargs: Any,
    ) -> None:
        kwargs = _on_policy_kwargs(type(self).__name__, env, kwargs, 256)
        super().__init__(policy, env, **kwargs)
        self._cce_init(probe_states, probe_seed)
