"""PPO whose rollouts are the trajectories of Confidence-Controlled Exploration.

Patel et al., "Confidence-Controlled Exploration" (arXiv 2306.06192), Algorithm 1, with PPO
as the update. The outermost wrapper (CCE, or a fixed or random K) flags the K-th step of
every trajectory and, by default, the last step of every episode; at every flag the script
runs ``--update-epochs`` epochs of clipped-surrogate minibatch updates on exactly the
transitions since the last ("PPO adaptively changes the size of its buffer" with K_c).
``--num-envs N``: K_c steps of N sub-envs. Box actions get REINFORCE's clipped Gaussian
policy, Discrete ones a categorical one. The CCE lines are marked ``# CCE:``.

Where it differs from CleanRL's PPO: a trajectory cut at K_c or truncated at T bootstraps
from V(s_next); every epoch splits the trajectory into minibatches of ``--minibatch-size``,
so the work per sample does not depend on K; no policy step is taken while every reward seen
is one value; advantages are divided by a running std. CleanRL's ppo_continuous_action settings::

    --hidden-sizes 64 64 --activation tanh --learning-rate 3e-4 --anneal-lr
    --trajectory fixed --fixed-length 2048 --no-boundary-at-episode-end
    --minibatch-size 64 --update-epochs 10 --normalize-obs --normalize-reward
    --clip-vloss --norm-adv minibatch --no-skip-no-signal --policy-std parameter
    --init-log-std 0

The paper's Husky settings: ``--env-id cce/HuskyEven-v0 --hidden-sizes 64 128 512 128 64
--activation relu --learning-rate 5e-4 --k0 180 --alpha 3200 --entropy-floor 0``.
Why each choice: docs/scripts/ppo.md. Usage: ``python -m algos.ppo --help``; outputs:
docs/api/formats.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn

from cce_experiments import training
from cce_wrappers import ReservoirProbeStates, categorical_entropy, check_wrapper_order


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
    """Box actions: the log-std is an output of the policy network per state (the paper's),
    or one state-independent parameter (CleanRL's)"""
    init_log_std: float = 0.4
    """Box actions: the initial log-std in every state; at 0.4 the clipped Gaussian's
    entropy peaks, so H_0 is the largest entropy the policy can have (CleanRL: 0)"""


def check_args(args: Args) -> None:
    """Every flag, the run folder and the env, before any work (``training.ArgChecks``)."""
    checks = training.ArgChecks(args)
    checks.each(("update_epochs", "minibatch_size"), lambda value: value >= 1, ">= 1")
    checks.each(("gamma", "gae_lambda"), lambda value: 0.0 <= value <= 1.0, "in [0, 1]")
    checks.each(("ent_coef", "vf_coef", "max_grad_norm", "clip_coef"),
                lambda value: value >= 0, ">= 0")
    if args.target_kl is not None:
        checks.check("target_kl", args.target_kl >= 0, ">= 0")
    checks.finish(training.clipped_initial_entropy, discrete_actions=True)


def make_env(args: Args) -> Any:
    env = training.base_env(args, normalize_obs=args.normalize_obs)
    # CCE: the outermost wrapper chooses the trajectory lengths and flags the boundaries.
    return training.seed_spaces(training.boundary_wrapper(env, args), args.seed)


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

    def logprob_entropy(self, obs: torch.Tensor, actions: torch.Tensor
                        ) -> tuple[torch.Tensor, torch.Tensor]:
        """log pi(a|s), and the Gaussian entropy of the unclipped policy (the bonus's)."""
        logprob, log_std = self.log_prob(obs, actions)
        return logprob, (log_std + 0.5 * np.log(2 * np.pi * np.e)).sum(-1)


class CategoricalAgent(nn.Module):
    """For a Discrete action space: a categorical policy, an MLP from the observation to the
    logits (CleanRL's ppo.py), and a critic MLP."""

    def __init__(self, obs_dim: int, num_actions: int, args: Args) -> None:
        super().__init__()
        self.critic = training.mlp([obs_dim, *args.hidden_sizes, 1], args.activation, 1.0)
        self.actor = training.mlp([obs_dim, *args.hidden_sizes, num_actions], args.activation,
                                  0.01)

    @property
    def device(self) -> torch.device:
        return self.actor[0].weight.device

    def get_value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)

    def logprob_entropy(self, obs: torch.Tensor, actions: torch.Tensor
                        ) -> tuple[torch.Tensor, torch.Tensor]:
        log_probs = torch.log_softmax(self.actor(obs), -1)
        return (log_probs.gather(-1, actions.long().unsqueeze(-1)).squeeze(-1),
                -(log_probs.exp() * log_probs).sum(-1))

    def sample(self, obs: np.ndarray, noise: np.random.Generator) -> np.ndarray:
        """Actions at ``obs`` by the inverse CDF of ``noise``'s uniform draws."""
        with torch.inference_mode():
            probs = torch.softmax(self.actor(torch.from_numpy(obs).to(self.device)), -1)
        cdf = np.cumsum(probs.cpu().numpy(), -1)
        draws = noise.random(cdf.shape[:-1])[..., None]
        return np.minimum((cdf < draws).sum(-1), cdf.shape[-1] - 1)

    def entropy_at(self, obs: np.ndarray) -> np.ndarray:
        """Per-state entropy of the action distribution (the CCE probe)."""
        with torch.no_grad():
            logits = self.actor(torch.as_tensor(obs, dtype=torch.float32, device=self.device))
        return np.asarray(categorical_entropy(logits.cpu().numpy()))

    def checkpoint(self, env: Any) -> dict[str, Any]:
        """The deterministic policy: the action of the largest logit."""
        return {"actor": self.actor, "squash": "argmax",
                "obs_normalization": training.observation_statistics(env),
                "agent_state_dict": self.state_dict()}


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
    newlogprob, entropy = agent.logprob_entropy(batch.obs[mb], batch.actions[mb])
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
    # The max-entropy bonus (a Gaussian policy: the entropy of the unclipped Gaussian).
    loss = policy_weight * pg_loss - args.ent_coef * entropy.mean() + v_loss * args.vf_coef
    return loss, {"policy_loss": pg_loss.detach(), "value_loss": v_loss.detach(),
                  "approx_kl": approx_kl, "clipfrac": clipfrac}


def advantages_of(rollout: training.Rollout, values: np.ndarray, args: Args) -> np.ndarray:
    """GAE of every transition, step-major: each segment of the rollout (a sub-env's steps
    inside one episode) bootstraps from V(s_next) unless its episode terminated."""
    grid = values[:rollout.n * rollout.num_envs].reshape(rollout.n, rollout.num_envs)
    advantages = np.empty(grid.shape)
    for env, start, stop, bootstrap in rollout.segments():
        next_value = 0.0 if bootstrap is None else float(values[bootstrap])
        advantages[start:stop, env] = gae(rollout.rewards[start:stop, env],
                                          grid[start:stop, env], next_value, args.gamma,
                                          args.gae_lambda)
    return advantages.reshape(-1)


def update(agent: Agent | CategoricalAgent, optimizer: torch.optim.Optimizer,
           rollout: training.Rollout, policy_weight: float,
           advantage_stats: training.RunningVariance, args: Args,
           shuffle: np.random.Generator) -> dict[str, float]:
    """PPO's update at a trajectory boundary, from the ``n = N x K`` transitions of the
    rollout: ``--update-epochs`` epochs of minibatch steps; the numbers to log."""
    n, device = rollout.n * rollout.num_envs, agent.device
    inputs = torch.from_numpy(rollout.value_inputs()).to(device)
    b_obs = inputs[:n]
    b_actions = torch.from_numpy(rollout.flat(rollout.actions)).to(device)
    # Values and log-probabilities in one batch: the parameters did not change during the
    # rollout, so this equals computing them per step, only faster.
    with torch.no_grad():
        values = agent.get_value(inputs).cpu().numpy()
        b_logprobs = agent.logprob_entropy(b_obs, b_actions)[0]
    advantages = advantages_of(rollout, values, args)
    returns = advantages + values[:n]
    if args.norm_adv == "running" and policy_weight:
        advantage_stats.update(advantages)  # informative advantages only
        advantages = advantages / (np.sqrt(advantage_stats.var) + 1e-8)
    batch = Batch(b_obs, b_actions, b_logprobs, *(torch.from_numpy(array).float().to(device)
                                                  for array in (advantages, returns,
                                                                values[:n])))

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


class RewardScale:
    """--normalize-reward, as gymnasium's NormalizeReward: rewards divided by a running std
    of each sub-env's discounted return, clipped to [-10, 10]."""

    def __init__(self, gamma: float, num_envs: int) -> None:
        self.gamma, self.stats, self.returns = gamma, training.RunningVariance(), \
            np.zeros(num_envs)

    def __call__(self, step: training.Step) -> np.ndarray:
        self.returns = self.returns * self.gamma + step.reward
        self.stats.update(self.returns)
        scaled = np.clip(step.reward / np.sqrt(self.stats.var + 1e-8), -10.0, 10.0)
        self.returns[step.ended] = 0.0
        return scaled


def main(args: Args) -> dict[str, Any]:
    check_args(args)
    args, run_dir = training.prepare_run(args)
    device = training.seed_everything(args)
    noise = np.random.default_rng(args.seed)
    shuffle = np.random.default_rng(args.seed + 1)

    env = make_env(args)
    observation_space, action_space = training.single_spaces(env)
    obs_dim = int(np.prod(observation_space.shape))
    discrete = isinstance(action_space, gym.spaces.Discrete)
    agent = (CategoricalAgent(obs_dim, int(action_space.n), args) if discrete else
             Agent(obs_dim, int(np.prod(action_space.shape)), args)).to(device)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5, fused=True)
    # CCE: the wrapper measures the policy's entropy over a reservoir of the states seen, at
    # every trajectory's first step (pull protocol); the first measurement is H_0.
    env.set_entropy_probe(agent.entropy_at, states=ReservoirProbeStates(seed=args.seed))
    check_wrapper_order(env)  # CCE: TimeLimit inside, normalisation inside a probed wrapper

    log = training.RunLog(run_dir, args)
    runner = training.Runner(env, args, log)
    rollout = runner.rollout(obs_dim, action_space.shape, np.int64 if discrete else np.float32)
    to_env = training.action_map(action_space)
    scale = RewardScale(args.gamma, runner.num_envs) if args.normalize_reward else None
    advantage_stats, signal = training.RunningVariance(), training.RewardSignal()
    updates = 0
    obs = runner.reset()
    while runner.running:
        if args.anneal_lr and runner.at_length_choice:  # linearly to 0 over the budget
            optimizer.param_groups[0]["lr"] = (1.0 - runner.progress) * args.learning_rate
        action = rollout.add_action(agent.sample(rollout.add_obs(obs), noise))
        step = runner.step(to_env(action))
        rollout.add_step(step, None if scale is None else scale(step))

        # CCE: one update at every flagged step, on the N x K transitions since the last.
        if step.boundary:
            # No update on no signal: while every raw reward is one value, only the critic
            # trains (the advantages carry no information about the actions).
            policy_weight = 1.0 if signal.update(rollout.flat(rollout.raw_rewards),
                                                 rollout.flat(rollout.terminated)) or \
                not args.skip_no_signal else 0.0
            stats = update(agent, optimizer, rollout, policy_weight, advantage_stats, args,
                           shuffle)
            updates += 1
            rollout.clear()
            log.scalar("charts/learning_rate", optimizer.param_groups[0]["lr"],
                       env.samples_used)
            for key, value in stats.items():
                log.scalar(f"losses/{key}", value, env.samples_used)
            log.scalar("cce/updates", updates, env.samples_used)
        obs = runner.observation()

    return log.finish(env, algo="ppo", updates=updates, initial_entropy=runner.initial_entropy,
                      entropy_floor=training.cce_entropy_floor(args, action_space),
                      policy=agent.checkpoint(env))


if __name__ == "__main__":
    training.command_line(main, Args, __file__)
