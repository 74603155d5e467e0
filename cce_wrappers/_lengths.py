"""Where each trajectory's length K comes from: the part the single-env and vector wrappers share.

A *length rule* answers three questions: the length of a trajectory that starts now
(:meth:`start`), the length of the open trajectory after an entropy report that arrives before
its first step (:meth:`revise`), and the length the next trajectory to start would take
(:meth:`upcoming`). CCE's rule follows the entropy, the fixed baseline's never moves, and the
random baseline's draws once each time a new trajectory gets its length (:meth:`start`), never
at a revision, so that the number of draws (and so a seeded run) never depends on how often the
learner reports.

:class:`LengthChoice` is the entropy side both wrapper families share: the push protocol
(:meth:`~LengthChoice.report_entropy`), the pull protocol (a probe), and the moment a length is
fixed (a trajectory's first step).
"""

from __future__ import annotations

import math
import multiprocessing
import warnings
from collections.abc import Callable
from typing import Any, Literal

import numpy as np
from gymnasium import spaces

from cce_wrappers._checks import per_state_entropies, require_finite, require_length
from cce_wrappers.diagnostics import ConstantTrajectoryLengthWarning
from cce_wrappers.probes import FixedProbeStates, GridProbeStates, ProbeStates, ReservoirProbeStates
from cce_wrappers.schedule import EntropyToLength, schedule_for_horizon

#: ``fn(observations) -> per-state entropies``: a batch of probe states in, shape ``(n,)`` out.
EntropyProbe = Callable[[np.ndarray], Any]

# Mixed into the seeds of the random lengths, so that reset(seed=s) gives the lengths a stream
# of their own, not the one the env's np_random draws from the same s.
_LENGTH_STREAM = 0x4B4C454E  # "KLEN"


class ScheduledLength:
    """CCE: the length from the latest entropy through an :class:`EntropyToLength`.

    With ``constant_from`` (``T``, when every episode end is a boundary) it warns once when K
    can no longer vary: ``k0 >= T`` (at construction), or a first entropy report whose
    ``K_c >= T`` (then every lower entropy gives ``K_c >= T`` too).
    """

    def __init__(self, schedule: EntropyToLength, constant_from: int | None = None) -> None:
        self.schedule = schedule
        self._pending = schedule.k0
        self._constant_from = constant_from
        if constant_from is not None and schedule.k0 >= constant_from:
            _warn_constant(f"k0={schedule.k0} >= T={constant_from}", constant_from)
            self._constant_from = None

    def record(self, entropy: float) -> None:
        self._pending = self.schedule.length(entropy)
        if self._constant_from is not None:  # only the first report is checked
            if self._pending >= self._constant_from:
                _warn_constant(f"the first entropy report gives K_c={self._pending} >= "
                               f"T={self._constant_from}", self._constant_from)
            self._constant_from = None

    def restored(self) -> None:
        """A saved run's ``H_0`` was set: its K may have grown long ago, so its next report
        is no "first" one and is not checked."""
        self._constant_from = None

    def start(self) -> int:
        return self._pending

    def revise(self, current: int) -> int:
        return self._pending

    def upcoming(self) -> int:
        return self._pending


def _warn_constant(cause: str, horizon: int) -> None:
    warnings.warn(
        f"CCE cannot vary K here: {cause}, so every trajectory is a whole episode and the "
        f"wrapper is a fixed length of T={horizon} (one update per episode). Choose k0 well "
        f"below T, e.g. (k0, alpha) = cce_wrappers.schedule_for_horizon({horizon}) = "
        f"{schedule_for_horizon(horizon)}",
        ConstantTrajectoryLengthWarning, stacklevel=5,  # the line that built or reported
    )


class ConstantLength:
    """The fixed-K baselines: ``k`` for every trajectory."""

    def __init__(self, k: int) -> None:
        self.k = require_length("k", k)

    def record(self, entropy: float) -> None:
        """Reports are only logged: the length stays ``k``."""

    def start(self) -> int:
        return self.k

    def revise(self, current: int) -> int:
        return self.k

    def upcoming(self) -> int:
        return self.k


RandomDistribution = Literal["geometric", "uniform"]


