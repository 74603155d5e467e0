"""``--num-envs N`` in ``algos/ppo.py`` and ``algos/reinforce.py``: rollouts of a vector env.

The semantics are CleanRL's and SB3's ``n_steps`` with a variable length: one K per rollout
(CCE: from the latest entropy), all N sub-envs step K times, one update on the N x K
transitions, each sub-env bootstrapped at the cut; episodes end inside a rollout and
autoreset (``SAME_STEP``). Each test fails on a script without it: the scripts had no
``--num-envs`` before, and a rollout that ignored episode ends or bootstraps would give
other segments or other advantages.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cce_experiments import training
from tests.test_algos import ENV_ID, algo, run

ON_POLICY = ("ppo", "reinforce")


def recorded_rollouts(name: str, monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, int]]:
    """(steps, sub-envs) of every rollout the script's update() receives."""
    module = algo(name)
    sizes: list[tuple[int, int]] = []
    original = module.update

    def recording(*args: Any, **kwargs: Any) -> Any:
        rollout = next(a for a in args if isinstance(a, training.Rollout))
        sizes.append((rollout.n, rollout.num_envs))
        return original(*args, **kwargs)

    monkeypatch.setattr(module, "update", recording)
    return sizes


def boundary_lengths(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The K in force at every boundary step the runner takes."""
    lengths: list[int] = []
    original = training.Runner.step

    def recording(self: training.Runner, action: Any) -> training.Step:
        step = original(self, action)
        if step.boundary:
            lengths.append(step.trajectory_length)
        return step

    monkeypatch.setattr(training.Runner, "step", recording)
    return lengths


@pytest.mark.parametrize("name", ON_POLICY)
@pytest.mark.parametrize("async_envs", [False, True])
def test_fixed_k_rollouts_are_n_by_k_and_the_step_budget_is_cleanrls(
        name: str, async_envs: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sizes = recorded_rollouts(name, monkeypatch)
    summary = run(name, tmp_path, total_episodes=None, total_timesteps=1000, num_envs=4,
                  async_envs=async_envs, trajectory="fixed", fixed_length=7)
    # CleanRL's arithmetic: total_timesteps // (N K) rollouts of N K transitions each.
    assert sizes == [(7, 4)] * (1000 // 28)
    assert summary["updates"] == summary["trajectories"] == 1000 // 28
    assert summary["samples_used"] == 1000 // 28 * 28
    # Episodes end inside rollouts (T = 25, K = 7), across all sub-envs, in completion order.
    episodes = summary["per_episode"]
    assert summary["episodes"] == len(episodes["length"]) > 4
    assert episodes["samples_used"] == sorted(episodes["samples_used"])
    unfinished = summary["samples_used"] - sum(episodes["length"])
    assert 0 <= unfinished < 4 * 25
    assert summary["budget"] == summary["episodes"] * 25 + unfinished


def test_sync_and_async_sub_envs_give_the_same_run(tmp_path: Path) -> None:
    """The sub-envs are seeded seed + i in both; only where they run differs."""
    settings = {"total_episodes": 16, "num_envs": 3, "learning_rate": 0.01}
    sync = run("ppo", tmp_path, run_name="sync", **settings)
    in_workers = run("ppo", tmp_path, run_name="async", async_envs=True, **settings)
    assert sync["per_episode"] == in_workers["per_episode"]
    assert sync["updates"] == in_workers["updates"] > 2


@pytest.mark.parametrize("name", ON_POLICY)
def test_cce_chooses_one_k_per_rollout_and_k_moves(name: str, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    sizes = recorded_rollouts(name, monkeypatch)
    lengths = boundary_lengths(monkeypatch)
    lr = {"reinforce": 0.05, "ppo": 0.02}[name]
    summary = run(name, tmp_path, total_episodes=None, total_timesteps=3000, num_envs=4,
                  learning_rate=lr, alpha=200.0, ent_coef=0.1)
    # Every rollout is K_c vector steps of all 4 sub-envs, K_c the length the wrapper chose.
    assert [n for n, _ in sizes] == lengths and {envs for _, envs in sizes} == {4}
    assert lengths[0] == 5  # k0: the first rollout's entropy is H_0
    # Seeds 0-4 on an AVX2 EPYC: K_c took 16 to 29 distinct values (asserted: more than 1).
    assert len(set(lengths)) > 1, "K_c should follow the entropy"
    assert all(5 <= k <= 200 for k in lengths)
    assert summary["samples_used"] == 4 * sum(lengths) <= 3000
    assert summary["updates"] == summary["trajectories"] == len(lengths)


def test_an_episode_budget_ends_at_the_episode_that_fills_it(tmp_path: Path) -> None:
    summary = run("reinforce", tmp_path, total_episodes=10, num_envs=4, trajectory="fixed",
                  fixed_length=6)
    # Sub-envs finishing at the same step all count: at least E, fewer than E + N.
    assert 10 <= summary["episodes"] < 14
    assert summary["updates"] == summary["trajectories"]
    assert summary["samples_used"] - 4 * 6 * summary["updates"] in range(0, 4 * 6)


class RawObservations(gym.ObservationWrapper):
    """Keeps every observation that passes through (before any normalisation)."""

    def __init__(self, env: gym.Env, seen: list[np.ndarray]) -> None:
        super().__init__(env)
        self.seen = seen

    def observation(self, observation: np.ndarray) -> np.ndarray:
        self.seen.append(np.array(observation))
        return observation


def test_the_vector_checkpoint_pools_the_sub_envs_statistics(tmp_path: Path) -> None:
    """Each sub-env normalises with its own running statistics (CleanRL's); the saved policy
    gets their pooled mean and variance, those of all the observations seen."""
    seen: list[np.ndarray] = []
    envs = gym.vector.SyncVectorEnv(
        [lambda: training.normalize_observations(RawObservations(gym.make(ENV_ID), seen))] * 3,
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    envs.reset(seed=0)
    envs.action_space.seed(0)
    for _ in range(60):
        envs.step(envs.action_space.sample())
    pooled = training.observation_statistics(envs)
    assert pooled is not None and pooled["clip"] == 10.0
    assert np.allclose(pooled["mean"], np.mean(seen, axis=0), rtol=1e-3)
    assert np.allclose(pooled["var"], np.var(seen, axis=0), rtol=1e-3)
    # The script saves them with the policy.
    run("ppo", tmp_path, total_episodes=8, num_envs=2, save_model=True, normalize_obs=True)
    saved = torch.load(tmp_path / "run" / "policy.pt", weights_only=True)["obs_normalization"]
    assert saved["var"].shape == (1,) and bool((saved["var"] > 0).all())


# -- what an update reads: segments inside episodes, bootstraps from the true next state ------
def filled_rollout(ended: np.ndarray, terminated: np.ndarray) -> training.Rollout:
    """A rollout of ``ended.shape`` = (n, N) steps whose observation at (t, i) is
    ``[t, i]`` and whose step led to ``[t + 1, i]`` (+0.5 when its episode ended there:
    the final observation, as SAME_STEP reports it)."""
    n, envs = ended.shape
    rollout = training.Rollout(n, envs, 2, (1,), vector=True)
    for t in range(n):
        rollout.add_obs(np.array([[t, i] for i in range(envs)], dtype=np.float32))
        next_obs = np.array([[t + 1 + 0.5 * ended[t, i], i] for i in range(envs)],
                            dtype=np.float32)
        rollout.add_step(training.Step(None, np.zeros(envs), terminated[t], ended[t], next_obs,
                                       t == n - 1, n))
    return rollout


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 6), st.integers(1, 3), st.data())
def test_segments_split_the_rollout_at_episode_ends(n: int, envs: int, data: Any) -> None:
    ended = np.array(data.draw(st.lists(st.lists(st.booleans(), min_size=envs, max_size=envs),
                                        min_size=n, max_size=n)))
    terminated = ended & np.array(data.draw(st.lists(
        st.lists(st.booleans(), min_size=envs, max_size=envs), min_size=n, max_size=n)))
    rollout = filled_rollout(ended, terminated)
    inputs = rollout.value_inputs()
    assert np.array_equal(inputs[:n * envs], rollout.flat(rollout.obs))
    covered = np.zeros((n, envs), dtype=int)
    for env, start, stop, bootstrap in rollout.segments():
        covered[start:stop, env] += 1
        last = stop - 1
        # A segment ends at an episode end or at the cut, and nowhere else.
        assert not ended[start:last, env].any() and (ended[last, env] or stop == n)
        if terminated[last, env]:
            assert bootstrap is None  # the only place a return ends
        else:  # V of the true next state: the final observation where the episode ended
            expected = [last + 1 + 0.5 * ended[last, env], env]
            assert inputs[bootstrap].tolist() == expected
    assert (covered == 1).all()


def test_ppo_advantages_are_gae_over_sub_envs_with_truncation_bootstraps() -> None:
    """Against a direct GAE over (t, i): delta = r + gamma V(s') (1 - terminated) - V(s),
    A_t = delta_t + gamma lambda (1 - ended_t) A_{t+1}, V(s') at the cut and at every
    truncation the value of the true next (final) observation."""
    ended = np.array([[0, 1], [1, 0], [0, 0], [0, 1]], dtype=bool)
    terminated = np.array([[0, 1], [0, 0], [0, 0], [0, 0]], dtype=bool)
    rollout = filled_rollout(ended, terminated)
    rng = np.random.default_rng(0)
    rollout.rewards[:4] = rng.normal(size=(4, 2))
    inputs = rollout.value_inputs()
    values = (inputs[:, 0] * 0.3 - inputs[:, 1] + 0.1).astype(np.float32)  # any V(s)
    args = algo("ppo").Args(gamma=0.9, gae_lambda=0.8)
    advantages = algo("ppo").advantages_of(rollout, values, args).reshape(4, 2)

    def value(obs: list[float]) -> float:
        return obs[0] * 0.3 - obs[1] + 0.1

    expected = np.zeros((4, 2))
    for i in range(2):
        following = 0.0
        for t in range(3, -1, -1):
            next_obs = [t + 1 + 0.5 * ended[t, i], i]
            delta = (rollout.rewards[t, i] + 0.9 * value(next_obs) * (1 - terminated[t, i])
                     - value([t, i]))
            following = delta + 0.9 * 0.8 * (1 - ended[t, i]) * following
            expected[t, i] = following
    assert np.allclose(advantages, expected, atol=1e-5)


@pytest.mark.parametrize("flags", [{"num_envs": 4}, {"async_envs": True}])
def test_sac_stays_with_one_env_and_says_why(flags: dict, tmp_path: Path) -> None:
    from tests.test_cli_errors import refused

    message = refused("sac", tmp_path, **flags)
    assert message.startswith("--num-envs must be 1, without --async-envs: SAC's gradient steps "
                              "per sample, not the env, bound its speed")
    assert "algos/ppo.py and algos/reinforce.py take --num-envs" in message
