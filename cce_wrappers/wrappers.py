"""Wrappers that mark trajectory boundaries in ``info`` for any learner to honour.

A learner that honours the flag performs one policy update at every step where
``info[TRAJECTORY_BOUNDARY]`` is True, using exactly the transitions since the previous
boundary. The wrappers never touch observations, actions or rewards. Three length rules on
one code path: CCE's (:class:`ConfidenceControlledExploration`), a constant one
(:class:`FixedTrajectoryLength`) and a random one (:class:`RandomTrajectoryLength`); their
vector forms are in :mod:`cce_wrappers.vector`.
"""

from __future__ import annotations

import sys
import warnings
from typing import Any, Generic, Literal, SupportsFloat

import gymnasium as gym
from gymnasium import spaces
from gymnasium.core import ActType, ObsType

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
from cce_wrappers.diagnostics import AbandonedTrajectoryWarning
from cce_wrappers.keys import POLICY_ENTROPY, TRAJECTORY_BOUNDARY, TRAJECTORY_LENGTH
from cce_wrappers.outcomes import SuccessKey
from cce_wrappers.schedule import EntropyMapping, mapping_for_spec, resolve_mapping

__all__ = [
    "ConfidenceControlledExploration",
    "FixedTrajectoryLength",
    "RandomTrajectoryLength",
    "TrajectoryBoundaryWrapper",
]


