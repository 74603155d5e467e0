"""The files a run leaves behind: one writer and one reader per format.

A training run of ``algos/reinforce.py``, ``algos/ppo.py`` or ``algos/sac.py`` writes a run
directory ``<output_dir>/<run_name>/`` holding TensorBoard event files, ``summary.json``
(always) and, with ``--save-model``, ``policy.pt`` and ``args.json``; ``examples/evaluate.py``
adds ``eval.json``; the grid (:mod:`cce_experiments.grid`) adds ``run.json`` and ``done`` (or
``error.txt``) per run and ``grid.json`` per grid. This module is the one place these formats
are defined:

============== ============================ ===================================================
file           writer                       reader
============== ============================ ===================================================
policy.pt,     :func:`save_policy`          :func:`load_policy`
args.json
summary.json   :func:`write_summary`        :func:`load_summary` (:func:`has_summary`)
               (of :func:`build_summary`)
eval.json      :func:`write_evaluation`     :func:`load_evaluation` (:func:`has_evaluation`)
run.json       :func:`write_run_record`     :func:`load_run_record`
done           :func:`mark_done`            :func:`is_done`
error.txt      :func:`write_error`,         :func:`has_error`
               :func:`clear_error`
grid.json      :func:`update_grid_log`,     :func:`load_grid_log`
               :func:`close_abandoned_invocations`
============== ============================ ===================================================

An evaluation harness or the report reads through the readers, without the training scripts'
classes or globals. The module imports the standard library and numpy at module level: torch
is imported inside the functions that need it (the policy's), so that the report, which reads
summaries only, runs without it.

``policy.pt`` (format ``cce-rl/policy-v1``), ``args.json``
    The deterministic policy and the script's arguments: defined, written and read by
    :mod:`cce_deploy.policy` (the package a deploying user installs, which needs numpy and
    torch only); :func:`save_policy`, :func:`load_policy` and :class:`Policy` are
    re-exported here. ``args.json`` is the ``args`` of ``policy.pt`` as JSON: the env a
    run trained on is rebuilt from it by :func:`make_run_env`.

``summary.json`` (format ``cce-rl/summary-v1``)
    ``format``; ``algo``; ``env_id``; ``trajectory`` (``"cce"``, ``"fixed"`` or
    ``"random"``); ``seed``; ``run_name``; ``episodes`` (E, the episodes that finished);
    ``samples_used`` (the sum of the episodes' lengths, plus ``unfinished_samples``);
    ``unfinished_samples`` (samples of the episodes still running when the run stopped: 0
    when every episode finished, as always under Algorithm 1 with one env; trajectories
    that span episodes, sub-envs or CleanRL's PPO, whose budget is steps, can stop
    mid-episode; older summaries lack it); ``budget`` (T per finished episode plus
    ``unfinished_samples``, which saved nothing: E * T when every episode finished);
    ``budget_saved`` (``1 - samples_used / budget``); ``budget_saved_success`` and
    ``budget_saved_failure`` (the part of ``budget_saved`` that successful episodes saved,
    :func:`cce_wrappers.budget_saved_by_success` with the run's T, ``args["max_episode_steps"]``
    - the wrappers' own accounting - and the rest: flip-overs, leaving the region, any other
    early end, and every early end of an env that reports no success; they sum to
    ``budget_saved``); ``updates`` (policy updates performed);
    ``trajectories`` (boundary flags the wrapper raised: equals ``updates``);
    ``initial_entropy`` (H_0, the first entropy reported) and ``entropy_floor`` (the floor
    the CCE mapping measures from; eq. 5 is ``K_c = round(alpha - (H_c - floor) /
    (H_0 - floor) * (alpha - k0))``, clipped to >= 1);
    ``last_n``; ``mean_return_last`` (mean episodic return of the last ``last_n`` episodes);
    ``success_rate_last`` (their success rate, ``null`` when the env reports no success);
    ``sps`` (samples per second, wall clock); ``wall_time_s``; ``args`` (dict);
    ``per_episode``: a dict of equal-length lists, one entry per episode, in order:
    ``return`` (float), ``length`` (int), ``success`` (bool or ``null``),
    ``trajectory_length`` (K_c in force), ``policy_entropy`` (the entropy that chose K_c,
    ``null`` before the first report), ``samples_used`` (cumulative, after the episode).
    Learning curves are drawn from ``per_episode`` without parsing TensorBoard.

Episode success (:func:`cce_wrappers.episode_success`, re-exported here for the scripts) is
read from an episode's last step's ``info``: ``info["is_success"]``, else ``info["success"]``
(:data:`cce_wrappers.DEFAULT_SUCCESS_KEYS`), ``None`` when the env reports neither.

``eval.json`` (written compact: a grid commits one per run)
    ``env_id``; ``policy`` (:func:`policy_label`: the script and the run folder's name, or
    :data:`PLANNER_LABEL`); ``seed`` (selects the test trials: trial ``i`` resets with seed
    ``seed * 1000 + i``, :func:`cce_envs.evaluation.trial_seed`); ``terrain_seed``;
    ``metrics``; ``wall_time_s``; ``episodes``. What ``metrics`` and ``episodes`` hold
    depends on the env:

    - **a Husky id** (:data:`cce_envs.evaluation.HUSKY_IDS`), the navigation trials:
      ``terrain_seed`` (``null``: a held-out terrain per trial); ``metrics``
      (:func:`cce_envs.evaluation.summarize`): ``episodes``, ``success_rate``,
      ``path_length`` (over successful trials), ``elevation_cost``,
      ``elevation_cost_successful``, ``flip_rate``, ``out_of_bounds_rate``,
      ``mean_steps``; ``episodes``: every trial (:func:`cce_envs.evaluation.as_json`:
      ``success``, ``flipped``, ``out_of_bounds``, ``path_length``, ``elevation_cost``,
      ``steps``, ``terrain_seed``, ``start``, ``goal``, ``path``).
    - **any other env**, seeded episodes of the env rebuilt from the run's ``args.json``
      (:func:`make_run_env`): ``terrain_seed`` ``null``; ``metrics``
      (:func:`cce_envs.evaluation.summarize_episodes`): ``episodes``, ``mean_return``,
      ``std_return``, ``min_return``, ``max_return``, ``mean_length``, ``success_rate``
      (over the episodes whose last step's info reported success; ``null`` when none did),
      ``success_reported`` (how many did), ``terminated_rate``, ``truncated_rate``;
      ``episodes``: one entry per episode, ``seed`` (its reset seed), ``return``,
      ``length``, ``success`` (bool or ``null``), ``terminated``, ``truncated``; and
      ``env``, how the env was built: ``max_episode_steps`` (T), ``env_kwargs``,
      ``flatten_obs``, ``success_key`` (the info keys read for success, in order).

    Every metric is a finite number or ``null`` (:func:`load_evaluation` checks it).

``run.json``
    The grid's :class:`~cce_experiments.plan.Run` as a dict (``name``, ``group``, ``algo``,
    ``env_id``, ``method``, ``seed``, ``folder`` as a string, ``commands`` as they ran) and
    ``seconds`` (wall time of the run's commands); a Ray run adds ``worker`` (``node_id``,
    ``host``, ``folder``). Runs written since the CPU was recorded add ``cpu``: ``model``
    (``/proc/cpuinfo``'s model name, or the platform's processor name; ``null`` if unknown)
    and ``torch_capability`` (``torch.backends.cpu.get_cpu_capability()`` of the Python that
    trained, e.g. ``"AVX2"`` or ``"AVX512"``: which vectorised float paths torch took;
    ``null`` for a run that does not train). Older runs lack ``cpu``.

``done``, ``error.txt``
    ``done`` (empty) marks a finished run; a run that failed has ``error.txt`` (exit code and
    the last lines of its log) and no ``done``.

``grid.json``
    ``{"profile": str, "invocations": [...]}``, one entry per invocation of the grid (its
    ``id``, ``started``/``finished`` as :data:`TIMESTAMP_FORMAT`, ``wall_seconds``, ``runs``,
    ``ran``, ``to_run``, ``failed``, ``interrupted``, ``stopped_by``, ``workers``,
    ``backend``, ``cpus``, ``command``). An invocation that ended without closing its entry
    (``finished: null``: killed by SIGKILL, a crash, a power cut) is closed by the next one
    on the folder (:func:`close_abandoned_invocations`): ``abandoned: true``, ``finished``
    its last logged moment (``started`` + ``wall_seconds``) and ``closed_by`` the closing
    invocation's ``id``.

``grid.lock``
    Held (``flock``) by the one grid that writes a results folder, for its whole invocation,
    and holding that grid's ``pid``, ``host``, ``started`` and ``command``
    (:func:`cce_experiments.grid.hold_results_folder`); not a result, never committed.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cce_deploy import (
    POLICY_FORMAT,
    Policy,
    UnreadableFileError,
    check_action_bounds,
    load_policy,
    save_policy,
)
from cce_deploy.files import atomic_write
from cce_wrappers import budget_saved_by_success, episode_success

__all__ = [
    "EPISODE_KEYS",
    "PLANNER_LABEL",
    "POLICY_FORMAT",
    "SUMMARY_FORMAT",
    "TIMESTAMP_FORMAT",
    "Policy",
    "UnreadableFileError",
    "atomic_write",
    "build_summary",
    "check_action_bounds",
    "clear_error",
    "close_abandoned_invocations",
    "env_name",
    "episode_success",
    "has_error",
    "has_evaluation",
    "has_summary",
    "is_done",
    "load_evaluation",
    "load_grid_log",
    "load_policy",
    "load_run_record",
    "load_summary",
    "make_run_env",
    "mark_done",
    "observation_normalization",
    "policy_label",
    "run_env_kwargs",
    "save_policy",
    "summary_line",
    "update_grid_log",
    "why_unwritable",
    "write_error",
    "write_evaluation",
    "write_run_record",
    "write_summary",
]

SUMMARY_FORMAT = "cce-rl/summary-v1"


def why_unwritable(folder: str | os.PathLike[str]) -> str | None:
    """Why no result file can be written into ``folder`` (None: one can). A file is created
    there and removed, so that a missing permission or a read-only mount shows before any
    work, whoever runs it (a permission check alone says yes to root).

    >>> why_unwritable(tempfile.mkdtemp()) is None
    True
    """
    try:
        with tempfile.TemporaryFile(dir=folder):
            return None
    except OSError as error:
        return error.strerror or type(error).__name__


def _read_json(path: Path, what: str) -> Any:
    """``path`` parsed as JSON; an :class:`UnreadableFileError` naming it if it does not
    (a ``FileNotFoundError`` if it does not exist)."""
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise UnreadableFileError(path, f"not a readable {what} ({error})") from None
    except IsADirectoryError:
        raise UnreadableFileError(path, f"is a directory, not a {what}") from None
    except PermissionError as error:
        raise UnreadableFileError(path, f"cannot be read ({error.strerror})") from None


# -- what the fields of a result file may hold ------------------------------------------------
def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:30]}... ({len(text)} characters)"


def is_finite_number(value: Any) -> bool:
    """Whether ``value`` is an int or a float (not a bool) that a float holds finitely.

    Example:
        >>> [is_finite_number(v) for v in (3, 0.5, True, "1", float("nan"), 10**400, None)]
        [True, True, False, False, False, False, False]
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:  # an int beyond a float's range
        return False


