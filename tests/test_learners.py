"""What REINFORCE and PPO do with sparse rewards, one test per behaviour.

Each test fails on a script that lacks the behaviour it names:

- no update on no signal: a run that never sees a reward different from the first keeps its
  initial policy exactly (its entropy never moves), unless ``--no-skip-no-signal``;
- PPO at K = 1 still learns (a one-step trajectory's advantage is not normalised to 0), and
  an entropy bonus cannot drive the log-std to NaN (it is bounded);
- PPO's value loss is not clipped on raw returns by default: its critic tracks returns of
  ~100 within a few updates;
- PPO's gradient steps per trajectory follow its length (``--minibatch-size``);
- the entropy that drives K_c is the clipped Gaussian's (a saturated policy is confident);
- REINFORCE's reward-to-go bootstraps from V(s_next) at cuts and at the time limit.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from cce_experiments import training
from cce_experiments.training import LOG_STD_MAX, LOG_STD_MIN
from cce_wrappers import clipped_gaussian_entropy, diagonal_gaussian_entropy
from tests.test_algos import TINY, algo, run

ON_POLICY = ("reinforce", "ppo")


class ConstantRewardEnv(gym.Env):
    """Observation [t / T]; the reward is ``reward`` at every step; never terminates."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, reward: float = 0.0, horizon: int = 20) -> None:
        self.reward, self.horizon = float(reward), horizon
        self.observation_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._t = 0
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._t += 1
        return (np.array([self._t / self.horizon], dtype=np.float32), self.reward, False,
                False, {})


gym.register(id="ConstantReward-v0", entry_point=ConstantRewardEnv, max_episode_steps=20)
CONSTANT = {"env_id": "tests.test_learners:ConstantReward-v0", "max_episode_steps": 20,
            "k0": 5, "alpha": 50.0}


# -- no update on no signal ------------------------------------------------------------------
def saved_state(run_dir: Path) -> dict[str, torch.Tensor]:
    """Every network the script trained, from its ``policy.pt``."""
    return torch.load(run_dir / "policy.pt", weights_only=True)["agent_state_dict"]


def actor_change(name: str, tmp_path: Path, run_name: str, **overrides: Any) -> float:
    """Largest change of an actor parameter over a run (the critic's are left out)."""
    summary = run(name, tmp_path, run_name=run_name, save_model=True, **overrides)
    module = algo(name)
    torch.manual_seed(summary["seed"])  # main() seeds torch just before building the agent
    initial = module.Agent(1, 2, module.Args(**{**TINY, **overrides})).state_dict()
    final = saved_state(tmp_path / run_name)
    return max(float((final[key] - initial[key]).abs().max()) for key in initial
               if not key.startswith("critic."))


@pytest.mark.parametrize("name", ON_POLICY)
def test_no_signal_leaves_the_policy_untouched(name: str, tmp_path: Path) -> None:
    """Exactly 0.0 with the rule (no update at all). Without it, the actor moved by 0.10-0.70
    on seeds 0-4 (AVX-512 and AVX2 kernels): asserted > 1e-4. Runs seed 1."""
    settings = {"total_episodes": 8, "learning_rate": 0.01, **CONSTANT}
    assert actor_change(name, tmp_path, "quiet", **settings) == 0.0
    # The same run without the rule moves the policy on pure noise.
    assert actor_change(name, tmp_path, "noisy", skip_no_signal=False,
                        norm_adv="none" if name == "ppo" else "trajectory", **settings) > 1e-4


@pytest.mark.parametrize("name", ON_POLICY)
def test_a_constant_nonzero_reward_is_no_signal_either(name: str, tmp_path: Path) -> None:
    assert actor_change(name, tmp_path, "one", total_episodes=4, learning_rate=0.01,
                        env_kwargs='{"reward": 1.0}', **CONSTANT) == 0.0


