"""One-step average-reward actor-critic, tabular, updating at the trajectory boundaries of CCE.

The paper's third experiment (Patel et al., arXiv 2306.06192, appendix: "CCE with
Actor-Critic (AC) in 2D gridworld"), as the authors' public code describes it: the 5 x 5 grid
``cce/GridWorld5x5-v0``, k0 = 4, alpha = 20, K recomputed after every rollout, and no reset
at a boundary. The policy is a softmax over a table of preferences theta[s, a], the critic a
table V[s], and eta estimates the average reward per step. The outermost wrapper
(``ConfidenceControlledExploration``; ``FixedTrajectoryLength`` or ``RandomTrajectoryLength``
for the baselines) flags every K-th step, counted across episode ends (trajectories span
episodes by default here, as in the authors' code). The policy of the last flag acts; at each
flag the script makes one textbook step per transition since the previous flag, in order::

    delta = r - eta + V(s') - V(s);  eta += lr_eta delta;  V(s) += lr_critic delta
    theta[s] += lr_actor delta (onehot(a) - pi(.|s))

The goal ends an episode and the next one starts at the start cell: in the average-reward view
reaching the goal moves the agent to the start state, so s' of that transition is the next
episode's first observation. A truncated episode bootstraps from the state where it was cut.
K_c follows the softmax's entropy averaged over every state. The CCE lines are marked
``# CCE:``.

Step sizes: the textbook's tabular values, fixed before any run of the round (never tuned on
its cells). Usage: ``python -m algos.actor_critic --help``; the round and its results:
docs/beyond-the-paper.md; outputs: docs/api/formats.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from cce_experiments import training
from cce_wrappers import (
    POLICY_ENTROPY,
    TRAJECTORY_BOUNDARY,
    TRAJECTORY_LENGTH,
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    RandomTrajectoryLength,
    categorical_entropy,
    episode_success,
)


@dataclass
class Args(training.RunArgs):
    exp_name: str = "actor_critic"
    """the name of this experiment (part of the default run name)"""
    env_id: str = "cce/GridWorld5x5-v0"
    """gymnasium id of an env with Discrete observations and actions (``module:id`` imports
    the module first); default: the paper's 5 x 5 gridworld"""
    total_episodes: int = 350
    """E, the number of training episodes (the round's 350)"""
    trajectory: Literal["cce", "fixed", "random"] = "cce"
    """cce: K_c from the policy entropy (paper eq. 5); fixed: K = --fixed-length; random:
    K drawn by --random-law at every trajectory start"""
    random_law: Literal["geometric", "uniform"] = "geometric"
    """--trajectory random: MAC's K = 2**J, J ~ Geometric(1/2) capped at log2 T; or uniform
    on the integers k0..alpha"""
    fixed_length: int = 20
    """K of --trajectory fixed (the round's baselines: 4 and 20, CCE's k0 and alpha)"""
    boundary_at_episode_end: bool = False
    """also flag every episode end (the paper's Algorithm 1); off: trajectories span
    episodes, a flag only every K steps (the authors' actor-critic)"""
    entropy_floor: float | None = None
    """the entropy eq. 5 measures from; default 0, a deterministic policy's"""

    # Algorithm
    learning_rate: float = 0.1
    """step size of the actor's preferences theta (textbook tabular value)"""
    critic_lr: float = 0.1
    """step size of the critic's table V (the textbook's tabular TD(0) value)"""
    reward_rate_lr: float = 0.01
    """step size of eta, the average-reward estimate (Sutton and Barto's 0.01, Example 10.2)"""


# The shared flags a tabular learner on one env has no use for, and why.
UNUSED_FLAGS = {"total_timesteps": "the budget is --total-episodes",
                "num_envs": "one env: the table updates transition by transition",
                "async_envs": "one env", "device": "a table runs on numpy",
                "cuda": "numpy only", "flatten_obs": "observations are Discrete states"}


