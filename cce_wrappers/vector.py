"""CCE on vector envs, and reading trajectory boundaries from vector-env ``infos``.

Two ways to run CCE on ``N`` sub-envs:

- **The vector wrappers** (:class:`VectorConfidenceControlledExploration`,
  :class:`VectorFixedTrajectoryLength`, :class:`VectorRandomTrajectoryLength`): CleanRL's and
  Stable-Baselines3's ``n_steps`` rollouts with a variable length. One ``K`` is chosen at each
  rollout's first vector step, all ``N`` sub-envs step ``K`` times, and the learner updates
  once on the ``N x K`` transitions; episodes end inside a rollout and autoreset.
  ``infos[TRAJECTORY_BOUNDARY]`` is one python ``bool``.
- **A single-env wrapper on every sub-env** (``gym.make_vec(..., wrappers=[...])``): each
  sub-env has its own boundaries (Algorithm 1 per sub-env), read with
  :func:`trajectory_boundaries`, which gives one flag per sub-env in every autoreset mode.

Gymnasium's vector envs batch each info key into an array plus a ``_key`` mask of the
sub-envs that set it. Where a sub-env's boundary flag ends up depends on the autoreset mode:

- ``NEXT_STEP`` (default) and ``DISABLED``: in ``infos[TRAJECTORY_BOUNDARY]``. The step
  after a done is a reset step whose info holds no flag, so it is masked out.
- ``SAME_STEP``: a done sub-env is reset within the same step; its last step's info moves
  to ``infos["final_info"]`` and the top level holds the reset info.

Learners push entropy to every sub-env's wrapper with ``envs.unwrapped.call("report_entropy",
h)``: ``call`` raises on a misspelled name (``set_attr`` would silently create an attribute),
and vector wrappers do not forward ``call``, hence ``.unwrapped``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.core import ActType, ObsType
from gymnasium.utils import RecordConstructorArgs
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper

from cce_wrappers._accounting import EpisodeAccounting
from cce_wrappers._checks import require_length
from cce_wrappers._lengths import (
    ConstantLength,
    EntropyScheduled,
    LengthChoice,
    RandomDistribution,
    random_length_rule,
    scheduled_length_rule,
)
from cce_wrappers.keys import POLICY_ENTROPY, TRAJECTORY_BOUNDARY, TRAJECTORY_LENGTH
from cce_wrappers.outcomes import SuccessKey
from cce_wrappers.schedule import EntropyMapping, mapping_for_spec, resolve_mapping

__all__ = [
    "VectorConfidenceControlledExploration",
    "VectorFixedTrajectoryLength",
    "VectorRandomTrajectoryLength",
    "VectorTrajectoryBoundaryWrapper",
    "trajectory_boundaries",
]


class VectorTrajectoryBoundaryWrapper(
    VectorWrapper[ObsType, ActType, ObsType, ActType, np.ndarray], LengthChoice,
    EpisodeAccounting,
):
    """Base class of the vector wrappers: rollouts of K vector steps over all sub-envs.

    A rollout is ``K`` calls of ``envs.step``; the one that completes it carries
    ``infos[TRAJECTORY_BOUNDARY] = True``, and the learner updates on the ``N x K`` entries
    it collected, each sub-env bootstrapped at the cut. ``K`` is chosen at each rollout's
    first vector step from the latest entropy, pushed with :meth:`report_entropy` on this
    wrapper or measured by a probe (:meth:`set_entropy_probe`) over observations of all
    sub-envs, evaluated here, in the learner's process (so it works with ``AsyncVectorEnv``).
    A report after the boundary and before the next ``step`` sets the next rollout's ``K``.
    Episodes end inside a rollout and autoreset; a seeded ``reset(seed=...)`` (the first
    reset, as a rule) starts a new rollout, any other ``reset`` (``DISABLED``'s
    ``reset_mask``) leaves it running. ``infos`` gets three plain python values, with no
    ``_key`` masks (they hold for every sub-env)::

        {..., 'trajectory_boundary': False, 'trajectory_length': 128, 'policy_entropy': 1.42}

    **What is counted** (across sub-envs). :attr:`samples_used` counts transitions: every
    sub-env's ``step`` under ``SAME_STEP`` and ``DISABLED``; under ``NEXT_STEP`` the vector
    step after a sub-env's episode end is a reset step for that sub-env, which is no sample
    (its entry in the rollout is the reset observation, to be masked out, as gymnasium
    documents). A rollout is ``K`` vector steps in every mode, so under ``NEXT_STEP`` it
    holds up to ``N x K`` samples. :attr:`episodes_started` counts sub-env resets (``N`` at
    a full reset, one per autoreset or masked reset); :attr:`episodes_finished` the episodes
    that ended (or a full reset abandoned); :attr:`budget_saved` is
    ``1 - samples / (episodes * T)`` over the finished episodes, ``T`` the sub-envs' step
    limit; :attr:`trajectories_completed` counts rollouts.

    Sub-envs that carry a single-env boundary wrapper of their own are refused at ``reset``:
    one of the two, never both. :func:`trajectory_boundaries` reads a vector wrapper's flag
    too (the same for every sub-env), so a learner written for per-sub-env flags runs
    unchanged:

        >>> import gymnasium as gym
        >>> from cce_wrappers import VectorFixedTrajectoryLength, trajectory_boundaries
        >>> envs = VectorFixedTrajectoryLength(gym.make_vec("Pendulum-v1", num_envs=3), k=2)
        >>> _ = envs.reset(seed=0)
        >>> [trajectory_boundaries(envs, envs.step(envs.action_space.sample())[4]).tolist()
        ...  for _ in range(2)]
        [[False, False, False], [True, True, True]]
        >>> envs.close()

    Args:
        env: the vector env; its ``metadata["autoreset_mode"]`` is read (gymnasium >= 1.1).
        max_episode_steps: the sub-envs' ``T`` for :attr:`budget_saved`; by default their
            ``spec.max_episode_steps``.
        success_key: the sub-env ``info`` key(s) of an episode's success; default
            ``("is_success", "success")``.
    """

    _probe_runs_in_env_process = False  # the probe runs here, in the learner's process

    def __init__(
        self,
        env: VectorEnv[ObsType, ActType, np.ndarray],
        *,
        max_episode_steps: int | None = None,
        success_key: SuccessKey | None = None,
    ) -> None:
        VectorWrapper.__init__(self, env)
        mode = env.metadata.get("autoreset_mode")
        if mode is None:
            raise ValueError(f"the vector env {env} has no metadata['autoreset_mode'] "
                             "(gymnasium < 1.1?): the wrapper needs it to count samples")
        self.autoreset_mode = AutoresetMode(mode)
        # The spaces pass through unchanged.
        self.observation_space, self.action_space = env.observation_space, env.action_space
        self.single_observation_space = env.single_observation_space
        self.single_action_space = env.single_action_space
        self._init_accounting(_sub_env_step_limit(env, max_episode_steps), success_key)
        #: Rollouts completed (each of K vector steps).
        self.trajectories_completed = 0
        self._rollout_steps = 0  # vector steps taken in the current rollout
        self._vector_steps = 0  # vector steps taken since the wrapper was built
        # Per sub-env: the vector step count after which its episode's steps count (its
        # length at step t is t minus this), and whether an episode is in progress.
        self._episode_begun_at = np.zeros(env.num_envs, dtype=np.int64)
        self._episode_open = np.zeros(env.num_envs, dtype=bool)
        # NEXT_STEP: the sub-envs whose next step is a reset step (they ended last step).
        self._resetting = np.zeros(env.num_envs, dtype=bool)
        self._any_resetting = False

    @property
    def _probe_space(self) -> spaces.Space:
        return self.single_observation_space

    def reset(
        self, *, seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[ObsType, dict[str, Any]]:
        mask = None if not options or "reset_mask" not in options else np.array(
            options["reset_mask"], dtype=bool)  # read first: SyncVectorEnv pops it
        observations, infos = self.env.reset(seed=seed, options=options)
        if TRAJECTORY_LENGTH in infos:
            raise RuntimeError(
                f"the sub-envs of {self.env} carry a boundary wrapper of their own (their "
                f"reset info has {TRAJECTORY_LENGTH!r}): use either a single-env wrapper on "
                f"each sub-env (read with trajectory_boundaries) or {type(self).__name__} "
                "around the vector env, not both"
            )
        reset = np.ones(self.num_envs, dtype=bool) if mask is None else mask
        abandoned = np.flatnonzero(self._episode_open & reset)
        for i in abandoned:  # a full reset abandons the episodes in progress
            self._finish_episode(self._vector_steps - int(self._episode_begun_at[i]), None)
        self._episodes.started += int(np.count_nonzero(reset))
        self._episode_open |= reset
        self._episode_begun_at[reset] = self._vector_steps
        self._resetting &= ~reset
        self._any_resetting = bool(self._resetting.any())
        if self._probe_states is not None:
            for i in np.flatnonzero(reset):
                self._probe_states.observe(observations[i])
        if seed is not None or self._length_open or not self._trajectory_started:
            self._rollout_steps = 0
            self._open_trajectory()
        infos[TRAJECTORY_LENGTH] = self._trajectory_length
        if self._policy_entropy is not None:
            infos[POLICY_ENTROPY] = self._policy_entropy
        return observations, infos

    def step(
        self, actions: ActType
    ) -> tuple[ObsType, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._length_open:  # the rollout's first step: its length is fixed now
            self._fix_length()
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        self._vector_steps += 1
        if self._any_resetting:  # NEXT_STEP: these sub-envs took a reset step, no transition
            resetting = self._resetting
            restarted = int(np.count_nonzero(resetting))
            self.samples_used += self.num_envs - restarted
            self._episodes.started += restarted
            self._episode_begun_at[resetting] = self._vector_steps
            self._episode_open |= resetting
            self._any_resetting = False
        else:
            self.samples_used += self.num_envs
        dones = terminations | truncations
        if np.count_nonzero(dones):  # a quarter of ndarray.any()'s cost on a few sub-envs
            self._episodes_end(dones, infos)
        if self._probe_states is not None:
            for observation in observations:
                self._probe_states.observe(observation)
        self._rollout_steps += 1
        boundary = self._rollout_steps >= self._trajectory_length
        infos[TRAJECTORY_BOUNDARY] = boundary
        infos[TRAJECTORY_LENGTH] = self._trajectory_length
        if self._policy_entropy is not None:
            infos[POLICY_ENTROPY] = self._policy_entropy
        if boundary:
            self.trajectories_completed += 1
            self._rollout_steps = 0
            self._open_trajectory()
        return observations, rewards, terminations, truncations, infos

    def _episodes_end(self, dones: np.ndarray, infos: dict[str, Any]) -> None:
        """Episodes ended in the sub-envs ``dones``: count them; note their restarts."""
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        last_infos = infos.get("final_info", {}) if same_step else infos
        for i in np.flatnonzero(dones):
            self._finish_episode(self._vector_steps - int(self._episode_begun_at[i]),
                                 self._sub_env_success(last_infos, i))
        if same_step:  # reset within this step: the next episode has begun
            self._episodes.started += int(np.count_nonzero(dones))
            self._episode_begun_at[dones] = self._vector_steps
        else:
            self._episode_open &= ~dones
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._resetting, self._any_resetting = dones, True

    def _sub_env_success(self, infos: Mapping[str, Any], i: int) -> bool | None:
        for key in self.success_key:
            if key in infos and infos.get(f"_{key}", np.ones(self.num_envs, bool))[i]:
                return bool(infos[key][i])
        return None


def _sub_env_step_limit(env: VectorEnv, max_episode_steps: int | None) -> int | None:
    """``T`` of the sub-envs: given, or their specs' (which must agree)."""
    if hasattr(env.unwrapped, "get_attr"):  # Sync and Async: each sub-env's own spec
        specs = env.unwrapped.get_attr("spec")
    else:  # a native vector env (e.g. CartPole's vector entry point): make_vec's spec
        specs = (env.spec,)
    limits = {spec.max_episode_steps for spec in specs if spec is not None} - {None}
    if max_episode_steps is not None:
        max_episode_steps = require_length("max_episode_steps", max_episode_steps)
        if limits and limits != {max_episode_steps}:
            raise ValueError(f"max_episode_steps={max_episode_steps} disagrees with the "
                             f"sub-envs' spec.max_episode_steps={sorted(limits)}; pass theirs "
                             "or leave max_episode_steps unset")
        return max_episode_steps
    if len(limits) > 1:
        raise ValueError(f"the sub-envs' step limits differ, {sorted(limits)}: the budget "
                         "E * T needs one T; pass max_episode_steps=")
    return limits.pop() if limits else None


