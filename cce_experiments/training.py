"""What the training scripts of ``algos/`` share beyond the run format (:mod:`.formats`).

Each script (``algos/reinforce.py``, ``algos/ppo.py``, ``algos/sac.py``) keeps its algorithm
in its own file: its ``Args``, ``make_env``, its agent, its loop and its ``update()``. This
module holds what would otherwise be written three times:

- :class:`RunArgs`, the flags every script has (run folder, env, budget, vector envs, CCE or
  a fixed or random K, and CleanRL's device, tracking and video flags);
- :class:`ArgChecks`, the validation before any work: every flag (NaN and inf included),
  the run folder (:func:`run_dir_errors`) and the env, built once (:func:`check_env`, which
  suggests the ``module:`` prefix of an unknown id); a bad value is one :class:`ArgsError`
  line, printed by :func:`command_line` with exit status 2;
- the env: :func:`make_base_env` (``gym.make``, ``FlattenObservation``, the check of every
  output, :class:`FiniteEnvOutputs`), :func:`vector_env` and :func:`boundary_wrapper`;
- :func:`prepare_run` (run name, budget, T, and k0 and alpha by default from T:
  :func:`cce_schedule`; one run per folder), :func:`seed_everything`, :func:`action_map`;
- the loop's machinery: :class:`Runner` (steps one env or a vector env, records every
  finished episode, keeps the budget) and :class:`Rollout` (the transitions since the last
  boundary, split into segments inside episodes, :class:`Segment`);
- the clipped Gaussian policy of REINFORCE and PPO (:class:`ClippedGaussianPolicy`), its
  layers (:func:`mlp`, :func:`layer_init`), :class:`RunningVariance`, :class:`RewardSignal`;
- :class:`RunLog`: TensorBoard (and Weights & Biases), the progress bar and lines, the
  per-episode lists of ``summary.json`` and the summary and checkpoint at the end.

It needs the ``algos`` extra (torch, tyro, TensorBoard, tqdm); only the scripts import it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import importlib
import importlib.util
import io
import itertools
import json
import math
import os
import random
import sys
import time
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple, TypeVar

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
    check_action_bounds,
    env_name,
    episode_success,
    observation_normalization,
    save_policy,
    summary_line,
    write_summary,
)
from cce_wrappers import (
    POLICY_ENTROPY,
    TRAJECTORY_BOUNDARY,
    TRAJECTORY_LENGTH,
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    RandomTrajectoryLength,
    VectorConfidenceControlledExploration,
    VectorFixedTrajectoryLength,
    VectorRandomTrajectoryLength,
    clipped_gaussian_entropy,
    schedule_for_horizon,
)

__all__ = [
    "DEFAULT_EPISODES",
    "DISCRETE_ACTIONS_HINT",
    "LOG_STD_MAX",
    "LOG_STD_MIN",
    "ArgChecks",
    "ArgsError",
    "ClippedGaussianPolicy",
    "EnvOutputError",
    "FiniteEnvOutputs",
    "RewardSignal",
    "Rollout",
    "RunArgs",
    "RunLog",
    "Runner",
    "RunningVariance",
    "Segment",
    "Step",
    "action_map",
    "action_scale",
    "base_env",
    "boundary_wrapper",
    "cce_entropy_floor",
    "cce_schedule",
    "check_env",
    "clipped_initial_entropy",
    "command_line",
    "earlier_run_files",
    "env_id_suggestions",
    "env_name",
    "layer_init",
    "make_base_env",
    "maze_defaults",
    "mlp",
    "normalize_observations",
    "observation_statistics",
    "prepare_run",
    "resolved_env_kwargs",
    "reuse_error",
    "run_dir_errors",
    "seed_everything",
    "seed_spaces",
    "single_spaces",
    "space_errors",
    "spans_episodes",
    "upcoming_length",
    "vector_env",
    "vectorized",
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
    device: Literal["cpu", "cuda"] = "cpu"
    """where the networks run; cuda is refused when torch sees no GPU"""
    cuda: bool = False
    """CleanRL's flag: the same as --device cuda"""
    progress: bool = True
    """show progress: a bar when stderr is a terminal, lines (--log-interval-seconds) when
    stdout is not"""
    log_interval_seconds: float = 30.0
    """when stdout is not a terminal (nohup, CI, a log file): a progress line every this many
    seconds and at the end (0: at every episode end)"""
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
    track: bool = False
    """also log to Weights & Biases (pip install wandb); offline unless WANDB_MODE is set"""
    wandb_project_name: str = "cce-rl"
    """the Weights & Biases project of --track"""
    wandb_entity: str | None = None
    """the Weights & Biases entity (team) of --track; default: the user's"""
    capture_video: bool = False
    """record videos of (sub-)env 0 into <run folder>/videos (gymnasium's RecordVideo; needs
    moviepy and an env that renders rgb_array)"""

    # Environment and sample budget
    env_id: str = "cce/HuskyEvenArrival-v0"
    """gymnasium id (``module:id`` imports the module first); default: the Husky on even
    ground with the arrival reward (docs/environments.md)"""
    total_episodes: int | None = None
    """E, the number of training episodes (default 150 unless --total-timesteps is given);
    the sample budget is E * T"""
    total_timesteps: int | None = None
    """a step budget instead of --total-episodes (CleanRL's flag): rollouts (one env under
    Algorithm 1: episodes of up to T) run while the next one fits in it"""
    max_episode_steps: int | None = None
    """T, the step limit of an episode; default: the env's registered limit"""
    env_kwargs: str = "{}"
    """JSON object of keyword arguments for gym.make, e.g. '{"goal": "fixed"}' (default for a
    gymnasium-robotics maze: continuing_task false, so that the goal ends the episode)"""
    flatten_obs: bool = False
    """flatten Dict (goal env) or other structured observations with gymnasium's
    FlattenObservation, before any normalisation"""
    success_key: str | None = None
    """the info key of an episode's success at its last step; default: is_success, then
    success (gymnasium-robotics' mazes)"""
    num_envs: int = 1
    """sub-envs stepped together (CleanRL's flag): > 1 runs a gymnasium vector env, whose
    rollouts of K steps per sub-env span episode ends"""
    async_envs: bool = False
    """run the sub-envs in worker processes (AsyncVectorEnv; default SyncVectorEnv)"""

    # Trajectory lengths: CCE, or a fixed or random baseline
    trajectory: Literal["cce", "fixed", "random"] = "cce"
    """cce: K_c from the policy entropy (paper eq. 5); fixed: K = --fixed-length; random: K
    drawn for every trajectory (--random-law)"""
    boundary_at_episode_end: bool = True
    """a boundary at every episode end too (the paper's Algorithm 1); off: rollouts of K
    steps span episode ends (CleanRL's and SB3's n_steps; vector envs always span)"""
    k0: int | None = None
    """K_0, CCE's initial trajectory length (and the low end of --random-law uniform);
    default T // 10 (the project's rule, docs/choosing-k0-alpha.md)"""
    alpha: float | None = None
    """CCE's sensitivity alpha >= k0, the trajectory length at the entropy floor (and the high
    end of --random-law uniform); default 2 T (the project's rule)"""
    allow_constant_k: bool = False
    """run CCE even where it cannot vary K (k0 >= T, or alpha rounding to k0)"""
    entropy_floor: float | None = None
    """the entropy eq. 5 measures from; default: the entropy at the log-std floor,
    N * (LOG_STD_MIN + log(2 pi e) / 2); 0 is the paper's eq. 5"""
    fixed_length: int = 300
    """K of --trajectory fixed (the paper's baselines: 200 and 300)"""
    random_law: Literal["geometric", "uniform"] = "geometric"
    """K of --trajectory random: MAC's 2**J, J ~ Geometric(1/2) capped at log2 T; or uniform
    on the integers [k0, alpha]; seeded from --seed"""