class TabularChecks(training.ArgChecks):
    """The checks of :class:`training.ArgChecks` with a tabular learner's own in place of the
    network's (it has no network and no Gaussian); its env must have Discrete spaces."""

    def check_learner(self) -> None:
        """Its step sizes and --save-model, and the shared flags a tabular learner on one env
        has no use for: refused unless at :class:`training.RunArgs`' default, never ignored."""
        args = self.args
        self.each(("learning_rate", "critic_lr", "reward_rate_lr"), lambda value: value > 0,
                  "> 0")
        if args.save_model:
            self.error("save_model", "--save-model must be off: policy.pt describes an MLP "
                                     "actor, and this policy is a table")
        defaults = {field.name: field.default for field in dataclasses.fields(training.RunArgs)}
        for flag, why in UNUSED_FLAGS.items():
            if getattr(args, flag) != defaults[flag]:
                self.error(flag, f"--{flag.replace('_', '-')} is not used by the tabular "
                                 f"actor-critic ({why}); leave it at its default")

    def finish(self) -> None:
        """The run folder, the env (Discrete spaces), the schedule against T and the floor
        against H_0 = log(actions), then every error as one :class:`training.ArgsError`."""
        args = self.args
        self.errors += training.run_dir_errors(args)
        box_errors, _, horizon = training.check_env(args)  # T is None only if no env
        if horizon is None:
            self.errors += box_errors  # the scripts' Box checks do not apply to a table
        else:
            env = training.make_base_env(args)
            spaces = {"observation": env.observation_space, "action": env.action_space}
            env.close()
            for name, space in spaces.items():
                if not isinstance(space, gym.spaces.Discrete):
                    self.errors.append(f"--env-id {args.env_id!r} must have a Discrete {name} "
                                       f"space (a table has one row per state and one column "
                                       f"per action), got {space}")
            if not {"k0", "alpha"} & self.failed:
                self.check_schedule(horizon)
            actions = spaces["action"]
            if args.entropy_floor is not None and isinstance(actions, gym.spaces.Discrete):
                h_0 = float(np.log(actions.n))
                self.check("entropy_floor", args.entropy_floor < h_0,
                           f"< H_0 = {h_0:.4f}, the uniform policy's entropy over "
                           f"{actions.n} actions")
        if self.errors:
            raise training.ArgsError("; ".join(self.errors))


def make_env(args: Args) -> (ConfidenceControlledExploration | FixedTrajectoryLength
                             | RandomTrajectoryLength):
    env = training.make_base_env(args)
    span = {"max_episode_steps": args.max_episode_steps,
            "boundary_at_episode_end": args.boundary_at_episode_end}
    # CCE: the outermost wrapper chooses the trajectory lengths and flags the boundaries.
    if args.trajectory == "cce":
        k0, alpha = training.cce_schedule(args)  # by default from T: T // 10 and 2 T
        env = ConfidenceControlledExploration(env, k0=k0, alpha=alpha,
                                              entropy_floor=args.entropy_floor or 0.0, **span)
    elif args.trajectory == "random":
        bounds = training.cce_schedule(args) if args.random_law == "uniform" else (None, None)
        env = RandomTrajectoryLength(env, args.random_law, k0=bounds[0],
                                     alpha=None if bounds[1] is None else int(bounds[1]),
                                     seed=args.seed, **span)
    else:
        env = FixedTrajectoryLength(env, k=args.fixed_length, **span)
    return training.seed_spaces(env, args.seed)


