"""REINFORCE that updates at the trajectory boundaries of Confidence-Controlled Exploration.

Patel et al., "Confidence-Controlled Exploration" (arXiv 2306.06192), Algorithm 1. The
outermost wrapper (CCE, or a fixed or random K) flags the K-th step of every trajectory and,
by default, the last step of every episode. At each flag this script makes one
policy-gradient update from exactly the transitions since the previous flag (``--num-envs
N``: K steps of N sub-envs). At every episode start the wrapper measures the policy's
entropy over a reservoir of the states seen so far and picks K_c from it (eq. 5): a
confident policy gets longer trajectories, hence fewer updates per sample. The CCE lines
are marked ``# CCE:``.

Where it differs from the textbook algorithm: the entropy that drives K_c is the clipped
Gaussian's, largest at the start; the estimator is the discounted reward-to-go with a learned
value baseline, bootstrapped where a trajectory is cut or truncated (the paper's eq. 2 is
``--estimator average-reward``); no policy step is taken while every reward seen is one
value; the advantages stay in reward units and every step is held inside a KL trust region.

The paper's Husky settings (``examples/reproduce.py`` passes them)::

    --env-id cce/HuskyEven-v0 --hidden-sizes 64 128 512 128 64 --activation relu
    --learning-rate 1e-4 --k0 180 --alpha 3200 --entropy-floor 0

Why each choice, with its evidence: docs/scripts/reinforce.md. Usage: ``python -m
algos.reinforce --help`` (or ``python algos/reinforce.py``); outputs: docs/api/formats.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch
import torch.nn as nn

from cce_experiments import training
from cce_wrappers import ReservoirProbeStates, check_wrapper_order


@dataclass
class Args(training.RunArgs):
    exp_name: str = "reinforce"
    """the name of this experiment (part of the default run name)"""

    # Algorithm
    estimator: Literal["reward-to-go", "average-reward"] = "reward-to-go"
    """discounted reward-to-go with a learned value baseline, or the paper's eq. 2
    (immediate reward minus an EMA baseline, 1/(K-1))"""
    learning_rate: float = 1e-3
    """Adam step size of the policy (the paper's 1e-4 on the Husky)"""
    gamma: float = 0.99
    """discount of the reward-to-go estimator"""
    norm_adv: Literal["running", "trajectory", "none"] = "none"
    """reward-to-go: advantages in reward units, divided by the running std of all
    advantages so far, or centred and scaled per trajectory"""
    skip_no_signal: bool = True
    """skip the policy step while every reward seen so far is one value"""
    value_epochs: int = 10
    """reward-to-go: epochs of critic regression after each trajectory's policy step"""
    minibatch_size: int = 64
    """reward-to-go: transitions per minibatch of the critic regression"""
    policy_minibatch_size: int = 0
    """the policy update is one pass over the trajectory in minibatches of this many
    samples; 0: one step on the whole trajectory"""
    value_learning_rate: float | None = None
    """reward-to-go: the critic's Adam step size; default: --learning-rate"""
    value_buffer: int = 2048
    """reward-to-go: the critic regresses on the last this-many transitions, not only the
    last trajectory (which it would overfit); 0: the trajectory only"""
    baseline_ema: float = 0.1
    """average-reward: rate of the exponential moving average reward baseline"""
    ent_coef: float = 0.0
    """entropy bonus coefficient; > 0 gives the 'fixed + max entropy' baseline"""
    max_grad_norm: float = 0.5
    """clip the global gradient norm to this value (0: no clipping)"""
    max_kl: float = 0.01
    """trust region: a policy step whose mean KL(pi_old || pi_new) over the trajectory's
    states exceeds this is shrunk until it does not (0: off)"""
    normalize_obs: bool = True
    """normalise observations with running statistics, clipped to [-10, 10]"""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """hidden layer widths of the policy and the critic (the paper's: 64 128 512 128 64)"""
    activation: Literal["relu", "tanh"] = "tanh"
    """activation between the hidden layers (the paper: relu)"""
    policy_std: Literal["state", "parameter"] = "state"
    """the log-std: an output of the policy network per state (the paper's), or one
    state-independent parameter (CleanRL's)"""
    init_log_std: float = 0.4
    """initial log-std in every state; at 0.4 the clipped Gaussian's entropy peaks, so H_0
    is the largest entropy the policy can have (CleanRL: 0)"""


def check_args(args: Args) -> None:
    """Every flag, the run folder and the env, before any work (``training.ArgChecks``)."""
    checks = training.ArgChecks(args)
    if args.value_learning_rate is not None:
        checks.check("value_learning_rate", args.value_learning_rate > 0, "> 0")
    checks.check("minibatch_size", args.minibatch_size >= 1, ">= 1")
    checks.each(("policy_minibatch_size", "value_buffer", "value_epochs", "ent_coef",
                 "max_grad_norm", "max_kl"), lambda value: value >= 0, ">= 0")
    checks.check("gamma", 0.0 <= args.gamma <= 1.0, "in [0, 1]")
    checks.check("baseline_ema", 0.0 < args.baseline_ema <= 1.0, "in (0, 1]")
    checks.finish(training.clipped_initial_entropy)


def make_env(args: Args) -> Any:
    env = training.base_env(args, normalize_obs=args.normalize_obs)
    # CCE: the outermost wrapper chooses the trajectory lengths and flags the boundaries.
    return training.seed_spaces(training.boundary_wrapper(env, args), args.seed)


class Agent(training.ClippedGaussianPolicy):
    """The clipped Gaussian policy and, for the reward-to-go estimator, a critic MLP."""

    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        critic = training.mlp([obs_dim, *args.hidden_sizes, 1], args.activation, 1.0) \
            if args.estimator == "reward-to-go" else None
        super().__init__(obs_dim, act_dim, args, critic=critic)


def actor_parameters(agent: Agent) -> list[nn.Parameter]:
    return [p for name, p in agent.named_parameters() if not name.startswith("critic.")]


def mean_kl(agent: Agent, obs: torch.Tensor, old_mean: torch.Tensor,
            old_log_std: torch.Tensor) -> torch.Tensor:
    """Mean over ``obs`` of KL(old || agent), diagonal Gaussians (unclipped)."""
    mean, log_std = agent(obs)
    variance_ratio = torch.exp(2 * (old_log_std - log_std))
    return (log_std - old_log_std + 0.5 * (variance_ratio - 1)
            + 0.5 * ((mean - old_mean) / log_std.exp()) ** 2).sum(-1).mean()


class ValueBuffer:
    """The last ``capacity`` (observation, return) pairs, a ring buffer."""

    def __init__(self, capacity: int, obs_dim: int, device: torch.device | str = "cpu") -> None:
        self.obs = torch.zeros((capacity, obs_dim), device=device)
        self.returns = torch.zeros(capacity, device=device)
        self.capacity, self.size, self.next = capacity, 0, 0

    def add(self, obs: torch.Tensor, returns: np.ndarray) -> None:
        obs, returns = obs[-self.capacity:], returns[-self.capacity:]
        slots = torch.from_numpy((self.next + np.arange(len(returns))) % self.capacity)
        self.obs[slots] = obs
        self.returns[slots] = torch.from_numpy(returns).float().to(self.returns.device)
        self.next = (self.next + len(returns)) % self.capacity
        self.size = min(self.size + len(returns), self.capacity)


@dataclass
class Learner:
    """REINFORCE's networks, its optimisers and what its estimator keeps between updates."""

    agent: Agent
    optimizer: torch.optim.Optimizer  # the policy's
    # The critic's own: critic-only steps must not move the actor through Adam's momentum.
    critic_optimizer: torch.optim.Optimizer | None
    value_buffer: ValueBuffer | None
    signal: training.RewardSignal = field(default_factory=training.RewardSignal)
    advantages: training.RunningVariance = field(default_factory=training.RunningVariance)
    reward_baseline: float = 0.0  # average-reward: the EMA of the per-step reward


def discounted_returns(rewards: np.ndarray, bootstrap: float, gamma: float) -> np.ndarray:
    """``G_t = r_t + gamma G_{t+1}`` inside one trajectory, ``G_n = bootstrap``."""
    returns = np.empty(len(rewards))
    running = bootstrap
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        returns[t] = running
    return returns


def sample_weights(learner: Learner, inputs: torch.Tensor, rollout: training.Rollout,
                   args: Args) -> tuple[np.ndarray, dict[str, float], np.ndarray | None]:
    """Per-sample weights ``w`` of the rollout's policy loss ``-sum_t w_t log pi(a_t|s_t)``
    (its ``n = N x K`` transitions, step-major; ``inputs``: its
    :meth:`~cce_experiments.training.Rollout.value_inputs`), the estimator's numbers for
    logging, and (reward-to-go) the critic's regression targets."""
    n, rewards = rollout.n * rollout.num_envs, rollout.flat(rollout.rewards)
    # No update on no signal: while all rewards seen so far are one value, the advantages
    # are noise; the policy term is skipped.
    signal = learner.signal.update(rewards, rollout.flat(rollout.terminated))
    policy_weight = 1.0 if signal or not args.skip_no_signal else 0.0
    stats: dict[str, float] = {"signal": policy_weight}
    returns = None
    if args.estimator == "average-reward":  # paper eq. 2 with an EMA reward baseline
        weights = (rewards - learner.reward_baseline) / (max(rollout.n - 1, 1)
                                                         * rollout.num_envs)
        learner.reward_baseline += args.baseline_ema * (rewards.mean() - learner.reward_baseline)
        stats["reward_baseline"] = learner.reward_baseline
    else:  # discounted reward-to-go, bootstrapped at cuts and time limits
        with torch.no_grad():
            values = learner.agent.critic(inputs).squeeze(-1).cpu().numpy()
        returns = np.empty((rollout.n, rollout.num_envs))
        for env, start, stop, bootstrap in rollout.segments():  # one episode each
            returns[start:stop, env] = discounted_returns(
                rollout.rewards[start:stop, env],
                0.0 if bootstrap is None else float(values[bootstrap]), args.gamma)
        returns = returns.reshape(-1)
        advantages = returns - values[:n]
        if args.norm_adv == "running":
            if policy_weight:  # statistics of informative advantages only
                learner.advantages.update(advantages)
            advantages = advantages / (np.sqrt(learner.advantages.var) + 1e-8)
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
    weights_t = torch.from_numpy(weights).float().to(log_prob.device)
    return -(weights_t * log_prob).sum() - args.ent_coef * entropy


def limit_kl(agent: Agent, parameters: list[nn.Parameter], old_parameters: list[torch.Tensor],
             obs: torch.Tensor, old_mean: torch.Tensor, old_log_std: torch.Tensor,
             max_kl: float) -> tuple[float, float]:
    """Shrink the last update, ``theta = old + beta (theta - old)``, until the mean KL over
    ``obs`` is at most ``max_kl`` (a backtracking line search: beta from
    ``sqrt(max_kl / KL)``, as KL is about quadratic in the step, then halved while it is still
    above, at most ten times, then 0); the KL reached and beta."""
    with torch.no_grad():
        kl = mean_kl(agent, obs, old_mean, old_log_std).item()
        if kl <= max_kl:
            return kl, 1.0
        new_parameters = [p.detach().clone() for p in parameters]
        first = float(np.sqrt(max_kl / kl))
        # Ten halvings, then 0: still too far after them, the old policy is kept.
        for beta in [first / 2 ** i for i in range(10)] + [0.0]:
            for p, old, new in zip(parameters, old_parameters, new_parameters, strict=True):
                p.copy_(old + beta * (new - old))
            kl = mean_kl(agent, obs, old_mean, old_log_std).item()
            if kl <= max_kl:
                break
        return kl, beta


def fit_critic(critic: nn.Module, optimizer: torch.optim.Optimizer, obs: torch.Tensor,
               returns: np.ndarray, args: Args, shuffle: np.random.Generator,
               buffer: ValueBuffer | None = None) -> float:
    """``--value-epochs`` epochs of minibatch regression of V(s) on the returns (with a
    ``buffer``: as many minibatch steps, drawn from the buffer's recent transitions); last
    loss."""
    targets = torch.from_numpy(returns).float().to(obs.device)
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


def update(learner: Learner, rollout: training.Rollout, args: Args,
           shuffle: np.random.Generator) -> dict[str, float]:
    """One update at a trajectory boundary, from the ``n = N x K`` transitions of the
    rollout: one pass of policy steps, held inside the trust region, then the critic's
    regression."""
    agent, n = learner.agent, rollout.n * rollout.num_envs
    inputs = torch.from_numpy(rollout.value_inputs()).to(agent.device)
    b_obs = inputs[:n]
    b_actions = torch.from_numpy(rollout.flat(rollout.actions)).to(agent.device)
    weights, stats, returns = sample_weights(learner, inputs, rollout, args)
    parameters = actor_parameters(agent)
    # The trust region needs the policy before the step (none is taken on no signal, where
    # every weight is 0).
    trust_region = args.max_kl > 0 and bool(weights.any())
    if trust_region:
        with torch.no_grad():
            old_mean, old_log_std = agent(b_obs)
        old_parameters = [p.detach().clone() for p in parameters]
    # One pass in minibatches of --policy-minibatch-size: every sample's gradient is applied
    # once, and the policy steps per sample do not depend on K.
    order = shuffle.permutation(n) if args.policy_minibatch_size else None
    size = args.policy_minibatch_size or n
    for first in range(0, n, size):
        mb = slice(first, first + size) if order is None else order[first:first + size]
        chunk = weights[mb]
        loss = policy_loss(agent, b_obs[mb], b_actions[mb], chunk * n / len(chunk), args)
        learner.optimizer.zero_grad()
        loss.backward()
        if args.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(parameters, args.max_grad_norm)
        learner.optimizer.step()
    stats["policy_loss"] = loss.item()
    if trust_region:
        stats["kl"], stats["step_scale"] = limit_kl(agent, parameters, old_parameters, b_obs,
                                                    old_mean, old_log_std, args.max_kl)
    if learner.critic_optimizer is not None and returns is not None:
        stats["value_loss"] = fit_critic(agent.critic, learner.critic_optimizer, b_obs, returns,
                                         args, shuffle, learner.value_buffer)
    return stats


def main(args: Args) -> dict[str, Any]:
    check_args(args)
    args, run_dir = training.prepare_run(args)
    device = training.seed_everything(args)
    noise = np.random.default_rng(args.seed)
    shuffle = np.random.default_rng(args.seed + 1)

    env = make_env(args)
    observation_space, action_space = training.single_spaces(env)
    obs_dim = int(np.prod(observation_space.shape))
    act_dim = int(np.prod(action_space.shape))
    agent = Agent(obs_dim, act_dim, args).to(device)
    has_critic = args.estimator == "reward-to-go"
    learner = Learner(
        agent, torch.optim.Adam(actor_parameters(agent), lr=args.learning_rate),
        torch.optim.Adam(agent.critic.parameters(), lr=args.value_learning_rate
                         or args.learning_rate) if has_critic else None,
        ValueBuffer(args.value_buffer, obs_dim, device) if has_critic and args.value_buffer
        else None)
    # CCE: the wrapper measures the policy's entropy over a reservoir of the states seen, at
    # every trajectory's first step (pull protocol); the first measurement is H_0.
    env.set_entropy_probe(agent.entropy_at, states=ReservoirProbeStates(seed=args.seed))
    check_wrapper_order(env)  # CCE: TimeLimit inside, normalisation inside a probed wrapper

    log = training.RunLog(run_dir, args)
    runner = training.Runner(env, args, log)
    rollout = runner.rollout(obs_dim, action_space.shape)
    to_env = training.action_map(action_space)
    updates = 0
    obs = runner.reset()
    while runner.running:
        action = rollout.add_action(agent.sample(rollout.add_obs(obs), noise))
        step = runner.step(to_env(action))
        rollout.add_step(step)

        # CCE: one update at every flagged step, from the N x K transitions since the last.
        if step.boundary:
            stats = update(learner, rollout, args, shuffle)
            updates += 1
            rollout.clear()
            for key, value in stats.items():
                log.scalar(f"losses/{key}", value, env.samples_used)
            log.scalar("cce/updates", updates, env.samples_used)
        obs = runner.observation()

    return log.finish(env, algo="reinforce", updates=updates,
                      initial_entropy=runner.initial_entropy,
                      entropy_floor=training.cce_entropy_floor(args, action_space),
                      policy=agent.checkpoint(env))


if __name__ == "__main__":
    training.command_line(main, Args, __file__)