class VectorConfidenceControlledExploration(
    EntropyScheduled, VectorTrajectoryBoundaryWrapper[ObsType, ActType], RecordConstructorArgs
):
    """CCE over a vector env: one ``K_c`` per rollout of ``K_c`` steps of all sub-envs.

    The schedule is :class:`~cce_wrappers.ConfidenceControlledExploration`'s (eq. 5, the
    ratio clipped to ``[0, 1]``); ``K_c`` is chosen at each rollout's first vector step from
    the latest entropy, as the authors' code recomputes K after every rollout. See
    :class:`VectorTrajectoryBoundaryWrapper` for what a rollout is and what is counted.
    Entropy: ``envs.report_entropy(h)`` after every update (push), or
    ``envs.set_entropy_probe(fn, states=...)`` (pull; ``fn`` is called here, over
    observations of all sub-envs, so it may close over the learner's policy).

    Args:
        env: the vector env (Sync or Async, any autoreset mode).
        k0, alpha: the schedule's ``K_0`` and sensitivity; ``None``: the project's rule
            :func:`~cce_wrappers.schedule_for_horizon` from the sub-envs' ``T``.
        initial_entropy, mapping, k_min, k_max, entropy_floor: as for
            :class:`~cce_wrappers.ConfidenceControlledExploration`.
        max_episode_steps, success_key: as for :class:`VectorTrajectoryBoundaryWrapper`.

    After a rollout of ``K_c`` steps ``infos`` looks like this::

        {..., 'trajectory_boundary': True, 'trajectory_length': 20, 'policy_entropy': 2.0}

    Example:
        >>> import gymnasium as gym
        >>> from cce_wrappers import VectorConfidenceControlledExploration
        >>> envs = VectorConfidenceControlledExploration(
        ...     gym.make_vec("Pendulum-v1", num_envs=4), k0=20, alpha=200)
        >>> _ = envs.reset(seed=0)
        >>> envs.report_entropy(2.0)  # H_0 before the first step: K_c = k0
        20
        >>> for step in range(1, 21):
        ...     infos = envs.step(envs.action_space.sample())[4]
        >>> infos[TRAJECTORY_BOUNDARY], infos[TRAJECTORY_LENGTH], envs.samples_used
        (True, 20, 80)
        >>> envs.report_entropy(1.0)  # after the update: the next rollout's K_c
        110
        >>> envs.step(envs.action_space.sample())[4][TRAJECTORY_LENGTH]
        110
        >>> envs.close()
    """

    def __init__(
        self,
        env: VectorEnv[ObsType, ActType, np.ndarray],
        k0: int | None = None,
        alpha: float | None = None,
        *,
        initial_entropy: float | None = None,
        mapping: EntropyMapping | str | None = None,
        k_min: int = 1,
        k_max: int | None = None,
        entropy_floor: float = 0.0,
        max_episode_steps: int | None = None,
        success_key: SuccessKey | None = None,
    ) -> None:
        mapping = resolve_mapping(mapping)
        RecordConstructorArgs.__init__(
            self, k0=k0, alpha=alpha, initial_entropy=initial_entropy,
            mapping=mapping_for_spec(mapping), k_min=k_min, k_max=k_max,
            entropy_floor=entropy_floor, max_episode_steps=max_episode_steps,
            success_key=success_key,
        )
        VectorTrajectoryBoundaryWrapper.__init__(
            self, env, max_episode_steps=max_episode_steps, success_key=success_key)
        self._init_length_choice(scheduled_length_rule(
            k0, alpha, self.max_episode_steps, mapping=mapping, k_min=k_min, k_max=k_max,
            entropy_floor=entropy_floor, initial_entropy=initial_entropy, constant_from=None))


