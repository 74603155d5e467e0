"""SAC that updates at the trajectory boundaries of Confidence-Controlled Exploration.

Patel et al., "Confidence-Controlled Exploration" (arXiv 2306.06192), Algorithm 1, with SAC
as the update (the paper only says SAC "adaptively changes the size of the replay buffer").
The outermost wrapper, ``ConfidenceControlledExploration`` (``FixedTrajectoryLength`` for
the fixed-K baselines), flags the K-th step of every trajectory and the last step of every
episode. At every flag the script takes ``max(1, round(--utd-ratio * n))`` gradient steps,
n being the trainable transitions since the previous flag; at the end of every episode it
reports the policy's entropy (the tanh-Gaussian estimate over stored observations, at least
the entropy floor) to the wrapper, which picks the next episode's K_c from it. The CCE lines
are marked ``# CCE:``.

Where it differs from CleanRL's SAC: no gradient step until the run has seen an informative
reward; pink exploration noise (``--noise-color 0``: white); the critics' target without the
entropy bonus (``--entropy-backup``: standard SAC); ``--buffer-trajectories m`` ties the
replay capacity to m * K_c (default: the whole run). ``--alpha`` is CCE's sensitivity; the
temperature is ``--sac-alpha``.

The paper's Husky settings (standard SAC on the paper's network): ``--env-id cce/HuskyEven-v0
--hidden-sizes 64 128 512 128 64 --batch-size 256 --q-lr 3e-4 --buffer-trajectories 10
--noise-color 0 --entropy-backup --k0 180 --alpha 3200``.

Why each choice, with its evidence: docs/scripts/sac.md. Usage: ``python -m algos.sac --help``
(or ``python algos/sac.py``); outputs: docs/api/formats.md.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from cce_experiments import training
from cce_experiments.training import LOG_STD_MAX, LOG_STD_MIN
from cce_wrappers import check_wrapper_order, tanh_gaussian_entropy


@dataclass
class Args(training.RunArgs):
    exp_name: str = "sac"
    """the name of this experiment (part of the default run name)"""
    entropy_floor: float | None = None
    """the entropy eq. 5 measures from (estimates below it are reported as it); default:
    the entropy at the log-std clamp, N * (LOG_STD_MIN + log(2 pi e) / 2)"""
    probe_states: int = 256
    """the reported entropy is averaged over up to this many observations seen so far"""

    # Algorithm
    learning_rate: float = 3e-4
    """Adam step size of the actor (the paper's 3e-4 on the Husky)"""
    q_lr: float | None = 1e-3
    """Adam step size of the critics and the temperature (CleanRL's); None: --learning-rate"""
    buffer_trajectories: int = 0
    """replay capacity: the last buffer_trajectories * K_c transitions (0: the whole run)"""
    utd_ratio: float = 1.0
    """update-to-data ratio: gradient steps per new trainable transition, at each boundary"""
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
    """SAC's temperature when --no-autotune (CleanRL's --alpha)"""
    ent_coef: float = 0.0
    """temperature floor added to the temperature; > 0 gives the 'fixed + max entropy'
    baseline"""
    entropy_backup: bool = False
    """add the entropy bonus to the critics' bootstrap target (standard SAC); off: the
    critics learn the task's return only"""
    learning_starts: int = 0
    """the first this many samples take uniformly random actions and no gradient steps"""
    noise_color: float = 1.0
    """exponent beta of the exploration noise's spectrum 1/f^beta over an episode: 1 pink,
    0 white (standard SAC), 2 red; each step's noise is N(0, 1)"""
    init_log_std: float = -0.2
    """initial log-std of the pre-tanh Gaussian, about where the squashed policy's entropy
    peaks"""
    hidden_sizes: tuple[int, ...] = (128, 128)
    """hidden layer widths of the actor and of each critic (CleanRL's: 256 256; the
    paper's: 64 128 512 128 64)"""
    activation: Literal["relu", "tanh"] = "relu"
    """activation between the hidden layers (the paper: ReLU)"""


def check_args(args: Args) -> None:
    """Every flag, the run folder and the env, before any work (``training.ArgChecks``)."""
    checks = training.ArgChecks(args)
    if args.alpha is not None and args.alpha < 1:  # CleanRL's --alpha is the temperature
        checks.error("alpha", f"--alpha is CCE's sensitivity; the temperature is --sac-alpha "
                              f"(got --alpha {args.alpha})")
    if args.q_lr is not None:
        checks.check("q_lr", args.q_lr > 0, "> 0")
    checks.each(("batch_size", "policy_frequency", "target_network_frequency",
                 "probe_states"), lambda value: value >= 1, ">= 1")
    checks.each(("buffer_trajectories", "learning_starts", "ent_coef", "sac_alpha"),
                lambda value: value >= 0, ">= 0")
    checks.check("utd_ratio", args.utd_ratio > 0, "> 0")
    checks.each(("gamma", "tau"), lambda value: 0.0 <= value <= 1.0, "in [0, 1]")
    checks.check("noise_color", 0.0 <= args.noise_color <= 2.0, "in [0, 2]")
    if training.vectorized(args):
        checks.error("num_envs", "--num-envs must be 1, without --async-envs: SAC's gradient "
                                 "steps per sample, not the env, bound its speed, so sub-envs "
                                 "would not make it faster, and its exploration noise and "
                                 "replay window follow one env's episodes; algos/ppo.py and "
                                 "algos/reinforce.py take --num-envs")
    checks.finish(initial_policy_entropy)


def initial_policy_entropy(args: Args, act_dim: int) -> float:
    """H_0 as ``policy_entropy`` will measure it, before the floor: the tanh-Gaussian
    entropy at mean 0 and --init-log-std, where the initial actor starts in every state.
    2**16 samples: the probe averages 256 per state over up to --probe-states states, so one
    state's 256 would be 0.03 nats off."""
    return float(tanh_gaussian_entropy(np.zeros(act_dim), np.full(act_dim, args.init_log_std),
                                       num_samples=2**16, seed=0))


def make_env(args: Args) -> Any:
    env = training.base_env(args, normalize_obs=False)
    # CCE: the outermost wrapper chooses the trajectory lengths and flags the boundaries.
    return training.seed_spaces(training.boundary_wrapper(env, args), args.seed)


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


def mlp(sizes: list[int], activation: str) -> nn.Sequential:
    """Linear layers of the given sizes, each followed by ``activation``."""
    # ReLU in place on the Linear's fresh output (its backward needs only the result): one
    # activation-sized buffer fewer per layer, the same numbers.
    act = {"relu": lambda: nn.ReLU(inplace=True), "tanh": nn.Tanh}[activation]
    layers: list[nn.Module] = []
    for fan_in, fan_out in itertools.pairwise(sizes):
        layers += [training.layer_init(nn.Linear(fan_in, fan_out)), act()]
    return nn.Sequential(*layers)


class SoftQNetwork(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, args: Args) -> None:
        super().__init__()
        *hidden, _ = mlp([obs_dim + act_dim, *args.hidden_sizes, 1], args.activation)
        self.net = nn.Sequential(*hidden)  # no activation after the output layer
        training.layer_init(self.net[-1], std=1.0)

    def forward(self, obs_actions: torch.Tensor) -> torch.Tensor:
        return self.net(obs_actions).squeeze(-1)


class TwinQ(nn.Module):
    """SAC's two soft Q-networks; ``forward`` concatenates its inputs once for both."""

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
        self.fc_mean = training.layer_init(nn.Linear(args.hidden_sizes[-1], act_dim), std=0.01)
        # Bias so that the clamped log-std starts at --init-log-std in every state.
        start = 2 * (args.init_log_std - LOG_STD_MIN) / (LOG_STD_MAX - LOG_STD_MIN) - 1
        self.fc_logstd = training.layer_init(nn.Linear(args.hidden_sizes[-1], act_dim),
                                             std=0.01, bias=float(np.arctanh(start)))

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
        mean, log_std = actor(torch.from_numpy(observations).to(actor.fc_mean.weight.device))
    estimate = float(np.mean(tanh_gaussian_entropy(mean.cpu().numpy(), log_std.cpu().numpy(),
                                                   seed=0)))
    return max(estimate, floor)


def informative(reward: float, first_reward: float, terminated: bool) -> bool:
    """Whether a transition ends "no signal": its reward differs from the run's first one, or
    it terminates under a constant non-zero reward (a survival task's only information)."""
    return reward != first_reward or (terminated and reward != 0.0)


class Columns(NamedTuple):
    """Where a transition's parts lie in a row of the replay storage."""

    obs: slice
    act: slice
    rew: slice
    term: slice
    next_obs: slice


def probe_observations(store: np.ndarray, stored: int, obs_col: slice, rng: np.random.Generator,
                       size: int) -> np.ndarray:
    """Up to ``size`` observations drawn uniformly from the first ``stored`` rows."""
    return np.ascontiguousarray(store[rng.integers(0, stored, size=min(size, stored)), obs_col])


@dataclass
class Learner:
    """SAC's networks, optimisers and temperature, and the latest losses (read out once per
    episode: no host round trip per gradient step)."""

    actor: Actor
    qf: TwinQ
    qf_target: TwinQ
    actor_optimizer: torch.optim.Optimizer
    q_optimizer: torch.optim.Optimizer
    log_alpha: torch.Tensor
    alpha_optimizer: torch.optim.Optimizer
    target_entropy: float
    temperature: torch.Tensor  # of the soft targets and the actor loss: alpha + --ent-coef
    gradient_steps: int = 0
    losses: dict[str, torch.Tensor | None] = field(default_factory=dict)


def make_learner(obs_dim: int, act_dim: int, args: Args,
                 device: torch.device | str = "cpu") -> Learner:
    q_lr = args.learning_rate if args.q_lr is None else args.q_lr
    actor = Actor(obs_dim, act_dim, args).to(device)
    qf, qf_target = TwinQ(obs_dim, act_dim, args), TwinQ(obs_dim, act_dim, args)
    qf_target.load_state_dict(qf.state_dict())
    qf.to(device)
    qf_target.to(device).requires_grad_(False)
    q_optimizer = torch.optim.Adam(qf.parameters(), lr=q_lr, fused=True)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=args.learning_rate, fused=True)
    log_alpha = torch.tensor(float(np.log(max(args.sac_alpha, 1e-8))), requires_grad=True,
                             device=device)
    alpha_optimizer = torch.optim.Adam([log_alpha], lr=q_lr, fused=True)
    return Learner(actor, qf, qf_target, actor_optimizer, q_optimizer, log_alpha,
                   alpha_optimizer, target_entropy=-float(act_dim),
                   temperature=log_alpha.detach().exp() + args.ent_coef)


