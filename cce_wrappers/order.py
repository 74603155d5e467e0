"""Checking the order of a wrapper stack, from the stack itself.

A gymnasium wrapper sees only what it wraps, never what wraps it, so a boundary wrapper
cannot tell that a ``TimeLimit`` outside truncates its episodes, or that a
``NormalizeObservation`` outside changes what the policy sees. The learner holds the whole
stack: it calls :func:`check_wrapper_order` once on the env it was given.
"""

from __future__ import annotations

import sys

import gymnasium as gym
from gymnasium.vector import SyncVectorEnv, VectorEnv, VectorObservationWrapper, VectorWrapper

from cce_wrappers.vector import VectorTrajectoryBoundaryWrapper
from cce_wrappers.wrappers import TrajectoryBoundaryWrapper

__all__ = ["check_wrapper_order"]


def check_wrapper_order(env: gym.Env | VectorEnv) -> None:
    """Raise ``ValueError`` if the stack's order breaks the boundaries or the probe.

    Walks from the outermost env inward (``env.env.env ...``) to the boundary wrapper and
    raises, with the order that works, on:

    - no boundary wrapper at all (a learner that waits for the flag would never update), or
      two of them;
    - a ``TimeLimit`` outside the boundary wrapper that can fire: shorter than every limit
      inside (the inner ``TimeLimit``s and the wrapper's ``T``). Its truncations never reach
      the wrapper: under Algorithm 1 the last trajectory of every truncated episode ends
      without its boundary, and in either mode the sample accounting misses the episode ends;
    - a wrapper that changes observations (any ``ObservationWrapper``, such as
      ``NormalizeObservation``, or one whose ``observation_space`` differs from its inner
      env's) outside a boundary wrapper that measures entropy through a probe: the probe
      would see observations the policy never sees.

    A vector env is walked through its ``VectorWrapper`` layers to a vector boundary wrapper
    (:class:`~cce_wrappers.VectorConfidenceControlledExploration`, ...). Without one, each
    sub-env's stack is checked: all of it under ``SyncVectorEnv``; under ``AsyncVectorEnv``,
    whose sub-envs live in worker processes, only that each has a boundary wrapper.

    Example:
        >>> import gymnasium as gym
        >>> from cce_wrappers import FixedTrajectoryLength, check_wrapper_order
        >>> check_wrapper_order(FixedTrajectoryLength(gym.make("Pendulum-v1"), k=10))
        >>> outer = gym.wrappers.TimeLimit(
        ...     FixedTrajectoryLength(gym.make("Pendulum-v1").unwrapped, k=10), 50)
        >>> check_wrapper_order(outer)
        Traceback (most recent call last):
        ...
        ValueError: a TimeLimit(max_episode_steps=50) wraps this FixedTrajectoryLength: ...
    """
    if isinstance(env, VectorEnv):
        _check_vector_stack(env)
    else:
        _check_stack(env)


def _layers(env: gym.Env) -> list[gym.Env]:
    """``env`` and every env it wraps, outermost first."""
    layers = [env]
    while isinstance(layers[-1], gym.Wrapper):
        layers.append(layers[-1].env)
    return layers


def _changes_observations(layer: gym.Wrapper | VectorWrapper) -> bool:
    if isinstance(layer, gym.ObservationWrapper | VectorObservationWrapper):
        return True
    return layer.observation_space != layer.env.observation_space


def _refuse_observation_change_outside(outer: list, boundary: object) -> None:
    """Raise if a layer of ``outer`` changes the observations a probe of ``boundary`` reads."""
    changing = [layer for layer in outer if _changes_observations(layer)]
    if not changing:
        return
    name, layer = type(boundary).__name__, type(changing[0]).__name__
    raise ValueError(
        f"{layer} changes observations outside {name}, whose entropy probe then sees "
        f"observations the policy never sees (e.g. raw instead of normalised ones). Put it "
        f"inside: {name}({layer}(env), ...)"
    )


def _check_stack(env: gym.Env, where: str = "") -> None:
    layers = _layers(env)
    found = [i for i, layer in enumerate(layers) if isinstance(layer, TrajectoryBoundaryWrapper)]
    if not found:
        raise ValueError(
            f"{where}{env} has no boundary wrapper, so no step is ever flagged as a trajectory "
            "boundary: wrap the env in ConfidenceControlledExploration, FixedTrajectoryLength "
            "or RandomTrajectoryLength"
        )
    if len(found) > 1:
        names = [type(layers[i]).__name__ for i in found]
        raise ValueError(f"{where}{env} has {len(found)} boundary wrappers ({', '.join(names)}): "
                         "their flags would disagree; keep one")
    boundary: TrajectoryBoundaryWrapper = layers[found[0]]
    outer, inner = layers[:found[0]], layers[found[0] + 1:]
    limit_inside = min([layer._max_episode_steps for layer in inner
                        if isinstance(layer, gym.wrappers.TimeLimit)]
                       + [boundary.max_episode_steps or sys.maxsize])
    for layer in outer:
        if isinstance(layer, gym.wrappers.TimeLimit) and layer._max_episode_steps < limit_inside:
            name, limit = type(boundary).__name__, layer._max_episode_steps
            raise ValueError(
                f"{where}a TimeLimit(max_episode_steps={limit}) wraps this {name}: its "
                f"truncations never reach {name}, so the last trajectory of every truncated "
                "episode would end without a trajectory_boundary flag (and the sample "
                f"accounting would miss the episode ends). Put the limit inside: "
                f"{name}(gym.wrappers.TimeLimit(env, {limit}), ...), e.g. wrap "
                f"gym.make(env_id, max_episode_steps={limit}); gym.make(env.spec) rebuilds "
                "this stack in that order"
            )
    if boundary.entropy_probe is not None:
        _refuse_observation_change_outside(outer, boundary)


def _check_vector_stack(envs: VectorEnv) -> None:
    layers: list = [envs]
    while isinstance(layers[-1], VectorWrapper):
        layers.append(layers[-1].env)
    found = [i for i, layer in enumerate(layers)
             if isinstance(layer, VectorTrajectoryBoundaryWrapper)]
    if len(found) > 1:
        raise ValueError(f"{envs} has {len(found)} vector boundary wrappers: keep one")
    if found:
        boundary = layers[found[0]]
        if boundary.entropy_probe is not None:
            _refuse_observation_change_outside(layers[:found[0]], boundary)
        return
    base = envs.unwrapped
    if isinstance(base, SyncVectorEnv):
        for i, sub_env in enumerate(base.envs):
            _check_stack(sub_env, where=f"sub-env {i}: ")
            for layer in _layers(sub_env):
                if isinstance(layer, TrajectoryBoundaryWrapper) and layer.entropy_probe:
                    _refuse_observation_change_outside(layers[:-1], layer)
        return
    try:
        base.get_attr("trajectories_completed")  # any boundary wrapper's attribute
    except AttributeError as error:
        raise ValueError(
            f"a sub-env of {envs} has no boundary wrapper ({error}): wrap each sub-env, e.g. "
            "gym.make_vec(env_id, n, wrappers=[lambda env: FixedTrajectoryLength(env, k)]), or "
            "wrap the vector env in VectorConfidenceControlledExploration"
        ) from None
