"""PPO whose rollouts are the trajectories of Confidence-Controlled Exploration.

Patel et al., "Confidence-Controlled Exploration" (arXiv 2306.06192), Algorithm 1, with PPO
as the update. The outermost wrapper, ``ConfidenceControlledExploration``
(``FixedTrajectoryLength`` for the fixed-K baselines), flags the K-th step of every
trajectory and the last step of every episode. The rollout buffer is the variable-length
trajectory between two flags ("PPO adaptively changes the size of its buffer" with K_c): at
every flag the script runs ``--update-epochs`` epochs of clipped-surrogate minibatch updates
on exactly those transitions. The policy, its entropy and the probe states are REINFORCE's
(docs/scripts/reinforce.md). The CCE lines are marked ``# CCE:``.

Where it differs from CleanRL's PPO: a trajectory cut at K_c or truncated at T bootstraps
from V(s_next); every epoch splits the trajectory into minibatches of ``--minibatch-size``,
so the work per sample does not depend on K; no policy step is taken while every reward seen
is one value; advantages are divided by a running std. CleanRL's ppo_continuous_action settings::

    --hidden-sizes 64 64 --activation tanh --learning-rate 3e-4 --anneal-lr
    --trajectory fixed --fixed-length 2048 --minibatch-size 64 --update-epochs 10
    --normalize-obs --normalize-reward --clip-vloss --norm-adv minibatch
    --no-skip-no-signal --policy-std parameter --init-log-std 0

The paper's Husky settings: ``--env-id cce/HuskyEven-v0 --hidden-sizes 64 128 512 128 64
--activation relu --learning-rate 5e-4 --k0 180 --alpha 3200 --entropy-floor 0``.
Why each choice, with its evidence: docs/scripts/ppo.md. Usage: ``python -m algos.ppo --help``
(or ``python algos/ppo.py``); outputs: docs/api/formats.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
import torch
import torch.nn as nn

from cce_experiments import training
from cce_wrappers import (
    POLICY_ENTROPY,
    TRAJECTORY_BOUNDARY,
    TRAJECTORY_LENGTH,
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    ReservoirProbeStates,
)


@dataclass
class Args(training.RunArgs):
    exp_name: str = "ppo"
    """the name of this experiment (part of the default run name)"""
    normalize_obs: bool = True
    """normalise observations with running statistics, clipped to [-10, 10] (CleanRL: on)"""
    normalize_reward: bool = True
    """scale rewards by a running std of the discounted return, clipped to [-10, 10]
    (CleanRL: on); the no-signal rule sees the raw rewards"""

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
    """transitions per minibatch (CleanRL: 2048 / 32 = 64)"""
    norm_adv: Literal["running", "minibatch", "none"] = "running"
    """divide the advantages by the running std of all informative advantages so far;
    centre and scale them per minibatch (CleanRL); or neither"""
    skip_no_signal: bool = True
    """skip the policy step while every reward seen so far is one value"""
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
    """the log-std: an output of the policy network per state (the paper's), or one
    state-independent parameter (CleanRL's)"""
    init_log_std: float = 0.4
    """initial log-std in every state; at 0.4 the clipped Gaussian's entropy peaks, so H_0
    is the largest entropy the policy can have (CleanRL: 0)"""


def check_args(args: Args) -> None:
    """Every flag, the run folder and the env, before any work (``training.ArgChecks``)."""
    checks = training.ArgChecks(args)
    checks.each(("update_epochs", "minibatch_size"), lambda value: value >= 1, ">= 1")
    checks.each(("gamma", "gae_lambda"), lambda value: 0.0 <= value <= 1.0, "in [0, 1]")
    checks.each(("ent_coef", "vf_coef", "max_grad_norm", "clip_coef"),
                lambda value: value >= 0, ">= 0")
    if args.target_kl is not None:
        checks.check("target_kl", args.target_kl >= 0, ">= 0")
    checks.finish(training.clipped_initial_entropy)


def make_env(args: Args) -> ConfidenceControlledExploration | FixedTrajectoryLength:
    env = training.make_base_env(args)
    if args.normalize_obs:
        env = training.normalize_observations(env)
    # CCE: the outermost wrapper chooses the trajectory lengths and flags the boundaries.
    if args.trajectory == "cce":
        k0, alpha = training.cce_schedule(args)  # by default from T: T // 10 and 2 T
        env = ConfidenceControlledExploration(
            env, k0=k0, alpha=alpha, max_episode_steps=args.max_episode_steps,
            entropy_floor=training.cce_entropy_floor(args, env.action_space.shape[0]))
    else:
        env = FixedTrajectoryLength(env, k=args.fixed_length,
                                    max_episode_steps=args.max_episode_steps)
    return training.seed_spaces(env, args.seed)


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


class Agent(training.ClippedGaussianPolicy):
    """The clipped Gaussian policy and a critic MLP."""

    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        super().__init__(obs_dim, act_dim, args,
                         critic=training.mlp([obs_dim, *args.hidden_sizes, 1], args.activation,
                                             1.0))

    def get_value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)


class Batch(NamedTuple):
    """One trajectory, as the update reads it."""

    obs: torch.Tensor
    actions: torch.Tensor
    logprobs: torch.Tensor  # of the actions under the policy that took them
    advantages: torch.Tensor
    returns: torch.Tensor
    values: torch.Tensor


def ppo_loss(agent: Agent, batch: Batch, mb: torch.Tensor, policy_weight: float,
             args: Args) -> tuple[torch.Tensor, dict[str, torch.Tensor | float]]:
    """The loss of minibatch ``mb``: clipped surrogate (times ``policy_weight``, 0 on no
    signal), value loss and entropy bonus; and its parts, for logging."""
    newlogprob, new_log_std = agent.log_prob(batch.obs[mb], batch.actions[mb])
    newvalue = agent.get_value(batch.obs[mb])
    logratio = newlogprob - batch.logprobs[mb]
    ratio = logratio.exp()
    with torch.no_grad():
        approx_kl = ((ratio - 1) - logratio).mean()
        clipfrac = ((ratio - 1.0).abs() > args.clip_coef).float().mean().item()
    mb_advantages = batch.advantages[mb]
    if args.norm_adv == "minibatch" and len(mb) > 1:
        mb_advantages = (mb_advantages - mb_advantages.mean()) / (mb_advantages.std() + 1e-8)
    pg_loss = torch.max(
        -mb_advantages * ratio,
        -mb_advantages * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef),
    ).mean()
    if args.clip_vloss:
        v_clipped = batch.values[mb] + torch.clamp(newvalue - batch.values[mb], -args.clip_coef,
                                                   args.clip_coef)
        v_loss = 0.5 * torch.max((newvalue - batch.returns[mb]) ** 2,
                                 (v_clipped - batch.returns[mb]) ** 2).mean()
    else:
        v_loss = 0.5 * ((newvalue - batch.returns[mb]) ** 2).mean()
    # Gaussian entropy of the unclipped policy: the max-entropy bonus.
    entropy = (new_log_std + 0.5 * np.log(2 * np.pi * np.e)).sum(-1).mean()
    loss = policy_weight * pg_loss - args.ent_coef * entropy + v_loss * args.vf_coef
    return loss, {"policy_loss": pg_loss.detach(), "value_loss": v_loss.detach(),
                  "approx_kl": approx_kl, "clipfrac": clipfrac}


