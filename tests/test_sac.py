"""SAC-specific behaviour of ``algos/sac.py``: the entropy floor with the tanh Jacobian, no
update on no signal, the exploration noise, the twin critics, and ``--alpha`` (CCE's) kept
apart from the temperature (``--sac-alpha``).
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import cce_envs  # noqa: F401 - registers cce/PointGoal-v0
from cce_experiments import training
from cce_wrappers import ConfidenceControlledExploration, tanh_gaussian_entropy
from tests.test_algos import algo

ENV_ID = "tests.sparse_goal_env:SparseGoal-v0"
TINY: dict[str, Any] = {
    "env_id": ENV_ID, "max_episode_steps": 25, "total_episodes": 6, "hidden_sizes": (16, 16),
    "k0": 5, "alpha": 50.0, "batch_size": 16, "progress": False,
}


def sac() -> ModuleType:
    """The module ``algos.sac``."""
    return algo("sac")


def run(tmp_path: Path, **overrides: Any) -> dict[str, Any]:
    module = sac()
    return module.main(module.Args(**{**TINY, "output_dir": str(tmp_path), "run_name": "run",
                                      **overrides}))


def scalars(tmp_path: Path, tag: str) -> list[float]:
    events = EventAccumulator(str(tmp_path / "run"))
    events.Reload()
    return [event.value for event in events.Scalars(tag)]


def saturated_actor(args: Any, obs_dim: int, act_dim: int, mean: float) -> Any:
    """An actor whose pre-tanh mean is ``mean`` and log-std LOG_STD_MIN in every state."""
    actor = sac().Actor(obs_dim, act_dim, args)
    with torch.no_grad():
        for layer, bias in ((actor.fc_mean, mean), (actor.fc_logstd, -20.0)):
            layer.weight.zero_()
            layer.bias.fill_(bias)
    return actor


# -- the tanh Jacobian and the entropy floor --------------------------------------------------
def test_saturated_policy_is_reported_at_the_floor_and_k_stays_at_most_alpha() -> None:
    module = sac()
    args = module.Args(**TINY)
    floor = training.cce_entropy_floor(args, 2)
    observations = np.zeros((32, 2), dtype=np.float32)
    actor = saturated_actor(args, 2, 2, mean=6.0)
    with torch.no_grad():
        mean, log_std = actor(torch.from_numpy(observations))
    estimate = float(np.mean(tanh_gaussian_entropy(mean.numpy(), log_std.numpy(), seed=0)))
    assert estimate < floor - 10  # the tanh Jacobian takes the estimate far below the floor
    reported = module.policy_entropy(actor, observations, floor)
    assert reported == floor
    env = ConfidenceControlledExploration(gym.make("cce/PointGoal-v0"), k0=20, alpha=400.0,
                                          entropy_floor=floor)
    h0 = module.policy_entropy(module.Actor(2, 2, args), observations, floor)
    env.report_entropy(h0)
    assert env.report_entropy(reported) == 400  # without the floor: K_c far above alpha
    # An unsaturated policy's estimate is passed through unchanged.
    centred = module.Actor(2, 2, args)
    with torch.no_grad():
        mean, log_std = centred(torch.from_numpy(observations))
    assert module.policy_entropy(centred, observations, floor) == pytest.approx(float(np.mean(
        tanh_gaussian_entropy(mean.numpy(), log_std.numpy(), seed=0))))


def test_training_run_never_exceeds_alpha_or_its_buffer(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """End to end: a policy whose estimate sinks below the floor (as a saturated one does)
    keeps K_c <= alpha and the tied replay buffer <= buffer_trajectories * alpha."""
    module = sac()
    calls = []

    def sinking(mean: Any, log_std: Any, **kwargs: Any) -> np.ndarray:
        calls.append(1)
        value = tanh_gaussian_entropy(mean, log_std, **kwargs)
        return value if len(calls) == 1 else value - 100.0 * len(calls)

    monkeypatch.setattr(module, "tanh_gaussian_entropy", sinking)
    summary = run(tmp_path, total_episodes=6, buffer_trajectories=2, alpha=30.0)
    lengths = summary["per_episode"]["trajectory_length"]
    assert lengths[0] == 5 and max(lengths[1:]) == 30 and min(lengths[2:]) == 30
    assert all(h >= summary["entropy_floor"] for h in summary["per_episode"]["policy_entropy"][1:])
    assert max(scalars(tmp_path, "cce/replay_size")) <= 2 * 30


# -- no update on no signal -------------------------------------------------------------------
UNREACHABLE = {"env_id": "cce/PointGoal-v0", "max_episode_steps": 20,
               "env_kwargs": '{"distance": 1.9, "radius": 0.05}'}  # 20 steps cover 1.0 at most


def test_no_gradient_step_before_the_first_informative_reward(tmp_path: Path) -> None:
    summary = run(tmp_path, **UNREACHABLE, total_episodes=5, save_model=True)
    assert not any(summary["per_episode"]["success"])
    assert summary["updates"] == summary["trajectories"] >= 5  # boundaries still count
    assert set(scalars(tmp_path, "losses/gradient_steps")) == {0.0}
    # The policy is the initial one: its entropy stays H_0 (up to the probe states drawn:
    # at most 0.0061 off on seeds 0-4, AVX-512 and AVX2 kernels), so K_c stays K_0; and its
    # weights are the initial ones.
    entropies = summary["per_episode"]["policy_entropy"][1:]
    assert entropies == pytest.approx([summary["initial_entropy"]] * len(entropies), abs=0.01)
    assert set(summary["per_episode"]["trajectory_length"]) == {TINY["k0"]}
    state = torch.load(tmp_path / "run" / "policy.pt", weights_only=True)["agent_state_dict"]
    torch.manual_seed(1)  # the script's seed: its actor is the first network it builds
    fresh = {f"actor.{k}": v for k, v in sac().Actor(2, 2, sac().Args(**TINY)).state_dict()
             .items()}
    for key, value in fresh.items():
        assert torch.equal(state[key], value), key


def test_gradient_steps_start_with_the_signal(tmp_path: Path) -> None:
    """Seeds 0-4, AVX-512 and AVX2 kernels: 1-3 successes in 8 episodes, the first by the
    initial policy (no gradient step before it, so no float path decides it). Runs seed 1."""
    summary = run(tmp_path, total_episodes=8)
    successes = summary["per_episode"]["success"]
    assert any(successes)
    steps = scalars(tmp_path, "losses/gradient_steps")
    first = successes.index(True)
    assert steps[:first] == [0.0] * first  # no reward but 0 before the first success
    assert steps[first] > 0


def test_learning_starts_means_random_actions_and_no_gradient_steps(tmp_path: Path) -> None:
    summary = run(tmp_path, total_episodes=4, learning_starts=10_000, trajectory="fixed",
                  fixed_length=1)
    assert summary["updates"] == summary["samples_used"]
    assert set(scalars(tmp_path, "losses/gradient_steps")) == {0.0}


# -- exploration noise ------------------------------------------------------------------------
@pytest.mark.parametrize("steps", [200, 25, 7])
@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_colored_noise_is_standard_normal_per_step(beta: float, steps: int) -> None:
    noise = sac().colored_noise(np.random.default_rng(0), beta, (3000, 2), steps)
    assert noise.shape == (3000, 2, steps)
    assert np.abs(noise.mean(axis=(0, 1))).max() < 0.1
    assert np.abs(noise.std(axis=(0, 1)) - 1).max() < 0.1
    lag1 = float(np.mean(noise[..., 1:] * noise[..., :-1]))
    assert (abs(lag1) < 0.05) if beta == 0 else lag1 > 0.25


# -- the twin critics -------------------------------------------------------------------------
def test_twin_critics_are_independent_and_the_checkpoint_names_both(tmp_path: Path) -> None:
    module = sac()
    qf = module.TwinQ(3, 2, module.Args(**{**TINY, "hidden_sizes": (8, 16)}))
    obs, act = torch.randn(5, 3), torch.randn(5, 2)
    q1, q2 = qf(obs, act)
    assert q1.shape == q2.shape == (5,) and not torch.allclose(q1, q2)
    assert torch.equal(q1, qf.qf1.net(torch.cat([obs, act], -1)).squeeze(-1))
    q1.sum().backward()
    assert all(p.grad is None for p in qf.qf2.parameters())
    run(tmp_path, total_episodes=2, save_model=True)
    state = torch.load(tmp_path / "run" / "policy.pt", weights_only=True)["agent_state_dict"]
    for name in ("qf1", "qf2", "qf1_target", "qf2_target"):
        assert f"{name}.net.0.weight" in state and f"{name}.net.4.bias" in state


def test_the_documented_paper_flag_set_parses_to_the_paper_settings() -> None:
    import re

    import tyro

    module = sac()
    flags = re.search(r"The paper's Husky settings.*?``(--[^`]+)``", module.__doc__, re.S)
    assert flags is not None
    args = tyro.cli(module.Args, args=flags.group(1).split())
    # E = 150: the default budget (--total-episodes unset, and no --total-timesteps)
    assert args.env_id == "cce/HuskyEven-v0" and args.total_episodes is None
    assert args.total_timesteps is None and training.DEFAULT_EPISODES == 150
    assert args.hidden_sizes == (64, 128, 512, 128, 64) and args.activation == "relu"
    assert args.learning_rate == args.q_lr == 3e-4
    assert (args.k0, args.alpha) == (180, 3200.0)
    assert args.entropy_backup and args.noise_color == 0 and args.batch_size == 256


def test_what_counts_as_signal(tmp_path: Path) -> None:
    informative = sac().informative
    assert not informative(0.0, 0.0, terminated=False)
    assert not informative(0.0, 0.0, terminated=True)  # all-zero returns, terminal or not
    assert informative(1.0, 0.0, terminated=False)
    assert not informative(1.0, 1.0, terminated=False)
    assert informative(1.0, 1.0, terminated=True)  # a survival task's failure
    # Zero rewards and scheduled terminations: no gradient step in the whole run.
    run(tmp_path, env_id="tests.scheduled_env:ScheduledEpisode-v0", max_episode_steps=20,
        env_kwargs='{"episode_lengths": [7, 12]}', total_episodes=4)
    assert set(scalars(tmp_path, "losses/gradient_steps")) == {0.0}


# -- CCE's alpha is not the temperature -------------------------------------------------------
@pytest.mark.parametrize("value", [0.2, 0.0, 0.999])
def test_a_temperature_passed_as_alpha_is_refused(value: float, tmp_path: Path) -> None:
    """CleanRL's ``--alpha 0.2`` is SAC's temperature; here --alpha is CCE's sensitivity
    (a trajectory length), so a value below 1 is refused with one line naming the flag
    that sets the temperature, before any work."""
    with pytest.raises(training.ArgsError) as caught:
        run(tmp_path, alpha=value)
    assert str(caught.value) == (f"--alpha is CCE's sensitivity; the temperature is "
                                 f"--sac-alpha (got --alpha {value})")
    assert not any(tmp_path.iterdir())
    # 1 is a length: not taken for a temperature (K = 1 throughout, so it is a constant K)
    run(tmp_path, alpha=1.0, k0=1, allow_constant_k=True, total_episodes=1)