def actor_steps(learner: Learner, b_obs: torch.Tensor, args: Args) -> None:
    """--policy-frequency actor (and temperature) steps on one minibatch."""
    learner.qf.requires_grad_(False)  # the actor loss needs no critic gradients
    for _ in range(args.policy_frequency):
        pi, log_pi = learner.actor.sample(b_obs)
        min_q_pi = torch.min(*learner.qf(b_obs, pi))
        actor_loss = (learner.temperature * log_pi - min_q_pi).mean()
        learner.actor_optimizer.zero_grad()
        actor_loss.backward()
        learner.actor_optimizer.step()
        if args.autotune:
            alpha_loss = (-learner.log_alpha.exp() * (log_pi.detach()
                                                      + learner.target_entropy)).mean()
            learner.alpha_optimizer.zero_grad()
            alpha_loss.backward()
            learner.alpha_optimizer.step()
            learner.temperature = learner.log_alpha.detach().exp() + args.ent_coef
    learner.qf.requires_grad_(True)
    learner.losses["actor_loss"] = actor_loss.detach()
    learner.losses["alpha_loss"] = alpha_loss.detach() if args.autotune else None


def update(learner: Learner, batches: torch.Tensor, store: torch.Tensor, columns: Columns,
           args: Args) -> None:
    """SAC's gradient steps at a trajectory boundary, one per row of ``batches`` (the
    storage rows of each minibatch)."""
    q_params, q_target_params = list(learner.qf.parameters()), \
        list(learner.qf_target.parameters())
    for step_indices in batches:
        learner.gradient_steps += 1
        batch = store[step_indices].to(learner.log_alpha.device)
        b_obs, b_act, b_next_obs = batch[:, columns.obs], batch[:, columns.act], \
            batch[:, columns.next_obs]
        b_rew, b_term = batch[:, columns.rew.start], batch[:, columns.term.start]
        with torch.no_grad():
            next_act, next_log_prob = learner.actor.sample(b_next_obs)
            min_q_next = torch.min(*learner.qf_target(b_next_obs, next_act))
            if args.entropy_backup:
                min_q_next = min_q_next - learner.temperature * next_log_prob
            q_target = b_rew + (1 - b_term) * args.gamma * min_q_next
        qf1_values, qf2_values = learner.qf(b_obs, b_act)
        qf1_loss = F.mse_loss(qf1_values, q_target)
        qf2_loss = F.mse_loss(qf2_values, q_target)
        learner.q_optimizer.zero_grad()
        (qf1_loss + qf2_loss).backward()
        learner.q_optimizer.step()
        if learner.gradient_steps % args.policy_frequency == 0:
            actor_steps(learner, b_obs, args)
        if learner.gradient_steps % args.target_network_frequency == 0:
            torch._foreach_lerp_(q_target_params, q_params, args.tau)
        learner.losses.update(qf1_values=qf1_values.detach(), qf2_values=qf2_values.detach(),
                              qf1_loss=qf1_loss.detach(), qf2_loss=qf2_loss.detach())