class TabularActorCritic:
    """A softmax policy over preferences ``theta[s, a]``, a critic ``V[s]`` and the average
    reward ``eta``, all zero at the start (the uniform policy)."""

    def __init__(self, states: int, actions: int, args: Args) -> None:
        self.preferences = np.zeros((states, actions))
        self.values = np.zeros(states)
        self.reward_rate = 0.0
        self.lr_actor, self.lr_critic = args.learning_rate, args.critic_lr
        self.lr_reward_rate = args.reward_rate_lr

    def probabilities(self, state: int) -> np.ndarray:
        logits = self.preferences[state]
        weights = np.exp(logits - logits.max())
        return weights / weights.sum()

    def act(self, state: int, rng: np.random.Generator) -> int:
        """An action drawn from pi(.|state) by inverting its CDF at one uniform draw."""
        cumulative = np.cumsum(self.probabilities(state))
        return int(min(np.searchsorted(cumulative, rng.random() * cumulative[-1],
                                       side="right"), len(cumulative) - 1))

    def entropy_at(self, states: np.ndarray) -> np.ndarray:
        """The softmax's entropy in each of ``states`` (the CCE probe)."""
        return np.asarray(categorical_entropy(self.preferences[np.asarray(states, dtype=int)]))

    def update(self, states: list[int], actions: list[int], rewards: list[float],
               next_states: list[int]) -> dict[str, float]:
        """One one-step average-reward actor-critic step per transition, in order (the
        module docstring's formula); the mean |delta| and eta, to log."""
        deltas = []
        for state, action, reward, next_state in zip(states, actions, rewards, next_states,
                                                     strict=True):
            delta = reward - self.reward_rate + self.values[next_state] - self.values[state]
            self.reward_rate += self.lr_reward_rate * delta
            self.values[state] += self.lr_critic * delta
            score = -self.probabilities(state)  # grad of log pi(a|s) in theta[s]: e_a - pi
            score[action] += 1.0
            self.preferences[state] += self.lr_actor * delta * score
            deltas.append(abs(delta))
        return {"td_error": float(np.mean(deltas)), "reward_rate": self.reward_rate}


def main(args: Args) -> dict[str, Any]:
    TabularChecks(args).finish()
    args, run_dir = training.prepare_run(args)
    training.seed_everything(args)
    rng = np.random.default_rng(args.seed)

    env = make_env(args)
    agent = TabularActorCritic(int(env.observation_space.n), int(env.action_space.n), args)
    # CCE: the wrapper measures the policy's entropy over every state at each trajectory
    # start (pull protocol); the first measurement is H_0 = log(actions).
    env.set_entropy_probe(agent.entropy_at, states=np.arange(env.observation_space.n))

    log = training.RunLog(run_dir, args)
    # The transitions since the last boundary; s' of a goal transition is filled in at the
    # reset that follows it (the start state), and an update waits for it.
    batch: dict[str, list] = {"states": [], "actions": [], "rewards": [], "next_states": []}
    awaiting_start: list[int] = []  # indices in the batch whose s' is the next reset's
    update_waits = False
    updates = 0
    initial_entropy: float | None = None

    def update_now() -> None:
        nonlocal updates
        stats = agent.update(**batch)
        updates += 1
        for values in batch.values():
            values.clear()
        for key, value in stats.items():
            log.scalar(f"losses/{key}", value, env.samples_used)
        log.scalar("cce/updates", updates, env.samples_used)

    def start_episode(seed: int | None) -> int:
        nonlocal update_waits
        obs, _ = env.reset(seed=seed)
        for index in awaiting_start:
            batch["next_states"][index] = int(obs)
        awaiting_start.clear()
        if update_waits:  # before the next trajectory's first step, which fixes its K
            update_now()
            update_waits = False
        return int(obs)

    log.start()
    while log.episodes < args.total_episodes:
        obs = start_episode(args.seed if log.episodes == 0 else None)
        while True:
            action = agent.act(obs, rng)
            next_obs, reward, terminated, truncated, info = env.step(action)
            h_c = info.get(POLICY_ENTROPY)
            initial_entropy = h_c if initial_entropy is None else initial_entropy
            batch["states"].append(obs)
            batch["actions"].append(action)
            batch["rewards"].append(float(reward))
            batch["next_states"].append(int(next_obs))
            if terminated:  # the goal: the average-reward task goes on from the start state
                awaiting_start.append(len(batch["states"]) - 1)
            obs = int(next_obs)
            # CCE: one update at every flagged step, on the transitions since the last.
            if info[TRAJECTORY_BOUNDARY]:
                if awaiting_start:
                    update_waits = True
                else:
                    update_now()
            if terminated or truncated:
                break
        log.end_episode(env, float(info["episode"]["r"]), int(info["episode"]["l"]),
                        episode_success(info, env.success_key), info[TRAJECTORY_LENGTH], h_c)
    if update_waits:  # the last flag fell on the goal: its start state comes from a reset
        start_episode(None)

    return log.finish(env, algo="actor_critic", updates=updates, initial_entropy=initial_entropy,
                      entropy_floor=args.entropy_floor or 0.0, policy=None)


if __name__ == "__main__":
    training.command_line(main, Args, __file__)