#: Field kinds: (what the error says it must be, the test).
_TEXT = ("a string", lambda value: isinstance(value, str))
_INTEGER = ("an integer", lambda value: isinstance(value, int) and is_finite_number(value))
_NUMBER = ("a finite number", is_finite_number)
_NUMBER_OR_NULL = ("a finite number or null",
                  lambda value: value is None or is_finite_number(value))
_INTEGER_OR_NULL = ("an integer or null",
                   lambda value: value is None or _INTEGER[1](value))
_FLAG_OR_NULL = ("true, false or null", lambda value: value is None or isinstance(value, bool))
_OBJECT = ("an object", lambda value: isinstance(value, dict))
_ARRAY = ("a list", lambda value: isinstance(value, list))
_Kind = tuple[str, Any]


def _check_fields(path: Path, content: Mapping[str, Any], kinds: Mapping[str, _Kind],
                  where: str = "") -> None:
    """An :class:`UnreadableFileError` naming ``path`` and the first field of ``content``
    that is not of its kind (a field the file lacks is not checked here: what a reader needs
    is checked by the reader)."""
    for key, (what, test) in kinds.items():
        if key in content and not test(content[key]):
            raise UnreadableFileError(path, f"{where}{key!r} must be {what}, got "
                                            f"{_shown(content[key])}")


