"""Input validation shared by the wrappers, the schedule and the entropy helpers.

Every error names the parameter, the value it got, and what is allowed.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np


def as_numpy(value: Any) -> np.ndarray:
    """Return ``value`` as a float64 numpy array; CPU torch tensors are accepted.

    torch is never imported here: anything with ``detach()`` is treated as a tensor.
    """
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=np.float64)


def require_length(name: str, value: Any) -> int:
    """A trajectory length: an integer >= 1 (python or numpy integer, not bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(
            f"{name} must be an integer number of steps >= 1, got {value!r} "
            f"({type(value).__name__})"
        )
    if value < 1:
        raise ValueError(f"{name} must be an integer number of steps >= 1, got {value!r}")
    return int(value)


def real_number(value: Any) -> float | None:
    """``value`` as a float if it is one real number, else None.

    One real number: a python or numpy int or float, or a 0-d array or tensor of one. Not a
    bool, not a string (numpy would parse ``"2.5"``), not an array of any other shape.
    """
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return float(value)
    if hasattr(value, "detach") or isinstance(value, np.ndarray):
        array = value.detach().cpu().numpy() if hasattr(value, "detach") else value
        if array.shape == () and array.dtype.kind in "iuf":
            return float(array)
    return None


def require_finite(name: str, value: Any) -> float:
    """A finite real scalar (python/numpy number, 0-d or 1-element array or tensor)."""
    if isinstance(value, bool | str | bytes):
        raise TypeError(
            f"{name} must be a finite real number, got {value!r} ({type(value).__name__})"
        )
    try:
        array = as_numpy(value)
    except (TypeError, ValueError) as error:
        raise TypeError(
            f"{name} must be a finite real number, got {value!r} ({type(value).__name__})"
        ) from error
    if array.size != 1:
        raise ValueError(
            f"{name} must be a single finite real number, got an array of shape {array.shape}"
        )
    number = float(array.reshape(()))
    if not math.isfinite(number):
        raise ValueError(f"{name} must be a finite real number, got {number!r}")
    return number


def callable_name(function: Any) -> str:
    """A readable name for a user's callable (a lambda's is ``<lambda>``)."""
    return getattr(function, "__name__", None) or repr(function)


def per_state_entropies(probe: Any, states: np.ndarray) -> np.ndarray:
    """``probe(states)`` as a finite float64 array of shape ``(len(states),)``.

    Anything but numbers (strings, objects, bools, None) is refused with the probe's name.
    """
    value = probe(states)
    array = value.detach().cpu().numpy() if hasattr(value, "detach") else np.asarray(value)
    name = callable_name(probe)
    if array.dtype.kind not in "iuf":
        raise TypeError(
            f"the entropy probe {name} must return numbers (a numpy array or CPU torch tensor "
            f"of float entropies, one per state), but returned {value!r:.200} (dtype "
            f"{array.dtype})"
        )
    if array.shape != (len(states),):
        raise ValueError(
            f"the entropy probe {name} must return one entropy per state, shape "
            f"({len(states)},), but returned shape {array.shape}"
        )
    entropies = array.astype(np.float64)
    if not np.all(np.isfinite(entropies)):
        raise ValueError(f"the entropy probe {name} returned non-finite entropies: {entropies}")
    return entropies
