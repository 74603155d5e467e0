"""Wrappers that mark trajectory boundaries in ``info`` for any learner to honour.

A learner that honours the flag performs one policy update at every step where
``info[TRAJECTORY_BOUNDARY]`` is True, using exactly the transitions since the previous
boundary. The wrappers never touch observations, actions or rewards.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np

from cce_wrappers._checks import as_numpy, require_finite, require_length
from cce_wrappers.keys import POLICY_ENTROPY, TRAJECTORY_BOUNDARY, TRAJECTORY_LENGTH
from cce_wrappers.outcomes import episode_success
from cce_wrappers.probes import FixedProbeStates, GridProbeStates, ProbeStates, ReservoirProbeStates
from cce_wrappers.schedule import EntropyMapping, EntropyToLength, linear_mapping

__all__ = ["ConfidenceControlledExploration", "FixedTrajectoryLength", "TrajectoryBoundaryWrapper"]

#: ``fn(observations) -> per-state entropies``: a batch of probe states in, shape ``(n,)`` out.
EntropyProbe = Callable[[np.ndarray], Any]


class TrajectoryBoundaryWrapper(gym.Wrapper):
    """Base class: counts steps and emits the boundary keys; subclasses choose the length.

    At every step ``info`` gets:

    - :data:`~cce_wrappers.keys.TRAJECTORY_BOUNDARY` (``bool``): True at the K-th step of a
      trajectory and, by default, at the last step of an episode (terminated or truncated).
      Counters restart after it.
    - :data:`~cce_wrappers.keys.TRAJECTORY_LENGTH` (``int``): the K in force for the current
      trajectory.
    - :data:`~cce_wrappers.keys.POLICY_ENTROPY` (``float``): the entropy that chose that K;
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
    latest entropy: the one after the learner's last update. ``reset`` chooses it (and puts
    it in its info as ``TRAJECTORY_LENGTH``, with ``POLICY_ENTROPY``) from the entropy
    known then; an entropy that arrives after ``reset`` but before the first step revises it:
    a :meth:`report_entropy` then re-chooses the current length, and a probe
    (:meth:`set_entropy_probe`) is evaluated again at the first step. This is what a learner
    needs under autoreset, where an episode is reset inside the step that ends it, before the
    update that step triggers (gymnasium's ``SAME_STEP``, Stable-Baselines3), or before the
    updates of other sub-envs (``NEXT_STEP``). So ``reset``'s info carries the length known
    at reset, possibly revised before the first step; the step infos always carry the one in
    force. Once the first step is taken the length stays fixed until the trajectory ends.

    The wrapper also keeps the sample accounting of the paper: :attr:`samples_used`,
    :attr:`episodes_started`, :attr:`trajectories_completed` and :attr:`budget_saved`, split
    into :attr:`budget_saved_by_success` and :attr:`budget_saved_by_failure`.

    **Wrapper order.** The time limit must be *inside* the wrapper (``gym.make`` puts its
    ``TimeLimit`` innermost, and ``gym.make(env.spec)`` rebuilds any stack in that order): a
    ``TimeLimit`` outside truncates where this wrapper cannot see it, and the last trajectory
    of every truncated episode would go without its boundary. ``reset`` raises when it finds
    such a ``TimeLimit`` that can fire (shorter than any limit inside). When ``T`` is known but
    nothing inside ends the episode at ``T``, the ``T``-th step is flagged as a boundary all
    the same, and a step past ``T`` raises (the budget ``E * T`` would no longer bound the
    samples).

    Args:
        env: the environment to wrap.
        max_episode_steps: ``T`` of the sample budget ``E * T``; by default read from
            ``env.spec.max_episode_steps``. Only :attr:`budget_saved` needs it.
        boundary_at_episode_end: True (Algorithm 1): a boundary at every episode end too;
            False: only every K steps, counted across episodes.
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        max_episode_steps: int | None = None,
        boundary_at_episode_end: bool = True,
    ) -> None:
        super().__init__(env)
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
        self.max_episode_steps: int | None = max_episode_steps or spec_steps
        self.samples_used = 0
        self.episodes_started = 0
        self.trajectories_completed = 0
        #: Episodes that ended in success (:func:`~cce_wrappers.outcomes.episode_success`).
        self.episodes_succeeded = 0
        self._samples_in_successes = 0
        self._horizon = self.max_episode_steps or sys.maxsize
        self._episode_offset = 0  # samples_used when the episode started
        self._deadline = self._horizon  # samples_used at the episode's T-th step
        # samples_used at the current trajectory's K-th step (start + K), and the next step
        # that needs a look, min(that, deadline); set at every trajectory start and whenever
        # K is chosen again.
        self._trajectory_end = self._deadline
        self._boundary_at = self._deadline
        self._trajectory_length = 1
        self._policy_entropy: float | None = None
        # Probe states see every observation passed on (set by the pull protocol).
        self._probe_states: ProbeStates | None = None
        self._probe: EntropyProbe | None = None
        # True from a trajectory's start until its first step: its length may still change.
        self._length_open = False
        # Evaluate the probe again at that first step (it was evaluated at the start).
        self._measure_at_first_step = False
        # Does every trajectory (not only every episode) start with a new choice of length?
        # Always when trajectories span episodes: there is no episode start to choose at.
        self._choose_at_every_trajectory = not boundary_at_episode_end
        # False until the first trajectory starts (spanning mode: at the first reset).
        self._trajectory_started = False

    # -- hook for subclasses --------------------------------------------------------------
    def _apply_entropy(self) -> None:
        """Put the latest recorded entropy (and the length it chose) in force."""

    # -- choosing the length ----------------------------------------------------------------
    def _open_trajectory(self) -> None:
        """A trajectory starts: choose its length now; it may change until its first step."""
        self._length_open = True
        self._trajectory_started = True
        self._measure_at_first_step = self._probe is not None
        self._choose_length()

    def _choose_length(self) -> None:
        """The length (and entropy) of the current trajectory, from the latest entropy."""
        if self._probe is not None:
            self._record_entropy(self.measure_entropy())
        self._apply_entropy()
        self._trajectory_end = self.samples_used + self._trajectory_length
        self._boundary_at = min(self._trajectory_end, self._deadline)

    # -- gymnasium API ----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        _refuse_outer_time_limit(self)
        observation, info = self.env.reset(seed=seed, options=options)
        self.episodes_started += 1
        self._episode_offset = self.samples_used
        self._deadline = self.samples_used + self._horizon
        if self._probe_states is not None:
            self._probe_states.observe(observation)
        if (self.boundary_at_episode_end or seed is not None or self._length_open
                or not self._trajectory_started):
            self._open_trajectory()
        else:  # spanning: the trajectory goes on into this episode
            self._boundary_at = min(self._trajectory_end, self._deadline)
        info[TRAJECTORY_LENGTH] = self._trajectory_length
        if self._policy_entropy is not None:
            info[POLICY_ENTROPY] = self._policy_entropy
        return observation, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        # The hot path of every learner: kept to a few attribute reads and dict writes
        # (benchmarks/wrapper_overhead.py).
        if self._length_open:  # the trajectory's first step: its length is fixed now
            self._length_open = False
            if self._measure_at_first_step:  # the policy may have changed since the start
                self._choose_length()
        observation, reward, terminated, truncated, info = self.env.step(action)
        samples = self.samples_used + 1
        self.samples_used = samples
        info[TRAJECTORY_LENGTH] = self._trajectory_length
        if self._policy_entropy is not None:
            info[POLICY_ENTROPY] = self._policy_entropy
        if self._probe_states is not None:
            self._probe_states.observe(observation)
        if samples >= self._boundary_at or terminated or truncated:
            self._trajectory_or_episode_end(samples, terminated or truncated, info)
        else:
            info[TRAJECTORY_BOUNDARY] = False
        return observation, reward, terminated, truncated, info

    def _trajectory_or_episode_end(self, samples: int, ended: bool, info: dict[str, Any]) -> None:
        """The step reached K, ``T`` or an episode end: flag it or not, and go on."""
        reached_length = samples >= self._trajectory_end
        episode_over = self._episode_bookkeeping(samples, ended, info)
        boundary = reached_length or (episode_over and self.boundary_at_episode_end)
        info[TRAJECTORY_BOUNDARY] = boundary
        if not boundary:  # spanning: the trajectory goes on past the episode end
            self._boundary_at = min(self._trajectory_end, self._deadline)
            return
        self.trajectories_completed += 1
        if self._choose_at_every_trajectory and not (episode_over and
                                                     self.boundary_at_episode_end):
            self._open_trajectory()
        else:  # Algorithm 1: the next reset chooses (or the episode's K goes on)
            self._trajectory_end = samples + self._trajectory_length
            self._boundary_at = min(self._trajectory_end, self._deadline)

    def _episode_bookkeeping(self, samples: int, ended: bool, info: dict[str, Any]) -> bool:
        """At a boundary step: success accounting and the step limit; True if the episode is
        over (ended here, or reached ``T`` with nothing inside ending it)."""
        if ended:
            if episode_success(info):
                self.episodes_succeeded += 1
                self._samples_in_successes += samples - self._episode_offset
            # Steps taken after the end without a reset count as a new episode's.
            self._episode_offset, self._deadline = samples, samples + self._horizon
            return True
        if samples > self._deadline:
            raise RuntimeError(
                f"step {samples - self._episode_offset} of an episode, past the step limit "
                f"T={self._horizon} of the sample budget: nothing inside this wrapper ends "
                "episodes at T. Wrap a TimeLimit first, e.g. "
                f"{type(self).__name__}(gym.wrappers.TimeLimit(env, {self._horizon}), ...), "
                "or wrap gym.make(env_id), whose TimeLimit is innermost"
            )
        # At T an outer limit (or the learner's loop) ends the episode: flag it here.
        return samples == self._deadline

    # -- state ------------------------------------------------------------------------------
    @property
    def trajectory_length(self) -> int:
        """The K in force for the current trajectory."""
        return self._trajectory_length

    @property
    def policy_entropy(self) -> float | None:
        """The entropy that chose :attr:`trajectory_length`; None before any report."""
        return self._policy_entropy

    @property
    def budget_saved(self) -> float:
        """``1 - samples_used / (episodes_started * T)``; 0.0 before the first episode."""
        budget = self._budget()
        return 1.0 - self.samples_used / budget if budget else 0.0

    def _budget(self) -> int:
        """The sample budget so far, ``episodes_started * T``."""
        if self.max_episode_steps is None:
            raise ValueError(
                "budget_saved needs the episode step limit T, but the env has no "
                "spec.max_episode_steps: pass max_episode_steps= to the wrapper"
            )
        return self.episodes_started * self.max_episode_steps

    @property
    def budget_saved_by_success(self) -> float:
        """The part of :attr:`budget_saved` saved by episodes that reached their goal.

        ``sum(T - length) / (episodes_started * T)`` over the episodes whose last step's
        ``info`` reports success (:func:`~cce_wrappers.outcomes.episode_success`).
        """
        budget = self._budget()
        if not budget:
            return 0.0
        saved = self.episodes_succeeded * self.max_episode_steps - self._samples_in_successes
        return saved / budget

    @property
    def budget_saved_by_failure(self) -> float:
        """The rest of :attr:`budget_saved`: episodes that ended early without success.

        Flip-overs, leaving the region, any other termination or truncation before ``T``,
        every early end of an env that reports no success (``episode_success`` is ``None``:
        the wrapper cannot tell a goal from a crash), and an episode abandoned by a ``reset``
        mid-way. Read at the last step of an episode the two parts sum to
        :attr:`budget_saved`; during an episode, its steps not yet taken (which
        :attr:`budget_saved` counts as unused) are counted here too, so they always do.
        """
        return self.budget_saved - self.budget_saved_by_success

    def report_entropy(self, entropy: float) -> int:
        """Push protocol: record the policy's entropy ``H_c``; returns the next length.

        For CCE the first report becomes ``H_0`` unless ``initial_entropy`` was given. The
        length returned is that of the next trajectory to take its first step: a report made
        after ``reset`` but before the episode's first step sets the length of that episode
        (the step infos carry it); a report made later sets the next episode's (or the next
        trajectory's, with ``update_length_at="trajectory"``). A fixed length only records
        the value, by the same timing. Vector envs: ``envs.unwrapped.call("report_entropy",
        h)``.
        """
        if self._probe is not None:
            raise RuntimeError(
                "this wrapper measures entropy itself through the probe given to "
                "set_entropy_probe(); a pushed value would be overwritten at the next "
                "measurement. Call set_entropy_probe(None) to go back to reporting."
            )
        length = self._record_entropy(entropy)
        if self._length_open:  # no step taken yet: this trajectory follows the report
            self._choose_length()
        return length

    def set_entropy_probe(
        self,
        probe: EntropyProbe | None,
        states: ProbeStates | np.ndarray | Literal["grid", "reservoir"] = "reservoir",
    ) -> None:
        """Pull protocol: the wrapper measures entropy itself at every episode start.

        CCE chooses the length from the measurement; a fixed length only records it
        (``info[POLICY_ENTROPY]``), so that CCE and its baselines log the same quantity.
        The probe is evaluated at ``reset`` (for its info) and again at the episode's first
        step, which fixes the length, so that an update in between counts (autoreset resets
        an episode before the update of the step that ended it). A probe set (or replaced)
        after ``reset`` measures from the next episode start on.

        A reservoir stacks observations into one numeric array: it needs a ``Box``,
        ``Discrete``, ``MultiBinary`` or ``MultiDiscrete`` observation space, and a ``Dict``,
        ``Tuple`` or other structured space raises ``TypeError`` here (they are not
        flattened behind the probe's back: the probe would get a layout the policy never
        sees). Flatten inside the wrapper, ``ConfidenceControlledExploration(
        gymnasium.wrappers.FlattenObservation(env), ...)``, or pass states your probe reads.

        Args:
            probe: ``fn(observations) -> per-state entropies`` (numpy or CPU torch, shape
                ``(n,)`` for ``n`` states); averaged over the states. ``None`` removes the
                probe and returns to the push protocol.
            states: the probe states: ``"reservoir"`` (default: a uniform, seeded sample of
                up to 256 observations seen), ``"grid"`` (5 points per axis of a bounded
                ``Box`` observation space), an array of states, or any
                :class:`~cce_wrappers.probes.ProbeStates`.
        """
        self._measure_at_first_step = False
        if probe is None:
            self._probe, self._probe_states = None, None
            return
        if not callable(probe):
            raise TypeError(f"probe must be callable observations -> entropies, got {probe!r}")
        if isinstance(states, str):
            if states == "reservoir":
                states = ReservoirProbeStates()
            elif states == "grid":
                states = GridProbeStates(self.observation_space)
            else:
                raise ValueError(f"states must be 'reservoir', 'grid', an array or a "
                                 f"ProbeStates, got {states!r}")
        elif not isinstance(states, ProbeStates):
            states = FixedProbeStates(states)
        if isinstance(states, ReservoirProbeStates):
            states.check_space(self.observation_space)
        self._probe, self._probe_states = probe, states

    def measure_entropy(self) -> float:
        """Evaluate the probe over its states and return the mean entropy."""
        if self._probe is None or self._probe_states is None:
            raise RuntimeError("no entropy probe is set: call set_entropy_probe(fn) first")
        states = self._probe_states.states()
        entropies = as_numpy(self._probe(states))
        if entropies.shape != (len(states),):
            raise ValueError(
                f"the entropy probe must return one entropy per state, shape "
                f"({len(states)},), but returned shape {entropies.shape}"
            )
        if not np.all(np.isfinite(entropies)):
            raise ValueError(f"the entropy probe returned non-finite entropies: {entropies}")
        return float(entropies.mean())

    def _record_entropy(self, entropy: float) -> int:
        """Record a reported or measured entropy; returns the next length."""
        raise NotImplementedError


