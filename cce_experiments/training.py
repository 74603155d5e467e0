"""What the training scripts of ``algos/`` share beyond the run format (:mod:`.formats`).

Each script (``algos/reinforce.py``, ``algos/ppo.py``, ``algos/sac.py``) keeps its algorithm
in its own file: its ``Args``, ``make_env``, its agent, its loop and its ``update()``. This
module holds what would otherwise be written three times:

- :class:`RunArgs`, the flags every script has (run folder, env, budget, CCE or fixed K);
- :class:`ArgChecks`, the validation before any work: every flag (NaN and inf included),
  the run folder (:func:`run_dir_errors`) and the env, built once (:func:`check_env`); a bad
  value is one :class:`ArgsError` line, printed by :func:`command_line` with exit status 2;
- :func:`make_base_env`, the env in :class:`FiniteEnvOutputs` (a NaN or infinite reward or
  observation is one :class:`EnvOutputError` line, exit status 1, before the learner sees it);
- :func:`prepare_run` (run name, T, and k0 and alpha by default from T: :func:`cce_schedule`;
  one run per folder: an earlier run's files are removed with ``--overwrite``, refused
  without), :func:`seed_everything`, :func:`action_scale`;
- the clipped Gaussian policy of REINFORCE and PPO (:class:`ClippedGaussianPolicy`), its
  layers (:func:`mlp`, :func:`layer_init`) and :class:`RunningVariance`;
- :class:`RunLog`: the TensorBoard writer, the progress bar, the per-episode lists of
  ``summary.json`` and the summary and checkpoint at the end.

It needs the ``algos`` extra (torch, tyro, TensorBoard, tqdm); only the scripts import it.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import random
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import tyro
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from cce_experiments.formats import (
    EPISODE_KEYS,
    build_summary,
    env_name,
    episode_success,
    observation_normalization,
    save_policy,
    summary_line,
    write_summary,
)
from cce_wrappers import clipped_gaussian_entropy, schedule_for_horizon

__all__ = [
    "LOG_STD_MAX",
    "LOG_STD_MIN",
    "ArgChecks",
    "ArgsError",
    "ClippedGaussianPolicy",
    "EnvOutputError",
    "FiniteEnvOutputs",
    "RewardSignal",
    "RunArgs",
    "RunLog",
    "RunningVariance",
    "action_scale",
    "cce_entropy_floor",
    "cce_schedule",
    "check_env",
    "clipped_initial_entropy",
    "command_line",
    "earlier_run_files",
    "env_name",
    "layer_init",
    "make_base_env",
    "mlp",
    "normalize_observations",
    "prepare_run",
    "reuse_error",
    "run_dir_errors",
    "seed_everything",
    "seed_spaces",
    "space_errors",
]

EnvType = TypeVar("EnvType", bound=gym.Env)

#: The range of every script's log-std (normalised action units).
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
LOG_SQRT_2PI = float(0.5 * np.log(2 * np.pi))


class ArgsError(ValueError):
    """A bad command-line value: reported as ``<script>: error: ...`` with exit status 2."""


class EnvOutputError(ValueError):
    """The env returned a NaN or infinite reward or observation: reported as ``<script>:
    error: ...`` with exit status 1, before the learner takes it in."""


@dataclass
class RunArgs:
    """The flags of every training script; each script's ``Args`` adds its algorithm's."""

    exp_name: str = "run"
    """the name of this experiment (part of the default run name)"""
    seed: int = 1
    """seed of python, numpy, torch, the env and its spaces, in [0, 2**64 - 1]"""
    torch_deterministic: bool = True
    """torch.use_deterministic_algorithms: the same seed gives the same returns (CPU)"""
    threads: int = 1
    """torch intra-op threads (1 is fastest for batch-1 acting with these small networks)"""
    progress: bool = True
    """show a progress bar over episodes (only when stderr is a terminal)"""
    run_name: str | None = None
    """run folder, a plain name inside --output-dir; default
    <env>__<exp_name>__<trajectory>__<seed>__<unix time>"""
    output_dir: str = "runs"
    """parent folder of the run folders (TensorBoard, summary.json, policy.pt)"""
    overwrite: bool = False
    """reuse the folder of an earlier run of that --run-name: its files are removed first"""
    save_model: bool = False
    """write the deterministic policy to <run folder>/policy.pt and the args to args.json"""
    summary_window: int = 10
    """the summary's mean return and success rate are over this many last episodes"""

    # Environment and sample budget
    env_id: str = "cce/HuskyEvenArrival-v0"
    """gymnasium id (``module:id`` imports the module first); default: the Husky on even
    ground with the arrival reward (docs/environments.md)"""
    total_episodes: int = 150
    """E, the number of training episodes; the sample budget is E * T"""
    max_episode_steps: int | None = None
    """T, the step limit of an episode; default: the env's registered limit"""
    env_kwargs: str = "{}"
    """JSON object of keyword arguments for gym.make, e.g. '{"goal": "fixed"}'"""

    # Trajectory lengths: CCE or a fixed-length baseline
    trajectory: Literal["cce", "fixed"] = "cce"
    """cce: K_c from the policy entropy (paper eq. 5); fixed: K = --fixed-length"""
    k0: int | None = None
    """K_0, CCE's initial trajectory length; default T // 10 (the project's rule,
    docs/choosing-k0-alpha.md)"""
    alpha: float | None = None
    """CCE's sensitivity alpha >= k0, the trajectory length at the entropy floor; default
    2 T (the project's rule, docs/choosing-k0-alpha.md)"""
    allow_constant_k: bool = False
    """run CCE even where it cannot vary K (k0 >= T, or alpha rounding to k0)"""
    entropy_floor: float | None = None
    """the entropy eq. 5 measures from; default: the entropy at the log-std floor,
    N * (LOG_STD_MIN + log(2 pi e) / 2); 0 is the paper's eq. 5"""
    fixed_length: int = 300
    """K of --trajectory fixed (the paper's baselines: 200 and 300)"""


