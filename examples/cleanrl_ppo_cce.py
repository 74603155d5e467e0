# CleanRL's ppo_continuous_action.py on gymnasium 1.x, with Confidence-Controlled Exploration.
# ruff: noqa: B007, B008, NPY002, RUF005, UP031
# (CleanRL's idioms, kept as CleanRL writes them so that the file compares line by line with
# CleanRL's: np.random's global seeding and shuffle, layer_init's np.sqrt(2) default, ...)
"""PPO for continuous actions in CleanRL's single-file style, whose rollouts CCE sizes.

CleanRL's PPO collects rollouts of ``--num-steps`` vector steps. Here the outermost wrapper,
``VectorConfidenceControlledExploration``, chooses each rollout's length ``K_c`` from the
policy's entropy (short rollouts while the policy is uncertain, longer ones as it grows
confident), and flags the vector step that ends the rollout; ``--trajectory fixed`` puts
``VectorFixedTrajectoryLength(k=--num-steps)`` there instead, which is CleanRL's own rollout.
The CCE lines are the ones marked ``# CCE:``; the lines marked ``# gymnasium 1.x:`` are the
port of CleanRL's file to gymnasium 1.x. The line-by-line diff from CleanRL's file, and the two
pitfalls it avoids, are on the docs page "docs/cleanrl-recipe.md"; what a rollout is over
``N`` sub-envs is on "docs/concepts.md".

Usage::

    python examples/cleanrl_ppo_cce.py                        # CCE on Pendulum-v1
    python examples/cleanrl_ppo_cce.py --trajectory fixed     # CleanRL's 2048-step rollouts
    python examples/cleanrl_ppo_cce.py --num-envs 4 --total-timesteps 200000
    tensorboard --logdir runs

The loop is in ``main(args)``, which returns the run's counters (also written by
``--summary-json``), so that tests can call it; the command line is ``tyro.cli(Args)``, as in
CleanRL.
"""

import json
import os
import random
import sys
import time
from dataclasses import dataclass
from typing import Literal

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.optim as optim
import tyro
from torch.distributions.normal import Normal
from torch.utils.tensorboard import SummaryWriter

from cce_wrappers import (
    TRAJECTORY_BOUNDARY,
    TRAJECTORY_LENGTH,
    VectorConfidenceControlledExploration,
    VectorFixedTrajectoryLength,
)


@dataclass
class Args:
    exp_name: str = os.path.basename(__file__)[: -len(".py")]
    """the name of this experiment"""
    seed: int = 1
    """seed of the experiment"""
    torch_deterministic: bool = True
    """if toggled, `torch.backends.cudnn.deterministic=False`"""
    cuda: bool = False
    """if toggled, cuda will be enabled (refused if torch sees no GPU; off by default here, where
    torch is a CPU build)"""
    threads: int = 1
    """torch intra-op threads (one is fastest for these small networks, and leaves the other
    cores to other runs)"""
    track: bool = False
    """if toggled, this experiment will be tracked with Weights and Biases (needs `pip install
    wandb`)"""
    wandb_project_name: str = "cleanRL"
    """the wandb's project name"""
    wandb_entity: str | None = None
    """the entity (team) of wandb's project"""
    capture_video: bool = False
    """whether to capture videos of the agent performances (check out `videos` folder)"""
    save_model: bool = False
    """whether to save model into the `runs/{run_name}` folder"""
    summary_json: str | None = None
    """write the run's counters (updates, rollout lengths, entropies) to this JSON file"""

    # Algorithm specific arguments
    env_id: str = "Pendulum-v1"
    """the id of the environment (it needs a step limit, spec.max_episode_steps, unless --k0
    and --alpha are given)"""
    total_timesteps: int = 1000000
    """total timesteps of the experiments (rollouts run while the next one fits in them)"""
    learning_rate: float = 3e-4
    """the learning rate of the optimizer"""
    num_envs: int = 1
    """the number of parallel game environments"""
    num_steps: int | None = None
    """the number of steps to run in each environment per policy rollout, with --trajectory
    fixed (default 2048, CleanRL's); CCE chooses the number itself"""
    anneal_lr: bool = True
    """Toggle learning rate annealing for policy and value networks (linear in the timesteps)"""
    gamma: float = 0.99
    """the discount factor gamma"""
    gae_lambda: float = 0.95
    """the lambda for the general advantage estimation"""
    minibatch_size: int = 64
    """the mini-batch size (CleanRL's 2048 // 32; fixed, whatever the rollout's length)"""
    update_epochs: int = 10
    """the K epochs to update the policy"""
    norm_adv: bool = True
    """Toggles advantages normalization"""
    clip_coef: float = 0.2
    """the surrogate clipping coefficient"""
    clip_vloss: bool = True
    """Toggles whether or not to use a clipped loss for the value function, as per the paper."""
    ent_coef: float = 0.0
    """coefficient of the entropy"""
    vf_coef: float = 0.5
    """coefficient of the value function"""
    max_grad_norm: float = 0.5
    """the maximum norm for the gradient clipping"""
    target_kl: float | None = None
    """the target KL divergence threshold"""

    # CCE: Confidence-Controlled Exploration
    trajectory: Literal["cce", "fixed"] = "cce"
    """cce: each rollout's length K_c follows the policy's entropy; fixed: --num-steps"""
    k0: int | None = None
    """CCE's K_0, the rollout length at the initial entropy (default: T // 10, T the env's step
    limit; cce_wrappers.schedule_for_horizon)"""
    alpha: float | None = None
    """CCE's alpha, the rollout length as the entropy falls to 0 (default: 2 T)"""