class TrajectoryBoundaryWrapper(
    gym.Wrapper[ObsType, ActType, ObsType, ActType], LengthChoice, EpisodeAccounting,
    Generic[ObsType, ActType],
):
    """Base class: counts steps and emits the boundary keys; a length rule chooses K.

    At every step ``info`` gets three keys; in the middle of a trajectory of K = 3 it looks
    like this (``reset``'s info carries the first two)::

        {'trajectory_length': 3, 'policy_entropy': 1.42, 'trajectory_boundary': False}

    - :data:`~cce_wrappers.keys.TRAJECTORY_BOUNDARY` (``bool``): True at the K-th step of a
      trajectory and, by default, at the last step of an episode (terminated or truncated):
      the learner updates here, on the steps since the previous boundary.
    - :data:`~cce_wrappers.keys.TRAJECTORY_LENGTH` (``int``): the K in force for the current
      trajectory.
    - :data:`~cce_wrappers.keys.POLICY_ENTROPY` (``float``): the entropy recorded for it;
      absent until the learner first reports one (a NaN placeholder would break
      ``check_env``: nan != nan).

    **Two modes.** ``boundary_at_episode_end=True`` (default) is the paper's Algorithm 1: a
    boundary at every K-th step of an episode and at its last step, so no update sees two
    episodes. ``boundary_at_episode_end=False`` counts the K steps across episode ends and
    resets, so a trajectory spans episodes, as CleanRL's and Stable-Baselines3's ``n_steps``
    rollouts do; the length is then chosen at every trajectory's first step (episodes and
    trajectories no longer align), from the latest entropy. Which steps each update sees,
    with K = 3 and episodes of 5, 4 and 2 steps (``|`` an episode end, ``[...]`` the steps of
    one update)::

        episode steps:     1  2  3  4  5 | 1  2  3  4 | 1  2 | ...
        Algorithm 1:      [1  2  3][4  5]|[1  2  3][4]|[1  2]| ...   6 updates
        spanning:         [1  2  3][4  5 | 1][2  3  4]|[1  2 | ...   3 updates, one open

    A spanning trajectory goes on through ``reset`` (the autoreset of a vector env, or the
    learner's own), except for a seeded ``reset(seed=...)``, which starts a new one (seeding
    restarts the run, so that the steps after it are deterministic, as ``check_env`` asks).
    The sample accounting stays per episode in both modes.

    **When the length is chosen.** A trajectory's length is fixed at its first step, from the
    latest entropy: the one after the learner's last update. It is chosen when the trajectory
    starts (at ``reset``, whose info carries it, or at the boundary before it), and an entropy
    that arrives before the first step revises it: a :meth:`report_entropy` re-chooses the
    current length, and a probe (:meth:`set_entropy_probe`) is evaluated again at the first
    step. This is what a learner needs under autoreset, where an episode is reset inside the
    step that ends it, before the update that step triggers (gymnasium's ``SAME_STEP``,
    Stable-Baselines3), or before the updates of other sub-envs (``NEXT_STEP``). So
    ``reset``'s info carries the length known at reset, possibly revised before the first
    step; the step infos always carry the one in force.

    **Sample accounting** (the paper's): :attr:`samples_used`, :attr:`episodes_started`,
    :attr:`episodes_finished`, :attr:`trajectories_completed` and :attr:`budget_saved`, split
    into :attr:`budget_saved_by_success` and :attr:`budget_saved_by_failure`. The budget
    counts finished episodes only (ended, or abandoned by a ``reset``): the episode in
    progress is left out, so its steps not yet taken are never "saved".

    **Wrapper order.** The time limit must be *inside* the wrapper (``gym.make`` puts its
    ``TimeLimit`` innermost, and ``gym.make(env.spec)`` rebuilds any stack in that order): a
    ``TimeLimit`` outside truncates where this wrapper cannot see it, and the last trajectory
    of every truncated episode goes without its boundary. A learner checks the stack it was
    given with :func:`~cce_wrappers.check_wrapper_order`; the wrapper itself warns once
    (:class:`~cce_wrappers.AbandonedTrajectoryWarning`) at a ``reset`` that abandons an episode
    in mid-trajectory. When ``T`` is known but nothing inside ends the episode at ``T``, the
    ``T``-th step is an episode end all the same (a boundary in Algorithm 1), and a step past
    ``T`` raises (the budget ``E * T`` would no longer bound the samples).

    Args:
        env: the environment to wrap.
        max_episode_steps: ``T`` of the sample budget ``E * T``; by default read from
            ``env.spec.max_episode_steps``. Only :attr:`budget_saved` needs it.
        boundary_at_episode_end: True (Algorithm 1): a boundary at every episode end too;
            False: only every K steps, counted across episodes.
        success_key: the ``info`` key (or keys, read in order) that reports an episode's
            success at its last step; default ``("is_success", "success")``. Used by
            :attr:`budget_saved_by_success` and :attr:`episodes_succeeded`.
    """

    def __init__(
        self,
        env: gym.Env[ObsType, ActType],
        *,
        max_episode_steps: int | None = None,
        boundary_at_episode_end: bool = True,
        success_key: SuccessKey | None = None,
    ) -> None:
        gym.Wrapper.__init__(self, env)
        if not isinstance(boundary_at_episode_end, bool):
            raise TypeError(f"boundary_at_episode_end must be True (Algorithm 1: a boundary at "
                            f"every episode end) or False (trajectories span episodes), got "
                            f"{boundary_at_episode_end!r}")
        self.boundary_at_episode_end = boundary_at_episode_end
        spec_steps = env.spec.max_episode_steps if env.spec is not None else None
        if max_episode_steps is not None:
            max_episode_steps = require_length("max_episode_steps", max_episode_steps)
            if spec_steps is not None and spec_steps != max_episode_steps:
                raise ValueError(
                    f"max_episode_steps={max_episode_steps} disagrees with the env's own "
                    f"limit spec.max_episode_steps={spec_steps}; pass the env's value or "
                    "leave max_episode_steps unset"
                )
        self._init_accounting(max_episode_steps or spec_steps, success_key)
        #: Trajectories that ended with a boundary.
        self.trajectories_completed = 0
        #: When a new trajectory gets its length: at every episode start ("episode", Algorithm
        #: 1) or at every trajectory start ("trajectory", always when trajectories span).
        self.update_length_at = "episode" if boundary_at_episode_end else "trajectory"
        self._episode_start = 0  # samples_used when the episode started
        self._episode_limit_at = self._episode_step_limit  # samples_used at its T-th step
        self._episode_open = False  # from reset until the episode ends
        # samples_used at the current trajectory's K-th step (it started K steps before), and
        # the next step count at which step() must look past its fast path: min(K-th, T-th).
        self._trajectory_end = self._episode_limit_at
        self._next_check_at = self._episode_limit_at

    #: Set once the abandoned-trajectory warning was given (an instance attribute from then).
    _warned_abandoned = False

    @property
    def _episode_step_limit(self) -> int:
        """``T``, or no limit when it is unknown."""
        return self.max_episode_steps or sys.maxsize

    #: The probe runs where the env runs: refused in a vector-env worker (see
    #: :meth:`set_entropy_probe`).
    _probe_runs_in_env_process = True

    def _length_chosen(self) -> None:
        self._trajectory_end = self.samples_used + self._trajectory_length
        self._next_check_at = min(self._trajectory_end, self._episode_limit_at)

    @property
    def _probe_space(self) -> spaces.Space:
        return self.observation_space

    # -- gymnasium API ----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        observation, info = self.env.reset(seed=seed, options=options)
        if self._episode_open:  # the learner (or a wrapper outside) abandons the episode
            self._finish_episode(self.samples_used - self._episode_start, None)
            unflagged = self.samples_used - (self._trajectory_end - self._trajectory_length)
            if self.boundary_at_episode_end and unflagged > 0:
                self._warn_abandoned(unflagged)
        self._episodes.started += 1
        self._episode_open = True
        self._episode_start = self.samples_used
        self._episode_limit_at = self.samples_used + self._episode_step_limit
        if self._probe_states is not None:
            self._probe_states.observe(observation)
        if self.boundary_at_episode_end or seed is not None or not self._trajectory_started:
            self._open_trajectory()
        elif self._length_open:
            # Spanning, and the last step's boundary opened a trajectory that starts here: its
            # length is chosen again as before a first step, not drawn anew. A second draw
            # would shift a random length's sequence in only the sub-envs whose episode ended
            # on a boundary, while the sub-envs of one learner must step K times together.
            self._choose_length(opening=False)
        else:  # spanning: the trajectory goes on into this episode
            self._next_check_at = min(self._trajectory_end, self._episode_limit_at)
        info[TRAJECTORY_LENGTH] = self._trajectory_length
        if self._policy_entropy is not None:
            info[POLICY_ENTROPY] = self._policy_entropy
        return observation, info

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        # The hot path of every learner: kept to a few attribute reads and dict writes
        # (benchmarks/wrapper_overhead.py).
        if self._length_open:  # the trajectory's first step: its length is fixed now
            self._fix_length()
        observation, reward, terminated, truncated, info = self.env.step(action)
        samples = self.samples_used + 1
        self.samples_used = samples
        info[TRAJECTORY_LENGTH] = self._trajectory_length
        if self._policy_entropy is not None:
            info[POLICY_ENTROPY] = self._policy_entropy
        if self._probe_states is not None:
            self._probe_states.observe(observation)
        if samples >= self._next_check_at or terminated or truncated:
            self._trajectory_or_episode_end(samples, terminated or truncated, info)
        else:
            info[TRAJECTORY_BOUNDARY] = False
        return observation, reward, terminated, truncated, info

    def _trajectory_or_episode_end(self, samples: int, ended: bool, info: dict[str, Any]) -> None:
        """The step reached K, ``T`` or an episode end: flag it or not, and go on."""
        reached_length = samples >= self._trajectory_end
        episode_over = self._episode_end(samples, ended, info)
        closes_episode = episode_over and self.boundary_at_episode_end
        boundary = reached_length or closes_episode
        info[TRAJECTORY_BOUNDARY] = boundary
        if not boundary:  # spanning: the trajectory goes on past the episode end
            self._next_check_at = min(self._trajectory_end, self._episode_limit_at)
            return
        self.trajectories_completed += 1
        if self.update_length_at == "trajectory" and not closes_episode:
            self._open_trajectory()
        else:  # Algorithm 1: the next reset chooses (or the episode's K goes on)
            self._length_chosen()

    def _episode_end(self, samples: int, ended: bool, info: dict[str, Any]) -> bool:
        """Success accounting and the step limit; True if the episode is over (it ended
        here, or reached ``T`` with nothing inside ending it)."""
        if ended:
            self._finish_episode(samples - self._episode_start, self._episode_success(info))
            self._episode_open = False
            # Steps taken after the end without a reset count as a new episode's.
            self._episode_start = samples
            self._episode_limit_at = samples + self._episode_step_limit
            return True
        if samples > self._episode_limit_at:
            raise RuntimeError(
                f"step {samples - self._episode_start} of an episode, past the step limit "
                f"T={self._episode_step_limit} of the sample budget: nothing inside this "
                "wrapper ends episodes at T. Wrap a TimeLimit first, e.g. "
                f"{type(self).__name__}(gym.wrappers.TimeLimit(env, "
                f"{self._episode_step_limit}), ...), or wrap gym.make(env_id), whose TimeLimit "
                "is innermost"
            )
        if samples < self._episode_limit_at:
            return False
        # At T an outer limit (or the learner's loop) ends the episode: count it here.
        if self._episode_open:
            self._finish_episode(self._episode_step_limit, None)
            self._episode_open = False
        return True

    def _warn_abandoned(self, steps: int) -> None:
        if self._warned_abandoned:
            return
        self._warned_abandoned = True
        name = type(self).__name__
        warnings.warn(
            f"reset() abandoned an episode {steps} step{'s' if steps > 1 else ''} into a "
            f"trajectory, so those steps got no trajectory_boundary and belong to no "
            f"update. The usual cause: a TimeLimit (or another wrapper that ends episodes) "
            f"outside this {name}, which truncates episodes it never sees end. Put the limit "
            f"inside, {name}(gym.make(env_id, max_episode_steps=T), ...); "
            "cce_wrappers.check_wrapper_order(env) checks the stack. (Warned once; a learner "
            "that resets early on purpose may ignore AbandonedTrajectoryWarning.)",
            AbandonedTrajectoryWarning, stacklevel=3,
        )


