"""What both families share: finding the boundary wrapper, reading its flag, pushing entropy,
and carrying the wrapper's state through ``save`` and ``load``.

The learner never holds the wrapper object: Stable-Baselines3 wraps the env in ``Monitor``
and a ``VecEnv`` (``DummyVecEnv``, or ``SubprocVecEnv`` in another process), maybe under
``VecNormalize``. Everything goes through the ``VecEnv`` API, which reaches the wrapper in
every case: ``env_is_wrapped`` to check it is there, ``env_method("report_entropy", h)`` to
push, ``get_attr`` to read, and the step ``infos`` for the flag.
"""

from __future__ import annotations

import io
import pathlib
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv

from cce_wrappers import (
    TRAJECTORY_BOUNDARY,
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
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


def flat_box_bounds(space: spaces.Box) -> tuple[np.ndarray, np.ndarray]:
    """The action box's bounds, flattened: SB3's distributions hold a ``Box`` of any shape
    as ``prod(shape)`` independent dimensions, and the entropy is their sum."""
    return (np.asarray(space.low, dtype=np.float64).ravel(),
            np.asarray(space.high, dtype=np.float64).ravel())


def boundary_flag(infos: list[dict[str, Any]]) -> bool:
    """The flag of the single sub-env; its absence is an error, never a silent False."""
    try:
        return bool(infos[0][_FLAG])
    except KeyError:
        raise RuntimeError(
            f"the step info has no {_FLAG!r} key: the boundary wrapper is missing or a wrapper "
            "outside it drops info keys"
        ) from None


def boundary_wrapper_state(env: VecEnv) -> dict[str, Any]:
    """The boundary wrapper's kind, settings and ``H_0``: what a saved model needs to continue
    on a fresh env exactly where it stopped (the latest entropy is the learner's own)."""
    if env.env_is_wrapped(ConfidenceControlledExploration)[0]:
        schedule = env.get_attr("schedule")[0]
        return {
            "wrapper": "ConfidenceControlledExploration",
            "k0": schedule.k0,
            "alpha": schedule.alpha,
            "entropy_floor": schedule.entropy_floor,
            "k_min": schedule.k_min,
            "k_max": schedule.k_max,
            "mapping": getattr(schedule.mapping, "__qualname__", repr(schedule.mapping)),
            "update_length_at": env.get_attr("update_length_at")[0],
            "initial_entropy": schedule.initial_entropy,
        }
    if env.env_is_wrapped(FixedTrajectoryLength)[0]:
        return {"wrapper": "FixedTrajectoryLength", "k": env.get_attr("trajectory_length")[0]}
    return {"wrapper": "TrajectoryBoundaryWrapper"}  # a user's own subclass: no known settings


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
        # boundary_wrapper_state() of the env trained on, taken at save() and set_env().
        self.wrapper_state: dict[str, Any] | None = None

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

    def restore(self, env: VecEnv, learner: str) -> None:
        """Put the saved wrapper state into ``env``'s fresh wrapper, through the push protocol.

        The settings must agree (else ``ValueError``). ``H_0`` goes in as the first report
        (which a CCE wrapper without ``initial_entropy`` takes as ``H_0``), then the latest
        entropy, which sets the next trajectory's K: the one the saved model would have used.
        """
        saved = self.wrapper_state
        if saved is None:
            return
        fresh = boundary_wrapper_state(env)
        initial = saved.get("initial_entropy")
        differences = [f"{key}={fresh.get(key)!r} (saved: {value!r})"
                       for key, value in saved.items() if key != "initial_entropy"
                       and fresh.get(key) != value]
        if initial is not None and fresh.get("initial_entropy") not in (None, initial):
            differences.append(f"initial_entropy={fresh['initial_entropy']!r} (saved H_0: "
                               f"{initial!r})")
        if differences:
            raise ValueError(
                f"{learner}: the env's boundary wrapper differs from the one the model was "
                f"trained on: {', '.join(differences)}. Build the env's wrapper with the saved "
                "settings to continue where training stopped, or pass restore_cce_state=False "
                "(to load or set_env) to start the new wrapper's schedule afresh"
            )
        if initial is not None and fresh.get("initial_entropy") is None:
            env.env_method("report_entropy", initial)
        if self.estimate is not None:
            answers = env.env_method("report_entropy", self.estimate)
            if self.next_length is not None and any(int(k) != self.next_length for k in answers):
                raise RuntimeError(
                    f"{learner}: after restoring H_0={initial!r} and the latest entropy "
                    f"{self.estimate!r}, the env's wrapper answers K={answers}, not the saved "
                    f"K={self.next_length}: its mapping differs from the saved one"
                )

    def forget_entropy(self) -> None:
        """Start the entropy record afresh: the next update first reports ``H_0``."""
        self.estimate = self.next_length = None


SelfCCE = TypeVar("SelfCCE", bound="CCEMixin")


class CCEMixin:
    """What the on- and off-policy mixins share: the probe states and the push, the checks,
    the read-outs, and the order of an update at a boundary (:meth:`_cce_train`)."""

    _cce: EntropyReporter
    env: VecEnv | None

    def _cce_init(self, probe_states: int, probe_seed: int) -> None:
        self._cce = EntropyReporter(probe_states, probe_seed)
        self.last_rollout_size = 0
        # Without an env (load for predict) the spaces come later, from the zip.
        check_observation_space(getattr(self, "observation_space", None), type(self).__name__)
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

    # -- save and load: the wrapper's state travels with the model ---------------------------
    def save(self, path: str | pathlib.Path | io.BufferedIOBase, *args: Any,
             **kwargs: Any) -> None:
        """SB3's ``save``, plus the boundary wrapper's state (kind, settings, ``H_0``).

        The zip also holds the learner's entropy record (the latest entropy, the K it chose,
        the update count) and its probe states, so that :meth:`load` with a fresh env goes on
        at the saved K and ``H_0``.
        """
        if self.env is not None:
            self._cce.wrapper_state = boundary_wrapper_state(self.env)
        super().save(path, *args, **kwargs)  # type: ignore[misc]

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfCCE],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        *,
        restore_cce_state: bool = True,
        **kwargs: Any,
    ) -> SelfCCE:
        """SB3's ``load``, plus CCE's state put back into ``env``'s boundary wrapper.

        **Security: ``load`` unpickles code from the zip** (Stable-Baselines3 stores the
        model's attributes with cloudpickle, and so do these learners): loading a file runs
        whatever code it carries. Never load a file you do not trust.

        With ``env``: the env's wrapper must have the settings of the one the model was
        trained on (kind, ``k0``, ``alpha``, floor, ...; ``ValueError`` naming the difference
        otherwise); its ``H_0`` is set to the saved one and the latest entropy is pushed, so
        that ``learn`` goes on at the saved K (and the saved update count and probe states).
        ``restore_cce_state=False`` skips this and starts the wrapper's schedule afresh: the
        loaded policy's entropy before its next update becomes ``H_0``. The wrapper's sample
        accounting (``samples_used``, ``budget_saved``) counts the new env's steps from zero.
        Without ``env`` the model loads for ``predict``; :meth:`set_env` later restores the
        state as ``load`` would.
        """
        model = super().load(  # type: ignore[misc]
            path, env=env, device=device, custom_objects=custom_objects,
            print_system_info=print_system_info, force_reset=force_reset, **kwargs)
        if model.env is not None:
            model._cce_adopt_env(restore_cce_state)
        return model

    def set_env(self, env: GymEnv, force_reset: bool = True, *,
                restore_cce_state: bool = True) -> None:
        """SB3's ``set_env``, plus CCE's state carried into ``env``'s boundary wrapper (as
        :meth:`load` does; ``restore_cce_state=False`` starts its schedule afresh)."""
        if self.env is not None:
            self._cce.wrapper_state = boundary_wrapper_state(self.env)
        super().set_env(env, force_reset)  # type: ignore[misc]
        self._cce_adopt_env(restore_cce_state)

    def _cce_adopt_env(self, restore: bool) -> None:
        check_boundary_env(self.env, type(self).__name__)
        if restore:
            self._cce.restore(self.env, type(self).__name__)
        else:
            self._cce.forget_entropy()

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