def _refuse_outer_time_limit(wrapper: TrajectoryBoundaryWrapper) -> None:
    """Raise if a ``TimeLimit`` outside ``wrapper`` can truncate episodes it never sees end.

    Gymnasium wrappers keep no reference to the wrappers around them; the only place an
    outer wrapper is visible is the call stack of ``reset``, which it calls through (``reset``
    is called once per episode, so the walk costs nothing measurable). The walk stops at the
    first caller that is not a wrapper around this one (a learner, a vector env).
    """
    inner = min((layer._max_episode_steps for layer in _layers(wrapper.env)
                 if isinstance(layer, gym.wrappers.TimeLimit)), default=sys.maxsize)
    frame = sys._getframe(1)  # wrapper.reset (and any subclass reset calling it)
    while frame is not None:
        owner = frame.f_locals.get("self")
        if owner is not wrapper:
            if not isinstance(owner, gym.Wrapper) or not any(
                    layer is wrapper for layer in _layers(owner.env)):
                return
            if isinstance(owner, gym.wrappers.TimeLimit) and owner._max_episode_steps < inner:
                name, limit = type(wrapper).__name__, owner._max_episode_steps
                raise RuntimeError(
                    f"a TimeLimit(max_episode_steps={limit}) wraps this {name}: its "
                    f"truncations never reach {name}, so the last trajectory of every "
                    "truncated episode would end without a trajectory_boundary flag. Put the "
                    f"limit inside: {name}(gym.wrappers.TimeLimit(env, {limit}), ...), e.g. "
                    f"wrap gym.make(env_id, max_episode_steps={limit}); gym.make(env.spec) "
                    "rebuilds this stack in that order"
                )
        frame = frame.f_back


