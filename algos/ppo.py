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

The policy is a Gaussian with a state-independent log-std over actions normalised to
[-1, 1] (the env receives ``low + (clip(u, -1, 1) + 1) / 2 * (high - low)``). Values and
log-probabilities of the rollout are computed in one batch at update time (the parameters
do not change during a rollout, so this equals computing them per step, only faster).
CleanRL's ppo_continuous_action settings, for like-for-like comparisons::

    --hidden-sizes 64 64 --activation tanh --learning-rate 3e-4 --anneal-lr
    --trajectory fixed --fixed-length 2048 --num-minibatches 32 --update-epochs 10
    --normalize-obs --normalize-reward   (and, on Pendulum-v1, --max-episode-steps 2048 so
                                           that a rollout spans 2048 steps of one episode)

Usage: ``python algos/ppo.py --help``; outputs: see ``cce_wrappers/checkpoint.py``.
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

from cce_wrappers import (
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    diagonal_gaussian_entropy,
)
from cce_wrappers.checkpoint import (
    EPISODE_KEYS,
    build_summary,
    episode_success,
    save_policy,
    summary_line,
    write_summary,
)


@dataclass
class Args:
    exp_name: str = "ppo"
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
    normalize_obs: bool = False
    """normalise observations with running statistics, clipped to [-10, 10] (CleanRL: on)"""
    normalize_reward: bool = False
    """scale rewards by a running return std, clipped to [-10, 10] (CleanRL: on)"""

    # Trajectory lengths: CCE or a fixed-length baseline
    trajectory: Literal["cce", "fixed"] = "cce"
    """cce: K_c from the policy entropy (paper eq. 5); fixed: K = --fixed-length"""
    k0: int = 180
    """K_0, CCE's initial trajectory length (the paper uses 180 on even, 200 on uneven)"""
    alpha: float = 3200.0
    """CCE's sensitivity alpha >= k0: the trajectory length at the entropy floor"""
    entropy_floor: float = 0.0
    """CCE measures entropy from this floor, K_c = round(alpha - (H_c - floor) /
    (H_0 - floor) * (alpha - k0)); H_0 must exceed it (0 is the paper's eq. 5)"""
    fixed_length: int = 300
    """K of --trajectory fixed (the paper's baselines: 200 and 300)"""

    # Algorithm
    learning_rate: float = 5e-4
    """Adam step size (the paper's 5e-4 on the Husky; CleanRL: 3e-4)"""
    anneal_lr: bool = False
    """decay the learning rate linearly to 0 over the episodes (CleanRL: on)"""
    gamma: float = 0.99
    """discount factor"""
    gae_lambda: float = 0.95
    """lambda of generalised advantage estimation"""
    update_epochs: int = 10
    """epochs over each trajectory"""
    num_minibatches: int = 4
    """minibatches per epoch (at most one per transition; CleanRL: 32 of a 2048 rollout)"""
    norm_adv: bool = True
    """normalise the advantages over the trajectory"""
    clip_coef: float = 0.2
    """surrogate clipping coefficient"""
    clip_vloss: bool = True
    """clip the value loss like the policy ratio"""
    ent_coef: float = 0.0
    """entropy bonus coefficient; > 0 gives the 'fixed + max entropy' baseline"""
    vf_coef: float = 0.5
    """value loss coefficient"""
    max_grad_norm: float = 0.5
    """clip the global gradient norm to this value (0: no clipping)"""
    target_kl: float | None = None
    """stop a trajectory's epochs early once the approximate KL exceeds this"""
    hidden_sizes: tuple[int, ...] = (64, 128, 512, 128, 64)
    """hidden layer widths of the actor and of the critic (the paper's 64-128-512-128-64)"""
    activation: Literal["relu", "tanh"] = "relu"
    """activation between the hidden layers (the paper: ReLU; CleanRL: tanh)"""
    init_log_std: float = 0.0
    """initial log standard deviation of the Gaussian policy (normalised action units)"""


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
    if args.k0 < 1:
        errors.append(f"--k0 must be >= 1, got {args.k0}")
    if args.k0 > args.alpha:
        errors.append(f"--k0 ({args.k0}) must be <= --alpha ({args.alpha}): eq. 5 needs "
                      "alpha >= K_0")
    for flag in ("fixed_length", "total_episodes", "threads",
                 "summary_window", "update_epochs", "num_minibatches"):
        if getattr(args, flag) < 1:
            errors.append(f"--{flag.replace('_', '-')} must be >= 1, got {getattr(args, flag)}")
    for flag in ("gamma", "gae_lambda"):
        if not 0.0 <= getattr(args, flag) <= 1.0:
            errors.append(f"--{flag.replace('_', '-')} must lie in [0, 1], got "
                          f"{getattr(args, flag)}")
    if min(args.ent_coef, args.vf_coef, args.max_grad_norm, args.clip_coef) < 0:
        errors.append("--ent-coef, --vf-coef, --max-grad-norm and --clip-coef must be >= 0")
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
    if args.normalize_reward:
        env = gym.wrappers.NormalizeReward(env, gamma=args.gamma)
        env = gym.wrappers.TransformReward(env, lambda reward: np.clip(reward, -10, 10))
    # CCE: the outermost wrapper chooses the trajectory lengths and flags the boundaries.
    if args.trajectory == "cce":
        env = ConfidenceControlledExploration(
            env, k0=args.k0, alpha=args.alpha, entropy_floor=args.entropy_floor,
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


def mlp(sizes: list[int], activation: str, out_std: float) -> nn.Sequential:
    """Linear layers of the given sizes with ``activation`` between them."""
    act = {"relu": nn.ReLU, "tanh": nn.Tanh}[activation]
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
        last = i == len(sizes) - 2
        layers.append(layer_init(nn.Linear(fan_in, fan_out), std=out_std if last else np.sqrt(2)))
        if not last:
            layers.append(act())
    return nn.Sequential(*layers)


LOG_SQRT_2PI = float(0.5 * np.log(2 * np.pi))


class Agent(nn.Module):
    """Critic MLP; Gaussian actor: an MLP mean and a state-independent log-std."""

    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        super().__init__()
        self.critic = mlp([obs_dim, *args.hidden_sizes, 1], args.activation, 1.0)
        self.actor_mean = mlp([obs_dim, *args.hidden_sizes, act_dim], args.activation, 0.01)
        self.actor_logstd = nn.Parameter(torch.full((act_dim,), float(args.init_log_std)))

    def get_value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        mean, log_std = self.actor_mean(obs), self.actor_logstd
        return (-0.5 * ((actions - mean) / log_std.exp()) ** 2 - log_std - LOG_SQRT_2PI).sum(-1)

    def entropy(self) -> torch.Tensor:
        return self.actor_logstd.sum() + 0.5 * self.actor_logstd.numel() * np.log(2 * np.pi * np.e)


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

    writer = SummaryWriter(str(run_dir))
    writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + "\n".join(
        f"|{key}|{value}|" for key, value in dataclasses.asdict(args).items()))

    obs_buf = np.zeros((T + 1, obs_dim), dtype=np.float32)  # + the bootstrap observation
    act_buf = np.zeros((T, act_dim), dtype=np.float32)
    rew_buf = np.zeros(T, dtype=np.float64)
    std = np.exp(agent.actor_logstd.detach().numpy())
    history: dict[str, list[Any]] = {key: [] for key in EPISODE_KEYS}  # summary.json lists
    updates = 0
    # CCE: the initial policy's entropy is H_0 (the first report); the first episode uses K_0.
    initial_entropy = float(diagonal_gaussian_entropy(agent.actor_logstd.detach()))
    env.report_entropy(initial_entropy)

    start_time = time.time()
    bar = tqdm(range(args.total_episodes), desc="episodes", dynamic_ncols=True,
               disable=not (args.progress and sys.stderr.isatty()))
    for episode in bar:
        if args.anneal_lr:
            optimizer.param_groups[0]["lr"] = (1.0 - episode / args.total_episodes) * \
                args.learning_rate
        obs, info = env.reset(seed=args.seed if episode == 0 else None)
        k_c, h_c = info["trajectory_length"], info.get("policy_entropy")
        n = 0  # transitions since the previous trajectory boundary
        while True:
            obs_buf[n] = obs
            with torch.inference_mode():
                mean = agent.actor_mean(torch.from_numpy(obs_buf[n])).numpy()
            act_buf[n] = mean + std * noise.standard_normal(act_dim)
            env_action = action_low + (np.clip(act_buf[n], -1.0, 1.0) + 1.0) * action_half
            obs, reward, terminated, truncated, info = env.step(env_action)
            rew_buf[n] = float(reward)
            n += 1

            # CCE: one update at every flagged step, on the n transitions since the last.
            if info["trajectory_boundary"]:
                obs_buf[n] = obs  # s_next: bootstrapped unless the episode terminated
                b_obs = torch.from_numpy(obs_buf[:n])
                b_actions = torch.from_numpy(act_buf[:n])
                with torch.no_grad():
                    values = agent.get_value(torch.from_numpy(obs_buf[:n + 1])).numpy()
                    b_logprobs = agent.log_prob(b_obs, b_actions)
                next_value = 0.0 if terminated else float(values[n])
                advantages = gae(rew_buf[:n], values[:n], next_value, args.gamma,
                                 args.gae_lambda)
                returns = advantages + values[:n]
                if args.norm_adv:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                b_advantages = torch.from_numpy(advantages).float()
                b_returns = torch.from_numpy(returns).float()
                b_values = torch.from_numpy(values[:n]).float()

                indices = np.arange(n)
                clipfracs = []
                for _epoch in range(args.update_epochs):
                    shuffle.shuffle(indices)
                    for mb in np.array_split(indices, min(args.num_minibatches, n)):
                        mb = torch.from_numpy(mb)
                        newlogprob = agent.log_prob(b_obs[mb], b_actions[mb])
                        newvalue = agent.get_value(b_obs[mb])
                        logratio = newlogprob - b_logprobs[mb]
                        ratio = logratio.exp()
                        with torch.no_grad():
                            approx_kl = ((ratio - 1) - logratio).mean()
                            clipfracs.append(((ratio - 1.0).abs() > args.clip_coef).float()
                                             .mean().item())
                        mb_advantages = b_advantages[mb]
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
                        entropy = agent.entropy()
                        loss = pg_loss - args.ent_coef * entropy + v_loss * args.vf_coef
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
                std = np.exp(agent.actor_logstd.detach().numpy())
                new_entropy = float(diagonal_gaussian_entropy(agent.actor_logstd.detach()))
                env.report_entropy(new_entropy)  # CCE: the next episode's K_c follows it
                step = env.samples_used
                writer.add_scalar("charts/learning_rate", optimizer.param_groups[0]["lr"], step)
                writer.add_scalar("losses/value_loss", v_loss.item(), step)
                writer.add_scalar("losses/policy_loss", pg_loss.item(), step)
                writer.add_scalar("losses/entropy", new_entropy, step)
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
        writer.add_scalar("cce/samples_used", step, step)
        writer.add_scalar("cce/budget_saved", env.budget_saved, step)
        bar.set_postfix(ret=f"{episode_return:.2f}", K=k_c, saved=f"{env.budget_saved:.1%}",
                        refresh=False)

    summary = build_summary(
        algo="ppo", args=dataclasses.asdict(args), per_episode=history,
        samples_used=env.samples_used, budget=args.total_episodes * T, updates=updates,
        trajectories=env.trajectories_completed, wall_time_s=time.time() - start_time,
        initial_entropy=initial_entropy, entropy_floor=args.entropy_floor,
        last_n=args.summary_window,
    )
    write_summary(run_dir, summary)
    if args.save_model:
        obs_normalization = None
        if args.normalize_obs:
            wrapper = env
            while not isinstance(wrapper, gym.wrappers.NormalizeObservation):
                wrapper = wrapper.env
            obs_normalization = {"mean": wrapper.obs_rms.mean, "var": wrapper.obs_rms.var,
                                 "epsilon": wrapper.epsilon, "clip": 10.0}
        save_policy(
            run_dir, agent.actor_mean, algo="ppo", env_id=args.env_id,
            observation_shape=env.observation_space.shape, action_low=env.action_space.low,
            action_high=env.action_space.high, activation=args.activation, squash="clip",
            args=dataclasses.asdict(args), obs_normalization=obs_normalization,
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