class ConfidenceControlledExploration(
    EntropyScheduled, TrajectoryBoundaryWrapper[ObsType, ActType],
    gym.utils.RecordConstructorArgs,
):
    """Trajectory lengths chosen from policy entropy (CCE, paper Algorithm 1 and eq. 5).

    At every episode start the length becomes
    ``K_c = round(alpha - r * (alpha - k0))`` with the entropy ratio
    ``r = (H_c - floor) / (H_0 - floor)`` clipped to ``[0, 1]`` (then clipped to
    ``[k_min, k_max]``), where ``H_c`` is the latest entropy: reported by the learner with
    :meth:`report_entropy` (push), or measured by the wrapper through a probe set with
    :meth:`set_entropy_probe` (pull). "Latest" means the last entropy before the episode's
    first step, so an update made after ``reset`` (autoreset) still counts; see
    :class:`TrajectoryBoundaryWrapper`. ``K_c`` stays fixed for the episode, as in
    Algorithm 1; ``update_length_at="trajectory"`` chooses a new length at every trajectory
    instead, by the same rule. With ``boundary_at_episode_end=False`` trajectories span
    episodes (a boundary only every ``K_c`` steps) and ``K_c`` is chosen at every
    trajectory's first step, as the authors' code recomputes K after every rollout.

    **K_c never leaves [k0, alpha].** Because the ratio is clipped, an entropy above ``H_0``
    (SAC's unbounded log-std can grow more uncertain than it started) gives ``k0``, not a
    shorter length, and an entropy below the floor gives ``alpha``, not a length past it.
    With the default linear mapping ``k0 <= K_c <= round(alpha)`` for every finite entropy
    and every finite ``alpha``.

    **When K cannot vary** (Algorithm 1 only): ``k0 >= T``, or a first report whose ``K_c``
    already reaches ``T``, makes every trajectory a whole episode; the wrapper warns once
    (:class:`~cce_wrappers.ConstantTrajectoryLengthWarning`, which defines both cases).

    At a step ``info`` looks like this (``policy_entropy`` from the first report on)::

        {'trajectory_length': 275, 'policy_entropy': 1.0, 'trajectory_boundary': False}

    Args:
        env: the environment to wrap.
        k0: initial trajectory length ``K_0`` (integer >= 1); ``None``: ``T // 10`` by
            :func:`~cce_wrappers.schedule_for_horizon`, from the env's step limit ``T``.
        alpha: sensitivity ``alpha >= k0``, the length at the entropy floor; ``None``:
            ``2 T``, by the same rule.
        initial_entropy: ``H_0``; by default the first reported (or measured) entropy.
        mapping: any monotonically non-increasing ``(ratio, k0, alpha) -> length`` returning
            one real number; it gets ratios in ``[0, 1]`` and is checked on a grid of them.
            ``None`` (default): the paper's linear eq. 5. A string ``"module:function"`` is
            imported; ``env.spec`` records a module-level function so, which keeps
            ``env.spec.to_json()`` working (a lambda or local function cannot be serialised).
        k_min, k_max: clip range of the length (default ``[1, no limit]``).
        entropy_floor: entropy measured from (default 0); ``H_0`` must lie above it.
        update_length_at: ``"episode"`` (Algorithm 1) or ``"trajectory"``; by default
            ``"episode"``, and ``"trajectory"`` when trajectories span episodes (the only
            choice then).
        max_episode_steps: ``T`` for :attr:`budget_saved`; default ``env.spec``'s.
        boundary_at_episode_end: True (Algorithm 1) or False (trajectories span episodes);
            see :class:`TrajectoryBoundaryWrapper`.
        success_key: the ``info`` key(s) of an episode's success; default ``("is_success",
            "success")``.

    Example:
        >>> import gymnasium as gym
        >>> from cce_wrappers import ConfidenceControlledExploration
        >>> env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=50, alpha=500)
        >>> _, info = env.reset(seed=0)
        >>> info
        {'trajectory_length': 50}
        >>> env.report_entropy(2.0)  # the first report is H_0: the length stays k0
        50
        >>> _, _, _, _, info = env.step(env.action_space.sample())
        >>> info
        {'trajectory_length': 50, 'policy_entropy': 2.0, 'trajectory_boundary': False}
        >>> env.report_entropy(1.0)  # half the entropy: longer trajectories, next episode
        275
        >>> while not env.step(env.action_space.sample())[3]:  # to the episode's end, T = 200
        ...     pass
        >>> _, info = env.reset()
        >>> info[TRAJECTORY_LENGTH], info[POLICY_ENTROPY]
        (275, 1.0)
        >>> env.report_entropy(0.0)  # before the episode's first step: this episode's K
        500
        >>> env.step(env.action_space.sample())[4][TRAJECTORY_LENGTH]
        500
        >>> env.report_entropy(-1e6), env.report_entropy(5.0)  # the ratio is clipped to [0, 1]
        (500, 50)

    Trajectories that span episodes (``T = 5`` here, ``K = 3``): the boundary comes every
    third step, whatever the episode ends in between:

        >>> env = ConfidenceControlledExploration(
        ...     gym.make("Pendulum-v1", max_episode_steps=5), k0=3, alpha=30,
        ...     boundary_at_episode_end=False)
        >>> _ = env.reset(seed=0)
        >>> flags = []
        >>> for _ in range(12):
        ...     *_, truncated, info = env.step(env.action_space.sample())
        ...     flags.append("B" if info[TRAJECTORY_BOUNDARY] else "|" if truncated else ".")
        ...     if truncated:
        ...         _ = env.reset()
        >>> "".join(flags)
        '..B.|B..B|.B'

    Without ``k0`` and ``alpha`` the project's rule picks them from ``T``:

        >>> env = ConfidenceControlledExploration(gym.make("Pendulum-v1"))  # T = 200
        >>> env.schedule.k0, env.schedule.alpha
        (20, 400.0)
    """

    def __init__(
        self,
        env: gym.Env[ObsType, ActType],
        k0: int | None = None,
        alpha: float | None = None,
        *,
        initial_entropy: float | None = None,
        mapping: EntropyMapping | str | None = None,
        k_min: int = 1,
        k_max: int | None = None,
        entropy_floor: float = 0.0,
        update_length_at: Literal["episode", "trajectory"] | None = None,
        max_episode_steps: int | None = None,
        boundary_at_episode_end: bool = True,
        success_key: SuccessKey | None = None,
    ) -> None:
        mapping = resolve_mapping(mapping)
        if update_length_at is None:  # the only choice that makes sense in each mode
            update_length_at = "episode" if boundary_at_episode_end is True else "trajectory"
        gym.utils.RecordConstructorArgs.__init__(
            self, k0=k0, alpha=alpha, initial_entropy=initial_entropy,
            mapping=mapping_for_spec(mapping), k_min=k_min, k_max=k_max,
            entropy_floor=entropy_floor, update_length_at=update_length_at,
            max_episode_steps=max_episode_steps, boundary_at_episode_end=boundary_at_episode_end,
            success_key=success_key,
        )
        TrajectoryBoundaryWrapper.__init__(
            self, env, max_episode_steps=max_episode_steps,
            boundary_at_episode_end=boundary_at_episode_end, success_key=success_key)
        self.update_length_at = _check_update_length_at(update_length_at,
                                                        boundary_at_episode_end)
        constant_from = self.max_episode_steps if boundary_at_episode_end else None
        self._init_length_choice(scheduled_length_rule(
            k0, alpha, self.max_episode_steps, mapping=mapping, k_min=k_min, k_max=k_max,
            entropy_floor=entropy_floor, initial_entropy=initial_entropy,
            constant_from=constant_from))