def update(agent: Agent, optimizer: torch.optim.Optimizer, obs: np.ndarray,
           actions: np.ndarray, rewards: np.ndarray, terminated: bool, policy_weight: float,
           advantage_stats: training.RunningVariance, args: Args,
           shuffle: np.random.Generator) -> dict[str, float]:
    """PPO's update at a trajectory boundary, from its ``n`` transitions (``obs`` holds
    n + 1 observations: the last is s_next, bootstrapped unless the episode ``terminated``):
    ``--update-epochs`` epochs of minibatch steps; the numbers to log."""
    n = len(rewards)
    b_obs, b_actions = torch.from_numpy(obs[:n]), torch.from_numpy(actions)
    # Values and log-probabilities in one batch: the parameters did not change during the
    # rollout, so this equals computing them per step, only faster.
    with torch.no_grad():
        values = agent.get_value(torch.from_numpy(obs)).numpy()
        b_logprobs = agent.log_prob(b_obs, b_actions)[0]
    next_value = 0.0 if terminated else float(values[n])
    advantages = gae(rewards, values[:n], next_value, args.gamma, args.gae_lambda)
    returns = advantages + values[:n]
    if args.norm_adv == "running" and policy_weight:
        advantage_stats.update(advantages)  # informative advantages only
        advantages = advantages / (np.sqrt(advantage_stats.var) + 1e-8)
    batch = Batch(b_obs, b_actions, b_logprobs, torch.from_numpy(advantages).float(),
                  torch.from_numpy(returns).float(), torch.from_numpy(values[:n]).float())

    indices = np.arange(n)
    clipfracs = []
    for _epoch in range(args.update_epochs):
        shuffle.shuffle(indices)
        for first in range(0, n, args.minibatch_size):
            mb = torch.from_numpy(indices[first:first + args.minibatch_size])
            loss, parts = ppo_loss(agent, batch, mb, policy_weight, args)
            clipfracs.append(parts["clipfrac"])
            optimizer.zero_grad()
            loss.backward()
            if args.max_grad_norm > 0:
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
            optimizer.step()
        if args.target_kl is not None and float(parts["approx_kl"]) > args.target_kl:
            break
    var_y = float(np.var(returns))
    explained_var = np.nan if var_y == 0 else 1 - np.var(returns - values[:n]) / var_y
    return {"value_loss": float(parts["value_loss"]), "policy_loss": float(parts["policy_loss"]),
            "signal": policy_weight, "approx_kl": float(parts["approx_kl"]),
            "clipfrac": float(np.mean(clipfracs)), "explained_variance": explained_var}