class ArgsError(ValueError):
    """A bad command-line value: reported as ``error: ...`` with exit status 2."""


def check_args(args: Args) -> None:
    """Raise :class:`ArgsError` for values the run cannot use, before any work."""
    for name in ("total_timesteps", "num_envs", "minibatch_size", "update_epochs", "threads"):
        if getattr(args, name) < 1:
            raise ArgsError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.trajectory == "cce" and args.num_steps is not None:
        raise ArgsError("--num-steps is the rollout length of --trajectory fixed; with "
                        "--trajectory cce the length K_c comes from the entropy, between --k0 "
                        "and --alpha")
    if args.trajectory == "fixed" and (args.k0 is not None or args.alpha is not None):
        raise ArgsError("--k0 and --alpha set CCE's schedule; with --trajectory fixed the "
                        "rollout length is --num-steps")
    if args.num_steps is not None and args.num_steps < 1:
        raise ArgsError(f"--num-steps must be >= 1, got {args.num_steps}")
    if args.cuda and not torch.cuda.is_available():
        raise ArgsError("--cuda: torch sees no CUDA device (this torch is a CPU build, or no "
                        "GPU is visible); run without --cuda")
    if args.track:
        try:
            import wandb  # noqa: F401
        except ImportError:
            raise ArgsError("--track logs to Weights and Biases, which is not installed: "
                            "`pip install wandb`, or run without --track") from None


def make_env(env_id, idx, capture_video, run_name, gamma):
    def thunk():
        if capture_video and idx == 0:
            env = gym.make(env_id, render_mode="rgb_array")
            env = gym.wrappers.RecordVideo(env, f"videos/{run_name}")
        else:
            env = gym.make(env_id)
        env = gym.wrappers.FlattenObservation(env)  # deal with dm_control's Dict observation space
        env = gym.wrappers.RecordEpisodeStatistics(env)
        env = gym.wrappers.ClipAction(env)
        env = gym.wrappers.NormalizeObservation(env)
        # gymnasium 1.x: TransformObservation takes the observation space of what it returns
        env = gym.wrappers.TransformObservation(
            env, lambda obs: np.clip(obs, -10, 10), env.observation_space)
        env = gym.wrappers.NormalizeReward(env, gamma=gamma)
        env = gym.wrappers.TransformReward(env, lambda reward: np.clip(reward, -10, 10))
        return env

    return thunk


def layer_init(layer, std=np.sqrt(2), bias_const=0.0):
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


class Agent(nn.Module):
    def __init__(self, envs):
        super().__init__()
        obs_dim = np.array(envs.single_observation_space.shape).prod()
        action_dim = np.prod(envs.single_action_space.shape)
        self.critic = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 1), std=1.0),
        )
        self.actor_mean = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, action_dim), std=0.01),
        )
        self.actor_logstd = nn.Parameter(torch.zeros(1, action_dim))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        action_mean = self.actor_mean(x)
        action_logstd = self.actor_logstd.expand_as(action_mean)
        action_std = torch.exp(action_logstd)
        probs = Normal(action_mean, action_std)
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)


def write_json_atomically(path, data):
    tmp_path = f"{path}.tmp{os.getpid()}"
    with open(tmp_path, "w") as f:
        json.dump(data, f, indent=1)
    os.replace(tmp_path, path)