class RandomLength:
    """The random-length baselines: one seeded draw per new trajectory length (:meth:`start`).

    ``"geometric"``: ``K = 2**J``, ``J ~ Geometric(1/2)`` on ``{1, 2, ...}``, then
    ``J = min(J, floor(log2 max_length))``. ``"uniform"``: ``K`` uniform on the integers
    ``low, ..., high``. The next trajectory's length is drawn when the current one starts,
    so that :meth:`upcoming` can answer before it is needed.
    """

    def __init__(self, distribution: RandomDistribution, *, low: int = 1, high: int = 1,
                 max_level: int = 1, seed: int | None = None) -> None:
        self.distribution = distribution
        self.low, self.high, self.max_level = low, high, max_level
        self.seed = seed
        self._rng = self._generator([])
        self._upcoming = self._draw()

    def _generator(self, reset_seeds: list[int]) -> np.random.Generator:
        entropy = [*reset_seeds, *([] if self.seed is None else [self.seed])]
        return np.random.default_rng([*entropy, _LENGTH_STREAM] if entropy else None)

    def reseed(self, reset_seeds: list[int]) -> None:
        """A seeded ``reset``: a new generator from its seeds (and ``seed=``); draws anew."""
        self._rng = self._generator(reset_seeds)
        self._upcoming = self._draw()

    def _draw(self) -> int:
        if self.distribution == "geometric":
            return 2 ** min(int(self._rng.geometric(0.5)), self.max_level)
        return int(self._rng.integers(self.low, self.high, endpoint=True))

    def record(self, entropy: float) -> None:
        """Reports are only logged: the lengths are drawn."""

    def start(self) -> int:
        length, self._upcoming = self._upcoming, self._draw()
        return length

    def revise(self, current: int) -> int:
        return current

    def upcoming(self) -> int:
        return self._upcoming


LengthRule = ScheduledLength | ConstantLength | RandomLength


def scheduled_length_rule(
    k0: int | None, alpha: float | None, horizon: int | None, *,
    mapping: Callable[[float, int, float], float], k_min: int, k_max: int | None,
    entropy_floor: float, initial_entropy: float | None, constant_from: int | None,
) -> ScheduledLength:
    """The rule of both CCE wrappers: ``k0``/``alpha`` (``None``: the project's rule from
    ``T``) through an :class:`EntropyToLength`."""
    k0, alpha = default_k0_alpha(k0, alpha, horizon)
    schedule = EntropyToLength(k0, alpha, mapping=mapping, k_min=k_min, k_max=k_max,
                               entropy_floor=entropy_floor, initial_entropy=initial_entropy)
    return ScheduledLength(schedule, constant_from)


class EntropyScheduled:
    """The read-outs of CCE's schedule, for the single-env and the vector CCE wrappers."""

    _lengths: ScheduledLength

    @property
    def schedule(self) -> EntropyToLength:
        """The entropy -> length schedule (``k0``, ``alpha``, ``H_0``, the mapping)."""
        return self._lengths.schedule

    @property
    def initial_entropy(self) -> float | None:
        """``H_0``: given, or the first entropy reported (or measured); None before.

        Settable while unknown, e.g. to restore a saved run's ``H_0`` before reporting its
        last entropy (which then sets K, with no ``ConstantTrajectoryLengthWarning``: the
        saved run's K may have grown to ``T`` long ago); once known, another value raises.
        """
        return self._lengths.schedule.initial_entropy

    @initial_entropy.setter
    def initial_entropy(self, value: float) -> None:
        self._lengths.schedule.initial_entropy = value
        self._lengths.restored()


def random_length_rule(
    distribution: str, *, max_length: int | None, k0: int | None, alpha: int | None,
    horizon: int | None, seed: int | None,
) -> RandomLength:
    """The rule of ``RandomTrajectoryLength(distribution, ...)``, its arguments checked."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
        raise TypeError(f"seed must be an integer or None, got {seed!r}")
    if distribution == "geometric":
        if k0 is not None or alpha is not None:
            raise ValueError("k0 and alpha bound the 'uniform' distribution; the geometric one "
                             "takes max_length (T_max) only")
        if max_length is None:
            if horizon is None:
                raise ValueError("the geometric lengths are capped at T_max, by default the "
                                 "env's step limit T, but the env has no spec.max_episode_steps: "
                                 "pass max_length= (or max_episode_steps=)")
            max_length = horizon
        max_length = require_length("max_length", max_length)
        if max_length < 2:
            raise ValueError(f"max_length (T_max) must be >= 2: the shortest geometric length is "
                             f"2**1, got {max_length}")
        return RandomLength("geometric", max_level=math.floor(math.log2(max_length)),
                            seed=None if seed is None else int(seed))
    if distribution == "uniform":
        if max_length is not None:
            raise ValueError("max_length caps the 'geometric' distribution; the uniform one "
                             "takes k0 and alpha")
        k0, alpha = default_k0_alpha(k0, alpha, horizon)
        low, high = require_length("k0", k0), require_length("alpha", alpha)
        if high < low:
            raise ValueError(f"alpha must be >= k0, got k0={k0!r} > alpha={alpha!r}")
        return RandomLength("uniform", low=low, high=high,
                            seed=None if seed is None else int(seed))
    raise ValueError(f"distribution must be 'geometric' (MAC's K = 2**J) or 'uniform' "
                     f"(integers k0..alpha), got {distribution!r}")


def default_k0_alpha(k0: Any, alpha: Any, horizon: int | None) -> tuple[Any, Any]:
    """``k0`` and ``alpha``, each ``None`` replaced by ``schedule_for_horizon(T)``'s value."""
    if k0 is not None and alpha is not None:
        return k0, alpha
    if horizon is None:
        raise ValueError("k0=None or alpha=None takes schedule_for_horizon(T), but the env has "
                         "no spec.max_episode_steps: pass max_episode_steps=, or k0 and alpha")
    rule_k0, rule_alpha = schedule_for_horizon(horizon)
    return (rule_k0 if k0 is None else k0), (rule_alpha if alpha is None else alpha)


