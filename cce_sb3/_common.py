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
    TRAJECTORY_LENGTH,
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    TrajectoryBoundaryWrapper,
)
from cce_wrappers.probes import ReservoirProbeStates

_FLAG = TRAJECTORY_BOUNDARY


def check_boundary_env(env: VecEnv | None, learner: str, *, parallel: bool) -> None:
    """Raise a clear error unless every sub-env of ``env`` has a trajectory-boundary wrapper,
    and, with several sub-envs, unless the learner trains on them (``parallel``) and their
    wrappers have the same settings, in the mode where trajectories span episodes."""
    if env is None:
        return
    if not all(env.env_is_wrapped(TrajectoryBoundaryWrapper)):
        raise TypeError(
            f"{learner} needs an env wrapped in ConfidenceControlledExploration or "
            "FixedTrajectoryLength (cce_wrappers), which flag the trajectory boundaries it "
            f"updates at; the env given (or one of its sub-envs) has no such wrapper. Wrap it, "
            f"e.g. {learner}('MlpPolicy', ConfidenceControlledExploration(gym.make(env_id), "
            "k0=20, alpha=400)); with a string env id or make_vec_env, pass wrapper_class= or "
            "build the env yourself."
        )
    if env.num_envs == 1:
        return
    if not parallel:
        raise ValueError(
            f"{learner} supports one environment (n_envs=1), got n_envs={env.num_envs}: "
            "SB3's off-policy learners take one step in every sub-env per update cycle and "
            "train on the replay buffer, not on the rollout, and which K (vector steps or "
            "transitions) CCE should hold their updates back for is a choice this adapter "
            "does not make. Pass a single env (DummyVecEnv or SubprocVecEnv with one env); "
            "CCEPPO and CCEA2C train on several."
        )
    if boundary_wrapper_state(env, learner).get("boundary_at_episode_end", True):
        raise ValueError(
            f"{learner} with n_envs={env.num_envs} needs trajectories that span episodes: "
            "build every sub-env's wrapper with boundary_at_episode_end=False (a boundary "
            "every K steps, counted across episode ends, so that all sub-envs step K times "
            "together and one update trains on the n_envs x K transitions, as SB3's n_steps "
            "does). In the default mode (the paper's Algorithm 1) a boundary is one sub-env's "
            "episode end, at a step of its own, while SB3 trains on all sub-envs as one batch."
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
    """The flag of the sub-envs, which must agree; its absence is an error, never a silent
    False."""
    try:
        flag = bool(infos[0][_FLAG])
        if len(infos) > 1 and any(bool(info[_FLAG]) != flag for info in infos[1:]):
            flagged = [i for i, info in enumerate(infos) if info[_FLAG]]
            raise RuntimeError(
                f"the sub-envs disagree on the trajectory boundary at this step: sub-envs "
                f"{flagged} flag one, the others do not (K in force per sub-env: "
                f"{[info.get(TRAJECTORY_LENGTH) for info in infos]}). All sub-envs must step K "
                "times together: give every sub-env's wrapper the same settings, and push "
                "entropy to all of them (the learner does; a seeded reset of one sub-env "
                "restarts its trajectory alone)"
            )
        return flag
    except KeyError:
        raise RuntimeError(
            f"the step info has no {_FLAG!r} key: the boundary wrapper is missing or a wrapper "
            "outside it drops info keys"
        ) from None


def _sub_env_wrapper_state(env: VecEnv, index: int) -> dict[str, Any]:
    def attr(name: str) -> Any:
        return env.get_attr(name, indices=[index])[0]

    if env.env_is_wrapped(ConfidenceControlledExploration, indices=[index])[0]:
        schedule = attr("schedule")
        state = {
            "wrapper": "ConfidenceControlledExploration",
            "k0": schedule.k0,
            "alpha": schedule.alpha,
            "entropy_floor": schedule.entropy_floor,
            "k_min": schedule.k_min,
            "k_max": schedule.k_max,
            "mapping": getattr(schedule.mapping, "__qualname__", repr(schedule.mapping)),
            "update_length_at": attr("update_length_at"),
            "initial_entropy": schedule.initial_entropy,
        }
    elif env.env_is_wrapped(FixedTrajectoryLength, indices=[index])[0]:
        state = {"wrapper": "FixedTrajectoryLength", "k": attr("trajectory_length")}
    else:
        state = {"wrapper": "TrajectoryBoundaryWrapper"}  # a user's own subclass
    return {**state, "boundary_at_episode_end": attr("boundary_at_episode_end")}


def boundary_wrapper_state(env: VecEnv, learner: str) -> dict[str, Any]:
    """The boundary wrapper's kind, settings and ``H_0``, the same in every sub-env (else
    ``ValueError``): what a saved model needs to continue on a fresh env exactly where it
    stopped (the latest entropy is the learner's own)."""
    states = [_sub_env_wrapper_state(env, index) for index in range(env.num_envs)]
    for index, state in enumerate(states[1:], start=1):
        differences = _differences(states[0], state, "sub-env 0: ")
        if differences:
            raise ValueError(
                f"{learner}: the sub-envs' boundary wrappers differ: sub-env {index} has "
                f"{', '.join(differences)}. All sub-envs must step K times together: build "
                "every sub-env's wrapper with the same settings"
            )
    return states[0]


def _differences(reference: dict[str, Any], other: dict[str, Any], label: str) -> list[str]:
    """``key=other's (label reference's)`` for every key of ``reference`` they differ on."""
    return [f"{key}={other.get(key)!r} ({label}{value!r})" for key, value in reference.items()
            if other.get(key) != value]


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
        """Every sub-env's observation, in sub-env order."""
        for observation in observations:
            self.probe.observe(observation)

    def report(self, env: VecEnv, per_state: Any) -> float:
        """Average ``per_state`` entropies and push the mean to the wrapper."""
        values = np.asarray(per_state, dtype=np.float64)
        if values.ndim != 1 or not np.all(np.isfinite(values)):
            raise ValueError(f"policy_entropy must return one finite entropy per probe state, "
                             f"got {values!r}")
        self.estimate = float(values.mean())
        # The wrapper clips the ratio (H_c - floor) / (H_0 - floor) to [0, 1], so K_c stays
        # in [k0, alpha] whatever the estimate; the value it records is the estimate itself.
        self.next_length = self._push(env, self.estimate)
        return self.estimate

    @staticmethod
    def _push(env: VecEnv, entropy: float) -> int:
        """``report_entropy`` to every sub-env; their answers (the next K) must agree."""
        answers = [int(k) for k in env.env_method("report_entropy", entropy)]
        if len(set(answers)) > 1:
            raise RuntimeError(
                f"the sub-envs answer different next K to the same entropy {entropy!r}: "
                f"{answers}; their wrappers' schedules differ (H_0 or settings)"
            )
        return answers[0]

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
        fresh = boundary_wrapper_state(env, learner)
        initial = saved.get("initial_entropy")
        differences = _differences({key: value for key, value in saved.items()
                                    if key != "initial_entropy"}, fresh, "saved: ")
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
            self._push(env, initial)
        if self.estimate is not None:
            length = self._push(env, self.estimate)
            if self.next_length is not None and length != self.next_length:
                raise RuntimeError(
                    f"{learner}: after restoring H_0={initial!r} and the latest entropy "
                    f"{self.estimate!r}, the env's wrapper answers K={length}, not the saved "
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
    #: Does the learner train on several sub-envs (their N x K transitions as one batch)?
    _cce_parallel: bool = False

    def _cce_init(self, probe_states: int, probe_seed: int) -> None:
        self._cce = EntropyReporter(probe_states, probe_seed)
        self.last_rollout_size = 0
        # Without an env (load for predict) the spaces come later, from the zip.
        check_observation_space(getattr(self, "observation_space", None), type(self).__name__)
        self._cce_check_env()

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
        self._cce_check_env()  # set_env() may have changed it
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
            self._cce.wrapper_state = boundary_wrapper_state(self.env, type(self).__name__)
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
            self._cce.wrapper_state = boundary_wrapper_state(self.env, type(self).__name__)
        super().set_env(env, force_reset)  # type: ignore[misc]
        self._cce_adopt_env(restore_cce_state)

    def _cce_check_env(self) -> None:
        check_boundary_env(self.env, type(self).__name__, parallel=self._cce_parallel)

    def _cce_adopt_env(self, restore: bool) -> None:
        self._cce_check_env()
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
