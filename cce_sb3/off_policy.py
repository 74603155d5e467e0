"""CCE for Stable-Baselines3's off-policy algorithms (SAC, TD3): updates held to boundaries.

Transitions go to SB3's replay buffer at every step, as usual; the gradient steps are held
back until a trajectory boundary, and then ``gradient_steps x n`` of them run, ``n`` being the
trajectory's length: the same number of gradient steps per sample as SB3's ``train_freq=1``,
batched at the flags. The replay buffer is SB3's, unchanged (``buffer_size``): CCE acts on
SAC through when the updates happen (how stale the acting policy is) and the samples a
confident policy leaves unused. At a fixed length K the parameters are bit-identical to
plain SB3 with ``train_freq=K, gradient_steps=-1`` (tests/test_sb3.py): for any K when the
trajectories span episodes (``boundary_at_episode_end=False``; SB3's ``train_freq`` also
counts steps across episode ends), for K dividing the episodes' length in the default mode.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise
from stable_baselines3.common.type_aliases import RolloutReturn, TrainFreq
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv

from cce_sb3._common import (
    CCEMixin,
    boundary_flag,
    flat_box_bounds,
)
from cce_wrappers.entropy import clipped_gaussian_entropy, tanh_gaussian_entropy
from cce_wrappers.keys import TRAJECTORY_LENGTH

__all__ = ["CCESAC", "CCETD3", "CCEOffPolicyMixin"]


class CCEOffPolicyMixin(CCEMixin):
    """Makes an SB3 off-policy algorithm train only at trajectory boundaries.

    Mix in before the algorithm (``class CCESAC(CCEOffPolicyMixin, SAC)``). Collection
    stops at the first flagged step; SB3's ``learn`` then calls ``train`` with the
    trajectory's ``n`` steps, and ``gradient_steps`` (per env step, default 1) times ``n``
    gradient steps run, once ``learning_starts`` is passed, as in SB3. After every update the
    entropy of the actions the env receives (:meth:`policy_entropy`), averaged over a seeded
    reservoir of up to ``probe_states`` observations the policy acted on, is pushed with
    ``report_entropy``; before the first update, while a CCE wrapper has no ``H_0`` yet, the
    initial policy's entropy is reported as ``H_0``. Bootstrapping is SB3's: the replay
    buffer stores each transition with ``done = terminated`` only (``handle_timeout_termination``)
    and the critic target bootstraps from the next state; a cut is not an episode end at all.

    **One env only** (``n_envs > 1`` is refused): SB3's off-policy learners take one step in
    every sub-env per update cycle and train on the replay buffer, not on the rollout, so
    whether K should count vector steps or transitions between updates is a design choice
    this adapter does not make. Trajectories that span episodes
    (``boundary_at_episode_end=False``) work with the one env. For parallel envs use
    :class:`~cce_sb3.CCEPPO` or :class:`~cce_sb3.CCEA2C`.

    Attributes set for inspection: ``cce_updates``, ``last_entropy``,
    ``next_trajectory_length``, ``last_rollout_size``; the logger gets ``cce/*`` keys.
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
        kwargs, self.cce_gradient_steps = _off_policy_kwargs(type(self).__name__, kwargs)
        super().__init__(policy, env, **kwargs)  # type: ignore[call-arg]
        self._cce_init(probe_states, probe_seed)

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        # SB3's learn() passes the trajectory's n steps (self.gradient_steps is -1, see
        # _off_policy_kwargs); the user's gradient_steps is per env step.
        steps = gradient_steps * self.cce_gradient_steps
        if steps <= 0:
            return
        self._cce_train(functools.partial(super().train, gradient_steps=steps,
                                          batch_size=batch_size))

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """SB3 2.9.2's ``OffPolicyAlgorithm.collect_rollouts``, stopped at the first boundary.

        ``train_freq`` is ignored: the boundary wrapper sets the length. Changes from SB3's
        loop are marked ``# CCE:``.
        """
        self.policy.set_training_mode(False)
        num_collected_steps, num_collected_episodes = 0, 0
        assert isinstance(env, VecEnv), "You must pass a VecEnv"
        if self.use_sde:
            self.actor.reset_noise(env.num_envs)

        callback.on_rollout_start()
        continue_training = True
        at_boundary = False
        while not at_boundary:  # CCE: not `should_collect_more_steps(train_freq, ...)`
            if (self.use_sde and self.sde_sample_freq > 0
                    and num_collected_steps % self.sde_sample_freq == 0):
                self.actor.reset_noise(env.num_envs)

            actions, buffer_actions = self._sample_action(learning_starts, action_noise,
                                                          env.num_envs)
            self._cce.observe(self._last_obs)  # CCE: probe states are the states acted on
            new_obs, rewards, dones, infos = env.step(actions)

            self.num_timesteps += env.num_envs
            num_collected_steps += 1

            callback.update_locals(locals())
            if not callback.on_step():
                return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes,
                                     continue_training=False)

            self._update_info_buffer(infos, dones)
            self._store_transition(replay_buffer, buffer_actions, new_obs, rewards, dones,
                                   infos)
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            self._on_step()

            for idx, done in enumerate(dones):
                if done:
                    num_collected_episodes += 1
                    self._episode_num += 1
                    if action_noise is not None:
                        kwargs = dict(indices=[idx]) if env.num_envs > 1 else {}
                        action_noise.reset(**kwargs)
                    if log_interval is not None and self._episode_num % log_interval == 0:
                        self.dump_logs()
            at_boundary = boundary_flag(infos)  # CCE

        self.last_rollout_size = num_collected_steps
        self.logger.record("cce/rollout_size", num_collected_steps)
        self.logger.record("cce/trajectory_length", infos[0].get(TRAJECTORY_LENGTH))
        callback.on_rollout_end()
        return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes,
                             continue_training)


def _off_policy_kwargs(learner: str, kwargs: dict[str, Any]) -> tuple[dict[str, Any], int]:
    if "train_freq" in kwargs:
        raise TypeError(
            f"{learner} takes no train_freq: it trains at the trajectory boundaries the "
            "wrapper flags (wrap the env in FixedTrajectoryLength(env, k) for every k steps)"
        )
    per_step = kwargs.pop("gradient_steps", 1)
    if isinstance(per_step, bool) or not isinstance(per_step, int):
        raise TypeError(f"gradient_steps must be an int, got {per_step!r}")
    # -1 (SB3: as many as env steps) is 1 per env step here.
    per_step = 1 if per_step < 0 else per_step
    # gradient_steps=-1 makes SB3's learn() pass the trajectory's length to train().
    return {**kwargs, "train_freq": (1, "step"), "gradient_steps": -1}, per_step


class CCESAC(CCEOffPolicyMixin, SAC):
    """SB3's SAC with its gradient steps held back to CCE's trajectory boundaries.

    Takes SAC's keyword arguments except ``train_freq``; ``gradient_steps`` counts per env
    step (default 1: ``n`` gradient steps after an ``n``-step trajectory). Plus
    ``probe_states`` (reservoir capacity, default 256) and ``probe_seed``.

    The entropy reported is the tanh-Gaussian's in env units (the squash, then the scaling to
    the action box), ``cce_wrappers.tanh_gaussian_entropy``: exact Gaussian part plus a
    seeded Monte-Carlo log-Jacobian. SAC's log-std is clamped to [-20, 2] only, so the
    entropy can rise above ``H_0`` early on, and it falls below 0 as SAC nears its
    target entropy (``-dim(A)``, in the [-1, 1] box): give the wrapper an ``entropy_floor``
    below the entropies you expect (e.g. ``diagonal_gaussian_entropy(np.full(N, -5.0))``);
    the wrapper clips the ratio, so K_c stays in ``[k0, alpha]`` either way. Extra
    ``action_noise``, if any, is not in the entropy.

    Example:
        >>> import gymnasium as gym
        >>> from cce_sb3 import CCESAC
        >>> from cce_wrappers import FixedTrajectoryLength
        >>> env = FixedTrajectoryLength(gym.make("Pendulum-v1"), k=50)
        >>> model = CCESAC("MlpPolicy", env, learning_starts=50, batch_size=32, seed=0,
        ...                policy_kwargs={"net_arch": [16]}, device="cpu")
        >>> model = model.learn(total_timesteps=150)
        >>> model.cce_updates, model._n_updates  # after steps 100 and 150: 50 + 50 steps
        (2, 100)
    """

    def policy_entropy(self, observations: np.ndarray) -> np.ndarray:
        """tanh-Gaussian entropy of SAC's actions, in env units, per state (summed over the
        flattened dimensions of a box of any shape)."""
        with th.no_grad():
            mean, log_std, extra = self.actor.get_action_dist_params(
                obs_as_tensor(observations, self.device))
            # The Gaussian before the squash (gSDE: its state-dependent std).
            normal = self.actor.action_dist.proba_distribution(mean, log_std, **extra).distribution
        mean = normal.loc.cpu().numpy()
        log_std = np.broadcast_to(normal.scale.log().cpu().numpy(), mean.shape)
        low, high = flat_box_bounds(self.action_space)
        return tanh_gaussian_entropy(mean, log_std, action_scale=(high - low) / 2)


class CCETD3(CCEOffPolicyMixin, TD3):
    """SB3's TD3 with its gradient steps held back to CCE's trajectory boundaries.

    As :class:`CCESAC`; TD3's behaviour policy is its deterministic actor plus the action
    noise, clipped to the box, so CCE needs ``action_noise=NormalActionNoise(...)``: the
    entropy reported is that clipped Gaussian's, in env units
    (``cce_wrappers.clipped_gaussian_entropy``). With a constant noise scale it changes only
    as the actor's actions move into or out of saturation.

    Example:
        >>> import gymnasium as gym, numpy as np
        >>> from stable_baselines3.common.noise import NormalActionNoise
        >>> from cce_sb3 import CCETD3
        >>> from cce_wrappers import FixedTrajectoryLength
        >>> env = FixedTrajectoryLength(gym.make("Pendulum-v1"), k=50)
        >>> model = CCETD3("MlpPolicy", env, action_noise=NormalActionNoise(np.zeros(1),
        ...                np.full(1, 0.3)), learning_starts=50, seed=0, device="cpu",
        ...                policy_kwargs={"net_arch": [16]}).learn(total_timesteps=100)
        >>> model.cce_updates
        1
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
        noise = kwargs.get("action_noise")
        # load() builds the model bare (_init_setup_model=False) and puts the saved noise in.
        if kwargs.get("_init_setup_model", True) and not isinstance(noise, NormalActionNoise):
            raise ValueError(
                f"{type(self).__name__} needs action_noise=NormalActionNoise(mean, sigma), "
                f"got {noise!r}: TD3's actor is deterministic, so the entropy CCE reads is "
                "that of its Gaussian action noise (clipped to the box)"
            )
        super().__init__(policy, env, probe_states=probe_states, probe_seed=probe_seed,
                         **kwargs)

    def policy_entropy(self, observations: np.ndarray) -> np.ndarray:
        """Clipped-Gaussian entropy of TD3's noisy actions, in env units, per state (summed
        over the flattened dimensions of a box of any shape)."""
        with th.no_grad():
            actor_actions = self.actor(obs_as_tensor(observations, self.device)).cpu().numpy()
        shape = self.action_space.shape
        mu, sigma = (np.broadcast_to(value, shape).ravel()
                     for value in (self.action_noise._mu, self.action_noise._sigma))
        low, high = flat_box_bounds(self.action_space)
        scale = (high - low) / 2
        # SB3 adds the noise in the [-1, 1] box and clips there; in env units that is a
        # Gaussian of mean unscale(actor + mu) and std sigma * scale, clipped to [low, high].
        mean = low + (actor_actions.reshape(len(actor_actions), -1) + mu + 1.0) * scale
        log_std = np.broadcast_to(np.log(sigma * scale), mean.shape)
        return clipped_gaussian_entropy(mean, log_std, low=low, high=high)