#: The per-episode lists of ``summary.json``, in this order.
EPISODE_KEYS = (
    "return", "length", "success", "trajectory_length", "policy_entropy", "samples_used"
)


def observation_normalization(env: Any, clip: float = 10.0) -> dict[str, Any] | None:
    """The ``obs_normalization`` entry of :func:`save_policy` for a wrapped env.

    The statistics of the first ``gymnasium.wrappers.NormalizeObservation`` in ``env``'s
    wrapper stack (``clip``: the bound the observations were clipped to after it), or ``None``
    when there is none.
    """
    import gymnasium as gym

    layer = env
    while isinstance(layer, gym.Wrapper):
        if isinstance(layer, gym.wrappers.NormalizeObservation):
            return {"mean": layer.obs_rms.mean, "var": layer.obs_rms.var,
                    "epsilon": layer.epsilon, "clip": float(clip)}
        layer = layer.env
    return None


# -- the env a run trained on ----------------------------------------------------------------
def env_name(env_id: str) -> str:
    """Import the module that registers ``env_id`` and return the id gymnasium knows
    (``module:id`` imports ``module``; ``cce/...`` imports ``cce_envs``)."""
    module, _, name = env_id.rpartition(":")
    if not module and name.startswith("cce/"):
        module = "cce_envs"
    if module:
        importlib.import_module(module)
    return name