def main(args: Args) -> dict:
    check_args(args)
    if args.trajectory == "fixed" and args.num_steps is None:
        args.num_steps = 2048  # CleanRL's default
    run_name = f"{args.env_id}__{args.exp_name}__{args.trajectory}__{args.seed}__{int(time.time())}"

    # TRY NOT TO MODIFY: seeding
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = args.torch_deterministic
    torch.set_num_threads(args.threads)

    device = torch.device("cuda" if args.cuda else "cpu")

    # env setup
    # gymnasium 1.x: SAME_STEP autoreset is what CleanRL's loop was written for (gymnasium 0.29):
    # a sub-env whose episode ends is reset within that step, so every entry of the rollout is a
    # transition, next_obs is always the state the next action is taken in, and the bootstrap
    # V(next_obs) at the rollout's cut is right for every sub-env (next_done masks one that has
    # just reset). Under 1.x's default, NEXT_STEP, the step after an episode end is a reset step
    # whose entry is no transition; this loop does not mask such entries.
    envs = gym.vector.SyncVectorEnv(
        [make_env(args.env_id, i, args.capture_video, run_name, args.gamma)
         for i in range(args.num_envs)],
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    assert isinstance(envs.single_action_space, gym.spaces.Box), \
        "only continuous action space is supported"
    # CCE: the boundary wrapper, outermost: one rollout length K for all sub-envs, flagged in
    # CCE: infos[TRAJECTORY_BOUNDARY]; k0/alpha None: schedule_for_horizon(T) = (T // 10, 2 T)
    if args.trajectory == "cce":
        try:
            envs = VectorConfidenceControlledExploration(envs, args.k0, args.alpha)  # CCE:
        except ValueError as error:  # e.g. no step limit T for the default k0 and alpha
            envs.close()
            raise ArgsError(f"--k0/--alpha on {args.env_id}: {error}") from None
        max_steps = round(envs.schedule.alpha)  # CCE: the longest rollout K_c can ask for
    else:
        envs = VectorFixedTrajectoryLength(envs, args.num_steps)  # CCE: CleanRL's own rollout
        max_steps = args.num_steps
    if args.num_envs * envs.trajectory_length > args.total_timesteps:
        envs.close()
        raise ArgsError(f"--total-timesteps {args.total_timesteps} is less than one rollout, "
                        f"num_envs * K = {args.num_envs} * {envs.trajectory_length}")

    if args.track:
        import wandb

        wandb.init(
            project=args.wandb_project_name,
            entity=args.wandb_entity,
            sync_tensorboard=True,
            config=vars(args),
            name=run_name,
            monitor_gym=True,
            save_code=True,
        )
    writer = SummaryWriter(f"runs/{run_name}")
    writer.add_text(
        "hyperparameters",
        "|param|value|\n|-|-|\n%s"
        % ("\n".join([f"|{key}|{value}|" for key, value in vars(args).items()])),
    )

    agent = Agent(envs).to(device)
    optimizer = optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    # ALGO Logic: Storage setup
    # CCE: (max_steps, ...): room for the longest rollout; each rollout fills [:num_steps]
    obs = torch.zeros((max_steps, args.num_envs) + envs.single_observation_space.shape).to(device)
    actions = torch.zeros((max_steps, args.num_envs) + envs.single_action_space.shape).to(device)
    logprobs = torch.zeros((max_steps, args.num_envs)).to(device)
    rewards = torch.zeros((max_steps, args.num_envs)).to(device)
    dones = torch.zeros((max_steps, args.num_envs)).to(device)
    values = torch.zeros((max_steps, args.num_envs)).to(device)

    # TRY NOT TO MODIFY: start the game
    global_step = 0
    start_time = time.time()
    next_obs, _ = envs.reset(seed=args.seed)
    next_obs = torch.Tensor(next_obs).to(device)
    next_done = torch.zeros(args.num_envs).to(device)
    # CCE: H_0, the untrained policy's entropy, before the first step: the first K_c is k0.
    # CCE: CleanRL's log-std is state-independent, so the mean over states is the one value.
    with torch.no_grad():
        policy_entropy = agent.get_action_and_value(next_obs)[2].mean().item()
    envs.report_entropy(policy_entropy)  # CCE:
    summary = {"update_steps": [], "rollout_lengths": [], "trajectory_lengths": [],
               "policy_entropies": [policy_entropy], "episodic_returns": []}

    iteration = 0
    # CCE: rollouts of varying length: run them while the next one fits in the budget (at a
    # CCE: fixed K, CleanRL's total_timesteps // batch_size iterations)
    while global_step + args.num_envs * envs.next_trajectory_length <= args.total_timesteps:  # CCE:
        iteration += 1  # CCE:
        # Annealing the rate if instructed to do so.
        if args.anneal_lr:
            frac = 1.0 - global_step / args.total_timesteps  # CCE: over timesteps, not iterations
            lrnow = frac * args.learning_rate
            optimizer.param_groups[0]["lr"] = lrnow

        for step in range(0, max_steps):  # CCE: until the boundary
            global_step += args.num_envs
            obs[step] = next_obs
            dones[step] = next_done

            # ALGO LOGIC: action logic
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
                values[step] = value.flatten()
            actions[step] = action
            logprobs[step] = logprob

            # TRY NOT TO MODIFY: execute the game and log data.
            next_obs, reward, terminations, truncations, infos = envs.step(action.cpu().numpy())
            next_done = np.logical_or(terminations, truncations)
            rewards[step] = torch.tensor(reward).to(device).view(-1)
            next_obs = torch.Tensor(next_obs).to(device)
            next_done = torch.Tensor(next_done).to(device)

            # gymnasium 1.x (SAME_STEP): the ended episodes' infos, batched, with a mask
            if "final_info" in infos and "episode" in infos["final_info"]:
                episode = infos["final_info"]["episode"]
                for i in np.flatnonzero(infos["final_info"]["_episode"]):
                    print(f"global_step={global_step}, episodic_return={episode['r'][i]}")
                    writer.add_scalar("charts/episodic_return", episode["r"][i], global_step)
                    writer.add_scalar("charts/episodic_length", episode["l"][i], global_step)
                    summary["episodic_returns"].append(float(episode["r"][i]))

            if infos[TRAJECTORY_BOUNDARY]:  # CCE: the rollout ends where the wrapper says
                break
        else:  # CCE: (cannot happen: K never exceeds max_steps)
            raise RuntimeError(f"no trajectory boundary within {max_steps} steps")
        num_steps = step + 1  # CCE: this rollout's length, K
        batch_size = args.num_envs * num_steps  # CCE: varies with K

        # bootstrap value if not done (CCE: at the cut, as CleanRL at the end of its rollout)
        with torch.no_grad():
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards[:num_steps]).to(device)  # CCE:
            lastgaelam = 0
            for t in reversed(range(num_steps)):  # CCE:
                if t == num_steps - 1:  # CCE:
                    nextnonterminal = 1.0 - next_done
                    nextvalues = next_value
                else:
                    nextnonterminal = 1.0 - dones[t + 1]
                    nextvalues = values[t + 1]
                delta = rewards[t] + args.gamma * nextvalues * nextnonterminal - values[t]
                advantages[t] = lastgaelam = (
                    delta + args.gamma * args.gae_lambda * nextnonterminal * lastgaelam)
            returns = advantages + values[:num_steps]  # CCE:

        # flatten the batch
        # CCE: the rollout's first num_steps entries
        b_obs = obs[:num_steps].reshape((-1,) + envs.single_observation_space.shape)  # CCE:
        b_logprobs = logprobs[:num_steps].reshape(-1)  # CCE:
        b_actions = actions[:num_steps].reshape((-1,) + envs.single_action_space.shape)  # CCE:
        b_advantages = advantages.reshape(-1)
        b_returns = returns.reshape(-1)
        b_values = values[:num_steps].reshape(-1)  # CCE:

        # Optimizing the policy and value network
        # CCE: minibatches of --minibatch-size over the variable-size batch (the last one
        # CCE: shorter), not batch_size // num_minibatches, which is empty or 1 at short K
        b_inds = np.arange(batch_size)  # CCE:
        clipfracs = []
        for epoch in range(args.update_epochs):
            np.random.shuffle(b_inds)
            for start in range(0, batch_size, args.minibatch_size):  # CCE:
                end = start + args.minibatch_size
                mb_inds = b_inds[start:end]

                _, newlogprob, entropy, newvalue = agent.get_action_and_value(
                    b_obs[mb_inds], b_actions[mb_inds])
                logratio = newlogprob - b_logprobs[mb_inds]
                ratio = logratio.exp()

                with torch.no_grad():
                    # calculate approx_kl http://joschu.net/blog/kl-approx.html
                    old_approx_kl = (-logratio).mean()
                    approx_kl = ((ratio - 1) - logratio).mean()
                    clipfracs += [((ratio - 1.0).abs() > args.clip_coef).float().mean().item()]

                mb_advantages = b_advantages[mb_inds]
                if args.norm_adv and len(mb_inds) > 1:  # CCE: a 1-sample minibatch has no std
                    mb_advantages = ((mb_advantages - mb_advantages.mean())
                                     / (mb_advantages.std() + 1e-8))

                # Policy loss
                pg_loss1 = -mb_advantages * ratio
                pg_loss2 = -mb_advantages * torch.clamp(
                    ratio, 1 - args.clip_coef, 1 + args.clip_coef)
                pg_loss = torch.max(pg_loss1, pg_loss2).mean()

                # Value loss
                newvalue = newvalue.view(-1)
                if args.clip_vloss:
                    v_loss_unclipped = (newvalue - b_returns[mb_inds]) ** 2
                    v_clipped = b_values[mb_inds] + torch.clamp(
                        newvalue - b_values[mb_inds],
                        -args.clip_coef,
                        args.clip_coef,
                    )
                    v_loss_clipped = (v_clipped - b_returns[mb_inds]) ** 2
                    v_loss_max = torch.max(v_loss_unclipped, v_loss_clipped)
                    v_loss = 0.5 * v_loss_max.mean()
                else:
                    v_loss = 0.5 * ((newvalue - b_returns[mb_inds]) ** 2).mean()

                entropy_loss = entropy.mean()
                loss = pg_loss - args.ent_coef * entropy_loss + v_loss * args.vf_coef

                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()

            if args.target_kl is not None and approx_kl > args.target_kl:
                break

        # CCE: the updated policy's entropy over the rollout's states (b_actions only fill the
        # CCE: call: the entropy does not depend on them) sets the next rollout's K_c
        with torch.no_grad():
            policy_entropy = agent.get_action_and_value(b_obs, b_actions)[2].mean().item()
        envs.report_entropy(policy_entropy)  # CCE:

        y_pred, y_true = b_values.cpu().numpy(), b_returns.cpu().numpy()
        var_y = np.var(y_true)
        explained_var = np.nan if var_y == 0 else 1 - np.var(y_true - y_pred) / var_y

        # TRY NOT TO MODIFY: record rewards for plotting purposes
        writer.add_scalar("charts/learning_rate", optimizer.param_groups[0]["lr"], global_step)
        writer.add_scalar("losses/value_loss", v_loss.item(), global_step)
        writer.add_scalar("losses/policy_loss", pg_loss.item(), global_step)
        writer.add_scalar("losses/entropy", entropy_loss.item(), global_step)
        writer.add_scalar("losses/old_approx_kl", old_approx_kl.item(), global_step)
        writer.add_scalar("losses/approx_kl", approx_kl.item(), global_step)
        writer.add_scalar("losses/clipfrac", np.mean(clipfracs), global_step)
        writer.add_scalar("losses/explained_variance", explained_var, global_step)
        writer.add_scalar("cce/trajectory_length", num_steps, global_step)  # CCE:
        writer.add_scalar("cce/policy_entropy", policy_entropy, global_step)  # CCE:
        print("SPS:", int(global_step / (time.time() - start_time)), "K:", num_steps)  # CCE: K
        writer.add_scalar("charts/SPS", int(global_step / (time.time() - start_time)), global_step)
        summary["update_steps"].append(global_step)
        summary["rollout_lengths"].append(num_steps)
        summary["trajectory_lengths"].append(int(infos[TRAJECTORY_LENGTH]))
        summary["policy_entropies"].append(policy_entropy)

    if args.save_model:
        model_path = f"runs/{run_name}/{args.exp_name}.cleanrl_model"
        torch.save(agent.state_dict(), model_path)
        print(f"model saved to {model_path}")

    summary.update(
        trajectory=args.trajectory, run_dir=f"runs/{run_name}", num_envs=args.num_envs,
        iterations=iteration, global_step=global_step, samples_used=int(envs.samples_used),
        k0=envs.schedule.k0 if args.trajectory == "cce" else None,
        alpha=envs.schedule.alpha if args.trajectory == "cce" else None,
    )
    if args.summary_json is not None:
        write_json_atomically(args.summary_json, summary)
    envs.close()
    writer.close()
    return summary


if __name__ == "__main__":
    args = tyro.cli(Args)
    try:
        main(args)
    except ArgsError as error:
        print(f"{os.path.basename(__file__)}: error: {error}", file=sys.stderr)
        sys.exit(2)
