"""algos/actor_critic.py: the update is the textbook formula, it learns a small grid, and it
updates at the wrapper's boundaries on exactly the transitions since the last one."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from algos import actor_critic as ac
from cce_experiments.training import ArgsError

ROOT = Path(__file__).resolve().parent.parent


def args(tmp_path: Path, **overrides) -> ac.Args:
    settings = {"output_dir": str(tmp_path), "run_name": "run", "progress": False,
                "overwrite": True} | overrides
    return ac.Args(**settings)


def recorded_batches(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, list]]:
    """Every update's batch, as the script passed it."""
    batches: list[dict[str, list]] = []
    original = ac.TabularActorCritic.update

    def recording(self, **batch):
        batches.append({key: list(values) for key, values in batch.items()})
        return original(self, **batch)

    monkeypatch.setattr(ac.TabularActorCritic, "update", recording)
    return batches


def test_the_update_is_the_one_step_average_reward_formula_on_two_states():
    """Hand-computed, every value a dyadic fraction (exact in floating point)."""
    agent = ac.TabularActorCritic(2, 2, ac.Args(learning_rate=0.5, critic_lr=0.5,
                                                reward_rate_lr=0.25))
    stats = agent.update(states=[0, 1], actions=[1, 0], rewards=[1.0, 0.0], next_states=[1, 0])
    # (0, a=1, r=1, s'=1): delta = 1 - 0 + 0 - 0 = 1; eta = 0.25; V(0) = 0.5;
    # theta[0] += 0.5 * 1 * ([0, 1] - [0.5, 0.5]).
    # (1, a=0, r=0, s'=0): delta = 0 - 0.25 + 0.5 - 0 = 0.25; eta = 0.25 + 0.25 * 0.25;
    # V(1) = 0.5 * 0.25; theta[1] += 0.5 * 0.25 * ([1, 0] - [0.5, 0.5]).
    assert agent.reward_rate == 0.3125
    assert agent.values.tolist() == [0.5, 0.125]
    assert agent.preferences.tolist() == [[-0.25, 0.25], [0.0625, -0.0625]]
    assert stats == {"td_error": 0.625, "reward_rate": 0.3125}


def test_the_entropy_probe_is_the_softmax_entropy_in_each_state():
    agent = ac.TabularActorCritic(3, 5, ac.Args())
    agent.preferences[2] = [10.0, 0.0, 0.0, 0.0, 0.0]
    entropies = agent.entropy_at(np.arange(3))
    assert entropies[:2] == pytest.approx([np.log(5)] * 2)
    assert 0 < entropies[2] < 0.01


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_it_learns_the_3x3_grid_within_100_episodes(tmp_path, seed):
    """The uniform policy needs 33.75 steps on average to reach the goal of the 3 x 3 grid
    (the hitting time of its random walk); the shortest path is 4. After 100 episodes at the
    defaults the last 10 average at most 12.2 steps on each of seeds 0-19 (CCE and fixed
    K): the bound 16 leaves a wide margin for another CPU's rounding."""
    summary = ac.main(args(tmp_path, env_kwargs='{"size": 3}', total_episodes=100, seed=seed,
                           k0=4, alpha=20))
    lengths = summary["per_episode"]["length"]
    assert np.mean(lengths[-10:]) <= 16
    assert summary["success_rate_last"] == 1.0


@pytest.mark.parametrize("k", [4, 20])
def test_fixed_k_updates_on_the_last_k_transitions_across_episode_ends(tmp_path, monkeypatch,
                                                                      k):
    batches = recorded_batches(monkeypatch)
    summary = ac.main(args(tmp_path, trajectory="fixed", fixed_length=k, total_episodes=30,
                           seed=1))
    assert {len(batch["states"]) for batch in batches} == {k}
    assert summary["updates"] == summary["trajectories"] == summary["samples_used"] // k
    # Trajectories span episodes: some batch holds the goal and the next episode's start.
    assert any(0 < batch["rewards"].index(1.0) < k - 1 for batch in batches
               if 1.0 in batch["rewards"])