# -- validation ---------------------------------------------------------------------------
class ArgChecks:
    """The errors of one script's arguments, all collected before any work, then raised as
    one :class:`ArgsError`. The flags of :class:`RunArgs` are checked on construction; the
    script checks its own with :meth:`check`, then calls :meth:`finish`."""

    def __init__(self, args: Any) -> None:
        self.args = args
        self.errors: list[str] = []
        self.failed: set[str] = set()  # flags that already have an error
        self.check("learning_rate", args.learning_rate > 0, "> 0")
        if args.k0 is not None:
            self.check("k0", args.k0 >= 1, ">= 1")
        if args.alpha is not None:
            self.check("alpha", True, ">= --k0")
        self.each(("fixed_length", "total_episodes", "threads", "summary_window"),
                  lambda value: value >= 1, ">= 1")
        self.check("init_log_std", LOG_STD_MIN < args.init_log_std < LOG_STD_MAX,
                   f"in ({LOG_STD_MIN}, {LOG_STD_MAX})")
        if args.entropy_floor is not None:  # compared with H_0 in finish, once N is known
            self.check("entropy_floor", True, "< H_0, the initial policy's entropy")
        self.check("hidden_sizes",
                   bool(args.hidden_sizes) and min(args.hidden_sizes, default=0) >= 1,
                   "positive widths")
        # torch.manual_seed takes at most 2**64 - 1; numpy and gymnasium refuse negative seeds.
        self.check("seed", 0 <= args.seed <= 2**64 - 1, "in [0, 2**64 - 1]")

    def check(self, flag: str, ok: bool, allowed: str) -> None:
        """Record ``--flag must be <allowed>, got <value>`` unless ``ok`` and, for a float,
        finite: NaN fails no ``<`` test, so it would train the whole budget before
        ``write_summary`` (allow_nan=False) refused the summary."""
        value = getattr(self.args, flag)
        finite = not isinstance(value, float) or bool(np.isfinite(value))
        if not (finite and ok):
            self.error(flag, f"--{flag.replace('_', '-')} must be "
                             f"{allowed if finite else 'finite and ' + allowed}, got {value}")

    def each(self, flags: Iterable[str], ok: Callable[[Any], bool], allowed: str) -> None:
        """:meth:`check` of every flag in ``flags`` with the same test."""
        for flag in flags:
            self.check(flag, ok(getattr(self.args, flag)), allowed)

    def error(self, flag: str, message: str) -> None:
        """Record ``message`` as an error of ``flag``."""
        self.errors.append(message)
        self.failed.add(flag)

    def finish(self, initial_entropy: Callable[[Any, int], float]) -> None:
        """Check the run folder, the env, k0 and alpha against each other and T, and the
        entropy floor against ``initial_entropy(args, N)`` (H_0 of the script's initial
        policy), then raise every error found as one :class:`ArgsError`."""
        args = self.args
        self.errors += run_dir_errors(args)
        env_errors, action_dim, horizon = check_env(args)
        self.errors += env_errors
        if horizon is not None and not {"k0", "alpha"} & self.failed:
            self.check_schedule(horizon)
        if action_dim is not None and args.entropy_floor is not None and not self.errors:
            # CCE: eq. 5 divides by H_0 - floor, and H_0 is the initial policy's entropy,
            # known before training (the wrapper would refuse it at the first episode start).
            h_0 = initial_entropy(args, action_dim)
            self.check("entropy_floor", args.trajectory != "cce" or args.entropy_floor < h_0,
                       f"< H_0 = {h_0:.4f}, the initial policy's entropy ({action_dim} action "
                       f"dimensions at --init-log-std {args.init_log_std}; "
                       "eq. 5 divides by H_0 - floor)")
        if self.errors:
            raise ArgsError("; ".join(self.errors))

    def check_schedule(self, horizon: int) -> None:
        """k0 <= alpha (eq. 5), and, for CCE, settings that can vary K at all: with k0 >= T
        every K_c (which lies in [k0, round(alpha)]) is a whole episode, and with
        round(alpha) = k0 it is k0 whatever the entropy; either is a fixed K, refused unless
        --allow-constant-k."""
        args = self.args
        k0, alpha = cce_schedule(args, horizon)
        k0_text = f"{k0}" if args.k0 is not None else f"{k0}, the default T // 10"
        alpha_text = f"{alpha}" if args.alpha is not None else f"{alpha}, the default 2 T"
        if k0 > alpha:
            self.error("k0", f"--k0 ({k0_text}) must be <= --alpha ({alpha_text}): eq. 5 "
                             "needs alpha >= K_0")
        elif args.trajectory == "cce" and not args.allow_constant_k:
            if k0 >= horizon:
                self.error("k0", f"--k0 ({k0_text}) must be below T = {horizon}, the episode's "
                                 "step limit: every trajectory would be a whole episode, so CCE "
                                 "would make one update per episode (a fixed K = T); pass a "
                                 "smaller --k0, or --allow-constant-k to run it anyway")
            elif round(alpha) == k0:
                self.error("alpha", f"--alpha ({alpha_text}) must round to more than --k0 "
                                    f"({k0_text}): K_c would be {k0} whatever the entropy (a "
                                    f"fixed K, which --trajectory fixed --fixed-length {k0} "
                                    "runs); pass a larger --alpha, or --allow-constant-k to "
                                    "run it anyway")


