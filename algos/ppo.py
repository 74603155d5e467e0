"""PPO whose rollouts are the trajectories of Confidence-Controlled Exploration.

Patel et al., "Confidence-Controlled Exploration" (arXiv 2306.06192), Algorithm 1, with PPO
as the update. The outermost wrapper, ``ConfidenceControlledExploration`` (or
``FixedTrajectoryLength`` for the fixed-K baselines), flags the K-th step of every trajectory
and the last step of every episode. The rollout buffer is the variable-length trajectory
between two flags: "PPO adaptively changes the size of its buffer" with K_c. At every flag
the script runs ``--update-epochs`` epochs of clipped-surrogate minibatch updates on exactly
those transitions, then reports the policy entropy to the wrapper (push protocol), which
picks the next episode's K_c from it. The CCE part is the few lines marked ``# CCE:``.

Bootstrapping (CleanRL issue #198 is the lesson): GAE treats only ``terminated`` as the end of
the return. When a trajectory is cut at K_c, or the episode is truncated at T, the last
transition bootstraps from ``V(s_next)``, the value of the observation the flagged step
returned (a single, non-vector env hands back the true final observation).

The policy, its entropy and the probe states are those of ``algos/reinforce.py`` (see its
docstring): the network outputs a per-state mean and log-std (``--policy-std parameter``:
CleanRL's state-independent log-std), the log-std is bounded to [-5, 2] and starts at 0.4,
where the clipped Gaussian's entropy peaks, so H_c cannot rise above H_0; the entropy that
drives K_c is the clipped Gaussian's (the env receives ``clip(u, -1, 1)``,
rescaled), averaged by the wrapper over a reservoir of the states seen, at every episode
start.

Work per sample does not depend on K: every epoch splits the trajectory into minibatches of
``--minibatch-size`` transitions (the last one shorter), so a 40-step tail gets a third of
the gradient steps of a 120-step trajectory, not as many.

No update on no signal: while every reward the run has seen is one value (a sparse task
before its first success), the clipped-surrogate term is skipped and only the critic trains:
every episode end is a boundary, so without this rule PPO takes its full epochs of noise
steps on each all-zero-reward episode, and the noise collapses the entropy before the goal
is found. Advantages are divided by a running standard deviation of all informative
advantages so far (``--norm-adv running``), not centred and scaled per minibatch (CleanRL's
``minibatch``), which would blow near-zero advantages up to unit scale, and gives a one-step
trajectory (K_c = 1) no gradient at all. The value loss is not clipped by default: clipping
it by 0.2 makes sense on normalised returns only (``--clip-vloss`` with
``--normalize-reward``, as in CleanRL).

Bootstrapping (CleanRL issue #198 is the lesson): GAE treats only ``terminated`` as the end of
the return. When a trajectory is cut at K_c, or the episode is truncated at T, the last
transition bootstraps from ``V(s_next)``, the value of the observation the flagged step
returned (a single, non-vector env hands back the true final observation).

Values and log-probabilities of the rollout are computed in one batch at update time (the
parameters do not change during a rollout, so this equals computing them per step, only
faster). CleanRL's ppo_continuous_action settings, for like-for-like comparisons::

    --hidden-sizes 64 64 --activation tanh --learning-rate 3e-4 --anneal-lr
    --trajectory fixed --fixed-length 2048 --minibatch-size 64 --update-epochs 10
    --normalize-obs --normalize-reward --clip-vloss --norm-adv minibatch
    --no-skip-no-signal --policy-std parameter --init-log-std 0
    (and, on Pendulum-v1, --max-episode-steps 2048 so that a rollout spans 2048 steps of
    one episode; our rollouts never span episodes)

The paper's Husky settings (``examples/reproduce.py`` passes them)::

    --env-id cce/HuskyEven-v0 --hidden-sizes 64 128 512 128 64 --activation relu
    --learning-rate 5e-4 --k0 180 --alpha 3200 --entropy-floor 0
    (uneven terrain: --env-id cce/HuskyUneven-v0 --k0 200)

Usage: ``python algos/ppo.py --help``; outputs: see ``cce_experiments/formats.py``.
"""

from __future__ import annotations