def in_worker_process() -> bool:
    """True in a daemonic multiprocessing child, such as an ``AsyncVectorEnv`` (or
    Stable-Baselines3 ``SubprocVecEnv``) worker, which a learner's objects reach only as
    pickled copies."""
    process = multiprocessing.current_process()
    return multiprocessing.parent_process() is not None and (
        process.daemon or process.name.startswith("Worker<"))


class LengthChoice:
    """The entropy input and the moment the length is fixed, for both wrapper families.

    A trajectory's length is chosen when it starts (:meth:`_open_trajectory`), from the latest
    entropy, and may be chosen again until its first step (:meth:`_fix_length`): a report, or
    a probe evaluated again at that step, revises it.

    One convention for what a host class (a single-env or a vector wrapper) provides: the
    length rule, passed once to :meth:`_init_length_choice`; the probe's observation space,
    as the ``_probe_space`` property; and one hook, :meth:`_length_chosen`, called after
    every choice (a no-op here), where the host recomputes where the trajectory ends. The
    host calls the moments (:meth:`_open_trajectory` at a trajectory's start,
    :meth:`_fix_length` at its first step); nothing else is overridden.
    """

    _lengths: LengthRule
    _trajectory_length: int
    _probe_runs_in_env_process: bool

    def _init_length_choice(self, lengths: LengthRule) -> None:
        self._lengths = lengths
        self._trajectory_length = lengths.upcoming()
        self._policy_entropy: float | None = None
        self._pending_entropy: float | None = None
        self._probe: EntropyProbe | None = None
        self._probe_states: ProbeStates | None = None
        # True from a trajectory's start until its first step: its length may still change.
        self._length_open = False
        # Evaluate the probe again at that first step (it was evaluated at the start).
        self._measure_at_first_step = False
        self._trajectory_started = False  # has any trajectory started yet?

    # -- the moments ----------------------------------------------------------------------
    def _open_trajectory(self) -> None:
        """A trajectory starts: choose its length now; it may change until its first step."""
        self._length_open = True
        self._trajectory_started = True
        self._measure_at_first_step = self._probe is not None
        self._choose_length(opening=True)

    def _fix_length(self) -> None:
        """The trajectory's first step: its length is fixed now (after a last measurement)."""
        self._length_open = False
        if self._measure_at_first_step:  # the policy may have changed since the start
            self._choose_length(opening=False)

    def _choose_length(self, opening: bool) -> None:
        if self._probe is not None:
            self._record_entropy(self.measure_entropy())
        self._commit_pending_length(opening)
        self._length_chosen()

    def _commit_pending_length(self, opening: bool) -> None:
        """Put the pending length and entropy in force for the current trajectory: a new
        trajectory's (``opening``), or the open one's after a report before its first step."""
        self._trajectory_length = (self._lengths.start() if opening
                                   else self._lengths.revise(self._trajectory_length))
        self._policy_entropy = self._pending_entropy

    def _length_chosen(self) -> None:
        """Called after every choice of the length (the host recomputes where it ends)."""

    def _record_entropy(self, entropy: Any) -> None:
        self._pending_entropy = require_finite("entropy", entropy)
        self._lengths.record(self._pending_entropy)

    # -- state ------------------------------------------------------------------------------
    @property
    def trajectory_length(self) -> int:
        """The K in force for the current trajectory."""
        return self._trajectory_length

    @property
    def next_trajectory_length(self) -> int:
        """The K of the next trajectory to take its first step: the current one's until its
        first step, then the following one's (what :meth:`report_entropy` returns)."""
        return self._trajectory_length if self._length_open else self._lengths.upcoming()

    @property
    def policy_entropy(self) -> float | None:
        """The entropy recorded for the current trajectory; None before any report."""
        return self._policy_entropy

    # -- push protocol ------------------------------------------------------------------------
    def report_entropy(self, entropy: float) -> int:
        """Push protocol: record the policy's entropy ``H_c``; returns the next length.

        For CCE the first report becomes ``H_0`` unless ``initial_entropy`` was given. The
        length returned is that of the next trajectory to take its first step: a report made
        after a trajectory starts but before its first step sets that trajectory's length (the
        step infos carry it); a report made later sets a later trajectory's. A fixed or random
        length only records the value, by the same timing (``info[POLICY_ENTROPY]``), so that
        CCE and its baselines log the same quantity.
        """
        if self._probe is not None:
            raise RuntimeError(
                "this wrapper measures entropy itself through the probe given to "
                "set_entropy_probe(); a pushed value would be overwritten at the next "
                "measurement. Call set_entropy_probe(None) to go back to reporting."
            )
        self._record_entropy(entropy)
        if self._length_open:  # no step taken yet: this trajectory follows the report
            self._choose_length(opening=False)
        return self.next_trajectory_length

    # -- pull protocol ------------------------------------------------------------------------
    @property
    def _probe_space(self) -> spaces.Space:
        """The space of one observation the probe sees."""
        raise NotImplementedError

    def set_entropy_probe(
        self,
        probe: EntropyProbe | None,
        states: ProbeStates | np.ndarray | Literal["grid", "reservoir"] = "reservoir",
    ) -> None:
        """Pull protocol: the wrapper measures entropy itself at every trajectory start.

        CCE chooses the length from the measurement; a fixed or random length only records it
        (``info[POLICY_ENTROPY]``). The probe is evaluated when a trajectory starts (for the
        ``reset`` info) and again at its first step, which fixes the length, so that an
        update in between counts (autoreset resets an episode before the update of the step
        that ended it). A probe set (or replaced) mid-trajectory measures from the next start.

        A reservoir stacks observations into one numeric array: it needs a ``Box``,
        ``Discrete``, ``MultiBinary`` or ``MultiDiscrete`` observation space, and a ``Dict``,
        ``Tuple`` or other structured space raises ``TypeError`` here (they are not
        flattened behind the probe's back: the probe would get a layout the policy never
        sees). Flatten inside the wrapper, e.g. ``ConfidenceControlledExploration(
        gymnasium.wrappers.FlattenObservation(env), ...)``, or pass states your probe reads.
        A wrapper that changes observations (``NormalizeObservation``, any
        ``ObservationWrapper``) belongs inside the boundary wrapper too, so that the probe
        sees what the policy sees; :func:`~cce_wrappers.check_wrapper_order` checks it.

        **Vector envs.** A single-env wrapper refuses a probe inside a daemonic multiprocessing
        child, such as an ``AsyncVectorEnv`` or Stable-Baselines3 ``SubprocVecEnv`` worker
        (``envs.unwrapped.call("set_entropy_probe", p)``): the probe, and the policy it
        closes over, would arrive there as a pickled copy that the learner's updates never
        reach, and K would stay at ``k0``. Two ways work: push through the vector env
        (``envs.unwrapped.call("report_entropy", h)``), or wrap the vector env in
        :class:`~cce_wrappers.VectorConfidenceControlledExploration`, whose probe runs in the
        learner's process. (``SyncVectorEnv`` runs its sub-envs in the learner's process, so
        ``call("set_entropy_probe", p)`` works there.)

        Args:
            probe: ``fn(observations) -> per-state entropies`` (numpy or CPU torch, shape
                ``(n,)`` for ``n`` states); averaged over the states. ``None`` removes the
                probe and returns to the push protocol.
            states: the probe states: ``"reservoir"`` (default: a uniform, seeded sample of
                up to 256 observations seen), ``"grid"`` (5 points per axis of a bounded
                ``Box`` observation space), an array of states, or any
                :class:`~cce_wrappers.probes.ProbeStates`.
        """
        if probe is not None and self._probe_runs_in_env_process and in_worker_process():
            raise RuntimeError(
                "set_entropy_probe() reached a worker process (AsyncVectorEnv or SubprocVecEnv): "
                "the probe arrived as a pickled copy that the learner's updates never reach, so "
                "K would stay at k0. Push instead, envs.unwrapped.call('report_entropy', h), or "
                "wrap the vector env in VectorConfidenceControlledExploration, whose probe runs "
                "in the learner's process"
            )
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
                states = GridProbeStates(self._probe_space)
            else:
                raise ValueError(f"states must be 'reservoir', 'grid', an array or a "
                                 f"ProbeStates, got {states!r}")
        elif not isinstance(states, ProbeStates):
            states = FixedProbeStates(states)
        if isinstance(states, ReservoirProbeStates):
            states.check_space(self._probe_space)
        self._probe, self._probe_states = probe, states

    @property
    def entropy_probe(self) -> EntropyProbe | None:
        """The probe set by :meth:`set_entropy_probe`; None under the push protocol."""
        return self._probe

    def measure_entropy(self) -> float:
        """Evaluate the probe over its states and return the mean entropy."""
        if self._probe is None or self._probe_states is None:
            raise RuntimeError("no entropy probe is set: call set_entropy_probe(fn) first")
        states = self._probe_states.states()
        return float(per_state_entropies(self._probe, states).mean())