def cce_schedule(args: RunArgs, horizon: int | None = None) -> tuple[int, float]:
    """CCE's ``(k0, alpha)``: --k0 and --alpha, each by default from the env's own T by the
    project's rule, :func:`cce_wrappers.schedule_for_horizon` (``T // 10`` and ``2 T``).
    ``horizon`` is T (default: --max-episode-steps, else the env's registered limit)."""
    if args.k0 is not None and args.alpha is not None:
        return args.k0, args.alpha
    if horizon is None:
        horizon = args.max_episode_steps or gym.spec(env_name(args.env_id)).max_episode_steps
    k0, alpha = schedule_for_horizon(horizon)
    return (k0 if args.k0 is None else args.k0,
            float(alpha) if args.alpha is None else args.alpha)


def run_dir_errors(args: RunArgs) -> list[str]:
    """The run folder <--output-dir>/<run name> must stay inside --output-dir (a run name
    with '/' or '..' would write elsewhere), be creatable or writable there, and hold no
    earlier run unless --overwrite (one run per folder)."""
    errors = []
    separators = [sep for sep in (os.sep, os.altsep, "\0") if sep]
    if any(sep in args.exp_name for sep in separators):  # part of the default run name
        errors.append(f"--exp-name must not contain a path separator, got {args.exp_name!r}")
    name = args.run_name or None  # prepare_run gives "" the default name too
    if name is not None and (name in (".", "..") or any(sep in name for sep in separators)):
        errors.append(f"--run-name must be a plain directory name inside --output-dir (not "
                      f"'.' or '..', no path separator), got {name!r}")
        name = None
    output = Path(args.output_dir)
    existing = next((path for path in (output, *output.parents) if path.exists()), Path("."))
    if not existing.is_dir():
        errors.append(f"--output-dir must be a directory or a path where one can be created, "
                      f"got {args.output_dir!r} ({str(existing)!r} is not a directory)")
    elif not os.access(existing, os.W_OK | os.X_OK):
        errors.append(f"--output-dir must be writable, got {args.output_dir!r} "
                      f"({str(existing)!r} is not)")
    elif name is not None:
        run_dir, parent = os.path.realpath(output / name), os.path.realpath(output)
        if os.path.dirname(run_dir) != parent:  # e.g. a symbolic link to elsewhere
            errors.append(f"--run-name must stay inside --output-dir {args.output_dir!r}, "
                          f"got {name!r} (resolves to {run_dir!r})")
        elif os.path.exists(run_dir) and not os.path.isdir(run_dir):
            errors.append(f"--run-name must name a directory, got {name!r} ({run_dir!r} is "
                          "a file)")
        elif os.path.isdir(run_dir) and not os.access(run_dir, os.W_OK | os.X_OK):
            errors.append(f"--run-name must name a writable folder, got {name!r} ({run_dir!r} "
                          "is not writable)")
        elif not args.overwrite and earlier_run_files(Path(run_dir)):
            errors.append(reuse_error(name, Path(run_dir)))
    return errors