import dataclasses
import importlib
import itertools
import json
import os
import random
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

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
    ReservoirProbeStates,
    clipped_gaussian_entropy,
)


@dataclass
class Args:
    exp_name: str = "ppo"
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
    """run directory name, a plain name inside --output-dir (no path separator, not . or
    ..); default <env>__<exp_name>__<trajectory>__<seed>__<unix time>"""
    output_dir: str = "runs"
    """parent directory of the run directories (TensorBoard, summary.json, policy.pt)"""
    save_model: bool = False
    """write the deterministic policy to <run dir>/policy.pt and the args to args.json"""
    summary_window: int = 10
    """the summary's mean return and success rate are over this many last episodes"""

    # Environment and sample budget
    env_id: str = "cce/HuskyEvenArrival-v0"
    """gymnasium id (``module:id`` imports the module first; ``cce/...`` imports cce_envs);
    the default is the Husky on even ground with the arrival reward (the paper's reward,
    ``cce/HuskyEven-v0``, pays more for parking half-way than for arriving)"""
    total_episodes: int = 150
    """E, the number of training episodes; the sample budget is E * T"""
    max_episode_steps: int | None = None
    """T, the step limit of an episode; default: the env's registered limit (the Husky's is
    the paper's 400, PointMaze Medium 2000, Large 10000)"""
    env_kwargs: str = "{}"
    """JSON object of keyword arguments for gym.make, e.g. '{"goal": "fixed"}' (checked by
    making the env once before any work; the step limit is --max-episode-steps)"""
    normalize_obs: bool = True
    """normalise observations with running statistics, clipped to [-10, 10] (CleanRL: on)"""
    normalize_reward: bool = True
    """scale rewards by a running std of the discounted return, clipped to [-10, 10], as
    gymnasium's NormalizeReward (CleanRL: on); done in the loop, so that the no-signal rule
    sees the raw rewards (a scaled constant reward is not constant)"""

    # Trajectory lengths: CCE or a fixed-length baseline
    trajectory: Literal["cce", "fixed"] = "cce"
    """cce: K_c from the policy entropy (paper eq. 5); fixed: K = --fixed-length"""
    k0: int = 180
    """K_0, CCE's initial trajectory length (the paper uses 180 on even, 200 on uneven)"""
    alpha: float = 3200.0
    """CCE's sensitivity alpha >= k0: the trajectory length at the entropy floor"""
    entropy_floor: float | None = None
    """CCE measures entropy from this floor, K_c = round(alpha - (H_c - floor) /
    (H_0 - floor) * (alpha - k0)); default: the entropy at the log-std floor,
    N * (LOG_STD_MIN + log(2 pi e) / 2); 0 is the paper's eq. 5"""
    fixed_length: int = 300
    """K of --trajectory fixed (the paper's baselines: 200 and 300)"""

    # Algorithm
    learning_rate: float = 3e-4
    """Adam step size (CleanRL's; the paper's Husky: 5e-4)"""
    anneal_lr: bool = False
    """decay the learning rate linearly to 0 over the episodes (CleanRL: on)"""
    gamma: float = 0.99
    """discount factor"""
    gae_lambda: float = 0.95
    """lambda of generalised advantage estimation"""
    update_epochs: int = 10
    """epochs over each trajectory"""
    minibatch_size: int = 64
    """transitions per minibatch (CleanRL: 2048 / 32 = 64); the work per sample is then the
    same whatever the trajectory's length"""
    norm_adv: Literal["running", "minibatch", "none"] = "running"
    """divide the advantages by the running std of all informative advantages so far;
    centre and scale them per minibatch (CleanRL); or neither"""
    skip_no_signal: bool = True
    """skip the policy step while every reward seen so far is one value (see the docstring)"""
    clip_coef: float = 0.2
    """surrogate clipping coefficient"""
    clip_vloss: bool = False
    """clip the value loss like the policy ratio (CleanRL: on, with normalised rewards)"""
    ent_coef: float = 0.0
    """entropy bonus coefficient; > 0 gives the 'fixed + max entropy' baseline"""
    vf_coef: float = 0.5
    """value loss coefficient"""
    max_grad_norm: float = 0.5
    """clip the global gradient norm to this value (0: no clipping)"""
    target_kl: float | None = None
    """stop a trajectory's epochs early once the approximate KL exceeds this"""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """hidden layer widths of the actor and of the critic (the paper's: 64 128 512 128 64)"""
    activation: Literal["relu", "tanh"] = "tanh"
    """activation between the hidden layers (CleanRL: tanh; the paper: relu)"""
    policy_std: Literal["state", "parameter"] = "state"
    """the log-std: an output of the policy network, per state (the paper's), or one
    state-independent parameter (CleanRL's)"""
    init_log_std: float = 0.4
    """initial log-std in every state (normalised action units); at 0.4 the clipped
    Gaussian's entropy peaks, so H_0 is the largest entropy the policy can have (elsewhere
    H_c can rise above H_0 and K_c fall below k0); CleanRL: 0"""