def main(args: Args) -> dict[str, Any]:
    check_args(args)
    args, run_dir = training.prepare_run(args)
    training.seed_everything(args)
    noise = np.random.default_rng(args.seed)
    shuffle = np.random.default_rng(args.seed + 1)

    env = make_env(args)
    obs_dim = int(np.prod(env.observation_space.shape))
    act_dim = int(np.prod(env.action_space.shape))
    action_low, action_half = training.action_scale(env.action_space)
    agent = Agent(obs_dim, act_dim, args)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5, fused=True)
    # CCE: the wrapper measures the policy's entropy over a reservoir of the states seen, at
    # every episode start (pull protocol); the first measurement is H_0.
    env.set_entropy_probe(agent.entropy_at, states=ReservoirProbeStates(seed=args.seed))

    log = training.RunLog(run_dir, args)
    T = args.max_episode_steps
    obs_buf = np.zeros((T + 1, obs_dim), dtype=np.float32)  # + the bootstrap observation
    act_buf = np.zeros((T, act_dim), dtype=np.float32)
    rew_buf = np.zeros(T, dtype=np.float64)  # as learned from (scaled if --normalize-reward)
    raw_rew_buf = np.zeros(T, dtype=np.float64)
    return_stats, discounted_return = training.RunningVariance(), 0.0  # --normalize-reward
    advantage_stats, signal = training.RunningVariance(), training.RewardSignal()
    updates = 0
    initial_entropy: float | None = None
    for episode in log.episodes():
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
                # No update on no signal: while every raw reward is one value, only the
                # critic trains (the advantages carry no information about the actions).
                policy_weight = 1.0 if signal.update(raw_rew_buf[:n]) or \
                    not args.skip_no_signal else 0.0
                stats = update(agent, optimizer, obs_buf[:n + 1], act_buf[:n], rew_buf[:n],
                               bool(terminated), policy_weight, advantage_stats, args, shuffle)
                updates += 1
                n = 0
                log.scalar("charts/learning_rate", optimizer.param_groups[0]["lr"],
                           env.samples_used)
                for key, value in stats.items():
                    log.scalar(f"losses/{key}", value, env.samples_used)
                log.scalar("cce/updates", updates, env.samples_used)
            if terminated or truncated:
                break
        log.end_episode(env, info, k_c, h_c)
        if h_c is not None:
            log.scalar("losses/entropy", h_c, env.samples_used)

    return log.finish(env, algo="ppo", updates=updates, initial_entropy=initial_entropy,
                      entropy_floor=training.cce_entropy_floor(args, act_dim),
                      policy=agent.checkpoint(env))


if __name__ == "__main__":
    training.command_line(main, Args, __file__)