def _check_update_length_at(update_length_at: str, boundary_at_episode_end: bool) -> str:
    if update_length_at not in ("episode", "trajectory"):
        raise ValueError(f"update_length_at must be 'episode' or 'trajectory', got "
                         f"{update_length_at!r}")
    if update_length_at == "episode" and not boundary_at_episode_end:
        raise ValueError(
            "update_length_at='episode' needs boundary_at_episode_end=True: when "
            "trajectories span episodes, K is chosen at each trajectory's first step; "
            "leave update_length_at unset"
        )
    return update_length_at


class FixedTrajectoryLength(
    TrajectoryBoundaryWrapper[ObsType, ActType], gym.utils.RecordConstructorArgs
):
    """A constant trajectory length ``k``: the fixed-K baselines, on the same code path.

    Entropy reports are accepted so that one learner serves CCE and the baselines: they
    are validated (NaN/inf still raise) and recorded in ``info[POLICY_ENTROPY]`` with the
    timing CCE would give them (from the next episode on; from this one if it has taken no
    step yet), but they never change the length.

    ``boundary_at_episode_end=False`` gives the fixed-length rollouts of CleanRL and
    Stable-Baselines3 (``n_steps = k``), spanning episodes; see
    :class:`TrajectoryBoundaryWrapper`.

    Args:
        env: the environment to wrap.
        k: the trajectory length (integer >= 1).
        max_episode_steps, boundary_at_episode_end, success_key: as for
            :class:`TrajectoryBoundaryWrapper`.

    Example:
        >>> import gymnasium as gym
        >>> from cce_wrappers import FixedTrajectoryLength
        >>> env = FixedTrajectoryLength(gym.make("Pendulum-v1"), k=2)
        >>> _ = env.reset(seed=0)
        >>> [env.step(env.action_space.sample())[4][TRAJECTORY_BOUNDARY] for _ in range(4)]
        [False, True, False, True]
        >>> env.report_entropy(1.5)
        2
        >>> env.reset()[1]
        {'trajectory_length': 2, 'policy_entropy': 1.5}
    """

    def __init__(
        self,
        env: gym.Env[ObsType, ActType],
        k: int,
        *,
        max_episode_steps: int | None = None,
        boundary_at_episode_end: bool = True,
        success_key: SuccessKey | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, k=k, max_episode_steps=max_episode_steps,
            boundary_at_episode_end=boundary_at_episode_end, success_key=success_key,
        )
        TrajectoryBoundaryWrapper.__init__(
            self, env, max_episode_steps=max_episode_steps,
            boundary_at_episode_end=boundary_at_episode_end, success_key=success_key)
        self._init_length_choice(ConstantLength(k))