class ArgsError(ValueError):
    """A bad command-line value: reported as ``error: ...`` with exit status 2."""


def env_name(env_id: str) -> str:
    """Import the module that registers ``env_id`` and return the id gymnasium knows."""
    module, _, name = env_id.rpartition(":")
    if not module and name.startswith("cce/"):
        module = "cce_envs"
    if module:
        importlib.import_module(module)
    return name


def check_args(args: Args) -> None:
    """All argument validation of the script, in one place, before any work: every flag
    (NaN and inf included), the run directory, and the env, built once as ``make_env`` will
    build it. A bad value costs one ``error:`` line, not a traceback after a trained run."""
    errors: list[str] = []

    def check(flag: str, ok: bool, allowed: str) -> None:
        """Record ``--flag must be <allowed>, got <value>`` unless ``ok`` and, for a float,
        finite: NaN fails no ``<`` test, so it would train the whole budget before
        ``write_summary`` (allow_nan=False) refused the summary."""
        value = getattr(args, flag)
        finite = not isinstance(value, float) or bool(np.isfinite(value))
        if not (finite and ok):
            errors.append(f"--{flag.replace('_', '-')} must be "
                          f"{allowed if finite else 'finite and ' + allowed}, got {value}")

    check("learning_rate", args.learning_rate > 0, "> 0")
    check("k0", args.k0 >= 1, ">= 1")
    check("alpha", True, ">= --k0")
    if args.k0 > args.alpha:
        errors.append(f"--k0 ({args.k0}) must be <= --alpha ({args.alpha}): eq. 5 needs "
                      "alpha >= K_0")
    for flag in ("fixed_length", "total_episodes", "threads", "summary_window",
                 "update_epochs", "minibatch_size"):
        check(flag, getattr(args, flag) >= 1, ">= 1")
    for flag in ("gamma", "gae_lambda"):
        check(flag, 0.0 <= getattr(args, flag) <= 1.0, "in [0, 1]")
    for flag in ("ent_coef", "vf_coef", "max_grad_norm", "clip_coef"):
        check(flag, getattr(args, flag) >= 0, ">= 0")
    if args.target_kl is not None:
        check("target_kl", args.target_kl >= 0, ">= 0")
    check("init_log_std", LOG_STD_MIN < args.init_log_std < LOG_STD_MAX,
          f"in ({LOG_STD_MIN}, {LOG_STD_MAX})")
    if args.entropy_floor is not None:  # compared with H_0 below, once the env is known
        check("entropy_floor", True, "< H_0, the initial policy's entropy")
    check("hidden_sizes", bool(args.hidden_sizes) and min(args.hidden_sizes, default=0) >= 1,
          "positive widths")
    # torch.manual_seed takes at most 2**64 - 1; numpy and gymnasium refuse negative seeds.
    check("seed", 0 <= args.seed <= 2**64 - 1, "in [0, 2**64 - 1]")
    errors += run_dir_errors(args)
    env_errors, action_dim = check_env(args)
    errors += env_errors
    if action_dim is not None and args.entropy_floor is not None and not errors:
        # CCE: eq. 5 divides by H_0 - floor, and H_0 is the initial policy's entropy, known
        # before training (the wrapper would refuse it at the first episode start).
        h_0 = initial_policy_entropy(args, action_dim)
        check("entropy_floor", args.trajectory != "cce" or args.entropy_floor < h_0,
              f"< H_0 = {h_0:.4f}, the initial policy's entropy ({action_dim} action "
              f"dimensions at --init-log-std {args.init_log_std}; eq. 5 divides by "
              "H_0 - floor)")
    if errors:
        raise ArgsError("; ".join(errors))