#: --total-episodes when neither it nor --total-timesteps is given.
DEFAULT_EPISODES = 150


# -- validation ---------------------------------------------------------------------------
class ArgChecks:
    """The errors of one script's arguments, all collected before any work, then raised as
    one :class:`ArgsError`. The flags of :class:`RunArgs` are checked on construction; the
    script checks its own with :meth:`check`, then calls :meth:`finish`."""

    def __init__(self, args: Any) -> None:
        self.args = args
        self.errors: list[str] = []
        self.failed: set[str] = set()  # flags that already have an error
        self.check_learner()
        self.check_run()

    def check_learner(self) -> None:
        """The flags of the scripts' neural learners (a script without them overrides this)."""
        args = self.args
        self.check("learning_rate", args.learning_rate > 0, "> 0")
        self.check("init_log_std", LOG_STD_MIN < args.init_log_std < LOG_STD_MAX,
                   f"in ({LOG_STD_MIN}, {LOG_STD_MAX})")
        self.check("hidden_sizes",
                   bool(args.hidden_sizes) and min(args.hidden_sizes, default=0) >= 1,
                   "positive widths")

    def check_run(self) -> None:
        """The flags of :class:`RunArgs`, which every script has."""
        args = self.args
        if args.k0 is not None:
            self.check("k0", args.k0 >= 1, ">= 1")
        if args.alpha is not None:
            self.check("alpha", True, ">= --k0")
        self.each(("fixed_length", "threads", "summary_window", "num_envs"),
                  lambda value: value >= 1, ">= 1")
        self.check_budget()
        self.check("log_interval_seconds", args.log_interval_seconds >= 0, ">= 0")
        if args.entropy_floor is not None:  # compared with H_0 in finish, once N is known
            self.check("entropy_floor", True, "< H_0, the initial policy's entropy")
        # torch.manual_seed takes at most 2**64 - 1; numpy and gymnasium refuse negative seeds.
        self.check("seed", 0 <= args.seed <= 2**64 - 1, "in [0, 2**64 - 1]")
        if args.success_key is not None:
            self.check("success_key", bool(args.success_key), "a non-empty info key")
        self.check_random_law()
        self.check_optional_features()

    def check_budget(self) -> None:
        """One budget: E episodes (--total-episodes) or a number of steps (--total-timesteps)."""
        args = self.args
        if args.total_episodes is not None and args.total_timesteps is not None:
            self.error("total_timesteps", f"--total-episodes ({args.total_episodes}) and "
                                          f"--total-timesteps ({args.total_timesteps}) are two "
                                          "budgets: give one (E episodes of up to T steps, or a "
                                          "number of steps)")
        for flag in ("total_episodes", "total_timesteps"):
            if getattr(args, flag) is not None:
                self.check(flag, getattr(args, flag) >= 1, ">= 1")

    def check_random_law(self) -> None:
        """--trajectory random: the geometric law takes no k0/alpha; the uniform one whole
        numbers."""
        args = self.args
        if args.trajectory != "random":
            return
        if args.random_law == "geometric" and (args.k0 is not None or args.alpha is not None):
            self.error("k0", "--k0 and --alpha bound --random-law uniform; the geometric law "
                             "(MAC's K = 2**J) is capped at T and takes neither: drop them, or "
                             "pass --random-law uniform")
        elif args.alpha is not None and "alpha" not in self.failed:
            self.check("alpha", float(args.alpha).is_integer(),
                       "a whole number with --random-law uniform (K is drawn from the integers "
                       "[k0, alpha])")

    def check_optional_features(self) -> None:
        """--device cuda needs a GPU; --track needs wandb and --capture-video moviepy."""
        args = self.args
        if (args.device == "cuda" or args.cuda) and not torch.cuda.is_available():
            flag = "--cuda" if args.cuda else "--device cuda"
            self.error("device", f"{flag}: torch sees no CUDA device (a CPU build of torch, or "
                                 "no GPU visible); run with --device cpu (the default)")
        if args.track and importlib.util.find_spec("wandb") is None:
            self.error("track", "--track logs to Weights & Biases, which is not installed: "
                                "pip install wandb (or run without --track)")
        if args.capture_video and importlib.util.find_spec("moviepy") is None:
            self.error("capture_video", "--capture-video writes videos with moviepy, which is "
                                        "not installed: pip install moviepy (or run without "
                                        "--capture-video)")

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

    def finish(self, initial_entropy: Callable[[Any, int], float], *,
               discrete_actions: bool = False) -> None:
        """Check the run folder, the env (a ``Discrete`` action space only with
        ``discrete_actions``), k0 and alpha against each other and T, the budget against T,
        and the entropy floor against H_0 of the script's initial policy
        (``initial_entropy(args, N)`` for N continuous actions; ``log n`` for n discrete
        ones), then raise every error found as one :class:`ArgsError`."""
        args = self.args
        self.errors += run_dir_errors(args)
        env_errors, action_space, horizon = check_env(args, discrete_actions)
        self.errors += env_errors
        if horizon is not None and not {"k0", "alpha"} & self.failed:
            self.check_schedule(horizon)
        if horizon is not None and args.total_timesteps is not None and not self.errors:
            self.check_step_budget(horizon)
        if action_space is not None and args.entropy_floor is not None and not self.errors:
            # CCE: eq. 5 divides by H_0 - floor, and H_0 is the initial policy's entropy,
            # known before training (the wrapper would refuse it at the first episode start).
            if isinstance(action_space, gym.spaces.Discrete):
                h_0 = float(np.log(action_space.n))
                policy = f"a uniform choice of {action_space.n} actions"
            else:
                h_0 = initial_entropy(args, int(action_space.shape[0]))
                policy = (f"{action_space.shape[0]} action dimensions at --init-log-std "
                          f"{args.init_log_std}")
            self.check("entropy_floor", args.trajectory != "cce" or args.entropy_floor < h_0,
                       f"< H_0 = {h_0:.4f}, the initial policy's entropy ({policy}; "
                       "eq. 5 divides by H_0 - floor)")
        if self.errors:
            raise ArgsError("; ".join(self.errors))

    def check_step_budget(self, horizon: int) -> None:
        """--total-timesteps must hold the first rollout: an episode of up to T steps under
        Algorithm 1, else N sub-envs times the shortest K the length rule can give."""
        args = self.args
        if not spans_episodes(args):
            if args.total_timesteps < horizon:
                self.error("total_timesteps", f"--total-timesteps must be >= T = {horizon} "
                           f"with one env under Algorithm 1 (an episode starts only while its "
                           f"T steps fit in the budget), got {args.total_timesteps}")
            return
        k0, _ = cce_schedule(args, horizon)
        shortest = {"cce": k0, "fixed": args.fixed_length,
                    "random": 2 if args.random_law == "geometric" else k0}[args.trajectory]
        if args.total_timesteps < args.num_envs * shortest:
            self.error("total_timesteps", f"--total-timesteps must hold one rollout, --num-envs "
                       f"* K = {args.num_envs} * {shortest}, got {args.total_timesteps}")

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
            if k0 >= horizon and not spans_episodes(args):  # spanning: K > T is a rollout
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