def run_env_kwargs(args: Mapping[str, Any]) -> dict[str, Any]:
    """The keyword arguments a run passed to ``gym.make``: its ``env_kwargs``, a JSON object
    (as the scripts' ``--env-kwargs`` takes it) or a dict; a ``ValueError`` naming it if it
    is neither."""
    kwargs = args.get("env_kwargs", "{}")
    if isinstance(kwargs, str):
        try:
            kwargs = json.loads(kwargs)
        except ValueError as error:
            raise ValueError(f"env_kwargs must be a JSON object, got {kwargs!r} ({error})"
                             ) from None
    if not isinstance(kwargs, dict):
        raise ValueError(f"env_kwargs must be a JSON object, got {kwargs!r}")
    return kwargs


def make_run_env(args: Mapping[str, Any], env_id: str | None = None) -> Any:
    """The env a run trained on, rebuilt from its arguments (``args.json``, or
    :attr:`Policy.args`) as its script built it: ``gym.make(env_id,
    max_episode_steps=max_episode_steps, **env_kwargs)`` (T, the step limit of the run),
    with its observations flattened (``gymnasium.wrappers.FlattenObservation``) if the run
    set ``flatten_obs``. ``env_id`` replaces the run's own.

    Not rebuilt: what the scripts wrap around it for training (the CCE wrapper, observation
    normalisation, whose statistics the policy applies itself, episode statistics). So
    ``policy(obs)`` takes this env's observations as they are.

    >>> env = make_run_env({"env_id": "Pendulum-v1", "max_episode_steps": 50,
    ...                     "env_kwargs": '{"g": 9.0}'})
    >>> env.spec.max_episode_steps, env.unwrapped.g
    (50, 9.0)
    """
    import gymnasium as gym

    env_id = env_id or args["env_id"]
    env = gym.make(env_name(env_id), max_episode_steps=args.get("max_episode_steps"),
                   **run_env_kwargs(args))
    if args.get("flatten_obs", False):
        env = gym.wrappers.FlattenObservation(env)
    return env