def run_dir_errors(args: Args) -> list[str]:
    """The run directory <--output-dir>/<run name> must stay inside --output-dir (a run name
    with '/' or '..' would write elsewhere) and be creatable there."""
    errors = []
    separators = [sep for sep in (os.sep, os.altsep, "\0") if sep]
    if any(sep in args.exp_name for sep in separators):  # part of the default run name
        errors.append(f"--exp-name must not contain a path separator, got {args.exp_name!r}")
    name = args.run_name or None  # main gives "" the default name too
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
    return errors


def check_env(args: Args) -> tuple[list[str], int | None]:
    """Build the env once, as ``make_env`` does, and close it: a bad --env-id, --env-kwargs
    (an unknown key, a wrong type or value) or --max-episode-steps is then an error line
    before any work. Returns the errors and the action dimension (None if no env)."""
    try:
        spec = gym.spec(env_name(args.env_id))
    except (gym.error.Error, ImportError) as error:
        return [f"unknown --env-id {args.env_id!r}: {error}"], None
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
                         f"({error})"], None
    if "max_episode_steps" in kwargs:  # gym.make's own argument, and T of the budget
        errors.append(f"--env-kwargs must not set max_episode_steps, got {args.env_kwargs!r}: "
                      "pass --max-episode-steps")
    if errors:
        return errors, None
    try:
        env = gym.make(env_name(args.env_id), max_episode_steps=args.max_episode_steps,
                       **kwargs)
    except (TypeError, ValueError, KeyError, AssertionError, gym.error.Error) as error:
        reason = " ".join(f"{type(error).__name__}: {error}".split())  # one line
        return [f"--env-kwargs {args.env_kwargs!r} must be keyword arguments that "
                f"--env-id {args.env_id!r} accepts: gym.make raised {reason}"], None
    space = env.action_space
    env.close()
    if not (isinstance(space, gym.spaces.Box) and space.is_bounded()):
        return [f"--env-id {args.env_id!r} must have a bounded Box action space, got "
                f"{space}"], None
    return [], int(np.prod(space.shape))


def initial_policy_entropy(args: Args, act_dim: int) -> float:
    """H_0 as the CCE probe will measure it: the clipped Gaussian's entropy at mean 0 and
    --init-log-std, where the initial policy starts in every state (its mean head's weights
    are near 0; mean 0 is where the clipped entropy is largest)."""
    return float(clipped_gaussian_entropy(np.zeros(act_dim), np.full(act_dim, args.init_log_std)))


def cce_entropy_floor(args: Args, act_dim: int) -> float:
    """--entropy-floor, by default the entropy at the log-std floor (the least possible)."""
    if args.entropy_floor is not None:
        return args.entropy_floor
    return float(act_dim * (LOG_STD_MIN + 0.5 * np.log(2 * np.pi * np.e)))


def make_env(args: Args) -> ConfidenceControlledExploration | FixedTrajectoryLength:
    env = gym.make(env_name(args.env_id), max_episode_steps=args.max_episode_steps,
                   **json.loads(args.env_kwargs))
    space = env.action_space
    if not (isinstance(space, gym.spaces.Box) and space.is_bounded()):
        raise ArgsError(f"--env-id {args.env_id!r} must have a bounded Box action space, "
                        f"got {space}")
    env = gym.wrappers.RecordEpisodeStatistics(env)  # raw returns, before any normalisation
    if args.normalize_obs:
        env = gym.wrappers.NormalizeObservation(env)
        env = gym.wrappers.TransformObservation(env, lambda obs: np.clip(obs, -10, 10),
                                                env.observation_space)
    # CCE: the outermost wrapper chooses the trajectory lengths and flags the boundaries.
    if args.trajectory == "cce":
        env = ConfidenceControlledExploration(
            env, k0=args.k0, alpha=args.alpha,
            entropy_floor=cce_entropy_floor(args, space.shape[0]),
            max_episode_steps=args.max_episode_steps,
        )
    else:
        env = FixedTrajectoryLength(env, k=args.fixed_length,
                                    max_episode_steps=args.max_episode_steps)
    env.action_space.seed(args.seed)
    env.observation_space.seed(args.seed)
    return env


