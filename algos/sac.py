"""SAC that updates at the trajectory boundaries of Confidence-Controlled Exploration.

Patel et al., "Confidence-Controlled Exploration" (arXiv 2306.06192), Algorithm 1, with SAC
as the update. The outermost wrapper, ``ConfidenceControlledExploration`` (or
``FixedTrajectoryLength`` for the fixed-K baselines), flags the K-th step of every trajectory
and the last step of every episode. The CCE part is the few lines marked ``# CCE:``.

Design (the paper only says SAC "adaptively changes the size of the replay buffer"):

- Updates at boundaries: at every flagged step the script takes
  ``max(1, round(--utd-ratio * n))`` gradient steps, ``n`` being the trainable transitions
  since the previous flag, so the update-to-data ratio is configurable and updates happen
  exactly at boundaries (one "update" = one flagged step; ``cce/updates`` counts them).
  A transition is trainable once ``--learning-starts`` samples have been taken (CleanRL's
  meaning: uniform actions and no gradient steps before) and the run has seen a signal.
- No update on no signal: until the run has seen two different rewards (or a termination
  under a constant non-zero reward, whose targets then differ), the returns carry no
  information (a sparse task before its first success: all 0). The critics' targets are
  then a constant (plus the entropy bonus with ``--entropy-backup``), the actor follows the
  critics' noise, and auto-tuning shrinks the temperature and with it the policy's entropy
  towards the target -N: exploration would collapse before the first success (as measured
  for PPO's normalised advantages on all-zero rewards). So a boundary before the
  first informative reward takes zero gradient steps: it is still an update in the
  protocol's sense (counted, entropy reported), it just leaves the networks as they are.
  The policy stays the initial, nearly uniform one, its entropy at H_0 and K_c at K_0.
  Dense-reward tasks differ from the first steps on: nothing changes for them.
- Exploration noise: the behaviour policy draws its pre-tanh noise from a temporally
  correlated sequence with power spectrum 1/f^beta over each episode (``--noise-color``,
  default 1: pink noise, Eberhard et al., "Pink Noise Is All You Need", ICLR 2023); each
  step's noise is still N(0, 1), so the policy and its updates are SAC's. White noise
  (standard SAC) is ``--noise-color 0``. Measured on ``cce/PointGoal-v0`` (a goal 1.3 away,
  step 0.05, T = 200): the initial policy reaches the goal in 0.03 % of episodes with white
  noise and 8 % with pink noise.
- Critic target without the entropy bonus (default; ``--entropy-backup`` restores standard
  SAC): the critics learn the task's return, the temperature enters only the actor's loss
  (the "SACLite" variant of Yu et al., "Do You Need the Entropy Reward (in Practice)?",
  2022). With a sparse reward the soft targets are dominated by the entropy bonus (about
  alpha * H / (1 - gamma) = 20 against a reward of 1), whose scale auto-tuning keeps moving;
  the critic then resolves the goal late, and by then the temperature has decayed and the
  policy has collapsed onto a wrong direction. Measured on ``cce/PointGoal-v0``, seed 1,
  64-64 networks: standard SAC 4 successes in the first 98 episodes, none after episode 30;
  without the entropy backup 270 of 300, every one of the last 50.
- Replay capacity tied to K_c (``--buffer-trajectories m > 0``): the buffer holds the last
  ``m * K_c`` transitions, K_c being the length in force. It is a window whose length
  follows K_c: when K_c grows, fewer old transitions are dropped from then on (nothing dropped
  comes back); when it shrinks, the oldest ones beyond the new capacity leave at once.
  The default ``0`` keeps everything (capacity = the whole budget E * T, as CleanRL's 1e6
  buffer does): with K_0 = 20, a tied buffer of 10 K_c holds one 200-step episode, and the
  first successes leave it before the critic has learnt from them. CCE then acts on SAC
  through the update schedule only (when the gradient steps happen, hence how stale the
  acting policy is, and the sample budget a confident policy leaves unused).
- Entropy: SAC's policy is state-dependent and tanh-squashed, so the entropy reported is
  the tanh-Gaussian estimate (exact Gaussian part + sampled log-Jacobian,
  ``cce_wrappers.tanh_gaussian_entropy``, fixed seed) averaged over up to ``--probe-states``
  observations drawn uniformly (seeded) from all observations seen so far, measured in the
  normalised action box [-1, 1]^N. H_0 is the initial policy's entropy over the first
  trajectory's states, reported just before the first update. K_c is set at episode starts
  (Algorithm 1), so the entropy is measured at the last boundary of each episode only.
- Entropy floor: the squashed policy's entropy is at most about ``N log 2`` and turns
  negative as the policy sharpens, so eq. 5 with a floor of 0 is meaningless here; the
  default floor is the entropy at the log-std clamp, ``N * (LOG_STD_MIN + log(2 pi e) / 2)``
  (``--entropy-floor`` overrides it). The tanh Jacobian adds ``E log(1 - tanh(u)^2) <= 0``,
  unbounded below as the mean saturates, so a saturated policy's estimate falls below any
  such floor and eq. 5 would give K_c above alpha (measured: K_c 7891 and a buffer of 78,910
  with alpha 3200). The reported entropy is therefore ``max(estimate, floor)``: a policy as
  sharp as the clamp or sharper gets K_c = alpha at most, and the buffer m * alpha at most.
  The log-std starts at ``--init-log-std`` = -0.2 in every state, near the maximum (the
  paper's advice: start at maximum entropy so that H_c cannot rise far above H_0).
- ``--ent-coef`` (the "+ max entropy" baseline) is a temperature floor: the temperature used
  in the actor loss (and the soft targets, with ``--entropy-backup``) is ``alpha + ent_coef``,
  so exploration stays up even when auto-tuning drives alpha towards 0.
- Defaults, chosen for sparse goal-reaching on envs nobody tuned them on: 128-128 ReLU,
  batch 128, lr 3e-4 (actor) / 1e-3 (critics, temperature; CleanRL's), one gradient step per
  sample, pink noise, no entropy backup, the whole run in the buffer. With only ``--env-id
  --total-episodes 300 --max-episode-steps 200 --k0 20 --alpha 400``: ``cce/PointGoal-v0``
  seeds 1, 2, 3 succeed in 100 % of the last 50 episodes (first success at episodes 3, 15,
  23), at angle 2.5 100 %, with ``--trajectory fixed --fixed-length 200`` 100 %; the 1-D
  ``SparseGoal-v0`` (T = 25) 92 %; 1-2.5 minutes a run on one shared thread. 128-128 at
  batch 128 costs about 1/8 of CleanRL's 256-256 at batch 256 in GEMM work; 256-256 started
  alike (seed 1: 10 successes in its first 45 episodes, against 12 in 42; stopped there) at
  a third of the speed.
- Speed (the same maths as the plain loop): the critics' weights take no gradient in the
  actor loss (CleanRL computes and discards them), fused Adam, one ``_foreach_lerp_`` for the
  target update, one gather per minibatch from a single replay array, the temperature stays
  a tensor (no host round trip per step), entropy probes at episode ends only, losses read
  out once per episode, ReLU in place. ``benchmarks/sac_speed.py``: 1.34x CleanRL's script
  at its settings.
  Not done, measured here: the twin critics as one ``baddbmm`` ensemble (no faster forward,
  0.5 ms slower input-gradient backward), ``torch.compile`` (38 s to compile the critic
  loss, 9 % off its step: break-even after ~70,000 steps), bf16 (this CPU has AVX2 only:
  no AVX-512, no AMX; bf16 matmul runs at 1.5 GFLOP/s against fp32's 75).

Usage: ``python algos/sac.py --help``; outputs: see ``cce_experiments/formats.py``.
The paper's Husky settings (standard SAC on the paper's network, batch and buffer as this
script had them before): ``--env-id cce/HuskyEven-v0 --hidden-sizes 64 128 512 128 64
--batch-size 256 --q-lr 3e-4 --buffer-trajectories 10 --noise-color 0 --entropy-backup``
(E = 150, T = 400, K_0 = 180, alpha = 3200 and lr 3e-4 are the defaults).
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
import torch.nn.functional as F
import tyro
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from cce_experiments.formats import (
    EPISODE_KEYS,
    build_summary,
    episode_success,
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
    tanh_gaussian_entropy,
)

LOG_STD_MAX = 2.0
LOG_STD_MIN = -5.0


@dataclass
class Args:
    exp_name: str = "sac"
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
    """CCE measures entropy from this floor (estimates below it are reported as it); default:
    the entropy at the log-std clamp, N * (LOG_STD_MIN + log(2 pi e) / 2)"""
    fixed_length: int = 300
    """K of --trajectory fixed (the paper's baselines: 200 and 300)"""
    probe_states: int = 256
    """the reported entropy is averaged over up to this many observations seen so far"""

    # Algorithm
    learning_rate: float = 3e-4
    """Adam step size of the actor (the paper's 3e-4 on the Husky)"""
    q_lr: float | None = 1e-3
    """Adam step size of the critics and the temperature (CleanRL's 1e-3); None:
    --learning-rate"""
    buffer_trajectories: int = 0
    """replay capacity in trajectories: it holds the last buffer_trajectories * K_c
    transitions (0, the default: everything, i.e. the whole budget E * T)"""
    utd_ratio: float = 1.0
    """update-to-data ratio: gradient steps per new trainable transition, taken at each
    boundary"""
    batch_size: int = 128
    """minibatch size of a gradient step"""
    gamma: float = 0.99
    """discount factor"""
    tau: float = 0.005
    """target smoothing coefficient"""
    policy_frequency: int = 2
    """actor (and temperature) updates every this many gradient steps, that many times"""
    target_network_frequency: int = 1
    """soft target updates every this many gradient steps"""
    autotune: bool = True
    """tune the temperature to the target entropy -N"""
    sac_alpha: float = 0.2
    """the temperature when --no-autotune"""
    ent_coef: float = 0.0
    """temperature floor added to alpha; > 0 gives the 'fixed + max entropy' baseline"""
    entropy_backup: bool = False
    """add the entropy bonus to the critics' bootstrap target (standard SAC); off (the
    default): the critics learn the task's return only, the entropy enters the actor loss"""
    learning_starts: int = 0
    """the first this many samples take uniformly random actions and no gradient steps
    (CleanRL's meaning)"""
    noise_color: float = 1.0
    """exponent beta of the exploration noise's spectrum 1/f^beta over an episode: 1 pink
    (the default), 0 white (standard SAC), 2 red; each step's noise is N(0, 1)"""
    init_log_std: float = -0.2
    """initial log-std of the pre-tanh Gaussian; -0.2 is about where the squashed policy's
    entropy peaks (nearly uniform on the box), so H_c can hardly rise above H_0"""
    hidden_sizes: tuple[int, ...] = (128, 128)
    """hidden layer widths of the actor and of each critic (CleanRL's: 256 256; the paper's:
    64 128 512 128 64, about 9x the compute per gradient step of the default)"""
    activation: Literal["relu", "tanh"] = "relu"
    """activation between the hidden layers (the paper: ReLU)"""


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
    if args.q_lr is not None:
        check("q_lr", args.q_lr > 0, "> 0")
    check("k0", args.k0 >= 1, ">= 1")
    check("alpha", True, ">= --k0")
    if args.k0 > args.alpha:
        errors.append(f"--k0 ({args.k0}) must be <= --alpha ({args.alpha}): eq. 5 needs "
                      "alpha >= K_0")
    for flag in ("fixed_length", "total_episodes", "threads", "summary_window",
                 "batch_size", "policy_frequency", "target_network_frequency", "probe_states"):
        check(flag, getattr(args, flag) >= 1, ">= 1")
    for flag in ("buffer_trajectories", "learning_starts", "ent_coef", "sac_alpha"):
        check(flag, getattr(args, flag) >= 0, ">= 0")
    check("utd_ratio", args.utd_ratio > 0, "> 0")
    for flag in ("gamma", "tau"):
        check(flag, 0.0 <= getattr(args, flag) <= 1.0, "in [0, 1]")
    check("noise_color", 0.0 <= args.noise_color <= 2.0, "in [0, 2]")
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
    """H_0 as ``policy_entropy`` will measure it, before the floor: the tanh-Gaussian
    entropy at mean 0 and --init-log-std, where the initial actor starts in every state (its
    mean head's weights are near 0; mean 0 is where the squashed entropy is largest). 2**16
    samples: the probe averages 256 per state over up to --probe-states states, so one
    state's 256 would be 0.03 nats off."""
    return float(tanh_gaussian_entropy(np.zeros(act_dim), np.full(act_dim, args.init_log_std),
                                       num_samples=2**16, seed=0))


def cce_entropy_floor(args: Args, act_dim: int) -> float:
    """--entropy-floor, by default the entropy at the log-std clamp (zero mean)."""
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
    entropy_floor = cce_entropy_floor(args, space.shape[0])
    env = gym.wrappers.RecordEpisodeStatistics(env)
    # CCE: the outermost wrapper chooses the trajectory lengths and flags the boundaries.
    if args.trajectory == "cce":
        env = ConfidenceControlledExploration(
            env, k0=args.k0, alpha=args.alpha, entropy_floor=entropy_floor,
            max_episode_steps=args.max_episode_steps,
        )
    else:
        env = FixedTrajectoryLength(env, k=args.fixed_length,
                                    max_episode_steps=args.max_episode_steps)
    env.action_space.seed(args.seed)
    env.observation_space.seed(args.seed)
    return env


def colored_noise(rng: np.random.Generator, beta: float, shape: tuple[int, ...],
                  steps: int) -> np.ndarray:
    """Gaussian sequences of length ``steps`` along the last axis, power spectrum 1/f^beta,
    each entry N(0, 1) (beta = 0: white noise; the zero frequency gets the lowest one's)."""
    if beta == 0 or steps < 2:
        return rng.standard_normal((*shape, steps))
    freqs = np.fft.rfftfreq(steps)
    freqs[0] = freqs[1]
    scale = freqs ** (-beta / 2)
    # White noise in frequency space: a real coefficient at the zero (and the Nyquist)
    # frequency, a complex one of the same power elsewhere; then shaped by 1/f^(beta/2).
    mid = np.ones(len(freqs), dtype=bool)
    mid[0] = False
    if steps % 2 == 0:
        mid[-1] = False
    coeffs = rng.standard_normal((*shape, len(freqs))) + 1j * mid * rng.standard_normal(
        (*shape, len(freqs)))
    coeffs *= scale * np.where(mid, np.sqrt(0.5), 1.0)
    sequence = np.fft.irfft(coeffs, n=steps)
    return sequence * steps / np.sqrt((np.where(mid, 2.0, 1.0) * scale**2).sum())


def layer_init(layer: nn.Linear, std: float = float(np.sqrt(2)), bias: float = 0.0) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


def mlp(sizes: list[int], activation: str) -> nn.Sequential:
    """Linear layers of the given sizes, each followed by ``activation``."""
    # ReLU in place on the Linear's fresh output (its backward needs only the result): one
    # activation-sized buffer fewer per layer, the same numbers.
    act = {"relu": lambda: nn.ReLU(inplace=True), "tanh": nn.Tanh}[activation]
    layers: list[nn.Module] = []
    for fan_in, fan_out in itertools.pairwise(sizes):
        layers += [layer_init(nn.Linear(fan_in, fan_out)), act()]
    return nn.Sequential(*layers)


class SoftQNetwork(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        super().__init__()
        *hidden, _ = mlp([obs_dim + act_dim, *args.hidden_sizes, 1], args.activation)
        self.net = nn.Sequential(*hidden)  # no activation after the output layer
        layer_init(self.net[-1], std=1.0)

    def forward(self, obs_actions: torch.Tensor) -> torch.Tensor:
        return self.net(obs_actions).squeeze(-1)


class TwinQ(nn.Module):
    """SAC's two soft Q-networks; ``forward`` concatenates its inputs once for both.

    (Measured here: the two as one batched ensemble, every layer a ``baddbmm`` over both, is
    no faster in the critic update and 0.5 ms slower in the actor's backward pass.)"""

    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        super().__init__()
        self.qf1, self.qf2 = SoftQNetwork(obs_dim, act_dim, args), \
            SoftQNetwork(obs_dim, act_dim, args)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor,
                                                                      torch.Tensor]:
        obs_actions = torch.cat([obs, actions], -1)
        return self.qf1(obs_actions), self.qf2(obs_actions)


class Actor(nn.Module):
    """tanh-squashed Gaussian over the normalised action box [-1, 1]^N."""

    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        super().__init__()
        self.trunk = mlp([obs_dim, *args.hidden_sizes], args.activation)
        self.fc_mean = layer_init(nn.Linear(args.hidden_sizes[-1], act_dim), std=0.01)
        # Bias so that the clamped log-std starts at --init-log-std in every state.
        start = 2 * (args.init_log_std - LOG_STD_MIN) / (LOG_STD_MAX - LOG_STD_MIN) - 1
        self.fc_logstd = layer_init(nn.Linear(args.hidden_sizes[-1], act_dim), std=0.01,
                                    bias=float(np.arctanh(start)))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        hidden = self.trunk(obs)
        log_std = torch.tanh(self.fc_logstd(hidden))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1)
        return self.fc_mean(hidden), log_std

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised action in [-1, 1]^N and its log-probability."""
        mean, log_std = self(obs)
        noise = torch.randn_like(mean)
        pre_tanh = mean + log_std.exp() * noise
        # log N(u; mean, std) - log(1 - tanh(u)^2), the latter as 2 (log 2 - u - softplus(-2u))
        log_prob = (-0.5 * noise**2 - log_std - 0.5 * np.log(2 * np.pi)
                    - 2 * (np.log(2) - pre_tanh - F.softplus(-2 * pre_tanh))).sum(-1)
        return torch.tanh(pre_tanh), log_prob

    def deterministic(self) -> nn.Sequential:
        """The mean path as one ``nn.Sequential`` (tanh applied by the checkpoint)."""
        return nn.Sequential(*self.trunk, self.fc_mean)


def policy_entropy(actor: Actor, observations: np.ndarray, floor: float) -> float:
    """The entropy CCE reads: the tanh-Gaussian estimate averaged over ``observations``, at
    least ``floor`` (the tanh Jacobian takes a saturated policy's estimate below any floor)."""
    with torch.no_grad():
        mean, log_std = actor(torch.from_numpy(observations))
    estimate = float(np.mean(tanh_gaussian_entropy(mean.numpy(), log_std.numpy(), seed=0)))
    return max(estimate, floor)


def informative(reward: float, first_reward: float, terminated: bool) -> bool:
    """Whether a transition ends "no signal": its reward differs from the run's first one, or
    it terminates under a constant non-zero reward (a survival task's only information)."""
    return reward != first_reward or (terminated and reward != 0.0)


def probe_observations(store: np.ndarray, stored: int, obs_col: slice, rng: np.random.Generator,
                    size: int) -> np.ndarray:
    """Up to ``size`` observations drawn uniformly from the first ``stored`` rows."""
    return np.ascontiguousarray(store[rng.integers(0, stored, size=min(size, stored)), obs_col])


def main(args: Args) -> dict[str, Any]:
    check_args(args)
    run_name = args.run_name or (f"{args.env_id.replace('/', '_').replace(':', '_')}__"
                                 f"{args.exp_name}__{args.trajectory}__{args.seed}__"
                                 f"{int(time.time())}")
    T = args.max_episode_steps or gym.spec(env_name(args.env_id)).max_episode_steps
    args = dataclasses.replace(args, run_name=run_name, max_episode_steps=T)
    run_dir = Path(args.output_dir) / run_name
    q_lr = args.learning_rate if args.q_lr is None else args.q_lr

    random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.use_deterministic_algorithms(args.torch_deterministic)
    torch.set_num_threads(args.threads)
    noise = np.random.default_rng(args.seed)
    sampler = np.random.default_rng(args.seed + 1)  # replay minibatches
    prober = np.random.default_rng(args.seed + 2)  # entropy probe states

    env = make_env(args)
    obs_dim = int(np.prod(env.observation_space.shape))
    act_dim = int(np.prod(env.action_space.shape))
    action_low = env.action_space.low.astype(np.float32)
    action_half = ((env.action_space.high - env.action_space.low) / 2).astype(np.float32)
    entropy_floor = cce_entropy_floor(args, act_dim)

    actor = Actor(obs_dim, act_dim, args)
    qf, qf_target = TwinQ(obs_dim, act_dim, args), TwinQ(obs_dim, act_dim, args)
    qf_target.load_state_dict(qf.state_dict())
    qf_target.requires_grad_(False)
    q_optimizer = torch.optim.Adam(qf.parameters(), lr=q_lr, fused=True)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=args.learning_rate, fused=True)
    target_entropy = -float(act_dim)
    log_alpha = torch.tensor(float(np.log(max(args.sac_alpha, 1e-8))), requires_grad=True)
    alpha_optimizer = torch.optim.Adam([log_alpha], lr=q_lr, fused=True)
    # The temperature of the soft targets and the actor loss, a tensor (no host round trip).
    temperature = log_alpha.detach().exp() + args.ent_coef
    q_params, q_target_params = list(qf.parameters()), list(qf_target.parameters())

    writer = SummaryWriter(str(run_dir))
    writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + "\n".join(
        f"|{key}|{value}|" for key, value in dataclasses.asdict(args).items()))

    # Append-only storage of every transition of the budget, one row per transition
    # [obs, action, reward, terminated, next_obs] (one gather per minibatch); the replay
    # buffer is the window [replay_start, stored) of it, whose length may follow K_c.
    budget = args.total_episodes * args.max_episode_steps
    columns = np.cumsum([0, obs_dim, act_dim, 1, 1, obs_dim])
    store = np.zeros((budget, columns[-1]), dtype=np.float32)
    store_t = torch.from_numpy(store)
    obs_col, act_col, rew_col, term_col, next_col = (slice(a, b) for a, b in
                                                     itertools.pairwise(columns))
    stored, replay_start, replay_size = 0, 0, 0

    history: dict[str, list[Any]] = {key: [] for key in EPISODE_KEYS}  # summary.json lists
    updates, gradient_steps, pending = 0, 0, 0
    signal = False  # the returns carry information (see "No update on no signal")
    initial_entropy: float | None = None
    h_next = float("nan")
    losses: dict[str, torch.Tensor | None] = {}  # the latest, read out once per episode
    seconds = dict.fromkeys(("acting", "env", "updates"), 0.0)  # wall clock spent in each
    start_time = time.time()
    bar = tqdm(range(args.total_episodes), desc="episodes", dynamic_ncols=True,
               disable=not (args.progress and sys.stderr.isatty()))
    for episode in bar:
        obs, info = env.reset(seed=args.seed if episode == 0 else None)
        k_c, h_c = info[TRAJECTORY_LENGTH], info.get(POLICY_ENTROPY)
        # CCE: the replay capacity follows the trajectory length in force.
        capacity = budget if args.buffer_trajectories == 0 else args.buffer_trajectories * k_c
        episode_noise = colored_noise(noise, args.noise_color, (act_dim,), T)
        t = 0
        while True:
            clock = time.perf_counter()
            row = store[stored]
            row[obs_col] = obs
            if stored < args.learning_starts:
                action = noise.uniform(-1.0, 1.0, act_dim).astype(np.float32)
            else:
                with torch.inference_mode():
                    mean, log_std = actor(store_t[stored, obs_col])
                action = np.tanh(mean.numpy() + np.exp(log_std.numpy()) * episode_noise[:, t])
            row[act_col] = action
            seconds["acting"] += (now := time.perf_counter()) - clock
            clock = now
            obs, reward, terminated, truncated, info = env.step(
                action_low + (row[act_col] + 1.0) * action_half)
            seconds["env"] += time.perf_counter() - clock
            row[next_col] = obs
            row[rew_col] = float(reward)
            row[term_col] = float(terminated)  # truncation and cuts still bootstrap
            first_reward = float(store[0, rew_col.start])
            signal = signal or informative(float(reward), first_reward, terminated)
            stored += 1
            t += 1
            pending += signal and stored > args.learning_starts

            # CCE: one update (utd_ratio * n gradient steps) at every flagged step.
            if info[TRAJECTORY_BOUNDARY]:
                clock = time.perf_counter()
                if updates == 0:
                    initial_entropy = policy_entropy(actor, probe_observations(
                        store, stored, obs_col, prober, args.probe_states), entropy_floor)
                    env.report_entropy(initial_entropy)  # CCE: H_0, the initial policy's
                replay_start = max(replay_start, stored - capacity)
                steps = max(1, round(args.utd_ratio * pending)) if pending else 0
                pending = 0
                indices = torch.from_numpy(sampler.integers(
                    replay_start, stored, size=(steps, args.batch_size)))
                for step_indices in indices:
                    gradient_steps += 1
                    batch = store_t[step_indices]
                    b_obs, b_act, b_next_obs = batch[:, obs_col], batch[:, act_col], \
                        batch[:, next_col]
                    b_rew, b_term = batch[:, rew_col.start], batch[:, term_col.start]
                    with torch.no_grad():
                        next_act, next_log_prob = actor.sample(b_next_obs)
                        min_q_next = torch.min(*qf_target(b_next_obs, next_act))
                        if args.entropy_backup:
                            min_q_next = min_q_next - temperature * next_log_prob
                        q_target = b_rew + (1 - b_term) * args.gamma * min_q_next
                    qf1_values, qf2_values = qf(b_obs, b_act)
                    qf1_loss = F.mse_loss(qf1_values, q_target)
                    qf2_loss = F.mse_loss(qf2_values, q_target)
                    qf_loss = qf1_loss + qf2_loss
                    q_optimizer.zero_grad()
                    qf_loss.backward()
                    q_optimizer.step()

                    if gradient_steps % args.policy_frequency == 0:
                        qf.requires_grad_(False)  # the actor loss needs no critic gradients
                        for _ in range(args.policy_frequency):
                            pi, log_pi = actor.sample(b_obs)
                            min_q_pi = torch.min(*qf(b_obs, pi))
                            actor_loss = (temperature * log_pi - min_q_pi).mean()
                            actor_optimizer.zero_grad()
                            actor_loss.backward()
                            actor_optimizer.step()
                            if args.autotune:
                                alpha_loss = (-log_alpha.exp()
                                              * (log_pi.detach() + target_entropy)).mean()
                                alpha_optimizer.zero_grad()
                                alpha_loss.backward()
                                alpha_optimizer.step()
                                temperature = log_alpha.detach().exp() + args.ent_coef
                        qf.requires_grad_(True)
                        losses["actor_loss"] = actor_loss.detach()
                        losses["alpha_loss"] = alpha_loss.detach() if args.autotune else None

                    if gradient_steps % args.target_network_frequency == 0:
                        torch._foreach_lerp_(q_target_params, q_params, args.tau)
                    losses.update(qf1_values=qf1_values.detach(), qf2_values=qf2_values.detach(),
                                  qf1_loss=qf1_loss.detach(), qf2_loss=qf2_loss.detach())
                seconds["updates"] += time.perf_counter() - clock
                updates += 1
                if stored - replay_start != replay_size:  # logged when it changes
                    replay_size = stored - replay_start
                    writer.add_scalar("cce/replay_size", replay_size, env.samples_used)
                if terminated or truncated:  # CCE: the next episode's K_c follows it
                    h_next = policy_entropy(actor, probe_observations(
                        store, stored, obs_col, prober, args.probe_states), entropy_floor)
                    env.report_entropy(h_next)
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
        writer.add_scalar("cce/samples_used", step, step)
        writer.add_scalar("cce/budget_saved", env.budget_saved, step)
        writer.add_scalar("cce/budget_saved_success", env.budget_saved_by_success, step)
        writer.add_scalar("cce/budget_saved_failure", env.budget_saved_by_failure, step)
        writer.add_scalar("losses/entropy", h_next, step)
        writer.add_scalar("losses/alpha", float(temperature) - args.ent_coef, step)
        writer.add_scalar("losses/gradient_steps", gradient_steps, step)
        for name, value in seconds.items():  # cumulative seconds: where the time goes
            writer.add_scalar(f"charts/seconds_{name}", value, step)
        writer.add_scalar("cce/updates", updates, step)
        if "qf1_loss" in losses:  # the last gradient step's (CleanRL's keys)
            values = {name: losses[name].mean().item() for name in (
                "qf1_values", "qf2_values", "qf1_loss", "qf2_loss")}
            for name, value in values.items():
                writer.add_scalar(f"losses/{name}", value, step)
            writer.add_scalar("losses/qf_loss", (values["qf1_loss"] + values["qf2_loss"]) / 2,
                              step)
        for name in ("actor_loss", "alpha_loss"):
            if losses.get(name) is not None:
                writer.add_scalar(f"losses/{name}", losses[name].item(), step)
        bar.set_postfix(ret=f"{episode_return:.2f}", K=k_c, saved=f"{env.budget_saved:.1%}",
                        refresh=False)

    summary = build_summary(
        algo="sac", args=dataclasses.asdict(args), per_episode=history,
        samples_used=env.samples_used, budget=budget, updates=updates,
        trajectories=env.trajectories_completed, wall_time_s=time.time() - start_time,
        initial_entropy=initial_entropy, entropy_floor=entropy_floor,
        last_n=args.summary_window,
    )
    write_summary(run_dir, summary)
    if args.save_model:
        state = {f"actor.{key}": value for key, value in actor.state_dict().items()}
        for suffix, twin in (("", qf), ("_target", qf_target)):
            state |= {f"{name}{suffix}.{key}": value for name, net in (
                ("qf1", twin.qf1), ("qf2", twin.qf2)) for key, value in net.state_dict().items()}
        state["log_alpha"] = log_alpha.detach()
        save_policy(
            run_dir, actor.deterministic(), algo="sac", env_id=args.env_id,
            observation_shape=env.observation_space.shape, action_low=env.action_space.low,
            action_high=env.action_space.high, activation=args.activation, squash="tanh",
            args=dataclasses.asdict(args), agent_state_dict=state,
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