# -- the policy: per-state log-std, bounded, H_0 the maximum ---------------------------------
@pytest.mark.parametrize("name", ON_POLICY)
def test_the_log_std_is_an_output_per_state(name: str) -> None:
    module = algo(name)
    agent = module.Agent(3, 2, module.Args())
    with torch.no_grad():
        agent.actor_logstd.weight.normal_()  # a trained head: the std depends on the state
        _, log_std = agent(torch.randn(5, 3))
    assert log_std.shape == (5, 2) and len(set(log_std[:, 0].tolist())) == 5
    cleanrl = module.Agent(3, 2, module.Args(policy_std="parameter", init_log_std=0.0))
    _, log_std = cleanrl(torch.randn(5, 3))
    assert torch.allclose(log_std, torch.zeros(5, 2), atol=1e-6)


@pytest.mark.parametrize("name", ON_POLICY)
def test_initial_entropy_is_the_largest_the_policy_can_have(name: str) -> None:
    module = algo(name)
    agent = module.Agent(2, 2, module.Args())
    h0 = agent.entropy_at(np.random.default_rng(0).normal(size=(64, 2)))
    peak = clipped_gaussian_entropy(np.zeros(2), np.full(2, 0.4))
    assert np.all(np.abs(peak - h0) < 1e-3)
    # Whatever the head outputs, the log-std stays in its bounds and the entropy <= H_0.
    with torch.no_grad():
        for parameter in agent.parameters():
            parameter.mul_(1000.0)
    mean, log_std = agent(torch.randn(256, 2))
    assert torch.all(torch.isfinite(mean))
    assert float(log_std.detach().min()) >= LOG_STD_MIN
    assert float(log_std.detach().max()) <= LOG_STD_MAX
    assert np.all(agent.entropy_at(np.random.default_rng(1).normal(size=(256, 2))) <= peak)


def test_ppo_entropy_bonus_cannot_run_the_log_std_to_nan(tmp_path: Path) -> None:
    summary = run("ppo", tmp_path, trajectory="fixed", fixed_length=1, ent_coef=10.0,
                  learning_rate=0.05, total_episodes=6, save_model=True)
    state = saved_state(tmp_path / "run")
    assert all(torch.all(torch.isfinite(value)) for value in state.values())
    assert all(math.isfinite(h) for h in summary["per_episode"]["policy_entropy"])


# -- PPO at K = 1, value clipping, minibatches ----------------------------------------------
def test_ppo_learns_from_one_step_trajectories(tmp_path: Path) -> None:
    """K = 1: each update sees one transition. Its advantage must still move the policy.
    Seeds 0-4, AVX-512 and AVX2 kernels: 2-11 successes in 20 episodes (the first comes from
    the initial policy: no update before it, so no float path decides it), and the entropy
    changed at every one of the 20 episodes. Runs seed 1."""
    summary = run("ppo", tmp_path, trajectory="fixed", fixed_length=1, total_episodes=20,
                  learning_rate=3e-3, update_epochs=2)
    assert any(summary["per_episode"]["success"]), "no signal reached the learner"
    entropies = summary["per_episode"]["policy_entropy"]
    assert len(set(entropies)) > 1


def critic_value_after(tmp_path: Path, run_name: str, **overrides: Any) -> float:
    """V(s_0) after 15 updates on a raw reward of 10 per step."""
    settings = {"env_id": CONSTANT["env_id"], "max_episode_steps": 20, "trajectory": "fixed",
                "fixed_length": 20, "env_kwargs": '{"reward": 10.0}', "normalize_obs": False,
                "normalize_reward": False, "gamma": 0.9, "total_episodes": 15,
                "learning_rate": 0.03, **overrides}
    run("ppo", tmp_path, run_name=run_name, save_model=True, **settings)
    module = algo("ppo")
    agent = module.Agent(1, 2, module.Args(hidden_sizes=TINY["hidden_sizes"]))
    agent.load_state_dict(saved_state(tmp_path / run_name))
    return float(agent.get_value(torch.zeros(1, 1)).detach())