def layer_init(layer: nn.Linear, std: float = float(np.sqrt(2)), bias: float = 0.0) -> nn.Linear:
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


LOG_SQRT_2PI = float(0.5 * np.log(2 * np.pi))
# The log-std's range. --init-log-std defaults to 0.4 inside it: the clipped Gaussian's entropy
# on [-1, 1] is largest at mean 0 and log-std 0.4 (1.385 per dimension), so a policy that
# starts there has the largest entropy it can ever have.
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class Agent(nn.Module):
    """Critic MLP; Gaussian actor over [-1, 1] units: an MLP outputs the mean and
    (``--policy-std state``) the log-std of each state."""

    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        super().__init__()
        self.critic = mlp([obs_dim, *args.hidden_sizes, 1], args.activation, 1.0)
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

    def get_value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)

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


def gae(rewards: np.ndarray, values: np.ndarray, next_value: float, gamma: float,
        lam: float) -> np.ndarray:
    """GAE advantages of one trajectory, which lies inside one episode.

    ``next_value`` is V(s_next) after the last step when the trajectory was cut or the
    episode truncated, and 0 when the episode terminated: the only place a return ends.
    """
    advantages = np.empty(len(rewards))
    last = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        delta = rewards[t] + gamma * next_value - values[t]
        last = delta + gamma * lam * last
        advantages[t] = last
        next_value = values[t]
    return advantages