#: The files of a run in its folder: the training script's (with the TensorBoard event files,
#: ``events.out.tfevents.*``) and the evaluation's, which belongs to the policy it evaluated.
RUN_FILES = ("summary.json", "policy.pt", "args.json", "eval.json")


def earlier_run_files(run_dir: Path) -> list[Path]:
    """The files of an earlier run in ``run_dir`` (none if it does not exist). Other files,
    such as the grid's ``log.txt``, are not a run's."""
    if not run_dir.is_dir():
        return []
    return sorted(path for path in run_dir.iterdir() if path.is_file() and (
        path.name in RUN_FILES or path.name.startswith("events.out.tfevents.")))


def reuse_error(name: str, run_dir: Path) -> str:
    """The one-line refusal of a --run-name whose folder holds an earlier run."""
    files = earlier_run_files(run_dir)
    events = sum(path.name.startswith("events.out.tfevents.") for path in files)
    listed = [path.name for path in files if path.name in RUN_FILES]
    listed += [f"{events} TensorBoard event file{'s' * (events > 1)}"] if events else []
    return (f"--run-name {name!r} names an earlier run ({str(run_dir)!r} holds "
            f"{', '.join(listed)}): pass --overwrite to replace it (its files are removed "
            "first), or choose another --run-name")


def check_env(args: RunArgs) -> tuple[list[str], int | None, int | None]:
    """Build the env once, as ``make_env`` does, and close it: a bad --env-id, --env-kwargs
    (an unknown key, a wrong type or value) or --max-episode-steps is then an error line
    before any work. Returns the errors, the action dimension N and T (None if no env)."""
    try:
        spec = gym.spec(env_name(args.env_id))
    except (gym.error.Error, ImportError) as error:
        return [f"unknown --env-id {args.env_id!r}: {error}"], None, None
    errors = []
    if args.max_episode_steps is None and spec.max_episode_steps is None:
        errors.append(f"--env-id {args.env_id!r} registers no step limit: pass "
                      "--max-episode-steps (T)")
    if args.max_episode_steps is not None and args.max_episode_steps < 1:
        errors.append(f"--max-episode-steps must be >= 1, got {args.max_episode_steps}")
    try:
        kwargs = json.loads(args.env_kwargs)
        if not isinstance(kwargs, dict):
            raise ValueError("not an object")
    except ValueError as error:
        return [*errors, f"--env-kwargs must be a JSON object, got {args.env_kwargs!r} "
                         f"({error})"], None, None
    if "max_episode_steps" in kwargs:  # gym.make's own argument, and T of the budget
        errors.append(f"--env-kwargs must not set max_episode_steps, got {args.env_kwargs!r}: "
                      "pass --max-episode-steps")
    if errors:
        return errors, None, None
    try:
        env = make_base_env(args)
    except (TypeError, ValueError, KeyError, AssertionError, gym.error.Error) as error:
        reason = " ".join(f"{type(error).__name__}: {error}".split())  # one line
        return [f"--env-kwargs {args.env_kwargs!r} must be keyword arguments that "
                f"--env-id {args.env_id!r} accepts: gym.make raised {reason}"], None, None
    space, observation_space = env.action_space, env.observation_space
    env.close()
    horizon = args.max_episode_steps or spec.max_episode_steps
    errors = space_errors(args.env_id, space, observation_space)
    return errors, None if errors else int(space.shape[0]), horizon