# -- run summaries ----------------------------------------------------------------------------
def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def build_summary(
    *,
    algo: str,
    args: Mapping[str, Any],
    per_episode: Mapping[str, Sequence[Any]],
    samples_used: int,
    budget: int,
    updates: int,
    trajectories: int,
    wall_time_s: float,
    initial_entropy: float | None,
    entropy_floor: float | None,
    last_n: int = 10,
    unfinished_samples: int = 0,
) -> dict[str, Any]:
    """Assemble the ``summary.json`` dict (format in the module docstring).

    ``per_episode`` must hold the lists named in :data:`EPISODE_KEYS`, all of one length;
    ``args`` must contain ``env_id``, ``trajectory``, ``seed``, ``run_name`` and
    ``max_episode_steps`` (T, which splits the saved budget by outcome).

    ``samples_used`` must be the sum of the episodes' lengths: the samples of an episode
    that did not finish are in no entry of ``per_episode``, and counted into
    ``budget_saved`` unseen they would make it say what no episode shows. A learner that
    stops mid-episode (a budget of steps, as CleanRL's PPO has) says how many samples its
    unfinished episode took, ``unfinished_samples``; the summary records them, and
    ``samples_used`` must then be the episodes' lengths plus them.
    """
    missing = [key for key in EPISODE_KEYS if key not in per_episode]
    if missing:
        raise ValueError(f"per_episode lacks {missing}")
    episodes = len(per_episode["return"])
    if any(len(per_episode[key]) != episodes for key in EPISODE_KEYS):
        raise ValueError("per_episode lists must all have one length (one entry per episode)")
    if not (isinstance(unfinished_samples, int) and unfinished_samples >= 0):
        raise ValueError(f"unfinished_samples must be an integer >= 0, got "
                         f"{unfinished_samples!r}")
    in_episodes = sum(int(length) for length in per_episode["length"])
    if samples_used != in_episodes + unfinished_samples:
        unfinished = f" + {unfinished_samples} unfinished" if unfinished_samples else ""
        raise ValueError(f"samples_used ({samples_used}) must be the samples of the episodes "
                         f"recorded ({in_episodes}, the sum of their lengths){unfinished}: "
                         f"{samples_used - in_episodes - unfinished_samples:+d} samples are in "
                         "no episode; record every finished episode, and pass the samples of "
                         "one that did not finish as unfinished_samples")
    last_n = max(1, int(last_n))
    last_returns = [float(r) for r in per_episode["return"][-last_n:]]
    last_successes = [s for s in per_episode["success"][-last_n:] if s is not None]
    budget_saved = 1.0 - samples_used / budget if budget else 0.0
    args_json = json.loads(json.dumps(dict(args), default=str))
    if args_json.get("max_episode_steps") is None:
        raise ValueError("args must contain max_episode_steps (T): the saved budget is split "
                         "by outcome with it")
    by_success = budget_saved_by_success(per_episode["length"], per_episode["success"],
                                         horizon=int(args_json["max_episode_steps"]),
                                         budget=budget)
    return {
        "format": SUMMARY_FORMAT,
        "algo": algo,
        "env_id": args_json["env_id"],
        "trajectory": args_json["trajectory"],
        "seed": args_json["seed"],
        "run_name": args_json["run_name"],
        "episodes": episodes,
        "samples_used": int(samples_used),
        "unfinished_samples": unfinished_samples,
        "budget": int(budget),
        "budget_saved": budget_saved,
        "budget_saved_success": by_success,
        "budget_saved_failure": budget_saved - by_success,
        "updates": int(updates),
        "trajectories": int(trajectories),
        "initial_entropy": None if initial_entropy is None else float(initial_entropy),
        "entropy_floor": None if entropy_floor is None else float(entropy_floor),
        "last_n": last_n,
        "mean_return_last": _mean(last_returns),
        "success_rate_last": (_mean([float(s) for s in last_successes])
                              if last_successes else None),
        "sps": samples_used / wall_time_s if wall_time_s > 0 else None,
        "wall_time_s": float(wall_time_s),
        "args": args_json,
        "per_episode": {key: list(per_episode[key]) for key in EPISODE_KEYS},
    }


def summary_line(summary: Mapping[str, Any]) -> str:
    """The one-line summary the scripts print at the end."""
    def fmt(value: float | None, spec: str) -> str:
        return "n/a" if value is None else format(value, spec)

    n = summary["last_n"]
    return (
        f"summary: algo={summary['algo']} env={summary['env_id']} "
        f"trajectory={summary['trajectory']} seed={summary['seed']} "
        f"episodes={summary['episodes']} samples={summary['samples_used']}/{summary['budget']} "
        f"budget_saved={summary['budget_saved']:.3f} "
        f"(success {summary['budget_saved_success']:.3f}, "
        # A difference of two sums: a float residue below 0 would print as -0.000.
        f"failure {round(summary['budget_saved_failure'], 3) + 0.0:.3f}) "
        f"mean_return(last {n})={fmt(summary['mean_return_last'], '.3f')} "
        f"success_rate(last {n})={fmt(summary['success_rate_last'], '.2f')} "
        f"updates={summary['updates']} sps={fmt(summary['sps'], '.0f')}"
    )


