"""``--trajectory random`` in all three scripts: the random-length baselines of CCE.

MAC's geometric law by default (K = 2**J, J ~ Geometric(1/2), capped at log2 T), uniform on
[k0, alpha] with ``--random-law uniform`` (CCE's k0 and alpha, and their defaults); seeded
from ``--seed``. The lengths never depend on the policy, so a run's K per episode is the
sequence a fresh ``RandomTrajectoryLength`` draws from the same seed.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import pytest

from cce_experiments import training
from cce_wrappers import TRAJECTORY_LENGTH, RandomTrajectoryLength
from tests.test_algos import ALGOS, ENV_ID, run
from tests.test_vector_scripts import boundary_lengths

RANDOM = {"trajectory": "random", "k0": None, "alpha": None}


def drawn_lengths(episodes: int, seed: int, **law: object) -> list[int]:
    """K of each of ``episodes`` episodes, as a fresh wrapper seeded like the scripts draws
    them (one draw per episode start under Algorithm 1, whatever the actions)."""
    env = RandomTrajectoryLength(gym.make(ENV_ID, max_episode_steps=25), seed=seed, **law)
    lengths = [env.reset(seed=seed)[1][TRAJECTORY_LENGTH]]
    while len(lengths) < episodes:
        if any(env.step(env.action_space.sample())[2:4]):
            lengths.append(env.reset()[1][TRAJECTORY_LENGTH])
    return lengths


@pytest.mark.parametrize("name", ALGOS)
def test_geometric_lengths_are_macs_and_seeded(name: str, tmp_path: Path) -> None:
    summary = run(name, tmp_path, total_episodes=8, **RANDOM)
    lengths = summary["per_episode"]["trajectory_length"]
    assert lengths == drawn_lengths(8, seed=1)
    assert set(lengths) <= {2 ** j for j in range(1, math.floor(math.log2(25)) + 1)}
    assert len(set(lengths)) > 1  # seed 1 draws 2, 4 and 16 in 8 episodes
    other = run(name, tmp_path, run_name="seed-2", seed=2, total_episodes=8, **RANDOM)
    assert other["per_episode"]["trajectory_length"] == drawn_lengths(8, seed=2) != lengths


@pytest.mark.parametrize("name", ALGOS)
def test_uniform_lengths_lie_in_k0_alpha(name: str, tmp_path: Path) -> None:
    summary = run(name, tmp_path, total_episodes=8, trajectory="random", random_law="uniform",
                  k0=3, alpha=9.0)
    lengths = summary["per_episode"]["trajectory_length"]
    assert lengths == drawn_lengths(8, seed=1, distribution="uniform", k0=3, alpha=9)
    assert set(lengths) <= set(range(3, 10)) and len(set(lengths)) > 1
    # Without --k0/--alpha: CCE's defaults from T = 25, T // 10 = 2 and 2 T = 50.
    default = run(name, tmp_path, run_name="default", total_episodes=8, trajectory="random",
                  random_law="uniform", k0=None, alpha=None)
    assert default["args"]["k0"] == 2 and default["args"]["alpha"] == 50.0
    assert default["per_episode"]["trajectory_length"] == drawn_lengths(
        8, seed=1, distribution="uniform", k0=2, alpha=50)


def test_random_lengths_on_a_vector_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                        ) -> None:
    lengths = boundary_lengths(monkeypatch)
    summary = run("ppo", tmp_path, total_episodes=None, total_timesteps=2000, num_envs=3,
                  **RANDOM)
    assert set(lengths) <= {2, 4, 8, 16} and len(set(lengths)) > 1
    assert summary["samples_used"] == 3 * sum(lengths)  # rollouts of K steps of 3 sub-envs


@pytest.mark.parametrize(("overrides", "message"), [
    ({"k0": 3}, "--k0 and --alpha bound --random-law uniform"),
    ({"alpha": 40.0}, "--k0 and --alpha bound --random-law uniform"),
    ({"random_law": "uniform", "k0": 3, "alpha": 9.5},
     r"--alpha must be a whole number with --random-law uniform .*, got 9.5"),
])
def test_law_arguments_that_do_not_fit_are_refused(overrides: dict, message: str,
                                                   tmp_path: Path) -> None:
    settings = {**RANDOM, **overrides}
    with pytest.raises(training.ArgsError, match=message):
        run("reinforce", tmp_path, **settings)
    assert not (tmp_path / "run").exists()