def test_ppo_critic_is_not_clipped_on_raw_returns(tmp_path: Path) -> None:
    """V(s_0) = 10 (1 - 0.9^20) / 0.1 ~ 87.8. The default critic gets there in 15 updates;
    a value loss clipped at 0.2 around the old values (the old default) lags far behind.

    Depends on floating point (a training outcome). Seeds 0-4, AVX-512 and AVX2 kernels (as in
    test_learns_sparse_goal_reaching_with_defaults): V(s_0) / target 0.910-0.919 by default
    (asserted within 0.8-1.2), 0.301-0.314 clipped (asserted < 0.5). Runs seed 1."""
    target = 10 * (1 - 0.9 ** 20) / 0.1
    assert critic_value_after(tmp_path, "default") == pytest.approx(target, rel=0.2)
    assert critic_value_after(tmp_path, "clipped", clip_vloss=True) < 0.5 * target


@pytest.fixture
def adam_steps(monkeypatch) -> list[int]:  # type: ignore[no-untyped-def]
    """A list that grows by one at every Adam step taken while the test runs."""
    steps: list[int] = []
    original = torch.optim.Adam.step

    def counting_step(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        steps.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", counting_step)
    return steps


def test_ppo_gradient_steps_follow_the_trajectory_length(tmp_path: Path,
                                                         adam_steps: list[int]) -> None:
    steps = adam_steps
    summary = run("ppo", tmp_path, env_id=CONSTANT["env_id"], max_episode_steps=20,
                  trajectory="fixed", fixed_length=8, minibatch_size=3, update_epochs=2,
                  total_episodes=2)
    # Episodes of 20 steps cut at K = 8: trajectories 8, 8, 4 -> ceil(n / 3) minibatches.
    assert summary["updates"] == 6
    assert len(steps) == 2 * 2 * (3 + 3 + 2)


# -- the entropy that drives K_c -------------------------------------------------------------
@pytest.mark.parametrize("name", ON_POLICY)
def test_reported_entropy_sees_the_clipping(name: str) -> None:
    module = algo(name)
    agent = module.Agent(1, 1, module.Args(policy_std="parameter"))
    h0 = float(agent.entropy_at(np.zeros((1, 1)))[0])
    with torch.no_grad():  # mean 3, log-std -0.5: 99.9 % of the actions sit at the bound
        agent.actor_mean.bias.fill_(3.0)
        fraction = (-0.5 - LOG_STD_MIN) / (LOG_STD_MAX - LOG_STD_MIN)
        agent.actor_logstd_raw.fill_(math.log(fraction / (1 - fraction)))
    saturated = float(agent.entropy_at(np.zeros((1, 1)))[0])
    # Nearly deterministic: far below H_0, and far below the Gaussian entropy of its log-std.
    assert saturated < 0.05 < h0 and saturated < float(diagonal_gaussian_entropy(np.full(1, -0.5)))
    assert saturated == pytest.approx(clipped_gaussian_entropy(np.full(1, 3.0),
                                                               np.full(1, -0.5)), abs=1e-5)


@settings(max_examples=300, deadline=None)
@given(st.floats(-6, 6), st.floats(-5, 2))
def test_clipped_entropy_lies_between_the_floor_and_the_peak(mean: float, log_std: float
                                                              ) -> None:
    """What makes the scripts' H_0 the largest entropy: no mean and no log-std in the
    policy's range [-5, 2] has more entropy than mean 0 at log-std 0.4, where they start."""
    h = clipped_gaussian_entropy(np.array([mean]), np.array([log_std]))
    floor = log_std + 0.5 * math.log(2 * math.pi * math.e)  # the unclipped Gaussian's
    assert min(floor, 0.0) - 1e-9 <= h <= clipped_gaussian_entropy(np.zeros(1),
                                                                   np.full(1, 0.4)) + 1e-9


def test_clipped_entropy_matches_a_monte_carlo_estimate() -> None:
    rng = np.random.default_rng(0)
    mean, log_std = 0.7, -0.3
    u = np.clip(rng.normal(mean, math.exp(log_std), 2_000_000), -1, 1)
    p_low, p_high = np.mean(u == -1.0), np.mean(u == 1.0)
    inside = u[(u > -1) & (u < 1)]
    counts, edges = np.histogram(inside, bins=2000, range=(-1, 1))
    density = counts / len(u) / (edges[1] - edges[0])
    estimate = (-p_low * math.log(p_low) - p_high * math.log(p_high)
                - np.sum(density[density > 0] * np.log(density[density > 0])) * (edges[1]
                                                                               - edges[0]))
    assert clipped_gaussian_entropy(np.array([mean]), np.array([log_std])) == \
        pytest.approx(estimate, abs=3e-3)


# -- REINFORCE bootstraps ------------------------------------------------------------------
def test_reinforce_reward_to_go_bootstraps_unless_terminated(tmp_path: Path,
                                                              monkeypatch) -> None:
    module = algo("reinforce")
    bootstraps: list[float] = []
    original = module.discounted_returns

    def recording(rewards, bootstrap, gamma):  # type: ignore[no-untyped-def]
        bootstraps.append(bootstrap)
        return original(rewards, bootstrap, gamma)

    monkeypatch.setattr(module, "discounted_returns", recording)
    summary = run("reinforce", tmp_path, trajectory="fixed", fixed_length=7, total_episodes=12)
    successes = sum(bool(s) for s in summary["per_episode"]["success"])
    assert len(bootstraps) == summary["updates"]
    assert sum(b == 0.0 for b in bootstraps) == successes  # only terminations end a return
    assert len(bootstraps) > successes
    returns = original(np.array([0.0, 1.0]), 2.0, 0.5)
    assert returns.tolist() == [0.5 * (1.0 + 0.5 * 2.0), 1.0 + 0.5 * 2.0]


def test_clipped_entropy_limits_and_bad_inputs() -> None:
    log_std = np.array([-1.0, 0.3])
    unclipped = clipped_gaussian_entropy(np.zeros(2), log_std, low=-np.inf, high=np.inf)
    assert unclipped == pytest.approx(diagonal_gaussian_entropy(log_std))
    # A mean far outside the box: the action is the bound, nearly deterministic.
    assert clipped_gaussian_entropy(np.full(2, 50.0), log_std) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="need low < high"):
        clipped_gaussian_entropy(np.zeros(1), np.zeros(1), low=1.0, high=1.0)
    with pytest.raises(ValueError, match="must have one shape"):
        clipped_gaussian_entropy(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="mean must be finite"):
        clipped_gaussian_entropy(np.array([np.nan]), np.zeros(1))