def write_summary(run_dir: str | os.PathLike[str], summary: Mapping[str, Any]) -> Path:
    """Write ``<run_dir>/summary.json``; returns its path."""
    path = Path(run_dir) / "summary.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, json.dumps(summary, indent=1, allow_nan=False) + "\n")


def load_summary(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read ``summary.json`` (the file or its run directory); checks the format tag."""
    path = Path(path)
    if path.is_dir():
        path = path / "summary.json"
    summary = _read_json(path, "JSON file")
    if not isinstance(summary, dict) or summary.get("format") != SUMMARY_FORMAT:
        found = summary.get("format") if isinstance(summary, dict) else type(summary).__name__
        raise UnreadableFileError(path, f"not a {SUMMARY_FORMAT} file: format={found!r}")
    episodes = summary.get("per_episode")
    if (not isinstance(episodes, dict)
            or any(not isinstance(episodes.get(key), list) for key in EPISODE_KEYS)
            or len({len(episodes[key]) for key in EPISODE_KEYS}) != 1):
        raise UnreadableFileError(path, f"per_episode must hold the lists {EPISODE_KEYS}, "
                                        "all of one length")
    _check_fields(path, summary, _SUMMARY_FIELDS)
    _check_fields(path, summary.get("args", {}), _SUMMARY_ARGS, where="args ")
    for key, (what, test) in _EPISODE_FIELDS.items():
        for index, value in enumerate(episodes[key]):
            if not test(value):
                raise UnreadableFileError(path, f"per_episode {key!r}[{index}] must be "
                                                f"{what}, got {_shown(value)}")
    return summary


# What the report and the grid read of a summary; each is checked where the file has it.
_SUMMARY_FIELDS: dict[str, _Kind] = {
    "algo": _TEXT, "env_id": _TEXT, "trajectory": _TEXT, "run_name": _TEXT, "seed": _INTEGER,
    "episodes": _INTEGER, "samples_used": _NUMBER, "unfinished_samples": _INTEGER,
    "budget": _NUMBER_OR_NULL,
    "budget_saved": _NUMBER, "budget_saved_success": _NUMBER, "budget_saved_failure": _NUMBER,
    "updates": _INTEGER, "trajectories": _INTEGER, "initial_entropy": _NUMBER_OR_NULL,
    "entropy_floor": _NUMBER_OR_NULL, "last_n": _INTEGER, "mean_return_last": _NUMBER_OR_NULL,
    "success_rate_last": _NUMBER_OR_NULL, "sps": _NUMBER_OR_NULL, "wall_time_s": _NUMBER,
    "args": _OBJECT,
}
_SUMMARY_ARGS: dict[str, _Kind] = {
    "max_episode_steps": _INTEGER_OR_NULL, "fixed_length": _INTEGER, "k0": _INTEGER,
    "alpha": _NUMBER, "seed": _INTEGER, "env_id": _TEXT, "run_name": _TEXT,
}
# A null (unknown) per-episode value reads as NaN; anything but a number or null is refused.
_EPISODE_FIELDS: dict[str, _Kind] = {
    "return": _NUMBER_OR_NULL, "length": _NUMBER_OR_NULL, "success": _FLAG_OR_NULL,
    "trajectory_length": _NUMBER_OR_NULL, "policy_entropy": _NUMBER_OR_NULL,
    "samples_used": _NUMBER_OR_NULL,
}


def has_summary(run_dir: str | os.PathLike[str]) -> bool:
    """Whether ``<run_dir>/summary.json`` exists (the learning suite's "finished")."""
    return (Path(run_dir) / "summary.json").exists()


# -- evaluations ------------------------------------------------------------------------------
def write_evaluation(
    folder: str | os.PathLike[str],
    *,
    env_id: str,
    policy: str,
    seed: int,
    terrain_seed: int | None,
    metrics: Mapping[str, Any],
    wall_time_s: float,
    episodes: Sequence[Mapping[str, Any]],
    env: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``<folder>/eval.json`` (format in the module docstring); returns its path.
    ``env``: how an env other than the Husky was built (written as ``env``; None: no such
    field, as in the Husky's evaluations)."""
    content = {"env_id": env_id, "policy": policy, "seed": seed, "terrain_seed": terrain_seed,
               "metrics": metrics, "wall_time_s": wall_time_s, "episodes": episodes}
    if env is not None:
        content["env"] = dict(env)
    return atomic_write(Path(folder) / "eval.json", json.dumps(
        content, separators=(",", ":")))  # compact: grids commit one per run


#: The ``policy`` label of the Ego-graph planner's evaluations.
PLANNER_LABEL = "Ego-graph planner"


def policy_label(algo: str, run_name: str) -> str:
    """The ``policy`` label of a trained policy's evaluation: its script and its run.

    >>> policy_label("ppo", "ppo__HuskyEvenArrival__cce__s0")
    'ppo (ppo__HuskyEvenArrival__cce__s0)'
    """
    return f"{algo} ({run_name})"


def has_evaluation(folder: str | os.PathLike[str]) -> bool:
    return (Path(folder) / "eval.json").exists()


_EVALUATION_FIELDS: dict[str, _Kind] = {
    "env_id": _TEXT, "policy": _TEXT, "seed": _INTEGER, "terrain_seed": _INTEGER_OR_NULL,
    "metrics": _OBJECT, "wall_time_s": _NUMBER, "episodes": _ARRAY, "env": _OBJECT,
}


def load_evaluation(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """Read ``<folder>/eval.json``; an :class:`UnreadableFileError` if it does not parse
    or a field has the wrong kind (every metric is a finite number or null)."""
    path = Path(folder) / "eval.json"
    evaluation = _read_json(path, "JSON file")
    if not isinstance(evaluation, dict) or not isinstance(evaluation.get("metrics"), dict):
        raise UnreadableFileError(path, "not an evaluation: it has no 'metrics' object")
    _check_fields(path, evaluation, _EVALUATION_FIELDS)
    _check_fields(path, evaluation["metrics"],
                  dict.fromkeys(evaluation["metrics"], _NUMBER_OR_NULL), where="metrics ")
    return evaluation


# -- the grid's per-run files -----------------------------------------------------------------
def write_run_record(folder: str | os.PathLike[str], run: Mapping[str, Any],
                     seconds: float) -> Path:
    """Write ``<folder>/run.json``: ``run`` (a grid run as a dict) and its wall ``seconds``."""
    return atomic_write(Path(folder) / "run.json", json.dumps(
        {key: str(value) if key == "folder" else value for key, value in run.items()}
        | {"seconds": seconds}, indent=2))


def load_run_record(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """Read ``<folder>/run.json``; an :class:`UnreadableFileError` if it does not parse or
    a field has the wrong kind."""
    path = Path(folder) / "run.json"
    record = _read_json(path, "JSON file")
    missing = [key for key in _RUN_RECORD_FIELDS
               if not isinstance(record, dict) or key not in record]
    if missing:
        raise UnreadableFileError(path, f"not a run record: it lacks {missing}")
    _check_fields(path, record, _RUN_RECORD_FIELDS | _RUN_RECORD_EXTRAS)
    return record


_RUN_RECORD_FIELDS: dict[str, _Kind] = {
    "name": _TEXT, "group": _TEXT, "algo": _TEXT, "env_id": _TEXT, "method": _TEXT,
    "seed": _INTEGER,
}
_RUN_RECORD_EXTRAS: dict[str, _Kind] = {
    "folder": _TEXT, "commands": _ARRAY, "seconds": _NUMBER, "worker": _OBJECT, "cpu": _OBJECT,
}


def mark_done(folder: str | os.PathLike[str]) -> None:
    """Mark the run in ``folder`` finished (the grid skips it from then on). Written last,
    after every other file of the run is in place (each written by :func:`atomic_write`)."""
    atomic_write(Path(folder) / "done", b"")


def is_done(folder: str | os.PathLike[str]) -> bool:
    return (Path(folder) / "done").exists()


def write_error(folder: str | os.PathLike[str], text: str) -> None:
    """Record why the run in ``folder`` failed (``error.txt``)."""
    atomic_write(Path(folder) / "error.txt", text)


def clear_error(folder: str | os.PathLike[str]) -> None:
    (Path(folder) / "error.txt").unlink(missing_ok=True)


def has_error(folder: str | os.PathLike[str]) -> bool:
    return (Path(folder) / "error.txt").exists()


# -- the grid log -----------------------------------------------------------------------------
#: How grid.json writes an invocation's start and end.
TIMESTAMP_FORMAT = "%Y-%m-%d %H:%M:%S"


def _rewrite_grid_log(log_path: Path, profile: str,
                      change: Callable[[list[dict[str, Any]]], None]) -> None:
    """Re-read ``grid.json``, apply ``change`` to its invocations in place, write it back.

    A log that does not parse (written by hand, or by a version that wrote in place and was
    killed mid-write) is kept beside it as ``grid.json.unreadable-<time>``, with a warning,
    and a new log is started: the runs themselves are not in it."""
    log_path = Path(log_path)
    try:
        invocations = load_grid_log(log_path)
    except UnreadableFileError as error:
        kept = log_path.with_name(f"{log_path.name}.unreadable-{time.time():.0f}")
        os.replace(log_path, kept)
        print(f"warning: {error}; kept it as {kept.name} and started a new log",
              file=sys.stderr)
        invocations = []
    change(invocations)
    atomic_write(log_path, json.dumps({"profile": profile, "invocations": invocations},
                                      indent=2))


def update_grid_log(log_path: Path, profile: str, invocation: dict) -> None:
    """Write ``invocation`` into ``grid.json``, keeping every other invocation's entry.

    Only the grid that holds the folder's ``grid.lock`` writes the log (one grid per results
    folder: :func:`cce_experiments.grid.hold_results_folder`); the log is re-read on every
    write all the same, so that no entry of an earlier invocation is lost."""
    def put(invocations: list[dict[str, Any]]) -> None:
        for index, entry in enumerate(invocations):
            if entry.get("id") == invocation["id"]:
                invocations[index] = invocation
                return
        invocations.append(invocation)

    _rewrite_grid_log(log_path, profile, put)


def close_abandoned_invocations(log_path: Path, profile: str, closed_by: str
                                ) -> list[dict[str, Any]]:
    """Close every entry of ``grid.json`` that never finished (``finished: null``), other
    than ``closed_by``'s own: its grid was killed (SIGKILL, a crash, a power cut) before it
    could close it. Call it only while holding the folder's lock, when no other grid can be
    running. Each gets ``abandoned: true``, ``closed_by`` and, as ``finished``, its last
    logged moment (``started`` + ``wall_seconds``; the closing time when that is unknown).
    Returns the entries closed (none when there is no log)."""
    if not Path(log_path).exists():
        return []
    closed: list[dict[str, Any]] = []

    def close(invocations: list[dict[str, Any]]) -> None:
        for entry in invocations:
            if (isinstance(entry, dict) and entry.get("finished") is None
                    and entry.get("id") != closed_by):
                try:
                    last = (time.mktime(time.strptime(entry["started"], TIMESTAMP_FORMAT))
                            + float(entry.get("wall_seconds", 0.0)))
                except (KeyError, TypeError, ValueError, OverflowError):
                    last = time.time()
                entry.update(finished=time.strftime(TIMESTAMP_FORMAT, time.localtime(last)),
                             abandoned=True, closed_by=closed_by)
                closed.append(entry)

    _rewrite_grid_log(log_path, profile, close)
    return closed


def load_grid_log(log_path: Path | None) -> list[dict[str, Any]]:
    """The invocations ``grid.json`` lists; none when there is no log; an
    :class:`UnreadableFileError` naming the file when it does not parse."""
    if log_path is None or not Path(log_path).exists():
        return []
    log = _read_json(Path(log_path), "JSON file")
    if not isinstance(log, dict) or not isinstance(log.get("invocations"), list):
        raise UnreadableFileError(log_path, "not a grid log: it has no 'invocations' list")
    return log["invocations"]