class RandomTrajectoryLength(
    TrajectoryBoundaryWrapper[ObsType, ActType], gym.utils.RecordConstructorArgs
):
    """Random trajectory lengths: the random-K baselines of CCE.

    With it one can tell whether CCE's entropy signal matters, or only that K varies. Same
    code path as :class:`FixedTrajectoryLength` (entropy reports are validated and logged,
    never change K), and the same two modes. A length is drawn where CCE would choose one:
    at every episode start under Algorithm 1 (``update_length_at="trajectory"``: at every
    trajectory start), and at every trajectory start when trajectories span episodes.

    - ``distribution="geometric"`` (default), the rollout lengths of multi-level Monte Carlo
      actor-critic (MAC; Suttle et al., ICML 2023): ``K = 2**J`` with ``J ~ Geometric(1/2)``
      on ``{1, 2, ...}`` (``P(J = j) = 2**-j``), capped at ``J_max = floor(log2 T_max)``. The
      cap reads as ``J = min(J, J_max)``: every draw above ``J_max`` becomes ``J_max``, so
      ``K`` is a power of two in ``[2, T_max]`` and ``P(J = J_max) = 2**-(J_max - 1)``.
      ``T_max`` is ``max_length``, by default the env's step limit ``T``.
    - ``distribution="uniform"``: ``K`` uniform on the integers ``k0, k0 + 1, ..., alpha``
      (both included); ``k0`` and ``alpha`` default to :func:`~cce_wrappers.schedule_for_horizon`
      of ``T``, CCE's range.

    **Seeding.** The lengths have their own generator, seeded by ``seed=`` and by every
    seeded ``reset(seed=s)`` (from ``s`` and ``seed=``), so that the steps after
    ``reset(seed=s)`` are deterministic; an unseeded ``reset`` does not touch it. One draw
    per length chosen, whatever the learner reports.

    Args:
        env: the environment to wrap.
        distribution: ``"geometric"`` (MAC) or ``"uniform"``.
        max_length: ``T_max`` of the geometric law (>= 2); default ``T``.
        k0, alpha: the uniform law's range (integers, ``1 <= k0 <= alpha``).
        seed: seed of the lengths' generator; ``None`` draws from fresh OS entropy until the
            first seeded ``reset``.
        update_length_at: as for :class:`ConfidenceControlledExploration`.
        max_episode_steps, boundary_at_episode_end, success_key: as for
            :class:`TrajectoryBoundaryWrapper`.

    Example:
        >>> import gymnasium as gym
        >>> from cce_wrappers import RandomTrajectoryLength
        >>> env = RandomTrajectoryLength(gym.make("Pendulum-v1"), seed=0,  # T_max = T = 200
        ...                              boundary_at_episode_end=False)
        >>> _ = env.reset(seed=0)
        >>> lengths = []
        >>> for _ in range(200):
        ...     info = env.step(env.action_space.sample())[4]
        ...     if info[TRAJECTORY_BOUNDARY]:
        ...         lengths.append(info[TRAJECTORY_LENGTH])
        >>> lengths  # powers of two, half of them 2 (J = 1), a quarter 4, ...
        [2, 4, 16, 2, 2, 2, 2, 2, 64, 8, 2, 4, 4, 2]
        >>> uniform = RandomTrajectoryLength(gym.make("Pendulum-v1"), "uniform", k0=5, alpha=9)
        >>> 5 <= uniform.reset(seed=1)[1][TRAJECTORY_LENGTH] <= 9
        True
    """

    def __init__(
        self,
        env: gym.Env[ObsType, ActType],
        distribution: RandomDistribution = "geometric",
        *,
        max_length: int | None = None,
        k0: int | None = None,
        alpha: int | None = None,
        seed: int | None = None,
        update_length_at: Literal["episode", "trajectory"] | None = None,
        max_episode_steps: int | None = None,
        boundary_at_episode_end: bool = True,
        success_key: SuccessKey | None = None,
    ) -> None:
        if update_length_at is None:
            update_length_at = "episode" if boundary_at_episode_end is True else "trajectory"
        gym.utils.RecordConstructorArgs.__init__(
            self, distribution=distribution, max_length=max_length, k0=k0, alpha=alpha,
            seed=seed, update_length_at=update_length_at, max_episode_steps=max_episode_steps,
            boundary_at_episode_end=boundary_at_episode_end, success_key=success_key,
        )
        TrajectoryBoundaryWrapper.__init__(
            self, env, max_episode_steps=max_episode_steps,
            boundary_at_episode_end=boundary_at_episode_end, success_key=success_key)
        self.update_length_at = _check_update_length_at(update_length_at,
                                                        boundary_at_episode_end)
        self.distribution = distribution
        self._init_length_choice(random_length_rule(
            distribution, max_length=max_length, k0=k0, alpha=alpha,
            horizon=self.max_episode_steps, seed=seed))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        if seed is not None:
            self._lengths.reseed([seed])
        return super().reset(seed=seed, options=options)