# -- REINFORCE's critic regresses on recent transitions ------------------------------------
def test_value_buffer_keeps_the_most_recent_transitions() -> None:
    module = algo("reinforce")
    buffer = module.ValueBuffer(capacity=5, obs_dim=1)
    for first in (0, 3, 6):  # three trajectories of 3: 0-2, 3-5, 6-8
        values = np.arange(first, first + 3, dtype=np.float64)
        buffer.add(torch.from_numpy(values).float()[:, None], values)
    assert buffer.size == 5
    assert sorted(buffer.returns.tolist()) == [4.0, 5.0, 6.0, 7.0, 8.0]
    assert sorted(buffer.obs[:, 0].tolist()) == [4.0, 5.0, 6.0, 7.0, 8.0]
    buffer.add(torch.arange(7.0)[:, None], np.arange(7.0))  # longer than the buffer
    assert sorted(buffer.returns.tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0]


def test_value_buffer_fit_takes_as_many_steps_as_the_trajectory_alone() -> None:
    module = algo("reinforce")
    args = module.Args(value_epochs=3, minibatch_size=4)
    critic = torch.nn.Linear(1, 1)
    sizes: list[int] = []
    original = critic.forward

    def recording(inputs):  # type: ignore[no-untyped-def]
        sizes.append(len(inputs))
        return original(inputs)

    critic.forward = recording  # type: ignore[method-assign]
    optimizer = torch.optim.Adam(critic.parameters(), lr=1e-3)
    buffer = module.ValueBuffer(capacity=100, obs_dim=1)
    buffer.add(torch.zeros((90, 1)), np.zeros(90))
    rng = np.random.default_rng(0)
    module.fit_critic(critic, optimizer, torch.ones((6, 1)), np.ones(6), args, rng, buffer)
    assert sizes == [4, 4] * 3  # ceil(6 / 4) full minibatches per epoch, from 96 transitions
    sizes.clear()
    module.fit_critic(critic, optimizer, torch.ones((6, 1)), np.ones(6), args, rng)
    assert sizes == [4, 2] * 3  # without a buffer: the trajectory's 6 transitions


