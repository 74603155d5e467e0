"""REINFORCE that updates at the trajectory boundaries of Confidence-Controlled Exploration.

Patel et al., "Confidence-Controlled Exploration" (arXiv 2306.06192), Algorithm 1. The
outermost wrapper, ``ConfidenceControlledExploration`` (or ``FixedTrajectoryLength`` for the
fixed-K baselines), flags the K-th step of every trajectory and the last step of every
episode. This script performs one policy-gradient update at each flagged step, from exactly
the transitions since the previous flag, then reports the policy entropy back to the wrapper
(push protocol), which picks the next episode's K_c from it (paper eq. 5). The CCE part of
the script is the few lines marked ``# CCE:``.

The policy (the paper's, l.175: the network "outputs the estimated mean and covariance" for
each state) is a diagonal Gaussian whose mean and log-std are both outputs of one MLP, over
actions normalised to [-1, 1]; the env receives ``low + (clip(u, -1, 1) + 1) / 2 *
(high - low)``. ``--policy-std parameter`` gives CleanRL's state-independent log-std instead.

Entropy (what drives K_c): the action the env receives is *clipped*, so the entropy reported
is that of the clipped Gaussian (``cce_wrappers.clipped_gaussian_entropy``: the atoms at the
bounds plus the density inside), which falls when the policy saturates, where the Gaussian's
would not. The log-std is squashed into [-5, 2] by a sigmoid (never NaN, never below the
floor) and starts at ``--init-log-std`` = 0.4 in every state, where the clipped Gaussian's
entropy peaks (1.385 per dimension, at mean 0): the initial entropy H_0 is then the largest
the policy can ever have, so H_c cannot rise above H_0 and drive K_c to the lower clip (the
paper's remedy, l.192: make "H_0 ... the maximum possible entropy"), and the start explores
widely (about half of the initial actions sit at the bounds). The entropy is the
mean over *probe states*: a uniform sample (reservoir, 256 states) of every observation
seen so far, measured by the wrapper at every episode start (the pull protocol,
``set_entropy_probe``). Why these states: they are where the policy acts, so their entropy is
its confidence on its own state distribution, and a running sample of the whole run is far
less noisy than the last trajectory's states (which change with wherever the last episode
went). The default entropy floor is the entropy at the log-std floor,
``N * (LOG_STD_MIN + log(2 pi e) / 2)``, the least this policy can have, so the ratio of eq. 5
runs from 1 (H_0) to 0 (fully confident).

Estimators (``--estimator``):

- ``reward-to-go`` (default): ``-mean_t A_t log pi(a_t|s_t)``, ``A_t = G_t - V(s_t)``, with
  ``G_t`` the discounted reward-to-go inside the trajectory, bootstrapped from
  ``V(s_next)`` where the trajectory was cut at K_c or the episode truncated at T (0 only
  where it terminated), and ``V`` a critic fitted after the trajectory's single policy step
  (with its own optimiser, so that its steps cannot move the actor through Adam's momentum):
  ``--value-epochs`` x ceil(n / 64) minibatch steps drawn from the last ``--value-buffer``
  (2048) transitions and their returns. Fitted to the last trajectory alone, V overfits it
  and the next trajectory's advantages inherit that error; the buffer took REINFORCE on the
  Husky (arrival reward, seeds 1-2) from 0.70 / 0.08 to 0.94 / 0.94 success over the last
  50 episodes (``make run``, seed 1, with this build: 0.84). Needed for goal-only rewards:
  every action before the goal gets credit for it.
- ``average-reward``: the paper's eq. 2, ``-1/(K-1) sum_k (r_k - b) log pi(a_k|s_k)``, with
  ``b`` an exponential moving average of the per-step reward (``--baseline-ema``). It credits
  an action only with its own immediate reward, so it cannot learn a goal-only reward; on the
  paper's Husky reward, whose per-step heading term is dense, it did better than
  reward-to-go with the old state-independent policy (last-50 return 217 +- 22 vs 161 +- 12).

No update on no signal: while every reward the run has seen is the same value (a sparse task
before its first success), the policy-gradient term is skipped (the critic still fits its
constant returns): such a trajectory's advantages carry no information about the actions,
and steps on them are noise that collapses the entropy before the goal is ever found.

After the first success, the advantages stay in reward units (``--norm-adv none``) and every
policy step is held inside a trust region (``--max-kl`` 0.01): where the mean KL between the
old and the new policy over the trajectory's states exceeds it, the step is shrunk along its
own direction until it does not (a line search, ``limit_kl``). Why both: Adam takes steps of
about one learning rate whatever the gradient's scale, so what keeps a step on critic noise
small is the advantages' own scale, and a division by their running std (the old default,
``--norm-adv running``) shrinks as the one success recedes among thousands of near-zero
advantages, blowing the critic's noise up to the success's scale. Without the trust region,
the first success's step and its momentum then collapse the entropy (2.77 -> 1.5 in 40
episodes without a second success), and a confident policy's small std makes the same
parameter step a large change of the policy, which walks it off a narrow path (a goal straight
ahead, angle 0, needs the y-action near 0 for 23 steps). On ``cce/PointGoal-v0`` (seeds 0-4,
last 50 of 300 episodes, CCE): with the goal at 45 degrees 0.92 / 0.00 / 0.02 / 1.00 / 0.88
before, 1.00 / 0.98 / 0.02 / 1.00 / 1.00 now; with the goal at angle 0 (``--env-kwargs
'{"angle": 0.0}'``) 0.00 / 0.00 / 0.40 / 0.98 / 0.60 before, 0.00 / 0.98 / 0.88 / 0.98 /
1.00 now; the trust region alone or the unscaled advantages alone did worse. The two failing
seeds are exploration: one's first success comes at episode 288, the other's only success at
episode 22. ``--norm-adv trajectory`` (centred and scaled per trajectory) is there to compare.

The paper's Husky settings are one flag set away (``examples/reproduce.py`` passes them)::

    --env-id cce/HuskyEven-v0 --hidden-sizes 64 128 512 128 64 --activation relu
    --learning-rate 1e-4 --k0 180 --alpha 3200 --entropy-floor 0
    (uneven terrain: --env-id cce/HuskyUneven-v0 --k0 200; the paper's eq. 2 is
    --estimator average-reward, which cannot learn the arrival reward's goal bonus and at
    lr 1e-4 moved K_c by under 10 steps in 150 episodes, against 24-87 for reward-to-go)

Usage: ``python algos/reinforce.py --help``; outputs: see ``cce_experiments/formats.py``.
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
    exp_name: str = "reinforce"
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
    estimator: Literal["reward-to-go", "average-reward"] = "reward-to-go"
    """policy-gradient estimator: the discounted reward-to-go with a learned value baseline,
    bootstrapped at cuts and time limits (learns goal-only rewards), or the paper's eq. 2
    (immediate reward, EMA reward baseline, 1/(K-1))"""
    learning_rate: float = 1e-3
    """Adam step size (the paper's 1e-4 on the Husky)"""
    gamma: float = 0.99
    """discount of the reward-to-go estimator"""
    norm_adv: Literal["running", "trajectory", "none"] = "none"
    """reward-to-go: leave the advantages in reward units (see the module docstring), or
    divide them by the running std of all advantages so far, or by the trajectory's own std
    after centring (blows near-zero advantages up to unit scale)"""
    skip_no_signal: bool = True
    """skip the policy step while every reward seen so far is one value (see the docstring)"""
    value_epochs: int = 10
    """reward-to-go: epochs of critic regression on each trajectory's returns, after its
    policy step (one policy step per trajectory, as REINFORCE; a critic fitted by one step
    per trajectory lags, and its bias becomes the policy's)"""
    minibatch_size: int = 64
    """reward-to-go: transitions per minibatch of the critic regression"""
    policy_minibatch_size: int = 0
    """the policy update at a boundary is one pass over the trajectory in minibatches of
    this many samples (each sample used once; steps per sample independent of K); 0: one
    step on the whole trajectory"""
    value_learning_rate: float | None = None
    """reward-to-go: the critic's Adam step size; default: --learning-rate"""
    value_buffer: int = 2048
    """reward-to-go: the critic regresses on the last this-many transitions and their
    returns (the same number of steps per trajectory, drawn from the buffer), not only on
    the trajectory just finished, which it would overfit (V then predicts the last
    trajectory, and the next one's advantages inherit the error); 0: the trajectory only"""
    baseline_ema: float = 0.1
    """average-reward: rate of the exponential moving average reward baseline"""
    ent_coef: float = 0.0
    """entropy bonus coefficient; > 0 gives the 'fixed + max entropy' baseline"""
    max_grad_norm: float = 0.5
    """clip the global gradient norm to this value (0: no clipping)"""
    max_kl: float = 0.01
    """trust region of each policy update: where the mean KL(pi_old || pi_new) over the
    trajectory's states exceeds this, the step is shrunk towards the old parameters until it
    does not (0: off); see the module docstring"""
    normalize_obs: bool = True
    """normalise observations with running statistics, clipped to [-10, 10]"""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """hidden layer widths of the policy and the critic (the paper's: 64 128 512 128 64)"""
    activation: Literal["relu", "tanh"] = "tanh"
    """activation between the hidden layers (the paper: relu)"""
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
    if args.value_learning_rate is not None:
        check("value_learning_rate", args.value_learning_rate > 0, "> 0")
    check("k0", args.k0 >= 1, ">= 1")
    check("alpha", True, ">= --k0")
    if args.k0 > args.alpha:
        errors.append(f"--k0 ({args.k0}) must be <= --alpha ({args.alpha}): eq. 5 needs "
                      "alpha >= K_0")
    for flag in ("fixed_length", "total_episodes", "threads", "summary_window",
                 "minibatch_size"):
        check(flag, getattr(args, flag) >= 1, ">= 1")
    for flag in ("policy_minibatch_size", "value_buffer", "value_epochs", "ent_coef",
                 "max_grad_norm", "max_kl"):
        check(flag, getattr(args, flag) >= 0, ">= 0")
    check("gamma", 0.0 <= args.gamma <= 1.0, "in [0, 1]")
    check("baseline_ema", 0.0 < args.baseline_ema <= 1.0, "in (0, 1]")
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
    """Gaussian policy over [-1, 1] units: an MLP outputs the mean and (``--policy-std
    state``) the log-std of each state; a critic MLP for the reward-to-go estimator."""

    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        super().__init__()
        if args.estimator == "reward-to-go":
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

    def kl_from(self, obs: torch.Tensor, old_mean: torch.Tensor, old_log_std: torch.Tensor
                ) -> torch.Tensor:
        """Mean over ``obs`` of KL(old || this policy), diagonal Gaussians (unclipped)."""
        mean, log_std = self(obs)
        variance_ratio = torch.exp(2 * (old_log_std - log_std))
        return (log_std - old_log_std + 0.5 * (variance_ratio - 1)
                + 0.5 * ((mean - old_mean) / log_std.exp()) ** 2).sum(-1).mean()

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


def discounted_returns(rewards: np.ndarray, bootstrap: float, gamma: float) -> np.ndarray:
    """``G_t = r_t + gamma G_{t+1}`` inside one trajectory, ``G_n = bootstrap``."""
    returns = np.empty(len(rewards))
    running = bootstrap
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        returns[t] = running
    return returns


def sample_weights(
    agent: Agent, obs: torch.Tensor, next_obs: torch.Tensor, rewards: np.ndarray,
    terminated: bool, args: Args, state: dict[str, Any],
) -> tuple[np.ndarray, dict[str, float], np.ndarray | None]:
    """Per-sample weights ``w`` of one trajectory's policy loss ``-sum_t w_t log pi(a_t|s_t)``,
    the estimator's numbers for logging, and (reward-to-go) the critic's regression targets.
    ``state`` carries what the estimator keeps between trajectories (reward baseline,
    advantage statistics, whether any signal was seen)."""
    n = len(rewards)
    # No update on no signal: while all rewards seen so far are one value, advantages are
    # noise (see the module docstring); the policy term is skipped.
    if state["first_reward"] is None:
        state["first_reward"] = float(rewards[0])
    state["signal"] = state["signal"] or bool(np.any(rewards != state["first_reward"]))
    policy_weight = 1.0 if state["signal"] or not args.skip_no_signal else 0.0
    stats: dict[str, float] = {"signal": policy_weight}
    returns = None
    if args.estimator == "average-reward":  # paper eq. 2 with an EMA reward baseline
        weights = (rewards - state["reward_baseline"]) / max(n - 1, 1)
        state["reward_baseline"] += args.baseline_ema * (rewards.mean() - state["reward_baseline"])
        stats["reward_baseline"] = state["reward_baseline"]
    else:  # discounted reward-to-go, bootstrapped at cuts and time limits
        with torch.no_grad():
            values = agent.critic(torch.cat([obs, next_obs])).squeeze(-1).numpy()
        bootstrap = 0.0 if terminated else float(values[n])
        returns = discounted_returns(rewards, bootstrap, args.gamma)
        advantages = returns - values[:n]
        if args.norm_adv == "running":
            if policy_weight:  # statistics of informative advantages only
                state["advantages"].update(advantages)
            advantages = advantages / (np.sqrt(state["advantages"].var) + 1e-8)
        elif args.norm_adv == "trajectory" and n > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        weights = advantages / n
    return policy_weight * weights, stats, returns


def policy_loss(agent: Agent, obs: torch.Tensor, actions: torch.Tensor, weights: np.ndarray,
                args: Args) -> torch.Tensor:
    """``-sum_t w_t log pi(a_t|s_t)`` minus the entropy bonus (the max-entropy baseline's:
    the Gaussian entropy of the unclipped policy, mean over the states)."""
    log_prob, log_std = agent.log_prob(obs, actions)
    entropy = (log_std + 0.5 * np.log(2 * np.pi * np.e)).sum(-1).mean()
    return -(torch.from_numpy(weights).float() * log_prob).sum() - args.ent_coef * entropy


def limit_kl(agent: Agent, parameters: list[nn.Parameter], old_parameters: list[torch.Tensor],
             obs: torch.Tensor, old_mean: torch.Tensor, old_log_std: torch.Tensor,
             max_kl: float) -> tuple[float, float]:
    """Shrink the last update, ``theta = old + beta (theta - old)``, until the mean KL over
    ``obs`` is at most ``max_kl`` (a backtracking line search: beta from
    ``sqrt(max_kl / KL)``, as KL is about quadratic in the step, then halved while it is still
    above, at most ten times, then 0); the KL reached and beta."""
    with torch.no_grad():
        kl = agent.kl_from(obs, old_mean, old_log_std).item()
        if kl <= max_kl:
            return kl, 1.0
        new_parameters = [p.detach().clone() for p in parameters]
        first = float(np.sqrt(max_kl / kl))
        # Ten halvings, then 0: still too far after them, the old policy is kept.
        for beta in [first / 2 ** i for i in range(10)] + [0.0]:
            for p, old, new in zip(parameters, old_parameters, new_parameters, strict=True):
                p.copy_(old + beta * (new - old))
            kl = agent.kl_from(obs, old_mean, old_log_std).item()
            if kl <= max_kl:
                break
        return kl, beta


class ValueBuffer:
    """The last ``capacity`` (observation, return) pairs, a ring buffer."""

    def __init__(self, capacity: int, obs_dim: int) -> None:
        self.obs = torch.zeros((capacity, obs_dim))
        self.returns = torch.zeros(capacity)
        self.capacity, self.size, self.next = capacity, 0, 0

    def add(self, obs: torch.Tensor, returns: np.ndarray) -> None:
        obs, returns = obs[-self.capacity:], returns[-self.capacity:]
        slots = torch.from_numpy((self.next + np.arange(len(returns))) % self.capacity)
        self.obs[slots] = obs
        self.returns[slots] = torch.from_numpy(returns).float()
        self.next = (self.next + len(returns)) % self.capacity
        self.size = min(self.size + len(returns), self.capacity)


def fit_critic(critic: nn.Module, optimizer: torch.optim.Optimizer, obs: torch.Tensor,
               returns: np.ndarray, args: Args, shuffle: np.random.Generator,
               buffer: ValueBuffer | None = None) -> float:
    """``--value-epochs`` epochs of minibatch regression of V(s) on the returns (with a
    ``buffer``: as many minibatch steps, drawn from the buffer's recent transitions); last
    loss."""
    targets = torch.from_numpy(returns).float()
    if buffer is not None:
        buffer.add(obs, returns)
        obs, targets = buffer.obs[:buffer.size], buffer.returns[:buffer.size]
    steps_per_epoch = -(-len(returns) // args.minibatch_size)
    indices, loss = np.arange(len(targets)), torch.zeros(())
    for _epoch in range(args.value_epochs):
        shuffle.shuffle(indices)
        for first in range(0, steps_per_epoch * args.minibatch_size, args.minibatch_size):
            mb = torch.from_numpy(indices[first:first + args.minibatch_size])
            loss = 0.5 * ((critic(obs[mb]).squeeze(-1) - targets[mb]) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            if args.max_grad_norm > 0:
                nn.utils.clip_grad_norm_(critic.parameters(), args.max_grad_norm)
            optimizer.step()
    return loss.item()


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
    critic = getattr(agent, "critic", None)
    actor_parameters = [p for name, p in agent.named_parameters()
                        if not name.startswith("critic.")]
    # Two optimisers: critic-only steps must not move the actor through Adam's momentum.
    optimizer = torch.optim.Adam(actor_parameters, lr=args.learning_rate)
    critic_optimizer = None if critic is None else \
        torch.optim.Adam(critic.parameters(), lr=args.value_learning_rate or args.learning_rate)
    value_buffer = ValueBuffer(args.value_buffer, obs_dim) \
        if critic is not None and args.value_buffer > 0 else None
    # CCE: the wrapper measures the policy's entropy over a reservoir of the states seen, at
    # every episode start (pull protocol); the first measurement is H_0.
    env.set_entropy_probe(agent.entropy_at, states=ReservoirProbeStates(seed=args.seed))

    writer = SummaryWriter(str(run_dir))
    writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + "\n".join(
        f"|{key}|{value}|" for key, value in dataclasses.asdict(args).items()))

    obs_buf = np.zeros((T + 1, obs_dim), dtype=np.float32)  # + the bootstrap observation
    act_buf = np.zeros((T, act_dim), dtype=np.float32)
    rew_buf = np.zeros(T, dtype=np.float64)
    history: dict[str, list[Any]] = {key: [] for key in EPISODE_KEYS}  # summary.json lists
    updates = 0
    estimator_state: dict[str, Any] = {"reward_baseline": 0.0, "advantages": RunningVariance(),
                                       "signal": False, "first_reward": None}
    initial_entropy: float | None = None

    start_time = time.time()
    bar = tqdm(range(args.total_episodes), desc="episodes", dynamic_ncols=True,
               disable=not (args.progress and sys.stderr.isatty()))
    for episode in bar:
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
            rew_buf[n] = float(reward)
            n += 1

            # CCE: one update at every flagged step, from the n transitions since the last.
            if info[TRAJECTORY_BOUNDARY]:
                obs_buf[n] = obs  # s_next: bootstrapped unless the episode terminated
                b_obs, b_actions = torch.from_numpy(obs_buf[:n]), torch.from_numpy(act_buf[:n])
                weights, stats, returns = sample_weights(
                    agent, b_obs, torch.from_numpy(obs_buf[n:n + 1]), rew_buf[:n],
                    bool(terminated), args, estimator_state)
                # One pass over the trajectory in minibatches of --policy-minibatch-size:
                # every sample's gradient is applied once, and the number of policy steps per
                # sample does not depend on K (Adam's step size does not scale with n).
                # The trust region needs the policy before the step (none is taken on no
                # signal, where every weight is 0).
                trust_region = args.max_kl > 0 and bool(weights.any())
                if trust_region:
                    with torch.no_grad():
                        old_mean, old_log_std = agent(b_obs)
                    old_parameters = [p.detach().clone() for p in actor_parameters]
                order = shuffle.permutation(n) if args.policy_minibatch_size else None
                size = args.policy_minibatch_size or n
                for first in range(0, n, size):
                    mb = slice(first, first + size) if order is None else order[first:first + size]
                    chunk = weights[mb]
                    loss = policy_loss(agent, b_obs[mb], b_actions[mb], chunk * n / len(chunk),
                                       args)
                    optimizer.zero_grad()
                    loss.backward()
                    if args.max_grad_norm > 0:
                        nn.utils.clip_grad_norm_(actor_parameters, args.max_grad_norm)
                    optimizer.step()
                stats["policy_loss"] = loss.item()
                if trust_region:
                    stats["kl"], stats["step_scale"] = limit_kl(
                        agent, actor_parameters, old_parameters, b_obs, old_mean, old_log_std,
                        args.max_kl)
                if critic is not None and critic_optimizer is not None and returns is not None:
                    stats["value_loss"] = fit_critic(critic, critic_optimizer, b_obs, returns,
                                                     args, shuffle, value_buffer)
                updates += 1
                n = 0
                step = env.samples_used
                for key, value in stats.items():
                    writer.add_scalar(f"losses/{key}", value, step)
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
        algo="reinforce", args=dataclasses.asdict(args), per_episode=history,
        samples_used=env.samples_used, budget=args.total_episodes * T, updates=updates,
        trajectories=env.trajectories_completed, wall_time_s=time.time() - start_time,
        initial_entropy=initial_entropy, entropy_floor=cce_entropy_floor(args, act_dim),
        last_n=args.summary_window,
    )
    write_summary(run_dir, summary)
    if args.save_model:
        save_policy(
            run_dir, agent.deterministic(), algo="reinforce", env_id=args.env_id,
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