class VectorFixedTrajectoryLength(
    VectorTrajectoryBoundaryWrapper[ObsType, ActType], RecordConstructorArgs
):
    """Rollouts of a constant ``k`` vector steps: SB3's and CleanRL's ``n_steps = k``.

    The fixed-K baseline of :class:`VectorConfidenceControlledExploration`, on the same code
    path: entropy reports (or a probe) are validated and logged in ``infos[POLICY_ENTROPY]``,
    never change ``k``. See :class:`VectorTrajectoryBoundaryWrapper`.

    Args:
        env: the vector env (Sync or Async, any autoreset mode).
        k: the rollout length in vector steps (integer >= 1).
        max_episode_steps, success_key: as for :class:`VectorTrajectoryBoundaryWrapper`.

    Example:
        >>> import gymnasium as gym
        >>> from cce_wrappers import VectorFixedTrajectoryLength
        >>> envs = VectorFixedTrajectoryLength(gym.make_vec("CartPole-v1", num_envs=2), k=3)
        >>> _ = envs.reset(seed=0)
        >>> [envs.step(envs.action_space.sample())[4][TRAJECTORY_BOUNDARY] for _ in range(6)]
        [False, False, True, False, False, True]
        >>> envs.samples_used, envs.trajectories_completed
        (12, 2)
        >>> envs.close()
    """

    def __init__(
        self,
        env: VectorEnv[ObsType, ActType, np.ndarray],
        k: int,
        *,
        max_episode_steps: int | None = None,
        success_key: SuccessKey | None = None,
    ) -> None:
        RecordConstructorArgs.__init__(self, k=k, max_episode_steps=max_episode_steps,
                                       success_key=success_key)
        VectorTrajectoryBoundaryWrapper.__init__(
            self, env, max_episode_steps=max_episode_steps, success_key=success_key)
        self._init_length_choice(ConstantLength(k))


