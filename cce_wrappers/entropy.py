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

import math
from typing import Any

import numpy as np

from cce_wrappers._checks import as_numpy

_LOG_2PI_E = float(np.log(2.0 * np.pi * np.e))
_LOG_2 = float(np.log(2.0))

__all__ = [
    "categorical_entropy",
    "clipped_gaussian_entropy",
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


_erf = np.vectorize(math.erf, otypes=[float])


def _normal_cdf(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + _erf(z / math.sqrt(2.0)))


def _xlogx(p: np.ndarray) -> np.ndarray:
    return np.where(p > 0.0, p * np.log(np.where(p > 0.0, p, 1.0)), 0.0)


def clipped_gaussian_entropy(
    mean: Any, log_std: Any, *, low: Any = -1.0, high: Any = 1.0
) -> np.ndarray | float:
    """Entropy of ``a = clip(u, low, high)``, ``u ~ N(mean, diag(std^2))``, in closed form.

    A clipped Gaussian (the actions of CleanRL-style PPO) is a mixed distribution: atoms of
    mass ``p_low = Phi((low - mean) / std)`` and ``p_high`` at the bounds, and the Gaussian
    density in between. Its entropy, with respect to Lebesgue measure inside plus counting
    measure at the bounds, is per dimension
    ``-p_low log p_low - p_high log p_high - integral_low^high f log f``; the integral has a
    closed form through the truncated-normal moments. Unlike the Gaussian entropy of ``u``,
    it falls when the policy saturates: a mean far outside the box gives a nearly
    deterministic action and an entropy near 0, whatever the std. Without clipping
    (``low=-inf``, ``high=inf``) it is the Gaussian entropy. On ``[-1, 1]`` at mean 0 it
    peaks at about 1.385 per dimension, at log-std about 0.4.

    Args:
        mean, log_std: shape ``(..., N)``, the Gaussian before clipping.
        low, high: the clip bounds, scalars or shape ``(N,)``; ``low < high``.

    Example:
        >>> import numpy as np
        >>> round(clipped_gaussian_entropy(np.zeros(1), np.zeros(1)), 4)
        1.3109
        >>> saturated = clipped_gaussian_entropy(np.full(1, 3.0), np.full(1, 0.5))
        >>> bool(saturated < 0.5 < diagonal_gaussian_entropy(np.full(1, 0.5)))
        True
    """
    mean = _finite("mean", as_numpy(mean)).astype(np.float64)
    log_std = _finite("log_std", as_numpy(log_std)).astype(np.float64)
    if mean.shape != log_std.shape:
        raise ValueError(f"mean {mean.shape} and log_std {log_std.shape} must have one shape")
    low, high = (np.broadcast_to(as_numpy(bound).astype(np.float64), mean.shape[-1:])
                 for bound in (low, high))
    if np.any(np.isnan(low)) or np.any(np.isnan(high)) or np.any(low >= high):
        raise ValueError(f"need low < high in every dimension, got low={low}, high={high}")
    std = np.exp(log_std)
    a, b = (low - mean) / std, (high - mean) / std
    p_low, p_high = _normal_cdf(a), 1.0 - _normal_cdf(b)
    p_inside = np.clip(1.0 - p_low - p_high, 0.0, 1.0)

    def z_density(z: np.ndarray) -> np.ndarray:  # z * phi(z), 0 at +-inf
        return np.where(np.isfinite(z), z * np.exp(-0.5 * np.square(np.where(
            np.isfinite(z), z, 0.0))) / math.sqrt(2.0 * math.pi), 0.0)

    # -integral f log f = P_in log(std sqrt(2 pi)) + E[z^2; inside] / 2, with
    # E[z^2; a < z < b] = P_in - (b phi(b) - a phi(a)).
    second_moment = p_inside - (z_density(b) - z_density(a))
    continuous = p_inside * (log_std + 0.5 * math.log(2.0 * math.pi)) + 0.5 * second_moment
    entropies = (continuous - _xlogx(p_low) - _xlogx(p_high)).sum(axis=-1)
    return _per_state(entropies)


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