def vectorized(args: RunArgs) -> bool:
    """Whether the run steps a vector env: --num-envs > 1, or --async-envs."""
    return args.num_envs > 1 or args.async_envs


def spans_episodes(args: RunArgs) -> bool:
    """Whether trajectories span episode ends: a vector env's rollouts always do; one env's
    with --no-boundary-at-episode-end."""
    return vectorized(args) or not args.boundary_at_episode_end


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


#: Packages that register gymnasium envs when imported: an unknown --env-id is looked up
#: among the installed ones, to suggest the ``module:`` prefix that registers it.
ENV_PACKAGES = ("gymnasium_robotics", "cce_envs", "ale_py", "minigrid", "shimmy", "highway_env",
                "panda_gym", "metaworld")


def entry_point_package(entry_point: Any) -> str:
    """The top-level package of a registered entry point: ``"module.sub:Class"`` as a string,
    or a callable (Shimmy registers ``functools.partial`` objects, whose own module is
    ``functools``: the wrapped function's is the package's)."""
    if isinstance(entry_point, str):
        return entry_point.split(":")[0].split(".")[0]
    function = getattr(entry_point, "func", entry_point)
    return str(getattr(function, "__module__", "") or "").split(".")[0]


def env_id_suggestions(env_id: str) -> list[str]:
    """The ids ``env_id`` may have meant: its name as registered by an installed package of
    :data:`ENV_PACKAGES` (``gymnasium_robotics:PointMaze_UMaze-v3``) or under a namespace
    (``cce/HuskyEven-v0``), written as --env-id takes them."""
    name = env_id.rpartition(":")[2]
    for package in ENV_PACKAGES:  # quietly: some print notices on import
        if package in sys.modules or importlib.util.find_spec(package) is None:
            continue
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(
                io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                importlib.import_module(package)
            except Exception:  # a broken optional package is no suggestion
                continue
    found = []
    for registered, spec in gym.registry.items():
        if registered != name and registered.rpartition("/")[2] != name:
            continue
        package = entry_point_package(spec.entry_point)
        if registered.startswith("cce/") or package == "gymnasium":
            found.append(registered)
        else:
            found.append(f"{package}:{registered}")
    return sorted(set(found) - {env_id})


def maze_defaults(env_id: str) -> dict[str, Any]:
    """Keyword defaults for gym.make that the scripts add: gymnasium-robotics' mazes keep
    going at the goal (``continuing_task=True``), so that no episode would end early; the
    scripts pass ``continuing_task=False`` unless --env-kwargs sets it."""
    entry_point = str(gym.spec(env_name(env_id)).entry_point)
    return {"continuing_task": False} if entry_point.startswith(
        "gymnasium_robotics.envs.maze") else {}


def resolved_env_kwargs(args: RunArgs) -> str:
    """--env-kwargs with :func:`maze_defaults` added (recorded in the run's args)."""
    kwargs = json.loads(args.env_kwargs)
    missing = {key: value for key, value in maze_defaults(args.env_id).items()
               if key not in kwargs}
    return json.dumps({**kwargs, **missing}) if missing else args.env_kwargs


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
    """The files of an earlier run in ``run_dir`` (none if it does not exist), its
    --capture-video files (``videos/``) included. Other files, such as the grid's
    ``log.txt``, are not a run's."""
    if not run_dir.is_dir():
        return []
    videos = sorted(path for path in (run_dir / "videos").glob("*") if path.is_file())
    return sorted(path for path in run_dir.iterdir() if path.is_file() and (
        path.name in RUN_FILES or path.name.startswith("events.out.tfevents."))) + videos


def reuse_error(name: str, run_dir: Path) -> str:
    """The one-line refusal of a --run-name whose folder holds an earlier run."""
    files = earlier_run_files(run_dir)
    events = sum(path.name.startswith("events.out.tfevents.") for path in files)
    listed = [path.name for path in files if path.name in RUN_FILES]
    listed += [f"{events} TensorBoard event file{'s' * (events > 1)}"] if events else []
    videos = sum(path.parent.name == "videos" for path in files)
    listed += [f"{videos} file{'s' * (videos > 1)} in videos/"] if videos else []
    return (f"--run-name {name!r} names an earlier run ({str(run_dir)!r} holds "
            f"{', '.join(listed)}): pass --overwrite to replace it (its files are removed "
            "first), or choose another --run-name")


def check_env(args: RunArgs, discrete_actions: bool = False
              ) -> tuple[list[str], gym.Space | None, int | None]:
    """Build the env once, as ``make_env`` does, and close it: a bad --env-id, --env-kwargs
    (an unknown key, a wrong type or value) or --max-episode-steps is then an error line
    before any work. Returns the errors, the action space and T (None if no env)."""
    try:
        spec = gym.spec(env_name(args.env_id))
    except (gym.error.Error, ImportError) as error:
        suggestions = env_id_suggestions(args.env_id)
        hint = (f"; did you mean --env-id {' or '.join(suggestions)}? (a 'module:' prefix "
                "imports the package that registers the id)") if suggestions else ""
        return [f"unknown --env-id {args.env_id!r}: {error}{hint}"], None, None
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
        env = make_base_env(dataclasses.replace(args, env_kwargs=resolved_env_kwargs(args)),
                            video=False)
    except (TypeError, ValueError, KeyError, AssertionError, gym.error.Error) as error:
        reason = " ".join(f"{type(error).__name__}: {error}".split())  # one line
        return [f"--env-kwargs {args.env_kwargs!r} must be keyword arguments that "
                f"--env-id {args.env_id!r} accepts: gym.make raised {reason}"], None, None
    space, observation_space = env.action_space, env.observation_space
    render_modes = env.metadata.get("render_modes") or []
    env.close()
    horizon = args.max_episode_steps or spec.max_episode_steps
    errors = space_errors(args.env_id, space, observation_space, discrete_actions)
    if args.capture_video and not errors:
        errors += render_errors(args, render_modes)
    return errors, None if errors else space, horizon


def render_errors(args: RunArgs, render_modes: list[str]) -> list[str]:
    """--capture-video: the env must render an rgb_array frame (one is rendered here)."""
    if "rgb_array" not in render_modes:
        return [f"--capture-video needs an env that renders rgb_array frames; --env-id "
                f"{args.env_id!r} renders {list(render_modes)}"]
    try:
        env = gym.make(env_name(args.env_id), max_episode_steps=args.max_episode_steps,
                       render_mode="rgb_array", **json.loads(resolved_env_kwargs(args)))
        env.reset(seed=0)
        frame = env.render()
        env.close()
    except Exception as error:  # a missing renderer (pygame, OpenGL) surfaces as anything
        reason = " ".join(f"{type(error).__name__}: {error}".split())
        return [f"--capture-video: --env-id {args.env_id!r} could not render a frame "
                f"({reason})"]
    if not isinstance(frame, np.ndarray) or frame.ndim != 3:
        return [f"--capture-video: --env-id {args.env_id!r} rendered no rgb_array frame, got "
                f"{type(frame).__name__}"]
    return []


#: Where the scripts that learn continuous actions only send users with a discrete env.
DISCRETE_ACTIONS_HINT = ("for discrete actions use algos/ppo.py (a categorical policy) or "
                         "cce_sb3's CCEPPO / CCEA2C")


def space_errors(env_id: str, action_space: gym.Space, observation_space: gym.Space,
                 discrete_actions: bool = False) -> list[str]:
    """What the scripts need of an env's spaces: a 1-D bounded Box of actions whose bounds
    and span are finite in float32 (:func:`~cce_experiments.formats.check_action_bounds`),
    or, with ``discrete_actions``, a ``Discrete`` one; and a 1-D Box of observations (the
    networks are MLPs; --flatten-obs flattens any other)."""
    errors = []
    discrete = isinstance(action_space, gym.spaces.Discrete)
    if discrete and not discrete_actions:
        errors.append(f"--env-id {env_id!r} has discrete actions, {action_space}, and this "
                      f"script learns continuous ones (a bounded Box): {DISCRETE_ACTIONS_HINT}")
    elif discrete:
        pass
    elif not (isinstance(action_space, gym.spaces.Box) and action_space.is_bounded()
              and len(action_space.shape) == 1):
        allowed = " or Discrete" if discrete_actions else ""
        errors.append(f"--env-id {env_id!r} must have a bounded Box action space of shape "
                      f"(N,){allowed}, got {action_space}")
    else:
        try:
            check_action_bounds(action_space.low, action_space.high)
        except ValueError as error:
            errors.append(f"--env-id {env_id!r} must have action bounds whose width is finite "
                          f"in float32 (the scripts send low + (y + 1) * (high - low) / 2 for "
                          f"y in [-1, 1]): {error}")
    if not (isinstance(observation_space, gym.spaces.Box)
            and len(observation_space.shape) == 1):
        errors.append(f"--env-id {env_id!r} must have a Box observation space of shape (N,) "
                      f"(pass --flatten-obs, gymnasium's FlattenObservation), got "
                      f"{observation_space}")
    return errors


# -- setting up a run ---------------------------------------------------------------------
def make_base_env(args: RunArgs, index: int = 0, video: bool = True) -> gym.Env:
    """``gym.make(--env-id, max_episode_steps=--max-episode-steps, **--env-kwargs)`` (env
    ``index`` of --num-envs), with --capture-video (env 0 only; not when ``video`` is False)
    in ``RecordVideo`` and with --flatten-obs in ``FlattenObservation``; then the check of
    every output (:class:`FiniteEnvOutputs`) and ``RecordEpisodeStatistics`` (the raw
    returns, before any normalisation): the env every script's ``make_env`` wraps further."""
    record = video and args.capture_video and index == 0
    env = gym.make(env_name(args.env_id), max_episode_steps=args.max_episode_steps,
                   **({"render_mode": "rgb_array"} if record else {}),
                   **json.loads(args.env_kwargs))
    if record:
        env = gym.wrappers.RecordVideo(env, str(Path(args.output_dir) / args.run_name / "videos"))
    if args.flatten_obs:
        env = gym.wrappers.FlattenObservation(env)
    return gym.wrappers.RecordEpisodeStatistics(FiniteEnvOutputs(env))


def vector_env(args: RunArgs, make_sub_env: Callable[[int], gym.Env]) -> gym.vector.VectorEnv:
    """--num-envs sub-envs ``make_sub_env(i)``, in worker processes with --async-envs.

    Autoreset ``SAME_STEP``: a sub-env whose episode ends is reset within that step, its
    final observation in ``infos["final_obs"]``, so every entry of a rollout is a transition
    and a truncated episode bootstraps from its true final observation (under gymnasium's
    default, ``NEXT_STEP``, the step after an end would be a reset step, no transition)."""
    make = [functools.partial(make_sub_env, i) for i in range(args.num_envs)]
    kind = gym.vector.AsyncVectorEnv if args.async_envs else gym.vector.SyncVectorEnv
    return kind(make, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def base_env(args: RunArgs, normalize_obs: bool) -> gym.Env | gym.vector.VectorEnv:
    """The run's env inside its boundary wrapper: one env (:func:`make_base_env`, with
    ``normalize_obs`` normalised, :func:`normalize_observations`), or with --num-envs a
    vector env of such sub-envs, each normalised with its own statistics (CleanRL's)."""
    def sub_env(index: int) -> gym.Env:  # one env, as CleanRL's make_env thunk builds it
        env = make_base_env(args, index)
        return normalize_observations(env) if normalize_obs else env

    return vector_env(args, sub_env) if vectorized(args) else sub_env(0)


def boundary_wrapper(env: gym.Env | gym.vector.VectorEnv, args: RunArgs) -> Any:
    """The outermost wrapper, which chooses the trajectory lengths and flags the boundaries:
    CCE (eq. 5), a fixed or a random K, in its vector form around a vector env."""
    vector = isinstance(env, gym.vector.VectorEnv)
    common: dict[str, Any] = {"max_episode_steps": args.max_episode_steps,
                              "success_key": args.success_key}
    if not vector:
        common["boundary_at_episode_end"] = args.boundary_at_episode_end
    if args.trajectory == "cce":
        k0, alpha = cce_schedule(args)  # by default from T: T // 10 and 2 T
        action_space = env.single_action_space if vector else env.action_space
        wrapper = VectorConfidenceControlledExploration if vector \
            else ConfidenceControlledExploration
        return wrapper(env, k0=k0, alpha=alpha,
                       entropy_floor=cce_entropy_floor(args, action_space), **common)
    if args.trajectory == "fixed":
        wrapper = VectorFixedTrajectoryLength if vector else FixedTrajectoryLength
        return wrapper(env, k=args.fixed_length, **common)
    law = {}
    if args.random_law == "uniform":
        k0, alpha = cce_schedule(args)
        law = {"k0": k0, "alpha": int(alpha)}
    wrapper = VectorRandomTrajectoryLength if vector else RandomTrajectoryLength
    return wrapper(env, args.random_law, seed=args.seed, **law, **common)


def single_spaces(env: gym.Env | gym.vector.VectorEnv) -> tuple[gym.Space, gym.Space]:
    """The observation and action space of one env (a vector env's sub-env's)."""
    if isinstance(env, gym.vector.VectorEnv):
        return env.single_observation_space, env.single_action_space
    return env.observation_space, env.action_space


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
    # A partial, not a lambda: the env's spec records it, and an AsyncVectorEnv pickles specs.
    return gym.wrappers.TransformObservation(env, functools.partial(np.clip, a_min=-clip,
                                                                    a_max=clip),
                                             env.observation_space)


def seed_spaces(env: EnvType, seed: int) -> EnvType:
    """Seed the action and observation spaces of ``env`` (the outermost wrapper's: a wrapper
    such as ``NormalizeObservation`` has a space of its own); returns ``env``."""
    env.action_space.seed(seed)
    env.observation_space.seed(seed)
    return env


def prepare_run(args: RunArgs) -> tuple[Any, Path]:
    """The args with the run name, the budget, T, k0 and alpha, the device and the env's
    keyword arguments filled in, and the run folder."""
    run_name = args.run_name or (f"{args.env_id.replace('/', '_').replace(':', '_')}__"
                                 f"{args.exp_name}__{args.trajectory}__{args.seed}__"
                                 f"{int(time.time())}")
    horizon = args.max_episode_steps or gym.spec(env_name(args.env_id)).max_episode_steps
    k0, alpha = cce_schedule(args, horizon)
    episodes = args.total_episodes
    if episodes is None and args.total_timesteps is None:
        episodes = DEFAULT_EPISODES
    args = dataclasses.replace(args, run_name=run_name, max_episode_steps=horizon, k0=k0,
                               alpha=alpha, total_episodes=episodes,
                               device="cuda" if args.cuda else args.device,
                               env_kwargs=resolved_env_kwargs(args))
    run_dir = Path(args.output_dir) / run_name
    earlier = earlier_run_files(run_dir)
    if earlier and not args.overwrite:  # a default name taken in the same second
        raise ArgsError(reuse_error(run_name, run_dir))
    for path in earlier:  # --overwrite: one run per folder, never two runs' files mixed
        path.unlink()
    return args, run_dir


def seed_everything(args: RunArgs) -> torch.device:
    """Seed python and torch, set torch's determinism and thread count; the device."""
    random.seed(args.seed)
    torch.manual_seed(args.seed)
    if args.device == "cuda":  # cuBLAS is deterministic only with a fixed workspace
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    torch.use_deterministic_algorithms(args.torch_deterministic)
    torch.set_num_threads(args.threads)
    return torch.device(args.device)


def action_scale(space: gym.spaces.Box) -> tuple[np.ndarray, np.ndarray]:
    """``(low, (high - low) / 2)`` in float32: the env receives ``low + (y + 1) * half`` for
    a normalised action ``y`` in [-1, 1]."""
    return (space.low.astype(np.float32),
            ((space.high - space.low) / 2).astype(np.float32))


def cce_entropy_floor(args: RunArgs, actions: int | gym.Space) -> float:
    """--entropy-floor; by default the entropy at the log-std floor (zero mean, unclipped)
    of ``actions`` (N continuous dimensions, or a Box), and 0 for a ``Discrete`` space (a
    deterministic choice)."""
    if args.entropy_floor is not None:
        return args.entropy_floor
    if isinstance(actions, gym.spaces.Discrete):
        return 0.0
    act_dim = actions if isinstance(actions, int) else int(actions.shape[0])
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

    def sample(self, obs: np.ndarray, noise: np.random.Generator) -> np.ndarray:
        """Actions at ``obs`` (one observation, or a batch), unclipped, in float32, from the
        normal draws of ``noise``."""
        with torch.inference_mode():
            mean, log_std = self(torch.from_numpy(obs).to(self.device))
        mean, log_std = mean.cpu().numpy(), log_std.cpu().numpy()
        return (mean + np.exp(log_std) * noise.standard_normal(mean.shape)).astype(np.float32)

    @property
    def device(self) -> torch.device:
        return self.trunk[0].weight.device

    def entropy_at(self, obs: np.ndarray) -> np.ndarray:
        """Per-state entropy of the *clipped* actions the env receives (the CCE probe)."""
        with torch.no_grad():
            mean, log_std = self(torch.as_tensor(obs, dtype=torch.float32, device=self.device))
        return np.asarray(clipped_gaussian_entropy(mean.cpu().numpy(), log_std.cpu().numpy()))

    def deterministic(self) -> nn.Sequential:
        """The mean path as one ``nn.Sequential`` (clipped by the checkpoint)."""
        return nn.Sequential(*self.trunk, self.actor_mean)

    def checkpoint(self, env: gym.Env) -> dict[str, Any]:
        """What :meth:`RunLog.finish` saves of this policy: the mean path, clipped, the
        observation normalisation of ``env`` (if any) and every network's state."""
        return {"actor": self.deterministic(), "squash": "clip",
                "obs_normalization": observation_statistics(env),
                "agent_state_dict": self.state_dict()}


def observation_statistics(env: Any, clip: float = 10.0) -> dict[str, Any] | None:
    """The ``obs_normalization`` of a checkpoint: the statistics of the env's
    ``NormalizeObservation`` (:func:`~cce_experiments.formats.observation_normalization`);
    of a vector env's sub-envs, each of which normalises with its own, pooled (their count
    weighted mean and variance); None without normalisation."""
    if not isinstance(env, gym.vector.VectorEnv):
        return observation_normalization(env, clip)
    try:
        stats = env.unwrapped.get_attr("obs_rms")
        epsilon = env.unwrapped.get_attr("epsilon")[0]
    except AttributeError:
        return None
    counts = np.array([float(s.count) for s in stats])[:, None]
    means, variances = np.stack([s.mean for s in stats]), np.stack([s.var for s in stats])
    mean = (counts * means).sum(0) / counts.sum()
    var = (counts * (variances + (means - mean) ** 2)).sum(0) / counts.sum()
    return {"mean": mean, "var": var, "epsilon": epsilon, "clip": float(clip)}


def action_map(space: gym.Space) -> Callable[[np.ndarray], np.ndarray]:
    """What the env receives for a policy's action: a Box's ``low + (clip(y, -1, 1) + 1) *
    (high - low) / 2`` (:func:`action_scale`); a ``Discrete`` action as it is."""
    if isinstance(space, gym.spaces.Discrete):
        return lambda action: action
    low, half = action_scale(space)
    return lambda action: low + (np.clip(action, -1.0, 1.0) + 1.0) * half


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
    """Whether the run's returns so far carry information: a reward that differs from the
    run's first one, or a termination under a constant non-zero reward (CartPole's +1 a
    step: the returns then differ with the time to the end). Until then (a sparse task
    before its first success) advantages carry no information about the actions, and
    REINFORCE and PPO skip the policy step ("no update on no signal")."""

    def __init__(self) -> None:
        self.first_reward: float | None = None
        self.seen = False

    def update(self, rewards: np.ndarray, terminated: np.ndarray | None = None) -> bool:
        """Take in a trajectory's raw rewards (and where its episodes terminated); whether
        the run has seen a signal."""
        if self.first_reward is None:
            self.first_reward = float(rewards[0])
        self.seen = self.seen or bool(np.any(rewards != self.first_reward)) or (
            terminated is not None and self.first_reward != 0.0 and bool(np.any(terminated)))
        return self.seen


# -- stepping the env: one env or a vector env, and the transitions since a boundary --------
class Step(NamedTuple):
    """One step of the run's env, each entry batched over its N sub-envs (one env: N = 1)."""

    obs: Any  # as the env returned it: one env's final observation at an episode end
    reward: np.ndarray  # (N,) float64, raw
    terminated: np.ndarray  # (N,) bool
    ended: np.ndarray  # (N,) bool: terminated or truncated
    next_obs: np.ndarray  # (N, ...): the observation each transition led to (the final one)
    boundary: bool  # the wrapper's trajectory_boundary: the learner updates now
    trajectory_length: int  # K in force


def upcoming_length(env: Any) -> int:
    """The K the next trajectory takes at its first step. A probe is measured now, as the
    wrapper will measure it at that step (after the learner's update)."""
    if env.entropy_probe is not None and hasattr(env, "schedule"):
        return env.schedule.length(env.measure_entropy())
    return env.next_trajectory_length


class Runner:
    """Steps the run's env, one env or a vector env, and keeps the run's books: the
    finished episodes (in the :class:`RunLog`, in order of completion, across sub-envs) and
    the budget.

    One env is reset by :meth:`observation`, after the learner's update at the step that
    ended its episode; a vector env resets its sub-envs itself (``SAME_STEP``, see
    :func:`vector_env`). The budget: --total-episodes E stops the run at the step that
    finishes the E-th episode; --total-timesteps B runs rollouts while the next one fits in
    B (``samples + N K <= B``, CleanRL's ``B // (N K)`` rollouts at a fixed K), and under
    Algorithm 1 episodes while ``samples + T <= B``.
    """

    def __init__(self, env: Any, args: RunArgs, log: RunLog) -> None:
        self.env, self.args, self.log = env, args, log
        self.vector = isinstance(env, gym.vector.VectorEnv)
        self.num_envs = env.num_envs if self.vector else 1
        self.spanning = spans_episodes(args)
        self.running = True
        self.initial_entropy: float | None = None
        self.episode_step = 0  # one env: steps taken in its current episode
        self.rollout_step = 0  # steps since the last boundary
        self._obs: Any = None
        self._ended = False  # one env: its episode ended at the last step
        self._boundary = False

    @property
    def longest_trajectory(self) -> int:
        """The most steps a trajectory can take (a buffer's length): round(alpha) for CCE
        (K_c lies in [k0, round(alpha)]), K, or the random law's largest; at most T when
        every episode end is a boundary."""
        args = self.args
        if args.trajectory == "cce":
            longest = max(args.k0, round(args.alpha))
        elif args.trajectory == "fixed":
            longest = args.fixed_length
        elif args.random_law == "geometric":  # MAC: 2**J, J capped at floor(log2 T)
            longest = 2 ** math.floor(math.log2(args.max_episode_steps))
        else:
            longest = int(args.alpha)
        return longest if self.spanning else min(longest, args.max_episode_steps)

    def rollout(self, obs_dim: int, action_shape: tuple[int, ...],
                action_dtype: type = np.float32) -> Rollout:
        """A :class:`Rollout` buffer for this env's trajectories."""
        return Rollout(self.longest_trajectory, self.num_envs, obs_dim, action_shape,
                       action_dtype, self.vector)

    def reset(self) -> Any:
        """The seeded reset that starts the run; its first observation."""
        self._obs, info = self.env.reset(seed=self.args.seed)
        self.initial_entropy = info.get(POLICY_ENTROPY)
        self.log.start()
        self.running = self._fits()
        return self._obs

    @property
    def at_length_choice(self) -> bool:
        """Whether the next step starts a trajectory whose K is chosen now: every
        trajectory's first step when they span episodes, every episode's under Algorithm 1."""
        return self.rollout_step == 0 if self.spanning else self.episode_step == 0

    @property
    def progress(self) -> float:
        """The share of the budget used: episodes finished of E, or samples of B."""
        if self.args.total_timesteps is not None:
            return self.env.samples_used / self.args.total_timesteps
        return self.log.episodes / self.args.total_episodes

    def step(self, action: Any) -> Step:
        """Step the env with ``action`` (batched for a vector env) and record every episode
        that ended."""
        step = self._vector_step(action) if self.vector else self._single_step(action)
        self.rollout_step = 0 if step.boundary else self.rollout_step + 1
        self._boundary = step.boundary
        if step.boundary:
            self.log.tick(self.env)
        return step

    def _single_step(self, action: Any) -> Step:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.episode_step += 1
        self._obs, self._ended = obs, terminated or truncated
        if self._ended:
            self.log.end_episode(self.env, float(info["episode"]["r"]),
                                 int(info["episode"]["l"]),
                                 episode_success(info, self.env.success_key),
                                 info[TRAJECTORY_LENGTH], info.get(POLICY_ENTROPY))
        return Step(obs, np.array([float(reward)]), np.array([terminated]),
                    np.array([self._ended]), np.asarray(obs)[None], info[TRAJECTORY_BOUNDARY],
                    info[TRAJECTORY_LENGTH])

    def _vector_step(self, action: Any) -> Step:
        obs, rewards, terminations, truncations, infos = self.env.step(action)
        self._obs = obs
        ended = terminations | truncations
        next_obs = obs
        if ended.any():  # SAME_STEP: the ended sub-envs were reset; their last infos
            next_obs = obs.copy()
            final, final_info = infos["final_obs"], infos["final_info"]
            for i in np.flatnonzero(ended):
                next_obs[i] = final[i]
                self.log.end_episode(self.env, float(final_info["episode"]["r"][i]),
                                     int(final_info["episode"]["l"][i]),
                                     sub_env_success(final_info, i, self.env.success_key),
                                     infos[TRAJECTORY_LENGTH], infos.get(POLICY_ENTROPY))
        return Step(obs, rewards.astype(np.float64), terminations, ended, next_obs,
                    infos[TRAJECTORY_BOUNDARY], infos[TRAJECTORY_LENGTH])

    def observation(self) -> Any:
        """After the learner's update at the last step: whether the run goes on
        (:attr:`running`), and the observation of the next step (one env: after its reset,
        if its episode ended and the run goes on)."""
        self.running = not self._spent()
        if self.running and self._ended:
            self._obs, _ = self.env.reset()
            self._ended, self.episode_step = False, 0
        return self._obs

    def _spent(self) -> bool:
        args = self.args
        if args.total_timesteps is None:
            return self.log.episodes >= args.total_episodes
        if not self.spanning:  # Algorithm 1: an episode starts only while T steps fit
            return self._ended and not self._fits()
        return self._boundary and not self._fits()

    def _fits(self) -> bool:
        """Whether the next episode (Algorithm 1) or rollout fits in --total-timesteps."""
        budget = self.args.total_timesteps
        if budget is None:
            return True
        if not self.spanning:
            return self.env.samples_used + self.args.max_episode_steps <= budget
        return self.env.samples_used + self.num_envs * upcoming_length(self.env) <= budget


def sub_env_success(infos: dict[str, Any], i: int, keys: Iterable[str]) -> bool | None:
    """Sub-env ``i``'s success in a vector env's batched ``infos`` (the first of ``keys``
    that sub-env set), None if it reports none."""
    for key in keys:
        if key in infos and infos.get(f"_{key}", np.ones(i + 1, dtype=bool))[i]:
            return bool(infos[key][i])
    return None


class Segment(NamedTuple):
    """The steps ``start:stop`` of sub-env ``env`` in a :class:`Rollout`: part of one
    episode, which ends at ``stop`` or goes on past the rollout's cut."""

    env: int
    start: int
    stop: int
    bootstrap: int | None  # the row of V(s_next) in Rollout.value_inputs(); None: terminated


class Rollout:
    """The transitions since the last trajectory boundary, as REINFORCE's and PPO's updates
    read them: ``n`` steps of ``N`` sub-envs side by side (one env: N = 1), in arrays of
    shape ``(n, N, ...)``. A trajectory that spans episode ends splits into
    :meth:`segments`, each inside one episode."""

    def __init__(self, size: int, envs: int, obs_dim: int, action_shape: tuple[int, ...] = (),
                 action_dtype: type = np.float32, vector: bool = False) -> None:
        self.vector, self.num_envs, self.n = vector, envs, 0
        self.obs = np.zeros((size, envs, obs_dim), dtype=np.float32)
        self.actions = np.zeros((size, envs, *action_shape), dtype=action_dtype)
        self.rewards = np.zeros((size, envs))  # as learned from (e.g. scaled)
        self.raw_rewards = np.zeros((size, envs))
        self.terminated = np.zeros((size, envs), dtype=bool)
        self.ended = np.zeros((size, envs), dtype=bool)
        self.next_obs = np.zeros((envs, obs_dim), dtype=np.float32)  # after the last step
        self.final_obs: dict[tuple[int, int], np.ndarray] = {}  # (t, i) of a truncation

    def add_obs(self, obs: Any) -> np.ndarray:
        """Store the observation of the next step; what the policy reads (float32)."""
        self.obs[self.n] = np.reshape(obs, self.obs.shape[1:])
        return self.obs[self.n] if self.vector else self.obs[self.n, 0]

    def add_action(self, action: np.ndarray) -> np.ndarray:
        """Store the policy's action for that step; the stored value (the buffer's dtype)."""
        self.actions[self.n] = np.reshape(action, self.actions.shape[1:])
        return self.actions[self.n] if self.vector else self.actions[self.n, 0]

    def add_step(self, step: Step, rewards: np.ndarray | None = None) -> None:
        """Store what the step returned; ``rewards`` (default the raw ones) are learned."""
        n = self.n
        self.raw_rewards[n] = step.reward
        self.rewards[n] = step.reward if rewards is None else rewards
        self.terminated[n], self.ended[n] = step.terminated, step.ended
        self.next_obs[:] = step.next_obs.reshape(self.next_obs.shape)
        if step.ended.any():
            for i in np.flatnonzero(step.ended & ~step.terminated):
                self.final_obs[n, int(i)] = self.next_obs[i].copy()
        self.n += 1

    def clear(self) -> None:
        self.n = 0
        self.final_obs.clear()

    def flat(self, array: np.ndarray) -> np.ndarray:
        """The first ``n`` steps of ``array``, step-major: ``(n * N, ...)``."""
        return array[:self.n].reshape(self.n * self.num_envs, *array.shape[2:])

    def _truncations(self) -> list[tuple[int, int]]:
        """The (t, i) of the episodes truncated before the last step (the last step's final
        observations are ``next_obs``)."""
        return sorted(key for key in self.final_obs if key[0] < self.n - 1)

    def value_inputs(self) -> np.ndarray:
        """Every observation the update needs a value of: the ``n * N`` states (step-major),
        each sub-env's observation after the last step, then the final observation of every
        episode truncated before it."""
        return np.concatenate([self.flat(self.obs), self.next_obs,
                               *([self.final_obs[key]] for key in self._truncations())])

    def segments(self) -> list[Segment]:
        """The rollout split at episode ends, per sub-env; each segment bootstraps from
        V(s_next) (a row of :meth:`value_inputs`) unless its episode terminated."""
        n, rows = self.n, self.n * self.num_envs
        truncation_rows = {key: rows + self.num_envs + j
                           for j, key in enumerate(self._truncations())}
        segments = []
        for i in range(self.num_envs):
            start = 0
            for t in [*np.flatnonzero(self.ended[:n - 1, i]), n - 1]:
                t = int(t)
                if self.terminated[t, i]:
                    row = None
                else:
                    row = rows + i if t == n - 1 else truncation_rows[t, i]
                segments.append(Segment(i, start, t + 1, row))
                start = t + 1
        return segments


# -- logging, the summary and the checkpoint ----------------------------------------------
class RunLog:
    """One run's TensorBoard writer (and, with --track, Weights & Biases), its progress (a
    bar on a terminal, lines in a log) and the per-episode lists of ``summary.json``;
    :meth:`finish` writes the summary (and the checkpoint).

    ``entropy_tag``: the scalar that each finished episode's entropy in force is logged
    under (None: the script logs its own)."""

    def __init__(self, run_dir: Path, args: Any, entropy_tag: str | None = "losses/entropy"
                 ) -> None:
        self.run_dir, self.args, self.entropy_tag = run_dir, args, entropy_tag
        self.wandb = start_wandb(args, run_dir) if args.track else None
        self.writer = SummaryWriter(str(run_dir))
        self.writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + "\n".join(
            f"|{key}|{value}|" for key, value in dataclasses.asdict(args).items()))
        self.history: dict[str, list[Any]] = {key: [] for key in EPISODE_KEYS}
        self.start_time = time.time()
        self.bar: tqdm | None = None
        # Progress lines go to stdout when it is not a terminal (a log file, nohup, CI).
        self.lines = args.progress and not sys.stdout.isatty()
        self.last_line = time.monotonic()

    @property
    def episodes(self) -> int:
        """Episodes finished so far."""
        return len(self.history["return"])

    def scalar(self, tag: str, value: float, step: int) -> None:
        self.writer.add_scalar(tag, value, step)

    def start(self) -> None:
        """The run starts: the clock, and the progress bar when stderr is a terminal."""
        self.start_time, self.last_line = time.time(), time.monotonic()
        steps = self.args.total_timesteps
        self.bar = tqdm(total=steps or self.args.total_episodes, dynamic_ncols=True,
                        desc="steps" if steps else "episodes",
                        disable=not (self.args.progress and sys.stderr.isatty()))

    def end_episode(self, env: Any, episode_return: float, episode_length: int,
                    success: bool | None, k_c: int, h_c: float | None) -> None:
        """Record a finished episode: its ``summary.json`` entries and its scalars (``k_c``
        and ``h_c``: the K and entropy in force at its last step)."""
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
        if self.entropy_tag is not None and h_c is not None:
            self.scalar(self.entropy_tag, h_c, step)
        if self.bar is not None:
            self.bar.set_postfix(ret=f"{episode_return:.2f}", K=k_c,
                                 saved=f"{env.budget_saved:.1%}", refresh=False)
            self.bar.update(step - self.bar.n if self.args.total_timesteps else 1)
        self.tick(env, every_episode=True)

    def tick(self, env: Any, every_episode: bool = False, force: bool = False) -> None:
        """A progress line, if lines are on and --log-interval-seconds have passed (0: at
        every episode end), or ``force``."""
        interval = self.args.log_interval_seconds
        now = time.monotonic()
        due = now - self.last_line >= interval if interval > 0 else every_episode
        if self.lines and (due or force):
            self.last_line = now
            print(self.progress_line(env), flush=True)

    def progress_line(self, env: Any) -> str:
        """``progress: episode 40/150 (27%) | samples 9600 | return 0.00 | success 0.30 (last
        10) | K_c 45 | 1520 samples/s | ETA 1m12s``."""
        args, history, samples = self.args, self.history, env.samples_used
        elapsed = max(time.time() - self.start_time, 1e-9)
        if args.total_timesteps:
            done = samples / args.total_timesteps
            where = f"episode {self.episodes} | samples {samples}/{args.total_timesteps}"
        else:
            done = self.episodes / args.total_episodes
            where = f"episode {self.episodes}/{args.total_episodes} | samples {samples}"
        window = [s for s in history["success"][-args.summary_window:] if s is not None]
        parts = [f"progress: {where} ({done:.0%})",
                 f"return {history['return'][-1]:.2f}" if history["return"] else "return -",
                 (f"success {np.mean(window):.2f} (last {args.summary_window})"
                  if window else "success -"),
                 f"K_c {env.trajectory_length}", f"{samples / elapsed:.0f} samples/s",
                 f"ETA {duration(elapsed * (1 - done) / done) if done > 0 else '-'}"]
        return " | ".join(parts)

    def finish(self, env: Any, *, algo: str, updates: int, initial_entropy: float | None,
               entropy_floor: float | None, policy: dict[str, Any] | None) -> dict[str, Any]:
        """Write ``summary.json`` and, with --save-model, ``policy.pt`` (``policy``: the
        :func:`~cce_experiments.formats.save_policy` arguments the script knows: ``actor``,
        ``squash``, ``agent_state_dict``, ``obs_normalization``; the action bounds are the
        Box's, or a ``Discrete`` space's first and last action); close everything, print a
        last progress line and the summary line, and return the summary.

        The summary's budget is T per finished episode plus the samples of the episodes
        still running at the end (they saved nothing): E * T when every episode ended."""
        args = self.args
        unfinished = env.samples_used - sum(self.history["length"])
        summary = build_summary(
            algo=algo, args=dataclasses.asdict(args), per_episode=self.history,
            samples_used=env.samples_used,
            budget=self.episodes * args.max_episode_steps + unfinished,
            updates=updates, trajectories=env.trajectories_completed,
            wall_time_s=time.time() - self.start_time, initial_entropy=initial_entropy,
            entropy_floor=entropy_floor, last_n=args.summary_window,
            unfinished_samples=unfinished,
        )
        write_summary(self.run_dir, summary)
        if args.save_model and policy is not None:
            observation_space, action_space = single_spaces(env)
            if isinstance(action_space, gym.spaces.Discrete):  # the actions' first and last
                bounds = {"action_low": int(action_space.start),
                          "action_high": int(action_space.start + action_space.n - 1)}
            else:
                bounds = {"action_low": action_space.low, "action_high": action_space.high}
            save_policy(self.run_dir, algo=algo, env_id=args.env_id,
                        observation_shape=observation_space.shape, activation=args.activation,
                        args=dataclasses.asdict(args), **bounds, **policy)
        self.tick(env, force=True)
        self.writer.close()
        if self.wandb is not None:
            self.wandb.finish()
        env.close()
        if self.bar is not None:
            self.bar.close()
        print(summary_line(summary))
        return summary


def duration(seconds: float) -> str:
    """``75.0`` -> ``1m15s``."""
    minutes, seconds = divmod(round(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{seconds:02d}s"


def start_wandb(args: Any, run_dir: Path) -> Any:
    """--track: a Weights & Biases run that mirrors the TensorBoard scalars, offline unless
    the user set ``WANDB_MODE`` (no network is needed; ``wandb sync`` uploads later)."""
    import wandb

    os.environ.setdefault("WANDB_MODE", "offline")
    wandb.init(project=args.wandb_project_name, entity=args.wandb_entity,
               sync_tensorboard=True, config=dataclasses.asdict(args), name=args.run_name,
               dir=str(run_dir))
    return wandb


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