class VectorRandomTrajectoryLength(
    VectorTrajectoryBoundaryWrapper[ObsType, ActType], RecordConstructorArgs
):
    """Rollouts of random length: :class:`~cce_wrappers.RandomTrajectoryLength` over a
    vector env (the same laws, one draw per rollout, at its start).

    ``reset(seed=s)`` reseeds the lengths from ``s`` (a list of seeds: from all of them) and
    ``seed=``. See :class:`VectorTrajectoryBoundaryWrapper` for what is counted.

    Args:
        env: the vector env (Sync or Async, any autoreset mode).
        distribution, max_length, k0, alpha, seed: as for
            :class:`~cce_wrappers.RandomTrajectoryLength`; ``T`` is the sub-envs'.
        max_episode_steps, success_key: as for :class:`VectorTrajectoryBoundaryWrapper`.

    Example:
        >>> import gymnasium as gym
        >>> from cce_wrappers import VectorRandomTrajectoryLength
        >>> envs = VectorRandomTrajectoryLength(gym.make_vec("CartPole-v1", num_envs=2),
        ...                                     "uniform", k0=2, alpha=4)
        >>> _ = envs.reset(seed=0)
        >>> lengths = [envs.step(envs.action_space.sample())[4][TRAJECTORY_LENGTH]
        ...            for _ in range(40)]
        >>> sorted(set(lengths))
        [2, 3, 4]
        >>> envs.close()
    """

    def __init__(
        self,
        env: VectorEnv[ObsType, ActType, np.ndarray],
        distribution: RandomDistribution = "geometric",
        *,
        max_length: int | None = None,
        k0: int | None = None,
        alpha: int | None = None,
        seed: int | None = None,
        max_episode_steps: int | None = None,
        success_key: SuccessKey | None = None,
    ) -> None:
        RecordConstructorArgs.__init__(
            self, distribution=distribution, max_length=max_length, k0=k0, alpha=alpha,
            seed=seed, max_episode_steps=max_episode_steps, success_key=success_key,
        )
        VectorTrajectoryBoundaryWrapper.__init__(
            self, env, max_episode_steps=max_episode_steps, success_key=success_key)
        self.distribution = distribution
        self._init_length_choice(random_length_rule(
            distribution, max_length=max_length, k0=k0, alpha=alpha,
            horizon=self.max_episode_steps, seed=seed))

    def reset(
        self, *, seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[ObsType, dict[str, Any]]:
        seeds = [seed] if isinstance(seed, int) else [s for s in seed or [] if s is not None]
        if seeds:
            self._lengths.reseed(seeds)
        return super().reset(seed=seed, options=options)


# -- reading the boundaries of single-env wrappers on the sub-envs ---------------------------
def _flags(infos: dict[str, Any], num_envs: int) -> np.ndarray:
    if TRAJECTORY_BOUNDARY not in infos:
        return np.zeros(num_envs, dtype=bool)
    return (np.asarray(infos[TRAJECTORY_BOUNDARY], dtype=bool)
            & np.asarray(infos[f"_{TRAJECTORY_BOUNDARY}"], dtype=bool))


def trajectory_boundaries(
    envs: VectorEnv, infos: dict[str, Any], autoreset_mode: AutoresetMode | str | None = None
) -> np.ndarray:
    """Per-sub-env boolean mask: True where a learner must update after this step.

    For sub-envs that each carry a single-env boundary wrapper, in every autoreset mode; for
    a vector wrapper (one flag for all sub-envs) the mask repeats its flag. Raises if the
    sub-envs' infos carry no boundary wrapper's keys: every sub-env's info (a step's, or
    under ``NEXT_STEP`` the reset step's) holds ``trajectory_length``, so a missing one means
    a stack without the wrapper, whose learner would otherwise never update.

    Args:
        envs: the vector env (its ``num_envs`` and ``metadata["autoreset_mode"]`` are read).
        infos: the ``infos`` that ``envs.step`` returned.
        autoreset_mode: override the mode read from ``envs.metadata``.

    Example:
        >>> import gymnasium as gym
        >>> from cce_wrappers import FixedTrajectoryLength, trajectory_boundaries
        >>> envs = gym.vector.SyncVectorEnv(
        ...     [lambda: FixedTrajectoryLength(gym.make("Pendulum-v1"), k=2)] * 3)
        >>> _ = envs.reset(seed=0)
        >>> masks = [trajectory_boundaries(envs, envs.step(envs.action_space.sample())[4])
        ...          for _ in range(2)]
        >>> [mask.tolist() for mask in masks]
        [[False, False, False], [True, True, True]]
    """
    flag = infos.get(TRAJECTORY_BOUNDARY)
    if isinstance(flag, bool):  # a vector wrapper: one rollout for all sub-envs
        return np.full(envs.num_envs, flag)
    mode = autoreset_mode if autoreset_mode is not None else envs.metadata.get("autoreset_mode")
    if mode is None:
        raise ValueError("the vector env's metadata has no 'autoreset_mode' (gymnasium < 1.1?): "
                         "pass autoreset_mode= explicitly")
    mode = AutoresetMode(mode)
    carried = np.asarray(infos.get(f"_{TRAJECTORY_LENGTH}", np.zeros(envs.num_envs)), dtype=bool)
    if not carried.all():
        raise RuntimeError(
            f"sub-envs {np.flatnonzero(~carried).tolist()} of {envs.num_envs} report no "
            f"{TRAJECTORY_LENGTH!r} in their info: they carry no boundary wrapper (or a wrapper "
            "outside it drops info keys), so no boundary would ever be flagged. Wrap each "
            "sub-env, e.g. gym.make_vec(env_id, n, wrappers=[lambda env: "
            "FixedTrajectoryLength(env, k)]), or wrap the vector env in "
            "VectorConfidenceControlledExploration / VectorFixedTrajectoryLength"
        )
    boundaries = _flags(infos, envs.num_envs)
    if mode == AutoresetMode.SAME_STEP and "final_info" in infos:
        finished = np.asarray(infos["_final_info"], dtype=bool)
        boundaries = np.where(finished, _flags(infos["final_info"], envs.num_envs), boundaries)
    return boundaries
