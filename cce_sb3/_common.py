"""What both families share: finding the boundary wrapper, reading its flag, pushing entropy.

The learner never holds the wrapper object: Stable-Baselines3 wraps the env in ``Monitor``
and a ``VecEnv`` (``DummyVecEnv``, or ``SubprocVecEnv`` in another process), maybe under
``VecNormalize``. Everything goes through the ``VecEnv`` API, which reaches the wrapper in
every case: ``env_is_wrapped`` to check it is there, ``env_method("report_entropy", h)`` to
push, ``get_attr`` to read, and the step ``infos`` for the flag.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from cce_wrappers import (
    TRAJECTORY_BOUNDARY,
    ConfidenceControlledExploration,
    TrajectoryBoundaryWrapper,
)
from cce_wrappers.probes import ReservoirProbeStates

_FLAG = TRAJECTORY_BOUNDARY


def check_boundary_env(env: VecEnv | None, learner: str) -> None:
    """Raise a clear error unless ``env`` is one sub-env with a trajectory-boundary wrapper."""
    if env is None:
        return
    if env.num_envs != 1:
        raise ValueError(
            f"{learner} supports one environment (n_envs=1) for now, got n_envs="
            f"{env.num_envs}: a trajectory boundary is an event of one sub-env, at a step of "
            "its own, while Stable-Baselines3 collects and trains on all sub-envs as one batch "
            "(an update when any sub-env flags would cut the others' trajectories short). Pass "
            "a single env (DummyVecEnv or SubprocVecEnv with one env is fine)."
        )
    if not env.env_is_wrapped(TrajectoryBoundaryWrapper)[0]:
        raise TypeError(
            f"{learner} needs an env wrapped in ConfidenceControlledExploration or "
            "FixedTrajectoryLength (cce_wrappers), which flag the trajectory boundaries it "
            f"updates at; the env given has no such wrapper. Wrap it, e.g. {learner}("
            "'MlpPolicy', ConfidenceControlledExploration(gym.make(env_id), k0=20, "
            "alpha=400)); with a string env id or make_vec_env, pass wrapper_class= or build "
            "the env yourself."
        )


def check_observation_space(space: spaces.Space | None, learner: str) -> None:
    if isinstance(space, spaces.Dict):
        raise NotImplementedError(
            f"{learner} does not support Dict observation spaces yet (its variable-length "
            "rollout buffer and probe states hold arrays); flatten the observation first, "
            "e.g. gymnasium.wrappers.FlattenObservation inside the CCE wrapper."
        )


def boundary_flag(infos: list[dict[str, Any]]) -> bool:
    """The flag of the single sub-env; its absence is an error, never a silent False."""
    try:
        return bool(infos[0][_FLAG])
    except KeyError:
        raise RuntimeError(
            f"the step info has no {_FLAG!r} key: the boundary wrapper is missing or a wrapper "
            "outside it drops info keys"
        ) from None


class EntropyReporter:
    """Probe states (a seeded reservoir of the observations the policy acted on) and the push.

    Its own seeded generator keeps numpy's and torch's global ones untouched, so that adding
    CCE changes no random draw of Stable-Baselines3 (the bit-identity tests rely on it).
    """

    def __init__(self, capacity: int, seed: int) -> None:
        self.probe = ReservoirProbeStates(capacity=capacity, seed=seed)
        self.updates = 0
        self.estimate: float | None = None  # the mean entropy over the probe states
        self.next_length: int | None = None  # what the wrapper answered to the last report

    def observe(self, observations: np.ndarray) -> None:
        self.probe.observe(observations[0])

    def report(self, env: VecEnv, per_state: Any) -> float:
        """Average ``per_state`` entropies and push the mean to the wrapper."""
        values = np.asarray(per_state, dtype=np.float64)
        if values.ndim != 1 or not np.all(np.isfinite(values)):
            raise ValueError(f"policy_entropy must return one finite entropy per probe state, "
                             f"got {values!r}")
        self.estimate = float(values.mean())
        # The wrapper clips the ratio (H_c - floor) / (H_0 - floor) to [0, 1], so K_c stays
        # in [k0, alpha] whatever the estimate; the value it records is the estimate itself.
        self.next_length = int(env.env_method("report_entropy", self.estimate)[0])
        return self.estimate

    def initial_entropy_known(self, env: VecEnv) -> bool:
        """False while a CCE wrapper still waits for its first report (H_0)."""
        if not env.env_is_wrapped(ConfidenceControlledExploration)[0]:
            return True  # a fixed length needs no H_0
        return env.get_attr("schedule")[0].initial_entropy is not None


class CCEMixin:
    """What the on- and off-policy mixins share: the probe states and the push, the checks,
    the read-outs, and the order of an update at a boundary (:meth:`_cce_train`)."""

    _cce: EntropyReporter
    env: VecEnv | None

    def _cce_init(self, probe_states: int, probe_seed: int) -> None:
        self._cce = EntropyReporter(probe_states, probe_seed)
        self.last_rollout_size = 0
        check_observation_space(self.observation_space, type(self).__name__)
        check_boundary_env(self.env, type(self).__name__)

    @property
    def cce_updates(self) -> int:
        """Updates made, one per trajectory boundary."""
        return self._cce.updates

    @property
    def last_entropy(self) -> float | None:
        """The last entropy estimate pushed to the wrapper."""
        return self._cce.estimate

    @property
    def next_trajectory_length(self) -> int | None:
        """The wrapper's answer to the last push: the K of the next trajectory."""
        return self._cce.next_length

    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        check_boundary_env(self.env, type(self).__name__)  # set_env() may have changed it
        return super()._setup_learn(*args, **kwargs)  # type: ignore[misc]

    def policy_entropy(self, observations: np.ndarray) -> np.ndarray:
        """Per-state entropy of the actions the env receives, shape ``(n,)``."""
        raise NotImplementedError

    def _cce_report(self) -> None:
        self.policy.set_training_mode(False)
        estimate = self._cce.report(self.env, self.policy_entropy(self._cce.probe.states()))
        self.logger.record("cce/policy_entropy", estimate)
        self.logger.record("cce/next_trajectory_length", self._cce.next_length)

    def _cce_train(self, update: Callable[[], None]) -> None:
        """One update at a boundary: first ``H_0`` (the initial policy's entropy on the states
        seen so far) while a CCE wrapper still waits for it, then ``update``, then the entropy
        after it, pushed before the next trajectory's first step."""
        if self._cce.estimate is None and not self._cce.initial_entropy_known(self.env):
            self._cce_report()
        update()
        self._cce.updates += 1
        self._cce_report()