def _layers(env: gym.Env) -> list[gym.Env]:
    """``env`` and every env it wraps, outermost first."""
    layers = [env]
    while isinstance(layers[-1], gym.Wrapper):
        layers.append(layers[-1].env)
    return layers


class ConfidenceControlledExploration(TrajectoryBoundaryWrapper, gym.utils.RecordConstructorArgs):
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
    shorter length, and an entropy below the floor gives ``alpha``, not a length past it
    (eq. 5 unclipped made ``report_entropy(-1e6)`` with ``k0=50, alpha=100`` a K of
    50,000,100). With the default linear mapping ``k0 <= K_c <= round(alpha)`` for every
    finite entropy.

    Args:
        env: the environment to wrap.
        k0: initial trajectory length ``K_0`` (integer >= 1).
        alpha: sensitivity ``alpha >= k0``; the length at the entropy floor.
        initial_entropy: ``H_0``; by default the first reported (or measured) entropy.
        mapping: any monotonically non-increasing ``(ratio, k0, alpha) -> length`` returning
            one real number; it gets ratios in ``[0, 1]`` and is checked on a grid of them.
            Default: the paper's linear eq. 5.
        k_min, k_max: clip range of the length (default ``[1, no limit]``).
        entropy_floor: entropy measured from (default 0); ``H_0`` must lie above it.
        update_length_at: ``"episode"`` (Algorithm 1) or ``"trajectory"``; by default
            ``"episode"``, and ``"trajectory"`` when trajectories span episodes (the only
            choice then).
        max_episode_steps: ``T`` for :attr:`budget_saved`; default ``env.spec``'s.
        boundary_at_episode_end: True (Algorithm 1) or False (trajectories span episodes);
            see :class:`TrajectoryBoundaryWrapper`.

    Example:
        >>> import gymnasium as gym
        >>> from cce_wrappers import ConfidenceControlledExploration
        >>> env = ConfidenceControlledExploration(gym.make("Pendulum-v1"), k0=50, alpha=500)
        >>> _, info = env.reset(seed=0)
        >>> info[TRAJECTORY_LENGTH]
        50
        >>> env.report_entropy(2.0)  # the first report is H_0: the length stays k0
        50
        >>> _, _, _, _, info = env.step(env.action_space.sample())
        >>> info[TRAJECTORY_LENGTH], info[TRAJECTORY_BOUNDARY]
        (50, False)
        >>> env.report_entropy(1.0)  # half the entropy: longer trajectories, next episode
        275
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
    """

    def __init__(
        self,
        env: gym.Env,
        k0: int,
        alpha: float,
        *,
        initial_entropy: float | None = None,
        mapping: EntropyMapping = linear_mapping,
        k_min: int = 1,
        k_max: int | None = None,
        entropy_floor: float = 0.0,
        update_length_at: Literal["episode", "trajectory"] | None = None,
        max_episode_steps: int | None = None,
        boundary_at_episode_end: bool = True,
    ) -> None:
        if update_length_at is None:  # the only choice that makes sense in each mode
            update_length_at = "episode" if boundary_at_episode_end is True else "trajectory"
        gym.utils.RecordConstructorArgs.__init__(
            self, k0=k0, alpha=alpha, initial_entropy=initial_entropy, mapping=mapping,
            k_min=k_min, k_max=k_max, entropy_floor=entropy_floor,
            update_length_at=update_length_at, max_episode_steps=max_episode_steps,
            boundary_at_episode_end=boundary_at_episode_end,
        )
        TrajectoryBoundaryWrapper.__init__(self, env, max_episode_steps=max_episode_steps,
                                           boundary_at_episode_end=boundary_at_episode_end)
        if update_length_at not in ("episode", "trajectory"):
            raise ValueError(f"update_length_at must be 'episode' or 'trajectory', got "
                             f"{update_length_at!r}")
        if update_length_at == "episode" and not boundary_at_episode_end:
            raise ValueError(
                "update_length_at='episode' needs boundary_at_episode_end=True: when "
                "trajectories span episodes, K is chosen at each trajectory's first step; "
                "leave update_length_at unset"
            )
        self.update_length_at = update_length_at
        self._choose_at_every_trajectory = update_length_at == "trajectory"
        self.schedule = EntropyToLength(
            k0, alpha, mapping=mapping, k_min=k_min, k_max=k_max,
            entropy_floor=entropy_floor, initial_entropy=initial_entropy,
        )
        self._trajectory_length = self.schedule.k0
        self._next_length = self.schedule.k0
        self._next_entropy: float | None = None

    @property
    def next_trajectory_length(self) -> int:
        """The length the next episode (or trajectory, see ``update_length_at``) will use.

        Between ``reset`` and the episode's first step that is the current episode's."""
        return self._next_length

    def _record_entropy(self, entropy: float) -> int:
        entropy = require_finite("entropy", entropy)
        self._next_length = self.schedule.length(entropy)
        self._next_entropy = entropy
        return self._next_length

    def _apply_entropy(self) -> None:
        self._trajectory_length = self._next_length
        self._policy_entropy = self._next_entropy


class FixedTrajectoryLength(TrajectoryBoundaryWrapper, gym.utils.RecordConstructorArgs):
    """A constant trajectory length ``k``: the fixed-K baselines, on the same code path.

    Entropy reports are accepted so that one learner serves CCE and the baselines: they
    are validated (NaN/inf still raise) and recorded in ``info[POLICY_ENTROPY]`` with the
    timing CCE would give them (from the next episode on; from this one if it has taken no
    step yet), but they never change the length.

    ``boundary_at_episode_end=False`` gives the fixed-length rollouts of CleanRL and
    Stable-Baselines3 (``n_steps = k``), spanning episodes; see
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
        env: gym.Env,
        k: int,
        *,
        max_episode_steps: int | None = None,
        boundary_at_episode_end: bool = True,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, k=k, max_episode_steps=max_episode_steps,
            boundary_at_episode_end=boundary_at_episode_end,
        )
        TrajectoryBoundaryWrapper.__init__(self, env, max_episode_steps=max_episode_steps,
                                           boundary_at_episode_end=boundary_at_episode_end)
        self._trajectory_length = require_length("k", k)
        self._next_entropy: float | None = None

    def _record_entropy(self, entropy: float) -> int:
        """Record the entropy for logging; the length stays ``k``."""
        self._next_entropy = require_finite("entropy", entropy)
        return self._trajectory_length

    def _apply_entropy(self) -> None:
        self._policy_entropy = self._next_entropy