def log_losses(log: training.RunLog, learner: Learner, step: int) -> None:
    """The last gradient step's losses (CleanRL's keys), once per episode."""
    losses = learner.losses
    if "qf1_loss" in losses:
        values = {name: losses[name].mean().item() for name in (  # type: ignore[union-attr]
            "qf1_values", "qf2_values", "qf1_loss", "qf2_loss")}
        for name, value in values.items():
            log.scalar(f"losses/{name}", value, step)
        log.scalar("losses/qf_loss", (values["qf1_loss"] + values["qf2_loss"]) / 2, step)
    for name in ("actor_loss", "alpha_loss"):
        if losses.get(name) is not None:
            log.scalar(f"losses/{name}", losses[name].item(), step)  # type: ignore[union-attr]


def main(args: Args) -> dict[str, Any]:
    check_args(args)
    args, run_dir = training.prepare_run(args)
    device = training.seed_everything(args)
    noise = np.random.default_rng(args.seed)
    sampler = np.random.default_rng(args.seed + 1)  # replay minibatches
    prober = np.random.default_rng(args.seed + 2)  # entropy probe states

    env = make_env(args)
    check_wrapper_order(env)  # CCE: TimeLimit inside the boundary wrapper
    obs_dim = int(np.prod(env.observation_space.shape))
    act_dim = int(np.prod(env.action_space.shape))
    action_low, action_half = training.action_scale(env.action_space)
    entropy_floor = training.cce_entropy_floor(args, act_dim)
    learner = make_learner(obs_dim, act_dim, args, device)
    log = training.RunLog(run_dir, args, entropy_tag=None)
    runner = training.Runner(env, args, log)

    # Append-only storage of every transition of the budget, one row per transition
    # [obs, action, reward, terminated, next_obs] (one gather per minibatch); the replay
    # buffer is the window [replay_start, stored) of it, whose length may follow K_c.
    T = args.max_episode_steps
    budget = args.total_timesteps or args.total_episodes * T
    columns = Columns(*(slice(a, b) for a, b in itertools.pairwise(
        np.cumsum([0, obs_dim, act_dim, 1, 1, obs_dim]))))
    store = np.zeros((budget, columns.next_obs.stop), dtype=np.float32)
    store_t = torch.from_numpy(store)
    stored, replay_start, replay_size = 0, 0, 0

    updates, pending = 0, 0
    signal = False  # the returns carry information (see informative)
    initial_entropy: float | None = None
    h_next = float("nan")
    seconds = dict.fromkeys(("acting", "env", "updates"), 0.0)  # wall clock spent in each
    obs = runner.reset()
    while runner.running:
        t = runner.episode_step
        if t == 0:
            episode_noise = colored_noise(noise, args.noise_color, (act_dim,), T)
        clock = time.perf_counter()
        row = store[stored]
        row[columns.obs] = obs
        if stored < args.learning_starts:
            action = noise.uniform(-1.0, 1.0, act_dim).astype(np.float32)
        else:
            with torch.inference_mode():
                mean, log_std = learner.actor(store_t[stored, columns.obs].to(device))
            action = np.tanh(mean.cpu().numpy() + np.exp(log_std.cpu().numpy())
                             * episode_noise[:, t])
        row[columns.act] = action
        seconds["acting"] += (now := time.perf_counter()) - clock
        clock = now
        step = runner.step(action_low + (row[columns.act] + 1.0) * action_half)
        seconds["env"] += time.perf_counter() - clock
        reward, terminated = float(step.reward[0]), bool(step.terminated[0])
        row[columns.next_obs] = step.obs
        row[columns.rew] = reward
        row[columns.term] = float(terminated)  # truncation and cuts still bootstrap
        first_reward = float(store[0, columns.rew.start])
        signal = signal or informative(reward, first_reward, terminated)
        stored += 1
        pending += signal and stored > args.learning_starts

        # CCE: one update (utd_ratio * n gradient steps) at every flagged step.
        if step.boundary:
            clock = time.perf_counter()
            if updates == 0:
                initial_entropy = policy_entropy(learner.actor, probe_observations(
                    store, stored, columns.obs, prober, args.probe_states), entropy_floor)
                env.report_entropy(initial_entropy)  # CCE: H_0, the initial policy's
            # CCE: the replay capacity follows the trajectory length in force.
            capacity = budget if args.buffer_trajectories == 0 else \
                args.buffer_trajectories * step.trajectory_length
            replay_start = max(replay_start, stored - capacity)
            # No update on no signal: a boundary before the first informative reward
            # takes no gradient step (it is still counted, and the entropy reported).
            steps = max(1, round(args.utd_ratio * pending)) if pending else 0
            pending = 0
            update(learner, torch.from_numpy(sampler.integers(
                replay_start, stored, size=(steps, args.batch_size))), store_t, columns, args)
            seconds["updates"] += time.perf_counter() - clock
            updates += 1
            if stored - replay_start != replay_size:  # logged when it changes
                replay_size = stored - replay_start
                log.scalar("cce/replay_size", replay_size, env.samples_used)
            # CCE: the next K_c follows it (Algorithm 1: the next episode's, at its end).
            if step.ended[0] or runner.spanning:
                h_next = policy_entropy(learner.actor, probe_observations(
                    store, stored, columns.obs, prober, args.probe_states), entropy_floor)
                env.report_entropy(h_next)
        if step.ended[0]:
            at = env.samples_used
            log.scalar("losses/entropy", h_next, at)
            log.scalar("losses/alpha", float(learner.temperature) - args.ent_coef, at)
            log.scalar("losses/gradient_steps", learner.gradient_steps, at)
            for name, value in seconds.items():  # cumulative seconds: where the time goes
                log.scalar(f"charts/seconds_{name}", value, at)
            log.scalar("cce/updates", updates, at)
            log_losses(log, learner, at)
        obs = runner.observation()

    state = {f"actor.{key}": value for key, value in learner.actor.state_dict().items()}
    for suffix, twin in (("", learner.qf), ("_target", learner.qf_target)):
        state |= {f"{name}{suffix}.{key}": value for name, net in (
            ("qf1", twin.qf1), ("qf2", twin.qf2)) for key, value in net.state_dict().items()}
    state["log_alpha"] = learner.log_alpha.detach()
    return log.finish(env, algo="sac", updates=updates, initial_entropy=initial_entropy,
                      entropy_floor=entropy_floor, policy={
                          "actor": learner.actor.deterministic(), "squash": "tanh",
                          "agent_state_dict": state})


if __name__ == "__main__":
    training.command_line(main, Args, __file__)
