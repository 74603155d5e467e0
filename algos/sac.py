"""SAC that updates at the trajectory boundaries of Confidence-Controlled Exploration.

Patel et al., "Confidence-Controlled Exploration" (arXiv 2306.06192), Algorithm 1, with SAC
as the update. The outermost wrapper, ``ConfidenceControlledExploration`` (or
``FixedTrajectoryLength`` for the fixed-K baselines), flags the K-th step of every trajectory
and the last step of every episode. The CCE part is the few lines marked ``# CCE:``.

Design (the paper only says SAC "adaptively changes the size of the replay buffer"):

- Replay capacity tied to K_c: the buffer holds the last ``--buffer-trajectories * K_c``
  transitions, K_c being the length in force. It is a ring buffer whose capacity follows
  K_c: when K_c grows, fewer old transitions are dropped from then on (nothing dropped
  comes back); when it shrinks, the oldest ones beyond the new capacity leave at once.
  ``--buffer-trajectories 0`` keeps everything (capacity = the whole budget E * T).
- Updates at boundaries: at every flagged step the script takes
  ``max(1, round(--utd-ratio * n))`` gradient steps, ``n`` being the transitions since the
  previous flag, so the update-to-data ratio is configurable and updates happen exactly at
  boundaries (one "update" = one flagged step; ``cce/updates`` counts them). Every flag
  updates, the first one included (CleanRL's 5000 warm-up steps would mean no update in a
  small budget); ``--learning-starts`` only makes the first steps' actions uniform.
- Entropy: SAC's policy is state-dependent and tanh-squashed, so the entropy reported after
  each update is the tanh-Gaussian estimate (exact Gaussian part + sampled log-Jacobian,
  ``cce_wrappers.tanh_gaussian_entropy``, fixed seed) averaged over up to
  ``--probe-states`` observations drawn uniformly (seeded) from all observations seen so far.
  H_0 is the initial policy's entropy over the first trajectory's states, reported just
  before the first update. It is measured in the normalised action box [-1, 1]^N.
- Entropy floor and H_0: the squashed policy's entropy is at most about ``N log 2`` and
  turns negative as the policy sharpens, so eq. 5 with a floor of 0 is meaningless here;
  the default floor is the entropy at the log-std clamp, ``N * (LOG_STD_MIN + log(2 pi e)
  / 2)`` (``--entropy-floor`` overrides it). The log-std starts at ``--init-log-std`` = -0.2
  in every state, near that maximum (the paper's advice: start at maximum entropy so that
  H_c cannot rise far above H_0 and drive K_c to the wrapper's lower clip, 1).
- ``--ent-coef`` (the "+ max entropy" baseline) is a temperature floor: the temperature used
  in the soft targets and the actor loss is ``alpha + ent_coef``, so exploration stays up even
  when auto-tuning drives alpha towards 0.

Usage: ``python algos/sac.py --help``; outputs: see ``cce_wrappers/checkpoint.py``.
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

from cce_wrappers import (
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    tanh_gaussian_entropy,
)
from cce_wrappers.checkpoint import (
    EPISODE_KEYS,
    build_summary,
    episode_success,
    save_policy,
    summary_line,
    write_summary,
)

LOG_STD_MAX = 2.0
LOG_STD_MIN = -5.0


@dataclass
class Args:
    exp_name: str = "sac"
    """the name of this experiment (part of the default run name)"""
    seed: int = 1
    """seed of python, numpy, torch, the env and its spaces"""
    torch_deterministic: bool = True
    """torch.use_deterministic_algorithms: the same seed gives the same returns (CPU)"""
    threads: int = 1
    """torch intra-op threads (1 is fastest for batch-1 acting with these small networks)"""
    progress: bool = True
    """show a progress bar over episodes (only when stderr is a terminal)"""
    run_name: str | None = None
    """run directory name; default <env>__<exp_name>__<trajectory>__<seed>__<unix time>"""
    output_dir: str = "runs"
    """parent directory of the run directories (TensorBoard, summary.json, policy.pt)"""
    save_model: bool = False
    """write the deterministic policy to <run dir>/policy.pt and the args to args.json"""
    summary_window: int = 10
    """the summary's mean return and success rate are over this many last episodes"""

    # Environment and sample budget
    env_id: str = "cce/HuskyEven-v0"
    """gymnasium id (``module:id`` imports the module first; ``cce/...`` imports cce_envs)"""
    total_episodes: int = 150
    """E, the number of training episodes; the sample budget is E * T"""
    max_episode_steps: int | None = None
    """T, the step limit of an episode; default: the env's registered limit (the Husky's is
    the paper's 400, PointMaze Medium 2000, Large 10000)"""
    env_kwargs: str = "{}"
    """JSON object of keyword arguments for gym.make, e.g. '{"goal": "fixed"}'"""

    # Trajectory lengths: CCE or a fixed-length baseline
    trajectory: Literal["cce", "fixed"] = "cce"
    """cce: K_c from the policy entropy (paper eq. 5); fixed: K = --fixed-length"""
    k0: int = 180
    """K_0, CCE's initial trajectory length (the paper uses 180 on even, 200 on uneven)"""
    alpha: float = 3200.0
    """CCE's sensitivity alpha >= k0: the trajectory length at the entropy floor"""
    entropy_floor: float | None = None
    """CCE measures entropy from this floor; default: the entropy at the log-std clamp,
    N * (LOG_STD_MIN + log(2 pi e) / 2) (SAC's entropy starts below 0)"""
    fixed_length: int = 300
    """K of --trajectory fixed (the paper's baselines: 200 and 300)"""
    probe_states: int = 256
    """the reported entropy is averaged over up to this many observations seen so far"""

    # Algorithm
    learning_rate: float = 3e-4
    """Adam step size of the actor (the paper's 3e-4 on the Husky)"""
    q_lr: float | None = None
    """Adam step size of the critics and the temperature; default: --learning-rate"""
    buffer_trajectories: int = 10
    """replay capacity in trajectories: it holds the last buffer_trajectories * K_c
    transitions (0: everything, i.e. the whole budget E * T)"""
    utd_ratio: float = 1.0
    """update-to-data ratio: gradient steps per new transition, taken at each boundary"""
    batch_size: int = 256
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
    learning_starts: int = 0
    """uniformly random actions for the first this many samples (updates still happen)"""
    init_log_std: float = -0.2
    """initial log-std of the pre-tanh Gaussian; -0.2 is about where the squashed policy's
    entropy peaks (nearly uniform on the box), so H_c can hardly rise above H_0"""
    hidden_sizes: tuple[int, ...] = (64, 128, 512, 128, 64)
    """hidden layer widths of the actor and of each critic (the paper's 64-128-512-128-64)"""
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
    """All argument validation of the script, in one place."""
    errors = []
    if not args.learning_rate > 0:
        errors.append(f"--learning-rate must be > 0, got {args.learning_rate}")
    if args.q_lr is not None and not args.q_lr > 0:
        errors.append(f"--q-lr must be > 0, got {args.q_lr}")
    if args.k0 < 1:
        errors.append(f"--k0 must be >= 1, got {args.k0}")
    if args.k0 > args.alpha:
        errors.append(f"--k0 ({args.k0}) must be <= --alpha ({args.alpha}): eq. 5 needs "
                      "alpha >= K_0")
    for flag in ("fixed_length", "total_episodes", "threads",
                 "summary_window", "batch_size", "policy_frequency",
                 "target_network_frequency", "probe_states"):
        if getattr(args, flag) < 1:
            errors.append(f"--{flag.replace('_', '-')} must be >= 1, got {getattr(args, flag)}")
    if min(args.buffer_trajectories, args.learning_starts) < 0:
        errors.append("--buffer-trajectories and --learning-starts must be >= 0")
    if not args.utd_ratio > 0:
        errors.append(f"--utd-ratio must be > 0, got {args.utd_ratio}")
    for flag in ("gamma", "tau"):
        if not 0.0 <= getattr(args, flag) <= 1.0:
            errors.append(f"--{flag} must lie in [0, 1], got {getattr(args, flag)}")
    if not LOG_STD_MIN < args.init_log_std < LOG_STD_MAX:
        errors.append(f"--init-log-std must lie in ({LOG_STD_MIN}, {LOG_STD_MAX}), got "
                      f"{args.init_log_std}")
    if args.ent_coef < 0 or args.sac_alpha < 0:
        errors.append("--ent-coef and --sac-alpha must be >= 0")
    if not args.hidden_sizes or min(args.hidden_sizes) < 1:
        errors.append(f"--hidden-sizes must be positive widths, got {args.hidden_sizes}")
    try:
        spec = gym.spec(env_name(args.env_id))
    except (gym.error.Error, ImportError) as error:
        errors.append(f"unknown --env-id {args.env_id!r}: {error}")
    else:
        if args.max_episode_steps is None and spec.max_episode_steps is None:
            errors.append(f"--env-id {args.env_id!r} registers no step limit: pass "
                          "--max-episode-steps (T)")
    if args.max_episode_steps is not None and args.max_episode_steps < 1:
        errors.append(f"--max-episode-steps must be >= 1, got {args.max_episode_steps}")
    try:
        if not isinstance(json.loads(args.env_kwargs), dict):
            raise ValueError("not an object")
    except ValueError as error:
        errors.append(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r} ({error})")
    if errors:
        raise ArgsError("; ".join(errors))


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


