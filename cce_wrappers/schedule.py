"""The entropy -> trajectory-length schedule of CCE (paper eq. 5), with the traps it skips.

``K_c = round(mapping(ratio, k0, alpha))`` with ``ratio = (H_c - floor) / (H_0 - floor)``,
clipped to ``[k_min, k_max]``. ``round`` is Python's: halves go to the even integer, as in
``numpy.round`` (``16.5 -> 16``, ``17.5 -> 18``). The default mapping is the paper's linear one,
``alpha - ratio * (alpha - k0)``, so with the default floor of 0 this is exactly eq. 5.

Why the extra parameters:
- differential entropy can be <= 0, where ``H_c / H_0`` means nothing: ``H_0`` must lie
  above ``entropy_floor`` (raise it, e.g. to the entropy at a log-std clamp, for policies
  whose entropy starts negative);
- an ``H_c`` above ``H_0`` drives eq. 5 below 1 step: ``k_min`` (default 1) clips it;
- NaN/inf entropy raises, it never becomes a silent K.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cce_wrappers._checks import require_finite, require_length

#: A mapping ``(entropy_ratio, k0, alpha) -> length``, monotonically non-increasing in the
#: ratio. The ratio is 1 at the initial entropy and 0 at the entropy floor.
EntropyMapping = Callable[[float, int, float], float]

# Ratios on which a user-given mapping is checked to be monotone: from the floor (0) to
# well past the initial entropy (entropy can rise above H_0 early in training).
_MONOTONICITY_CHECK_RATIOS = np.linspace(0.0, 4.0, 401)


def linear_mapping(entropy_ratio: float, k0: int, alpha: float) -> float:
    """The paper's eq. 5: ``alpha - ratio * (alpha - k0)``.

    Example:
        >>> linear_mapping(1.0, 180, 3200)  # at H_0 the length is k0
        180.0
        >>> round(linear_mapping(0.96, 180, 3200))
        301
    """
    return float(alpha - entropy_ratio * (alpha - k0))


class EntropyToLength:
    """Maps a policy entropy to a trajectory length; the first entropy seen becomes ``H_0``.

    Args:
        k0: the initial length, used while the entropy equals ``H_0`` (paper's ``K_0``).
        alpha: sensitivity, ``alpha >= k0``; the length reached at the floor (paper's alpha).
        mapping: any monotonically non-increasing ``(ratio, k0, alpha) -> length``.
        k_min, k_max: clip range for the rounded length (``k_max=None``: no upper clip).
        entropy_floor: the entropy measured from; ``H_0`` must exceed it.
        initial_entropy: ``H_0``; ``None`` takes the first entropy passed to :meth:`length`.

    Example:
        >>> schedule = EntropyToLength(k0=180, alpha=3200)
        >>> schedule.length(2.5)  # first entropy: becomes H_0, so K = k0
        180
        >>> schedule.length(0.96 * 2.5)
        301
    """

    def __init__(
        self,
        k0: int,
        alpha: float,
        *,
        mapping: EntropyMapping = linear_mapping,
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
        if not callable(mapping):
            raise TypeError(f"mapping must be callable (ratio, k0, alpha) -> length, got "
                            f"{mapping!r}")
        self.mapping = mapping
        if mapping is not linear_mapping:
            self._check_monotone(mapping)
        self.entropy_floor = require_finite("entropy_floor", entropy_floor)
        self._initial_entropy: float | None = None
        if initial_entropy is not None:
            self._set_initial_entropy(initial_entropy, "initial_entropy")

    @property
    def initial_entropy(self) -> float | None:
        """``H_0``: given, or the first entropy passed to :meth:`length`; None before."""
        return self._initial_entropy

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

    def _check_monotone(self, mapping: EntropyMapping) -> None:
        lengths = np.array([mapping(float(r), self.k0, self.alpha)
                            for r in _MONOTONICITY_CHECK_RATIOS])
        if not np.all(np.isfinite(lengths)):
            raise ValueError("mapping returned a non-finite length on the check grid of "
                             "entropy ratios [0, 4]")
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
        """``(H_c - floor) / (H_0 - floor)``; needs ``H_0``."""
        if self._initial_entropy is None:
            raise ValueError("the initial entropy H_0 is not known yet: pass initial_entropy "
                             "or call length() once")
        return (entropy - self.entropy_floor) / (self._initial_entropy - self.entropy_floor)

    def length(self, entropy: float) -> int:
        """The trajectory length for policy entropy ``entropy`` (sets ``H_0`` the first time)."""
        entropy = require_finite("entropy", entropy)
        if self._initial_entropy is None:
            self._set_initial_entropy(entropy, "the first reported entropy")
        raw = float(self.mapping(self.entropy_ratio(entropy), self.k0, self.alpha))
        if not np.isfinite(raw):
            raise ValueError(f"mapping returned a non-finite length {raw!r} for entropy "
                             f"{entropy!r}")
        length = max(round(raw), self.k_min)
        return length if self.k_max is None else min(length, self.k_max)