def space_errors(env_id: str, action_space: gym.Space, observation_space: gym.Space
                 ) -> list[str]:
    """What the scripts need of an env's spaces: a 1-D bounded Box of actions whose bounds
    and half-width are finite in float32 (:func:`action_scale`), and a 1-D Box of
    observations (the networks are MLPs)."""
    errors = []
    if not (isinstance(action_space, gym.spaces.Box) and action_space.is_bounded()
            and len(action_space.shape) == 1):
        errors.append(f"--env-id {env_id!r} must have a bounded Box action space of shape "
                      f"(N,), got {action_space}")
    else:
        with np.errstate(over="ignore", invalid="ignore"):
            low, half = action_scale(action_space)
            top = low + 2 * half
        if not (np.isfinite(low).all() and np.isfinite(half).all() and np.isfinite(top).all()):
            errors.append(f"--env-id {env_id!r} must have action bounds whose width is finite "
                          f"in float32 (the scripts send low + (y + 1) * (high - low) / 2 for "
                          f"y in [-1, 1]), got low={action_space.low.tolist()} "
                          f"high={action_space.high.tolist()}")
    if not (isinstance(observation_space, gym.spaces.Box)
            and len(observation_space.shape) == 1):
        errors.append(f"--env-id {env_id!r} must have a Box observation space of shape (N,) "
                      f"(wrap it in gymnasium.wrappers.FlattenObservation), got "
                      f"{observation_space}")
    return errors


# -- setting up a run ---------------------------------------------------------------------
def make_base_env(args: RunArgs) -> gym.Env:
    """``gym.make(--env-id, max_episode_steps=--max-episode-steps, **--env-kwargs)`` in
    ``RecordEpisodeStatistics`` (the raw returns, before any normalisation): the env every
    script's ``make_env`` wraps further."""
    env = gym.make(env_name(args.env_id), max_episode_steps=args.max_episode_steps,
                   **json.loads(args.env_kwargs))
    return gym.wrappers.RecordEpisodeStatistics(FiniteEnvOutputs(env))