class SoftQNetwork(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        super().__init__()
        self.net = mlp([obs_dim + act_dim, *args.hidden_sizes, 1], args.activation, 1.0)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, actions], -1)).squeeze(-1)


class Actor(nn.Module):
    """tanh-squashed Gaussian over the normalised action box [-1, 1]^N."""

    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        super().__init__()
        self.trunk = mlp([obs_dim, *args.hidden_sizes], args.activation, None)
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
        std = log_std.exp()
        pre_tanh = mean + std * torch.randn_like(mean)
        action = torch.tanh(pre_tanh)
        log_prob = (-0.5 * ((pre_tanh - mean) / std) ** 2 - log_std
                    - 0.5 * np.log(2 * np.pi)).sum(-1)
        # log(1 - tanh(u)^2) = 2 * (log 2 - u - softplus(-2u)), stable for large |u|.
        log_prob -= (2 * (np.log(2) - pre_tanh - F.softplus(-2 * pre_tanh))).sum(-1)
        return action, log_prob

    def deterministic(self) -> nn.Sequential:
        """The mean path as one ``nn.Sequential`` (tanh applied by the checkpoint)."""
        return nn.Sequential(*self.trunk, self.fc_mean)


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

    actor = Actor(obs_dim, act_dim, args)
    qf1, qf2 = SoftQNetwork(obs_dim, act_dim, args), SoftQNetwork(obs_dim, act_dim, args)
    qf1_target, qf2_target = SoftQNetwork(obs_dim, act_dim, args), \
        SoftQNetwork(obs_dim, act_dim, args)
    qf1_target.load_state_dict(qf1.state_dict())
    qf2_target.load_state_dict(qf2.state_dict())
    q_optimizer = torch.optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=q_lr,
                                   fused=True)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=args.learning_rate, fused=True)
    target_entropy = -float(act_dim)
    log_alpha = torch.tensor(float(np.log(max(args.sac_alpha, 1e-8))), requires_grad=True)
    alpha_optimizer = torch.optim.Adam([log_alpha], lr=q_lr)
    sac_alpha = args.sac_alpha

    writer = SummaryWriter(str(run_dir))
    writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + "\n".join(
        f"|{key}|{value}|" for key, value in dataclasses.asdict(args).items()))

    # Append-only storage of every transition of the budget; the replay buffer is the window
    # [replay_start, stored) of it, whose length follows K_c (see the module docstring).
    budget = args.total_episodes * args.max_episode_steps
    obs_store = np.zeros((budget, obs_dim), dtype=np.float32)
    next_obs_store = np.zeros((budget, obs_dim), dtype=np.float32)
    act_store = np.zeros((budget, act_dim), dtype=np.float32)
    rew_store = np.zeros(budget, dtype=np.float32)
    term_store = np.zeros(budget, dtype=np.float32)
    stored, replay_start = 0, 0

    def policy_entropy() -> float:
        probe = obs_store[prober.integers(0, stored, size=min(args.probe_states, stored))]
        with torch.no_grad():
            mean, log_std = actor(torch.from_numpy(probe))
        return float(np.mean(tanh_gaussian_entropy(mean.numpy(), log_std.numpy(), seed=0)))

    history: dict[str, list[Any]] = {key: [] for key in EPISODE_KEYS}  # summary.json lists
    updates, gradient_steps = 0, 0
    initial_entropy: float | None = None
    start_time = time.time()
    bar = tqdm(range(args.total_episodes), desc="episodes", dynamic_ncols=True,
               disable=not (args.progress and sys.stderr.isatty()))
    for episode in bar:
        obs, info = env.reset(seed=args.seed if episode == 0 else None)
        k_c, h_c = info["trajectory_length"], info.get("policy_entropy")
        # CCE: the replay capacity follows the trajectory length in force.
        capacity = budget if args.buffer_trajectories == 0 else args.buffer_trajectories * k_c
        n = 0  # transitions since the previous trajectory boundary
        while True:
            obs_store[stored] = obs
            if stored < args.learning_starts:
                action = noise.uniform(-1.0, 1.0, act_dim).astype(np.float32)
            else:
                with torch.inference_mode():
                    mean, log_std = actor(torch.from_numpy(obs_store[stored]))
                action = np.tanh(mean.numpy() + np.exp(log_std.numpy())
                                 * noise.standard_normal(act_dim))
            act_store[stored] = action
            obs, reward, terminated, truncated, info = env.step(
                action_low + (act_store[stored] + 1.0) * action_half)
            next_obs_store[stored] = obs
            rew_store[stored] = float(reward)
            term_store[stored] = float(terminated)  # truncation and cuts still bootstrap
            stored += 1
            n += 1

            # CCE: one update (utd_ratio * n gradient steps) at every flagged step.
            if info["trajectory_boundary"]:
                if updates == 0:
                    initial_entropy = policy_entropy()
                    env.report_entropy(initial_entropy)  # CCE: H_0, the initial policy's
                replay_start = max(replay_start, stored - capacity)
                for _ in range(max(1, round(args.utd_ratio * n))):
                    gradient_steps += 1
                    idx = torch.from_numpy(sampler.integers(replay_start, stored,
                                                            size=args.batch_size))
                    b_obs, b_next_obs = torch.from_numpy(obs_store)[idx], \
                        torch.from_numpy(next_obs_store)[idx]
                    b_act = torch.from_numpy(act_store)[idx]
                    b_rew, b_term = torch.from_numpy(rew_store)[idx], \
                        torch.from_numpy(term_store)[idx]
                    temperature = sac_alpha + args.ent_coef
                    with torch.no_grad():
                        next_act, next_log_prob = actor.sample(b_next_obs)
                        min_q_next = torch.min(qf1_target(b_next_obs, next_act),
                                               qf2_target(b_next_obs, next_act))
                        min_q_next = min_q_next - temperature * next_log_prob
                        q_target = b_rew + (1 - b_term) * args.gamma * min_q_next
                    qf1_values, qf2_values = qf1(b_obs, b_act), qf2(b_obs, b_act)
                    qf1_loss = F.mse_loss(qf1_values, q_target)
                    qf2_loss = F.mse_loss(qf2_values, q_target)
                    qf_loss = qf1_loss + qf2_loss
                    q_optimizer.zero_grad()
                    qf_loss.backward()
                    q_optimizer.step()

                    if gradient_steps % args.policy_frequency == 0:
                        for _ in range(args.policy_frequency):
                            pi, log_pi = actor.sample(b_obs)
                            min_q_pi = torch.min(qf1(b_obs, pi), qf2(b_obs, pi))
                            actor_loss = ((sac_alpha + args.ent_coef) * log_pi - min_q_pi).mean()
                            actor_optimizer.zero_grad()
                            actor_loss.backward()
                            actor_optimizer.step()
                            if args.autotune:
                                alpha_loss = (-log_alpha.exp()
                                              * (log_pi.detach() + target_entropy)).mean()
                                alpha_optimizer.zero_grad()
                                alpha_loss.backward()
                                alpha_optimizer.step()
                                sac_alpha = log_alpha.exp().item()

                    if gradient_steps % args.target_network_frequency == 0:
                        with torch.no_grad():
                            for net, target in ((qf1, qf1_target), (qf2, qf2_target)):
                                for param, target_param in zip(net.parameters(),
                                                               target.parameters(), strict=True):
                                    target_param.lerp_(param, args.tau)
                updates += 1
                n = 0
                new_entropy = policy_entropy()
                env.report_entropy(new_entropy)  # CCE: the next episode's K_c follows it
                step = env.samples_used
                writer.add_scalar("losses/qf1_values", qf1_values.mean().item(), step)
                writer.add_scalar("losses/qf1_loss", qf1_loss.item(), step)
                writer.add_scalar("losses/qf2_loss", qf2_loss.item(), step)
                writer.add_scalar("losses/qf_loss", qf_loss.item() / 2.0, step)
                if gradient_steps >= args.policy_frequency:
                    writer.add_scalar("losses/actor_loss", actor_loss.item(), step)
                writer.add_scalar("losses/alpha", sac_alpha, step)
                writer.add_scalar("losses/entropy", new_entropy, step)
                writer.add_scalar("cce/replay_size", stored - replay_start, step)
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
        writer.add_scalar("cce/samples_used", step, step)
        writer.add_scalar("cce/budget_saved", env.budget_saved, step)
        bar.set_postfix(ret=f"{episode_return:.2f}", K=k_c, saved=f"{env.budget_saved:.1%}",
                        refresh=False)

    summary = build_summary(
        algo="sac", args=dataclasses.asdict(args), per_episode=history,
        samples_used=env.samples_used, budget=budget, updates=updates,
        trajectories=env.trajectories_completed, wall_time_s=time.time() - start_time,
        initial_entropy=initial_entropy, entropy_floor=cce_entropy_floor(args, act_dim),
        last_n=args.summary_window,
    )
    write_summary(run_dir, summary)
    if args.save_model:
        state = {f"{name}.{key}": value for name, net in (
            ("actor", actor), ("qf1", qf1), ("qf2", qf2), ("qf1_target", qf1_target),
            ("qf2_target", qf2_target)) for key, value in net.state_dict().items()}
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
