"""Probe states: the observations over which the pull protocol measures policy entropy.

A probe-state source has ``states() -> np.ndarray`` (a batch, first axis over states) and
``observe(observation)``, which the wrapper calls with every observation it passes on.
Three sources ship: a user-given array, a grid over a bounded ``Box`` observation space,
and a bounded, seeded reservoir sample of the observations seen so far.
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces

__all__ = ["FixedProbeStates", "GridProbeStates", "ProbeStates", "ReservoirProbeStates"]


@runtime_checkable
class ProbeStates(Protocol):
    """What :meth:`set_entropy_probe` accepts as ``states``."""

    def states(self) -> np.ndarray:
        """The probe states, first axis over states."""
        ...

    def observe(self, observation: Any) -> None:
        """Called with every observation the wrapper passes on."""
        ...


class FixedProbeStates:
    """A user-given batch of states, shape ``(n, *observation_shape)``.

    Example:
        >>> import numpy as np
        >>> FixedProbeStates(np.zeros((3, 2))).states().shape
        (3, 2)
    """

    def __init__(self, states: Any) -> None:
        states = np.array(states)  # a copy: later edits of the caller's array do not leak in
        if states.ndim < 1 or states.shape[0] == 0:
            raise ValueError(f"states must hold at least one state along axis 0, got shape "
                             f"{states.shape}")
        self._states = states

    def states(self) -> np.ndarray:
        return self._states

    def observe(self, observation: Any) -> None:
        """Fixed states ignore what the env emits."""


class GridProbeStates:
    """A regular grid over a bounded ``Box``: ``points_per_dimension`` per axis.

    Example:
        >>> import numpy as np
        >>> from gymnasium import spaces
        >>> box = spaces.Box(low=-1.0, high=1.0, shape=(2,))
        >>> GridProbeStates(box, points_per_dimension=3).states().shape
        (9, 2)
    """

    def __init__(
        self, space: spaces.Space, points_per_dimension: int = 5, max_states: int = 100_000
    ) -> None:
        if not isinstance(space, spaces.Box):
            raise TypeError(f"a grid probe needs a Box observation space, got {space!r}")
        if not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
            unbounded = np.flatnonzero(~(np.isfinite(space.low) & np.isfinite(space.high)))
            raise ValueError(
                f"a grid probe needs a bounded Box observation space, but dimensions "
                f"{unbounded.tolist()} are unbounded (low={space.low}, high={space.high}); "
                "give the states yourself (an array) or use the reservoir"
            )
        if isinstance(points_per_dimension, bool) or not isinstance(points_per_dimension, int) \
                or points_per_dimension < 1:
            raise ValueError(f"points_per_dimension must be an integer >= 1, got "
                             f"{points_per_dimension!r}")
        count = points_per_dimension ** int(np.prod(space.shape))
        if count > max_states:
            raise ValueError(
                f"a grid of {points_per_dimension} points over {int(np.prod(space.shape))} "
                f"dimensions has {count} states, more than max_states={max_states}; lower "
                "points_per_dimension or use the reservoir"
            )
        axes = [np.linspace(lo, hi, points_per_dimension)
                for lo, hi in zip(space.low.ravel(), space.high.ravel(), strict=True)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, *space.shape)
        self._states = grid.astype(space.dtype)

    def states(self) -> np.ndarray:
        return self._states

    def observe(self, observation: Any) -> None:
        """A grid does not depend on what the env emits."""


class ReservoirProbeStates:
    """A uniform sample of at most ``capacity`` observations seen so far (seeded).

    Uses Li's Algorithm L: after the reservoir fills, it draws how many observations to
    skip before the next replacement, so the per-step cost is one integer comparison.

    Example:
        >>> import numpy as np
        >>> reservoir = ReservoirProbeStates(capacity=4, seed=0)
        >>> for t in range(100):
        ...     reservoir.observe(np.array([t, t]))
        >>> reservoir.states().shape
        (4, 2)
    """

    def __init__(self, capacity: int = 256, seed: int = 0) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity must be an integer >= 1, got {capacity!r}")
        self.capacity = capacity
        self._rng = np.random.default_rng(seed)
        self._buffer: np.ndarray | None = None
        self._filled = 0
        self._seen = 0
        self._next_replacement = 0
        self._weight = 1.0

    def _draw_next_replacement(self) -> None:
        # Algorithm L: W <- W * U^(1/k); skip floor(log U' / log(1 - W)) items.
        # 1 - random() lies in (0, 1], so the logs stay finite.
        self._weight *= math.exp(math.log(1.0 - self._rng.random()) / self.capacity)
        skip = math.floor(math.log(1.0 - self._rng.random()) / math.log1p(-self._weight))
        self._next_replacement = self._seen + skip + 1

    def observe(self, observation: Any) -> None:
        if self._filled < self.capacity:
            observation = np.asarray(observation)
            if self._buffer is None:
                self._buffer = np.empty((self.capacity, *observation.shape), observation.dtype)
            self._buffer[self._filled] = observation
            self._filled += 1
            self._seen += 1
            if self._filled == self.capacity:
                self._draw_next_replacement()
            return
        self._seen += 1
        if self._seen == self._next_replacement:
            self._buffer[self._rng.integers(self.capacity)] = observation
            self._draw_next_replacement()

    def states(self) -> np.ndarray:
        if self._buffer is None:
            raise ValueError("the reservoir is empty: no observation has been seen yet")
        return self._buffer[: self._filled]

    #: Observation spaces whose observations are numeric arrays of one shape: what a
    #: reservoir can stack.
    ARRAY_SPACES = (spaces.Box, spaces.Discrete, spaces.MultiBinary, spaces.MultiDiscrete)

    @classmethod
    def check_space(cls, space: spaces.Space) -> None:
        """Raise ``TypeError`` unless ``space``'s observations stack into a numeric array.

        A ``Dict``, ``Tuple`` (or ``Text``, ``Graph``, ...) observation would reach the probe
        as a ``dtype=object`` array. Such spaces are refused rather than flattened: a
        flattened layout is one the policy (and so the probe) never sees.

        Example:
            >>> from gymnasium import spaces
            >>> ReservoirProbeStates.check_space(spaces.Box(-1.0, 1.0, shape=(3,)))
            >>> ReservoirProbeStates.check_space(spaces.Dict({"a": spaces.Discrete(2)}))
            Traceback (most recent call last):
            ...
            TypeError: a reservoir of probe states stacks observations into one numeric ...
        """
        if not isinstance(space, cls.ARRAY_SPACES):
            allowed = ", ".join(allowed.__name__ for allowed in cls.ARRAY_SPACES)
            raise TypeError(
                "a reservoir of probe states stacks observations into one numeric array, but "
                f"the observation space is {space!r}: its observations would reach the probe "
                f"as a dtype=object array. Allowed: {allowed} observation spaces. Flatten "
                "inside the wrapper (ConfidenceControlledExploration(gymnasium.wrappers."
                "FlattenObservation(env), ...), so that the policy and the probe both see "
                "flat arrays), or pass states= an array (or a ProbeStates) your probe reads"
            )