class FiniteEnvOutputs(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Raises :class:`EnvOutputError` the moment the env returns a NaN or infinite reward or
    observation, naming the value, the step and the episode (counted from 1); otherwise it
    passes everything on unchanged. Without it such a value reaches the learner and turns
    its parameters into NaN, and the error surfaces steps later, far from its cause.

    Example:
        >>> from gymnasium.wrappers import TransformReward
        >>> env = FiniteEnvOutputs(TransformReward(gym.make("Pendulum-v1"),
        ...                                        lambda reward: float("nan")))
        >>> _ = env.reset(seed=0)
        >>> env.step(env.action_space.sample())
        Traceback (most recent call last):
        ...
        cce_experiments.training.EnvOutputError: the env returned a non-finite reward, nan,
        at step 1 of episode 1: the learner would train on it (its parameters would become NaN)
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self.episodes, self.steps = 0, 0  # this episode's steps

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.episodes, self.steps = self.episodes + 1, 0
        if not np.isfinite(obs).all():
            self._refuse("observation", obs, "at the reset of")
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        if not math.isfinite(reward):
            self._refuse("reward", reward, f"at step {self.steps} of")
        if not np.isfinite(obs).all():
            self._refuse("observation", obs, f"at step {self.steps} of")
        return obs, reward, terminated, truncated, info

    def _refuse(self, what: str, value: Any, when: str) -> None:
        if what == "observation":
            flat = np.asarray(value, dtype=np.float64).reshape(-1)
            index = int(np.flatnonzero(~np.isfinite(flat))[0])
            value = f"{flat[index]} at index {index} of {flat.size}"
        raise EnvOutputError(f"the env returned a non-finite {what}, {value}, {when} episode "
                             f"{self.episodes}: the learner would train on it (its parameters "
                             "would become NaN)")


def normalize_observations(env: gym.Env, clip: float = 10.0) -> gym.Env:
    """Observations normalised by running statistics (``NormalizeObservation``), then clipped
    to ``[-clip, clip]``; :func:`~cce_experiments.formats.observation_normalization` reads
    the statistics back for the checkpoint."""
    env = gym.wrappers.NormalizeObservation(env)
    return gym.wrappers.TransformObservation(env, lambda obs: np.clip(obs, -clip, clip),
                                             env.observation_space)


def seed_spaces(env: EnvType, seed: int) -> EnvType:
    """Seed the action and observation spaces of ``env`` (the outermost wrapper's: a wrapper
    such as ``NormalizeObservation`` has a space of its own); returns ``env``."""
    env.action_space.seed(seed)
    env.observation_space.seed(seed)
    return env


def prepare_run(args: RunArgs) -> tuple[Any, Path]:
    """The args with the run name, T, k0 and alpha filled in, and the run folder."""
    run_name = args.run_name or (f"{args.env_id.replace('/', '_').replace(':', '_')}__"
                                 f"{args.exp_name}__{args.trajectory}__{args.seed}__"
                                 f"{int(time.time())}")
    horizon = args.max_episode_steps or gym.spec(env_name(args.env_id)).max_episode_steps
    k0, alpha = cce_schedule(args, horizon)
    args = dataclasses.replace(args, run_name=run_name, max_episode_steps=horizon, k0=k0,
                               alpha=alpha)
    run_dir = Path(args.output_dir) / run_name
    earlier = earlier_run_files(run_dir)
    if earlier and not args.overwrite:  # a default name taken in the same second
        raise ArgsError(reuse_error(run_name, run_dir))
    for path in earlier:  # --overwrite: one run per folder, never two runs' files mixed
        path.unlink()
    return args, run_dir


def seed_everything(args: RunArgs) -> None:
    """Seed python and torch, and set torch's determinism and thread count."""
    random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.use_deterministic_algorithms(args.torch_deterministic)
    torch.set_num_threads(args.threads)


def action_scale(space: gym.spaces.Box) -> tuple[np.ndarray, np.ndarray]:
    """``(low, (high - low) / 2)`` in float32: the env receives ``low + (y + 1) * half`` for
    a normalised action ``y`` in [-1, 1]."""
    return (space.low.astype(np.float32),
            ((space.high - space.low) / 2).astype(np.float32))


def cce_entropy_floor(args: RunArgs, act_dim: int) -> float:
    """--entropy-floor, by default the entropy at the log-std floor (zero mean, unclipped)."""
    if args.entropy_floor is not None:
        return args.entropy_floor
    return float(act_dim * (LOG_STD_MIN + 0.5 * np.log(2 * np.pi * np.e)))


# -- the policy of REINFORCE and PPO ------------------------------------------------------
def layer_init(layer: nn.Linear, std: float = float(np.sqrt(2)), bias: float = 0.0) -> nn.Linear:
    """Orthogonal weights of gain ``std`` and a constant bias (CleanRL's)."""
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


def mlp(sizes: list[int], activation: str, out_std: float | None) -> nn.Sequential:
    """Linear layers of the given sizes with ``activation`` between them; ``out_std=None``
    ends with the activation instead of a last layer."""
    act = {"relu": nn.ReLU, "tanh": nn.Tanh}[activation]
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
        last = i == len(sizes) - 2 and out_std is not None
        layers.append(layer_init(nn.Linear(fan_in, fan_out), std=out_std if last else np.sqrt(2)))
        if not last:
            layers.append(act())
    return nn.Sequential(*layers)


def clipped_initial_entropy(args: Any, act_dim: int) -> float:
    """H_0 of :class:`ClippedGaussianPolicy` as the CCE probe will measure it: the clipped
    Gaussian's entropy at mean 0 and --init-log-std, where the policy starts in every state
    (its mean head's weights are near 0; mean 0 is where the clipped entropy is largest)."""
    return float(clipped_gaussian_entropy(np.zeros(act_dim), np.full(act_dim, args.init_log_std)))


class ClippedGaussianPolicy(nn.Module):
    """Gaussian policy over [-1, 1] action units, clipped there by the script: an MLP outputs
    the mean and (``--policy-std state``) the log-std of each state, or the log-std is one
    state-independent parameter (``parameter``, CleanRL's). The log-std is squashed into
    [LOG_STD_MIN, LOG_STD_MAX] by a sigmoid and starts at ``--init-log-std``.

    ``critic``, if given, is registered first (its parameters come first in
    ``parameters()``, as the scripts' optimisers and gradient clipping expect)."""

    def __init__(self, obs_dim: int, act_dim: int, args: Any,
                 critic: nn.Module | None = None) -> None:
        super().__init__()
        if critic is not None:
            self.critic = critic
        self.trunk = mlp([obs_dim, *args.hidden_sizes], args.activation, None)
        self.actor_mean = layer_init(nn.Linear(args.hidden_sizes[-1], act_dim), std=0.01)
        # log_std = LOG_STD_MIN + (LOG_STD_MAX - LOG_STD_MIN) * sigmoid(raw): bounded and
        # smooth, --init-log-std at the start (raw = the bias, the weights near 0).
        fraction = (args.init_log_std - LOG_STD_MIN) / (LOG_STD_MAX - LOG_STD_MIN)
        raw = float(np.log(fraction / (1 - fraction)))
        if args.policy_std == "state":
            self.actor_logstd = layer_init(nn.Linear(args.hidden_sizes[-1], act_dim), std=0.01,
                                           bias=raw)
        else:
            self.actor_logstd_raw = nn.Parameter(torch.full((act_dim,), raw))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log-std of the Gaussian at ``obs``."""
        hidden = self.trunk(obs)
        mean = self.actor_mean(hidden)
        raw = self.actor_logstd(hidden) if hasattr(self, "actor_logstd") else \
            self.actor_logstd_raw.expand_as(mean)
        return mean, LOG_STD_MIN + (LOG_STD_MAX - LOG_STD_MIN) * torch.sigmoid(raw)

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor]:
        """log pi(a|s) of the unclipped actions, and the log-stds."""
        mean, log_std = self(obs)
        return (-0.5 * ((actions - mean) / log_std.exp()) ** 2 - log_std
                - LOG_SQRT_2PI).sum(-1), log_std

    def entropy_at(self, obs: np.ndarray) -> np.ndarray:
        """Per-state entropy of the *clipped* actions the env receives (the CCE probe)."""
        with torch.no_grad():
            mean, log_std = self(torch.as_tensor(obs, dtype=torch.float32))
        return np.asarray(clipped_gaussian_entropy(mean.numpy(), log_std.numpy()))

    def deterministic(self) -> nn.Sequential:
        """The mean path as one ``nn.Sequential`` (clipped by the checkpoint)."""
        return nn.Sequential(*self.trunk, self.actor_mean)

    def checkpoint(self, env: gym.Env) -> dict[str, Any]:
        """What :meth:`RunLog.finish` saves of this policy: the mean path, clipped, the
        observation normalisation of ``env`` (if any) and every network's state."""
        return {"actor": self.deterministic(), "squash": "clip",
                "obs_normalization": observation_normalization(env),
                "agent_state_dict": self.state_dict()}


class RunningVariance:
    """Count-weighted running mean and variance (Chan et al.'s parallel update)."""

    def __init__(self) -> None:
        self.mean, self.var, self.count = 0.0, 0.0, 0

    def update(self, values: np.ndarray) -> None:
        n = len(values)
        total = self.count + n
        delta = float(values.mean()) - self.mean
        self.var = (self.var * self.count + float(values.var()) * n
                    + delta ** 2 * self.count * n / total) / total
        self.mean += delta * n / total
        self.count = total


class RewardSignal:
    """Whether any reward of the run so far differs from its first one: until then (a sparse
    task before its first success) advantages carry no information about the actions, and
    REINFORCE and PPO skip the policy step ("no update on no signal")."""

    def __init__(self) -> None:
        self.first_reward: float | None = None
        self.seen = False

    def update(self, rewards: np.ndarray) -> bool:
        """Take in a trajectory's raw rewards; whether the run has seen a signal."""
        if self.first_reward is None:
            self.first_reward = float(rewards[0])
        self.seen = self.seen or bool(np.any(rewards != self.first_reward))
        return self.seen


# -- logging, the summary and the checkpoint ----------------------------------------------
class RunLog:
    """One run's TensorBoard writer, progress bar and the per-episode lists of
    ``summary.json``; :meth:`finish` writes the summary (and the checkpoint)."""

    def __init__(self, run_dir: Path, args: Any) -> None:
        self.run_dir, self.args = run_dir, args
        self.writer = SummaryWriter(str(run_dir))
        self.writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + "\n".join(
            f"|{key}|{value}|" for key, value in dataclasses.asdict(args).items()))
        self.history: dict[str, list[Any]] = {key: [] for key in EPISODE_KEYS}
        self.start_time = time.time()
        self.bar: tqdm | None = None

    def scalar(self, tag: str, value: float, step: int) -> None:
        self.writer.add_scalar(tag, value, step)

    def episodes(self) -> Iterator[int]:
        """The episode indices, behind a progress bar when stderr is a terminal."""
        self.start_time = time.time()
        self.bar = tqdm(range(self.args.total_episodes), desc="episodes", dynamic_ncols=True,
                        disable=not (self.args.progress and sys.stderr.isatty()))
        return iter(self.bar)

    def end_episode(self, env: Any, info: dict[str, Any], k_c: int, h_c: float | None) -> None:
        """Record a finished episode: its ``summary.json`` entries and its scalars
        (``info`` is its last step's; ``k_c`` and ``h_c`` the K and entropy in force)."""
        episode_return, episode_length = float(info["episode"]["r"]), int(info["episode"]["l"])
        success = episode_success(info)
        step = env.samples_used
        for key, value in zip(self.history, (episode_return, episode_length, success, k_c, h_c,
                                             step), strict=True):
            self.history[key].append(value)
        self.scalar("charts/episodic_return", episode_return, step)
        self.scalar("charts/episodic_length", episode_length, step)
        if success is not None:
            self.scalar("charts/success", float(success), step)
        self.scalar("charts/SPS", int(step / (time.time() - self.start_time)), step)
        self.scalar("cce/trajectory_length", k_c, step)
        if h_c is not None:
            self.scalar("cce/policy_entropy", h_c, step)
        self.scalar("cce/samples_used", step, step)
        self.scalar("cce/budget_saved", env.budget_saved, step)
        self.scalar("cce/budget_saved_success", env.budget_saved_by_success, step)
        self.scalar("cce/budget_saved_failure", env.budget_saved_by_failure, step)
        if self.bar is not None:
            self.bar.set_postfix(ret=f"{episode_return:.2f}", K=k_c,
                                 saved=f"{env.budget_saved:.1%}", refresh=False)

    def finish(self, env: Any, *, algo: str, updates: int, initial_entropy: float | None,
               entropy_floor: float | None, policy: dict[str, Any] | None) -> dict[str, Any]:
        """Write ``summary.json`` and, with --save-model, ``policy.pt`` (``policy``: the
        :func:`~cce_experiments.formats.save_policy` arguments the script knows: ``actor``,
        ``squash``, ``agent_state_dict``, ``obs_normalization``); close everything, print
        the summary line and return the summary."""
        args = self.args
        summary = build_summary(
            algo=algo, args=dataclasses.asdict(args), per_episode=self.history,
            samples_used=env.samples_used, budget=args.total_episodes * args.max_episode_steps,
            updates=updates, trajectories=env.trajectories_completed,
            wall_time_s=time.time() - self.start_time, initial_entropy=initial_entropy,
            entropy_floor=entropy_floor, last_n=args.summary_window,
        )
        write_summary(self.run_dir, summary)
        if args.save_model and policy is not None:
            save_policy(
                self.run_dir, algo=algo, env_id=args.env_id,
                observation_shape=env.observation_space.shape,
                action_low=env.action_space.low, action_high=env.action_space.high,
                activation=args.activation,
                args=dataclasses.asdict(args), **policy,
            )
        self.writer.close()
        env.close()
        if self.bar is not None:
            self.bar.close()
        print(summary_line(summary))
        return summary


def command_line(main: Callable[[Any], Any], args_type: type, script: str) -> None:
    """Parse the command line into ``args_type`` (tyro) and run ``main``; an
    :class:`ArgsError` is printed as ``<script>: error: ...`` with exit status 2, an
    :class:`EnvOutputError` likewise with exit status 1."""
    args = tyro.cli(args_type)
    try:
        main(args)
    except (ArgsError, EnvOutputError) as error:
        print(f"{os.path.basename(script)}: error: {error}", file=sys.stderr)
        sys.exit(2 if isinstance(error, ArgsError) else 1)
