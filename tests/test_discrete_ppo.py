"""Discrete actions: ``algos/ppo.py``'s categorical policy, and the other scripts' refusal.

A ``Discrete(n)`` action space gets a categorical policy (an MLP from the observation to n
logits, CleanRL's ppo.py) whose entropy over the probe states, ``categorical_entropy``,
drives K_c (eq. 5 from H_0 = log n of the near-uniform initial policy down to the floor 0,
a deterministic choice). It works with ``--num-envs``, ``--flatten-obs`` and every length
rule. ``algos/reinforce.py`` and ``algos/sac.py`` learn continuous actions only and say so,
pointing to ``algos/ppo.py`` and ``cce_sb3``'s CCEPPO / CCEA2C.
"""

from __future__ import annotations

import json
import math
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.test_algos import ROOT, algo, command, run, subprocess_env
from tests.test_cli_errors import refused

DISCRETE = json.dumps({"actions": "discrete"})


def test_cartpole_trains_from_the_command_line_and_k_leaves_k0(tmp_path: Path) -> None:
    result = subprocess.run(
        [*command("ppo", "path"), "--env-id", "CartPole-v1", "--total-episodes", "20",
         "--output-dir", str(tmp_path), "--run-name", "cartpole", "--threads", "1"],
        capture_output=True, text=True, env=subprocess_env(), timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "cartpole" / "summary.json").read_text())
    assert (summary["args"]["k0"], summary["args"]["alpha"]) == (50, 1000.0)  # T = 500
    lengths = summary["per_episode"]["trajectory_length"]
    # Seeds 0-4 on an AVX2 EPYC: the largest K_c of 20 episodes was 64 to 537.
    assert lengths[0] == 50 and max(lengths) > 50
    assert summary["initial_entropy"] == pytest.approx(math.log(2), abs=1e-3)


def test_k_c_is_eq_5_of_the_categorical_entropy(tmp_path: Path) -> None:
    summary = run("ppo", tmp_path, env_kwargs=DISCRETE, total_episodes=12,
                  learning_rate=0.01, alpha=200.0)
    episodes = summary["per_episode"]
    h0 = summary["initial_entropy"]
    assert h0 == pytest.approx(math.log(3), abs=1e-3) and summary["entropy_floor"] == 0.0
    assert len(set(episodes["policy_entropy"])) > 1
    for h, k in zip(episodes["policy_entropy"], episodes["trajectory_length"], strict=True):
        assert k == max(1, round(200.0 - h / h0 * (200.0 - 5)))


@pytest.mark.parametrize(("overrides"), [
    {"num_envs": 3},
    {"num_envs": 2, "async_envs": True, "trajectory": "random", "k0": None, "alpha": None},
    {"trajectory": "fixed", "boundary_at_episode_end": False},
    {"env_kwargs": json.dumps({"actions": "discrete", "goal_dict": True}), "flatten_obs": True},
])
def test_the_categorical_policy_runs_with_every_option(overrides: dict, tmp_path: Path) -> None:
    summary = run("ppo", tmp_path, **{"env_kwargs": DISCRETE, "total_episodes": 8,
                                      **overrides})
    assert summary["episodes"] >= 8 and summary["updates"] == summary["trajectories"] > 0


def test_the_categorical_policy_samples_its_probabilities() -> None:
    module = algo("ppo")
    agent = module.CategoricalAgent(1, 3, module.Args(hidden_sizes=(4,)))
    with torch.no_grad():
        agent.actor[-1].weight.zero_()
        agent.actor[-1].bias.copy_(torch.log(torch.tensor([0.2, 0.3, 0.5])))
    draws = agent.sample(np.zeros((20_000, 1), dtype=np.float32), np.random.default_rng(0))
    counts = np.bincount(draws, minlength=3)
    expected = 20_000 * np.array([0.2, 0.3, 0.5])
    assert np.all(np.abs(counts - expected) < 5 * np.sqrt(expected))  # 5-sigma binomial
    assert agent.entropy_at(np.zeros((2, 1)))[0] == pytest.approx(
        -sum(p * math.log(p) for p in (0.2, 0.3, 0.5)), abs=1e-6)


def test_the_checkpoint_is_the_argmax_of_the_logits(tmp_path: Path) -> None:
    """What --save-model passes to the policy format (squash "argmax", the actions' first
    and last, the MLP from observation to logits)."""
    module = algo("ppo")
    agent = module.CategoricalAgent(2, 3, module.Args(hidden_sizes=(8,)))
    checkpoint = agent.checkpoint(object())  # no normalisation in a bare object
    assert checkpoint["squash"] == "argmax" and checkpoint["obs_normalization"] is None
    obs = torch.randn(5, 2)
    assert torch.equal(checkpoint["actor"](obs), agent.actor(obs))
    assert checkpoint["actor"](obs).shape == (5, 3)


@pytest.mark.parametrize("name", ["reinforce", "sac"])
def test_the_continuous_scripts_point_to_ppo_and_cce_sb3(name: str, tmp_path: Path) -> None:
    message = refused(name, tmp_path, env_kwargs=DISCRETE)
    assert "has discrete actions, Discrete(3), and this script learns continuous ones" in message
    assert "algos/ppo.py" in message and "CCEPPO / CCEA2C" in message


def test_multi_discrete_actions_are_refused(tmp_path: Path) -> None:
    message = refused("ppo", tmp_path, env_kwargs=json.dumps({"actions": "multi_discrete"}))
    assert "must have a bounded Box action space of shape (N,) or Discrete, got " \
           "MultiDiscrete([3])" in message


def argmax_policies_saved() -> bool:
    """Whether cce_experiments.formats saves squash="argmax" policies (the discrete format,
    added on another branch at the time of writing)."""
    from cce_experiments import formats

    with tempfile.TemporaryDirectory() as folder:
        try:
            formats.save_policy(Path(folder), torch.nn.Sequential(torch.nn.Linear(1, 2)),
                                algo="ppo", env_id="x", observation_shape=(1,), action_low=0,
                                action_high=1, activation="tanh", squash="argmax", args={})
        except ValueError:
            return False
    return True


@pytest.mark.skipif(not argmax_policies_saved(), reason="the policy format has no argmax yet")
def test_a_discrete_run_saves_its_deterministic_policy(tmp_path: Path) -> None:
    from cce_experiments.formats import load_policy

    run("ppo", tmp_path, env_kwargs=DISCRETE, total_episodes=4, save_model=True)
    policy = load_policy(tmp_path / "run")
    actions = policy(np.array([[0.6], [-0.6]], dtype=np.float32))
    assert set(np.asarray(actions).reshape(-1).tolist()) <= {0, 1, 2}
