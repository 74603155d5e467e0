"""The entropy -> trajectory-length schedule of CCE (paper eq. 5), with the traps it skips.

``K_c = round(mapping(ratio, k0, alpha))`` with ``ratio = (H_c - floor) / (H_0 - floor)``
clipped to ``[0, 1]``, then clipped to ``[k_min, k_max]``. ``round`` is Python's: halves go to
the even integer, as in ``numpy.round`` (``16.5 -> 16``, ``17.5 -> 18``). The default mapping
is the paper's linear one, ``alpha - ratio * (alpha - k0)``, so with the default floor of 0
this is exactly eq. 5 for every ``H_c`` in ``[0, H_0]``, and ``K_c`` always lies in
``[k0, round(alpha)]``.

Why the extra parameters:
- differential entropy can be <= 0, where ``H_c / H_0`` means nothing: ``H_0`` must lie
  above ``entropy_floor`` (raise it, e.g. to the entropy at a log-std clamp, for policies
  whose entropy starts negative);
- the ratio is clipped to ``[0, 1]``: an ``H_c`` above ``H_0`` (a policy whose log-std is
  unbounded, such as SAC's, can grow more uncertain than it started) gives ``k0``, not a
  length below it (eq. 5 reaches 1 step and below at ``H_c >= H_0 * alpha / (alpha - k0)``),
  and an ``H_c`` below the floor gives ``alpha``, not a length past it without limit
  (``H_c = -1e6`` with ``k0=50, alpha=100`` gave 50,000,100 before the clip);
- ``k_min``/``k_max`` (default ``[1, no limit]``) bound what a custom mapping returns;
- NaN/inf entropy raises, it never becomes a silent K; so does a mapping that returns
  anything but one real number;
- the linear mapping is exact at both ends for any finite ``alpha``: ``alpha - r (alpha -
  k0)`` loses ``k0`` once ``alpha`` passes about ``2**53`` (``alpha=1e300`` gave a first K of
  1, not ``k0``), so there it is computed as ``r k0 + (1 - r) alpha``.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable

import numpy as np

from cce_wrappers._checks import callable_name, real_number, require_finite, require_length

#: A mapping ``(entropy_ratio, k0, alpha) -> length``, monotonically non-increasing in the
#: ratio, returning one real number. The ratio is 1 at the initial entropy and 0 at the
#: entropy floor; :class:`EntropyToLength` clips it to ``[0, 1]`` before the call.
EntropyMapping = Callable[[float, int, float], float]

# Ratios on which a user-given mapping is checked to be monotone: all it is ever given.
_MONOTONICITY_CHECK_RATIOS = np.linspace(0.0, 1.0, 101)


def linear_mapping(entropy_ratio: float, k0: int, alpha: float) -> float:
    """The paper's eq. 5: ``alpha - ratio * (alpha - k0)``.

    :class:`EntropyToLength` passes the ratio clipped to ``[0, 1]``, so the length lies in
    ``[k0, alpha]``: ``k0`` at (and above) ``H_0``, ``alpha`` at (and below) the floor.

    Exact at ratio 1 (``k0``) and 0 (``alpha``) for any finite ``alpha``: where ``alpha - k0``
    is not exact in floating point (``alpha`` beyond about ``2**53``), the length is computed
    as ``ratio * k0 + (1 - ratio) * alpha`` instead.

    Example:
        >>> linear_mapping(1.0, 180, 3200)  # at H_0 the length is k0
        180.0
        >>> round(linear_mapping(0.96, 180, 3200))
        301
        >>> linear_mapping(1.0, 50, 1e300), linear_mapping(0.0, 50, 1e300)
        (50.0, 1e+300)
    """
    gap = alpha - k0
    if alpha - gap == k0:  # the subtraction was exact: eq. 5 as written, the committed runs'
        return float(alpha - entropy_ratio * gap)
    return float(entropy_ratio * k0 + (1.0 - entropy_ratio) * alpha)


def resolve_mapping(mapping: EntropyMapping | str | None) -> EntropyMapping:
    """A wrapper's ``mapping`` argument as a function: ``None`` is :func:`linear_mapping`, a
    string ``"module:function"`` is imported (what an ``env.spec`` records)."""
    if mapping is None:
        return linear_mapping
    if isinstance(mapping, str):
        module_name, _, qualname = mapping.partition(":")
        try:
            target: object = importlib.import_module(module_name)
            for part in qualname.split("."):
                target = getattr(target, part)
        except (ImportError, AttributeError, ValueError) as error:
            raise ValueError(f"mapping {mapping!r} does not name an importable function "
                             f"'module:function': {error}") from error
        mapping = target  # type: ignore[assignment]
    if not callable(mapping):
        raise TypeError(f"mapping must be callable (ratio, k0, alpha) -> length, an import path "
                        f"'module:function', or None (linear), got {mapping!r}")
    return mapping


def mapping_for_spec(mapping: EntropyMapping) -> EntropyMapping | str | None:
    """What ``env.spec`` records for ``mapping``: ``None`` for the linear default, the import
    path ``"module:function"`` for a function importable by that path, else the callable
    itself (``spec.to_json()`` then fails on it; define the mapping at module level)."""
    if mapping is linear_mapping:
        return None
    path = f"{getattr(mapping, '__module__', None)}:{getattr(mapping, '__qualname__', '')}"
    try:
        if "<" not in path and resolve_mapping(path) is mapping:
            return path
    except (ValueError, TypeError):
        pass
    return mapping


def schedule_for_horizon(max_episode_steps: int) -> tuple[int, int]:
    """The project's rule for ``(k0, alpha)`` on an env with episode step limit ``T``.

    ``k0 = max(1, T // 10)`` and ``alpha = 2 * T``: short trajectories while the policy is
    uncertain, and ``K_c`` reaches ``T`` only when the entropy ratio has fallen to one half
    (``alpha - r (alpha - k0) = T`` at ``r = T / (2 T - k0)``, about 0.53). These are the
    settings of the learning suite, where every learner in ``algos/`` learned sparse goals it
    was not tuned on; the evidence, and what other choices did, is on the "Choosing k0 and
    alpha" page of the docs.

    Example:
        >>> schedule_for_horizon(400), schedule_for_horizon(200), schedule_for_horizon(5)
        ((40, 800), (20, 400), (1, 10))
    """
    horizon = require_length("max_episode_steps", max_episode_steps)
    return max(1, horizon // 10), 2 * horizon


class EntropyToLength:
    """Maps a policy entropy to a trajectory length; the first entropy seen becomes ``H_0``.

    The entropy ratio ``(H_c - floor) / (H_0 - floor)`` is clipped to ``[0, 1]`` before the
    mapping: with the default linear mapping the length always lies in ``[k0, round(alpha)]``
    (``k0`` for any ``H_c >= H_0``, ``alpha`` for any ``H_c <= floor``).

    Args:
        k0: the initial length, used while the entropy equals ``H_0`` (paper's ``K_0``).
        alpha: sensitivity, ``alpha >= k0``; the length reached at the floor (paper's alpha).
        mapping: any monotonically non-increasing ``(ratio, k0, alpha) -> length`` that
            returns one real number, for ratios in ``[0, 1]``; checked on a grid of them.
        k_min, k_max: clip range for the rounded length (``k_max=None``: no upper clip).
        entropy_floor: the entropy measured from; ``H_0`` must exceed it.
        initial_entropy: ``H_0``; ``None`` takes the first entropy passed to :meth:`length`.

    Example:
        >>> schedule = EntropyToLength(k0=180, alpha=3200)
        >>> schedule.length(2.5)  # first entropy: becomes H_0, so K = k0
        180
        >>> schedule.length(0.96 * 2.5)
        301
        >>> schedule.length(5.0), schedule.length(-1e6)  # the ratio is clipped to [0, 1]
        (180, 3200)
    """

    def __init__(
        self,
        k0: int,
        alpha: float,
        *,
        mapping: EntropyMapping | str | None = linear_mapping,
        k_min: int = 1,
        k_max: int | None = None,
        entropy_floor: float = 0.0,
        initial_entropy: float | None = None,
    ) -> None:
        self.k0 = require_length("k0", k0)
        self.alpha = require_finite("alpha", alpha)
        if self.alpha < self.k0:
            raise ValueError(f"alpha must be >= k0 (the paper's alpha >= K0), got alpha={alpha!r} "
                             f"< k0={k0!r}")
        self.k_min = require_length("k_min", k_min)
        self.k_max = None if k_max is None else require_length("k_max", k_max)
        if self.k_max is not None and self.k_min > self.k_max:
            raise ValueError(f"k_min must be <= k_max, got k_min={k_min!r} > k_max={k_max!r}")
        if self.k0 < self.k_min or (self.k_max is not None and self.k0 > self.k_max):
            raise ValueError(
                f"k0={k0!r} lies outside [k_min, k_max] = [{k_min!r}, {k_max!r}]: "
                "the initial length would be clipped away"
            )
        self.mapping = resolve_mapping(mapping)
        mapping = self.mapping
        if mapping is not linear_mapping:
            self._check_monotone(mapping)
        self.entropy_floor = require_finite("entropy_floor", entropy_floor)
        self._initial_entropy: float | None = None
        if initial_entropy is not None:
            self._set_initial_entropy(initial_entropy, "initial_entropy")

    @property
    def initial_entropy(self) -> float | None:
        """``H_0``: given, or the first entropy passed to :meth:`length`; None before.

        Settable while unknown (to restore a saved run's ``H_0`` before its next report); once
        known it anchors every length, and setting another value raises.
        """
        return self._initial_entropy

    @initial_entropy.setter
    def initial_entropy(self, value: float) -> None:
        if self._initial_entropy is not None:
            if require_finite("initial_entropy", value) == self._initial_entropy:
                return
            raise ValueError(f"H_0 is already {self._initial_entropy!r} and anchors every "
                             f"length so far; it cannot become {value!r}. Build a new wrapper "
                             "(initial_entropy=) to start from another H_0")
        self._set_initial_entropy(value, "initial_entropy")

    def _set_initial_entropy(self, value: float, name: str) -> None:
        initial_entropy = require_finite(name, value)
        if initial_entropy <= self.entropy_floor:
            raise ValueError(
                f"{name} (H_0) must be above entropy_floor={self.entropy_floor!r}, got "
                f"{initial_entropy!r}: the ratio (H_c - floor) / (H_0 - floor) needs a "
                "positive denominator; lower entropy_floor (differential entropy can be "
                "negative) or pass initial_entropy"
            )
        self._initial_entropy = initial_entropy

    def _mapped(self, ratio: float) -> float:
        """``mapping(ratio, k0, alpha)`` as a float; raises unless it is one real number."""
        value = self.mapping(ratio, self.k0, self.alpha)
        number = real_number(value)
        if number is None:
            name = callable_name(self.mapping)
            raise TypeError(
                f"mapping {name} must return one real number of steps (a python or numpy "
                f"int or float, or a 0-d array), but {name}({ratio!r}, k0={self.k0!r}, "
                f"alpha={self.alpha!r}) returned {value!r} ({type(value).__name__})"
            )
        return number

    def _check_monotone(self, mapping: EntropyMapping) -> None:
        lengths = np.array([self._mapped(float(r)) for r in _MONOTONICITY_CHECK_RATIOS])
        if not np.all(np.isfinite(lengths)):
            raise ValueError("mapping returned a non-finite length on the check grid of "
                             "entropy ratios [0, 1]")
        rises = np.flatnonzero(np.diff(lengths) > 1e-9 * max(1.0, float(np.abs(lengths).max())))
        if rises.size:
            i = int(rises[0])
            ratio_low, ratio_high = _MONOTONICITY_CHECK_RATIOS[i], _MONOTONICITY_CHECK_RATIOS[i + 1]
            raise ValueError(
                "mapping must be monotonically non-increasing in the entropy ratio, but "
                f"mapping({ratio_low:.2f})={lengths[i]:.6g} < "
                f"mapping({ratio_high:.2f})={lengths[i + 1]:.6g}"
            )

    def entropy_ratio(self, entropy: float) -> float:
        """``(H_c - floor) / (H_0 - floor)``, not clipped; needs ``H_0``."""
        if self._initial_entropy is None:
            raise ValueError("the initial entropy H_0 is not known yet: pass initial_entropy "
                             "or call length() once")
        floor = self.entropy_floor
        above, initial_above = entropy - floor, self._initial_entropy - floor
        if not (math.isfinite(above) and math.isfinite(initial_above)):  # past 1.8e308: halve
            above, initial_above = entropy / 2 - floor / 2, self._initial_entropy / 2 - floor / 2
        return above / initial_above

    def length(self, entropy: float) -> int:
        """The trajectory length for policy entropy ``entropy`` (sets ``H_0`` the first time).

        The mapping gets :meth:`entropy_ratio` clipped to ``[0, 1]``.
        """
        entropy = require_finite("entropy", entropy)
        if self._initial_entropy is None:
            self._set_initial_entropy(entropy, "the first reported entropy")
        raw = self._mapped(min(max(self.entropy_ratio(entropy), 0.0), 1.0))
        if not np.isfinite(raw):
            raise ValueError(f"mapping returned a non-finite length {raw!r} for entropy "
                             f"{entropy!r}")
        length = max(round(raw), self.k_min)
        return length if self.k_max is None else min(length, self.k_max)