def test_reinforce_policy_minibatches_follow_the_trajectory_length(
        tmp_path: Path, adam_steps: list[int]) -> None:
    steps = adam_steps
    # No critic steps (--value-epochs 0), so every Adam step is a policy step.
    common = dict(env_id=CONSTANT["env_id"], max_episode_steps=20, trajectory="fixed",
                  fixed_length=8, value_epochs=0, total_episodes=2, skip_no_signal=False)
    summary = run("reinforce", tmp_path, policy_minibatch_size=3, **common)
    assert summary["updates"] == 6  # trajectories 8, 8, 4 per episode
    assert len(steps) == 2 * (3 + 3 + 2)  # ceil(n / 3) steps each
    steps.clear()
    run("reinforce", tmp_path, run_name="whole", **common)
    assert len(steps) == 6  # the default: one step on the whole trajectory


# -- REINFORCE's trust region: no update moves the policy by more than --max-kl ------------
@settings(max_examples=25, deadline=None)
@given(scale=st.floats(1e-4, 3.0), max_kl=st.floats(1e-3, 0.1), seed=st.integers(0, 2**16))
def test_reinforce_update_is_shrunk_to_the_kl_limit(scale: float, max_kl: float,
                                                     seed: int) -> None:
    module = algo("reinforce")
    torch.manual_seed(seed)
    agent = module.Agent(3, 2, module.Args())
    parameters = [p for name, p in agent.named_parameters() if not name.startswith("critic.")]
    obs = torch.randn(32, 3)
    with torch.no_grad():
        old_mean, old_log_std = agent(obs)
        old = [p.detach().clone() for p in parameters]
        step = [scale * torch.randn_like(p) for p in parameters]
        for p, delta in zip(parameters, step, strict=True):
            p.add_(delta)
        kl_of_step = module.mean_kl(agent, obs, old_mean, old_log_std).item()
    kl, beta = module.limit_kl(agent, parameters, old, obs, old_mean, old_log_std, max_kl)
    with torch.no_grad():
        assert kl == pytest.approx(module.mean_kl(agent, obs, old_mean, old_log_std).item())
    if kl_of_step <= max_kl:  # a small step is kept as it was
        assert beta == 1.0 and kl == pytest.approx(kl_of_step)
    else:  # a large one is shrunk along its own direction, to within the limit
        assert beta < 1.0 and kl <= max_kl
    for p, start, delta in zip(parameters, old, step, strict=True):
        assert torch.allclose(p, start + beta * delta, atol=1e-6)


def test_reinforce_advantages_stay_in_reward_units_by_default() -> None:
    """A lone success among near-zero advantages keeps its scale (the old running-std
    division put a weight of ~200 on it, then blew later critic noise up to its scale)."""
    module = algo("reinforce")
    args = module.Args()
    assert args.norm_adv == "none" and args.max_kl == 0.01
    torch.manual_seed(0)
    agent = module.Agent(2, 2, args)
    learner = module.Learner(agent, torch.optim.Adam(agent.parameters()), None, None)
    obs, next_obs = torch.randn(5, 2), torch.randn(1, 2)
    rewards = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    rollout = training.Rollout(5, 1, 2, (2,))
    for t in range(5):  # one trajectory of 5 steps, which terminates
        rollout.add_obs(obs[t].numpy())
        done = np.array([t == 4])
        rollout.add_step(training.Step(None, rewards[t:t + 1], done, done,
                                       next_obs.numpy(), bool(done[0]), 5))
    inputs = torch.from_numpy(rollout.value_inputs())
    weights, stats, returns = module.sample_weights(learner, inputs, rollout, args)
    with torch.no_grad():
        values = agent.critic(obs).squeeze(-1).numpy()
    assert stats["signal"] == 1.0
    assert np.allclose(returns, args.gamma ** np.arange(4, -1, -1))  # terminated: no bootstrap
    assert np.allclose(weights, (returns - values) / 5, atol=1e-6)