def test_the_goal_leads_to_the_start_state_and_a_cut_bootstraps_where_it_was_cut(
        tmp_path, monkeypatch):
    batches = recorded_batches(monkeypatch)
    # T = 5 on the 5 x 5 grid: no episode can reach the goal (8 steps), every one is cut.
    ac.main(args(tmp_path / "cut", trajectory="fixed", fixed_length=7, total_episodes=20,
                 max_episode_steps=5))
    states = [s for batch in batches for s in batch["states"]]
    next_states = [s for batch in batches for s in batch["next_states"]]
    for step in range(len(states) - 1):
        if (step + 1) % 5 == 0:  # the truncated step: the next episode starts at 0
            assert states[step + 1] == 0
        else:
            assert next_states[step] == states[step + 1]
    assert len({next_states[step] for step in range(4, len(states), 5)}) > 1

    batches.clear()
    summary = ac.main(args(tmp_path / "goal", trajectory="fixed", fixed_length=3,
                           total_episodes=20))
    goals = [next_state for batch in batches
             for reward, next_state in zip(batch["rewards"], batch["next_states"], strict=True)
             if reward == 1.0]
    # Every goal reached (all but one trajectory, still open, updated): s' is the start
    # cell, not the goal (24).
    assert len(goals) >= sum(summary["per_episode"]["success"]) - 1 >= 10
    assert set(goals) == {0}


def test_cce_lengths_stay_in_k0_alpha_and_are_chosen_at_every_trajectory(tmp_path, monkeypatch):
    batches = recorded_batches(monkeypatch)
    summary = ac.main(args(tmp_path, k0=4, alpha=20, total_episodes=100, seed=2,
                           env_kwargs='{"size": 3}'))
    lengths = [len(batch["states"]) for batch in batches]
    assert min(lengths) >= 4 and max(lengths) <= 20 and len(set(lengths)) > 1
    # Every step belongs to one update but those of the last trajectory, still open.
    assert 0 <= summary["samples_used"] - sum(lengths) < 20
    assert summary["initial_entropy"] == pytest.approx(np.log(5))
    assert summary["updates"] == summary["trajectories"] == len(batches)


def test_random_lengths_are_mac_powers_of_two_up_to_t(tmp_path, monkeypatch):
    batches = recorded_batches(monkeypatch)
    ac.main(args(tmp_path, trajectory="random", total_episodes=60, seed=0))
    lengths = {len(batch["states"]) for batch in batches}
    assert lengths <= {2, 4, 8, 16, 32, 64, 128} and {2, 4} <= lengths


@pytest.mark.parametrize(("overrides", "message"), [
    ({"env_id": "Pendulum-v1"}, "must have a Discrete observation space"),
    ({"save_model": True}, "--save-model must be off"),
    ({"critic_lr": 0.0}, "--critic-lr must be > 0"),
    ({"reward_rate_lr": float("nan")}, "--reward-rate-lr must be finite and > 0"),
    ({"k0": 30, "alpha": 20}, "must be <= --alpha"),
    ({"k0": 200, "alpha": 400, "boundary_at_episode_end": True}, "must be below T = 200"),
    ({"entropy_floor": 2.0}, "< H_0 = 1.6094"),
    ({"total_timesteps": 5000}, "--total-timesteps is not used by the tabular actor-critic"),
    ({"num_envs": 4}, "--num-envs is not used"),
    ({"device": "cuda"}, "--device is not used"),
    # The checks every script shares (training.ArgChecks.check_run) apply here too.
    ({"trajectory": "random", "k0": 4}, "the geometric law"),
    ({"log_interval_seconds": -1.0}, "--log-interval-seconds must be >= 0"),
])
def test_bad_settings_are_refused_before_any_work(tmp_path, overrides, message):
    with pytest.raises(ArgsError, match=message.replace("(", r"\(")):
        ac.main(args(tmp_path, **overrides))
    assert not (tmp_path / "run").exists()


def test_the_command_line_reports_a_bad_env_in_one_line():
    result = subprocess.run([sys.executable, "-m", "algos.actor_critic", "--env-id",
                             "CartPole-v1", "--output-dir", "/tmp/unused-ac-runs"],
                            capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert result.returncode == 2
    assert result.stderr.startswith("actor_critic.py: error: --env-id 'CartPole-v1' must have "
                                    "a Discrete observation space")
