"""Policy entropy helpers: numpy in (CPU torch tensors accepted), per-state entropies out.

Each function returns one entropy per state: an array shaped like the batch dimensions
of its input (a float for a single state). Average them over probe states with
``float(np.mean(...))`` before reporting to a wrapper; :meth:`set_entropy_probe` does the
averaging itself.

The differential entropy of a Gaussian is ``0.5 * log((2*pi*e)^N det Sigma)``. The paper's
eq. (4) carries a stray minus sign in front of it; these helpers use the correct sign, so
that a wider policy has a larger entropy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cce_wrappers._checks import as_numpy

_LOG_2PI_E = float(np.log(2.0 * np.pi * np.e))
_LOG_2 = float(np.log(2.0))

__all__ = [
    "categorical_entropy",
    "diagonal_gaussian_entropy",
    "gaussian_entropy",
    "tanh_gaussian_entropy",
]


def _finite(name: str, array: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array!r}")
    if array.ndim == 0:
        raise ValueError(f"{name} needs a last axis over action dimensions, got a scalar")
    return array


def _per_state(values: np.ndarray) -> np.ndarray | float:
    return float(values) if values.ndim == 0 else values


def diagonal_gaussian_entropy(log_std: Any) -> np.ndarray | float:
    """Entropy of a diagonal Gaussian from its log standard deviations.

    Args:
        log_std: shape ``(..., N)``, one log-std per action dimension.

    Example:
        >>> import numpy as np
        >>> round(diagonal_gaussian_entropy(np.zeros(2)), 4)  # 2-D standard normal
        2.8379
    """
    log_std = _finite("log_std", as_numpy(log_std))
    entropies = log_std.sum(axis=-1) + 0.5 * log_std.shape[-1] * _LOG_2PI_E
    return _per_state(entropies)


def gaussian_entropy(covariance: Any) -> np.ndarray | float:
    """Entropy of a full-covariance Gaussian, ``0.5 * log((2*pi*e)^N det Sigma)``.

    Args:
        covariance: shape ``(..., N, N)``, symmetric positive definite.

    Example:
        >>> import numpy as np
        >>> round(gaussian_entropy(np.eye(2)), 4)
        2.8379
    """
    covariance = _finite("covariance", as_numpy(covariance))
    if covariance.ndim < 2 or covariance.shape[-1] != covariance.shape[-2]:
        raise ValueError(
            f"covariance must have shape (..., N, N), got {covariance.shape}"
        )
    try:
        cholesky = np.linalg.cholesky(covariance)
    except np.linalg.LinAlgError as error:
        raise ValueError(f"covariance must be symmetric positive definite, got {covariance!r}"
                         ) from error
    log_det = 2.0 * np.log(np.diagonal(cholesky, axis1=-2, axis2=-1)).sum(axis=-1)
    entropies = 0.5 * (covariance.shape[-1] * _LOG_2PI_E + log_det)
    return _per_state(entropies)


def tanh_gaussian_entropy(
    mean: Any,
    log_std: Any,
    *,
    num_samples: int = 256,
    seed: int = 0,
    action_scale: Any = 1.0,
) -> np.ndarray | float:
    """Monte-Carlo entropy of ``a = action_scale * tanh(u)``, ``u ~ N(mean, diag(std^2))``.

    The squash is a change of variables, so
    ``H[a] = H[u] + E[sum log(action_scale * (1 - tanh(u)^2))]``: the Gaussian part is exact,
    only the log-Jacobian term is sampled (lower variance than sampling ``-log pi`` whole).
    The estimate is seeded, so the same inputs give the same value.

    Args:
        mean, log_std: shape ``(..., N)`` (SAC's actor outputs for a batch of states).
        num_samples: Monte-Carlo samples per state.
        seed: seed of the sampler.
        action_scale: half-width of the action box per dimension (``(high - low) / 2``).

    Example:
        >>> import numpy as np
        >>> h = tanh_gaussian_entropy(np.zeros(2), np.zeros(2))
        >>> bool(h < diagonal_gaussian_entropy(np.zeros(2)))  # squashing removes entropy
        True
    """
    mean = _finite("mean", as_numpy(mean))
    log_std = _finite("log_std", as_numpy(log_std))
    if mean.shape != log_std.shape:
        raise ValueError(f"mean {mean.shape} and log_std {log_std.shape} must have one shape")
    if isinstance(num_samples, bool) or not isinstance(num_samples, int) or num_samples < 1:
        raise ValueError(f"num_samples must be an integer >= 1, got {num_samples!r}")
    scale = as_numpy(action_scale)
    if not np.all(np.isfinite(scale)) or np.any(scale <= 0):
        raise ValueError(f"action_scale must be finite and > 0, got {action_scale!r}")
    noise = np.random.default_rng(seed).standard_normal((num_samples, *mean.shape))
    pre_squash = mean + np.exp(log_std) * noise
    # log(1 - tanh(u)^2) = 2 * (log 2 - u - softplus(-2u)), stable for large |u|.
    log_jacobian = 2.0 * (_LOG_2 - pre_squash - np.logaddexp(0.0, -2.0 * pre_squash))
    log_jacobian = (log_jacobian + np.log(scale)).sum(axis=-1).mean(axis=0)
    return _per_state(np.asarray(diagonal_gaussian_entropy(log_std)) + log_jacobian)


def categorical_entropy(logits: Any) -> np.ndarray | float:
    """Entropy of a categorical distribution from unnormalised logits, shape ``(..., A)``.

    Example:
        >>> import numpy as np
        >>> round(categorical_entropy(np.zeros(4)), 4)  # uniform over 4 = log 4
        1.3863
    """
    logits = _finite("logits", as_numpy(logits))
    log_probs = logits - np.logaddexp.reduce(logits, axis=-1, keepdims=True)
    entropies = -(np.exp(log_probs) * log_probs).sum(axis=-1)
    return _per_state(entropies)