def main(args: Args) -> dict[str, Any]:
    check_args(args)
    run_name = args.run_name or (f"{args.env_id.replace('/', '_').replace(':', '_')}__"
                                 f"{args.exp_name}__{args.trajectory}__{args.seed}__"
                                 f"{int(time.time())}")
    T = args.max_episode_steps or gym.spec(env_name(args.env_id)).max_episode_steps
    args = dataclasses.replace(args, run_name=run_name, max_episode_steps=T)
    run_dir = Path(args.output_dir) / run_name

    random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.use_deterministic_algorithms(args.torch_deterministic)
    torch.set_num_threads(args.threads)
    noise = np.random.default_rng(args.seed)
    shuffle = np.random.default_rng(args.seed + 1)

    env = make_env(args)
    obs_dim = int(np.prod(env.observation_space.shape))
    act_dim = int(np.prod(env.action_space.shape))
    action_low = env.action_space.low.astype(np.float32)
    action_half = ((env.action_space.high - env.action_space.low) / 2).astype(np.float32)
    agent = Agent(obs_dim, act_dim, args)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5, fused=True)

    # CCE: the wrapper measures the policy's entropy over a reservoir of the states seen, at
    # every episode start (pull protocol); the first measurement is H_0.
    env.set_entropy_probe(agent.entropy_at, states=ReservoirProbeStates(seed=args.seed))

    writer = SummaryWriter(str(run_dir))
    writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + "\n".join(
        f"|{key}|{value}|" for key, value in dataclasses.asdict(args).items()))

    obs_buf = np.zeros((T + 1, obs_dim), dtype=np.float32)  # + the bootstrap observation
    act_buf = np.zeros((T, act_dim), dtype=np.float32)
    rew_buf = np.zeros(T, dtype=np.float64)  # as learned from (scaled if --normalize-reward)
    raw_rew_buf = np.zeros(T, dtype=np.float64)
    return_stats, discounted_return = RunningVariance(), 0.0  # --normalize-reward
    history: dict[str, list[Any]] = {key: [] for key in EPISODE_KEYS}  # summary.json lists
    updates = 0
    advantage_stats = RunningVariance()
    signal, first_reward = False, None  # has any reward differed from the first one?
    initial_entropy: float | None = None

    start_time = time.time()
    bar = tqdm(range(args.total_episodes), desc="episodes", dynamic_ncols=True,
               disable=not (args.progress and sys.stderr.isatty()))
    for episode in bar:
        if args.anneal_lr:
            optimizer.param_groups[0]["lr"] = (1.0 - episode / args.total_episodes) * \
                args.learning_rate
        obs, info = env.reset(seed=args.seed if episode == 0 else None)
        k_c, h_c = info[TRAJECTORY_LENGTH], info.get(POLICY_ENTROPY)
        initial_entropy = h_c if initial_entropy is None else initial_entropy
        n = 0  # transitions since the previous trajectory boundary
        while True:
            obs_buf[n] = obs
            with torch.inference_mode():
                mean, log_std = agent(torch.from_numpy(obs_buf[n]))
            act_buf[n] = mean.numpy() + np.exp(log_std.numpy()) * noise.standard_normal(act_dim)
            env_action = action_low + (np.clip(act_buf[n], -1.0, 1.0) + 1.0) * action_half
            obs, reward, terminated, truncated, info = env.step(env_action)
            raw_rew_buf[n] = rew_buf[n] = float(reward)
            if args.normalize_reward:
                discounted_return = discounted_return * args.gamma + float(reward)
                return_stats.update(np.array([discounted_return]))
                rew_buf[n] = np.clip(reward / np.sqrt(return_stats.var + 1e-8), -10.0, 10.0)
                if terminated or truncated:
                    discounted_return = 0.0
            n += 1

            # CCE: one update at every flagged step, on the n transitions since the last.
            if info[TRAJECTORY_BOUNDARY]:
                obs_buf[n] = obs  # s_next: bootstrapped unless the episode terminated
                rewards = rew_buf[:n]
                first_reward = float(raw_rew_buf[0]) if first_reward is None else first_reward
                signal = signal or bool(np.any(raw_rew_buf[:n] != first_reward))
                policy_weight = 1.0 if signal or not args.skip_no_signal else 0.0
                b_obs = torch.from_numpy(obs_buf[:n])
                b_actions = torch.from_numpy(act_buf[:n])
                with torch.no_grad():
                    values = agent.get_value(torch.from_numpy(obs_buf[:n + 1])).numpy()
                    b_logprobs = agent.log_prob(b_obs, b_actions)[0]
                next_value = 0.0 if terminated else float(values[n])
                advantages = gae(rewards, values[:n], next_value, args.gamma, args.gae_lambda)
                returns = advantages + values[:n]
                if args.norm_adv == "running" and policy_weight:
                    advantage_stats.update(advantages)  # informative advantages only
                    advantages = advantages / (np.sqrt(advantage_stats.var) + 1e-8)
                b_advantages = torch.from_numpy(advantages).float()
                b_returns = torch.from_numpy(returns).float()
                b_values = torch.from_numpy(values[:n]).float()

                indices = np.arange(n)
                clipfracs = []
                for _epoch in range(args.update_epochs):
                    shuffle.shuffle(indices)
                    for first in range(0, n, args.minibatch_size):
                        mb = torch.from_numpy(indices[first:first + args.minibatch_size])
                        newlogprob, new_log_std = agent.log_prob(b_obs[mb], b_actions[mb])
                        newvalue = agent.get_value(b_obs[mb])
                        logratio = newlogprob - b_logprobs[mb]
                        ratio = logratio.exp()
                        with torch.no_grad():
                            approx_kl = ((ratio - 1) - logratio).mean()
                            clipfracs.append(((ratio - 1.0).abs() > args.clip_coef).float()
                                             .mean().item())
                        mb_advantages = b_advantages[mb]
                        if args.norm_adv == "minibatch" and len(mb) > 1:
                            mb_advantages = (mb_advantages - mb_advantages.mean()) / (
                                mb_advantages.std() + 1e-8)
                        pg_loss = torch.max(
                            -mb_advantages * ratio,
                            -mb_advantages * torch.clamp(ratio, 1 - args.clip_coef,
                                                         1 + args.clip_coef),
                        ).mean()
                        if args.clip_vloss:
                            v_clipped = b_values[mb] + torch.clamp(
                                newvalue - b_values[mb], -args.clip_coef, args.clip_coef)
                            v_loss = 0.5 * torch.max((newvalue - b_returns[mb]) ** 2,
                                                     (v_clipped - b_returns[mb]) ** 2).mean()
                        else:
                            v_loss = 0.5 * ((newvalue - b_returns[mb]) ** 2).mean()
                        # Gaussian entropy of the unclipped policy: the max-entropy bonus.
                        entropy = (new_log_std + 0.5 * np.log(2 * np.pi * np.e)).sum(-1).mean()
                        loss = policy_weight * pg_loss - args.ent_coef * entropy \
                            + v_loss * args.vf_coef
                        optimizer.zero_grad()
                        loss.backward()
                        if args.max_grad_norm > 0:
                            nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                        optimizer.step()
                    if args.target_kl is not None and approx_kl.item() > args.target_kl:
                        break
                var_y = float(np.var(returns))
                explained_var = np.nan if var_y == 0 else 1 - np.var(returns - values[:n]) / var_y
                updates += 1
                n = 0
                step = env.samples_used
                writer.add_scalar("charts/learning_rate", optimizer.param_groups[0]["lr"], step)
                writer.add_scalar("losses/value_loss", v_loss.item(), step)
                writer.add_scalar("losses/policy_loss", pg_loss.item(), step)
                writer.add_scalar("losses/signal", policy_weight, step)
                writer.add_scalar("losses/approx_kl", approx_kl.item(), step)
                writer.add_scalar("losses/clipfrac", float(np.mean(clipfracs)), step)
                writer.add_scalar("losses/explained_variance", explained_var, step)
                writer.add_scalar("cce/updates", updates, step)
            if terminated or truncated:
                break

        episode_return, episode_length = float(info["episode"]["r"]), int(info["episode"]["l"])
        success = episode_success(info)
        for key, value in zip(history, (episode_return, episode_length, success, k_c, h_c,
                                        env.samples_used), strict=True):
            history[key].append(value)
        step = env.samples_used
        writer.add_scalar("charts/episodic_return", episode_return, step)
        writer.add_scalar("charts/episodic_length", episode_length, step)
        if success is not None:
            writer.add_scalar("charts/success", float(success), step)
        writer.add_scalar("charts/SPS", int(step / (time.time() - start_time)), step)
        writer.add_scalar("cce/trajectory_length", k_c, step)
        if h_c is not None:
            writer.add_scalar("cce/policy_entropy", h_c, step)
            writer.add_scalar("losses/entropy", h_c, step)
        writer.add_scalar("cce/samples_used", step, step)
        writer.add_scalar("cce/budget_saved", env.budget_saved, step)
        writer.add_scalar("cce/budget_saved_success", env.budget_saved_by_success, step)
        writer.add_scalar("cce/budget_saved_failure", env.budget_saved_by_failure, step)
        bar.set_postfix(ret=f"{episode_return:.2f}", K=k_c, saved=f"{env.budget_saved:.1%}",
                        refresh=False)

    summary = build_summary(
        algo="ppo", args=dataclasses.asdict(args), per_episode=history,
        samples_used=env.samples_used, budget=args.total_episodes * T, updates=updates,
        trajectories=env.trajectories_completed, wall_time_s=time.time() - start_time,
        initial_entropy=initial_entropy, entropy_floor=cce_entropy_floor(args, act_dim),
        last_n=args.summary_window,
    )
    write_summary(run_dir, summary)
    if args.save_model:
        save_policy(
            run_dir, agent.deterministic(), algo="ppo", env_id=args.env_id,
            observation_shape=env.observation_space.shape, action_low=env.action_space.low,
            action_high=env.action_space.high, activation=args.activation, squash="clip",
            args=dataclasses.asdict(args), obs_normalization=observation_normalization(env),
            agent_state_dict=agent.state_dict(),
        )
    writer.close()
    env.close()
    bar.close()
    print(summary_line(summary))
    return summary


if __name__ == "__main__":
    cli_args = tyro.cli(Args)
    try:
        main(cli_args)
    except ArgsError as error:
        print(f"{os.path.basename(__file__)}: error: {error}", file=sys.stderr)
        sys.exit(2)
