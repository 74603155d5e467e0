"""cce_sb3: Stable-Baselines3 learners that honour the trajectory-boundary flag.

Bit-identity with plain SB3 at a fixed length catches drift when SB3 changes its loops (the
collection loops of cce_sb3 are adapted copies of SB3 2.9.2's). K divides Pendulum's T = 200,
so that plain SB3's fixed-size rollouts and the wrapper's trajectories (which also end at
every episode end) are the same transitions.
"""

from __future__ import annotations

import doctest
import importlib

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch as th
from stable_baselines3 import A2C, PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv

from cce_sb3 import CCEA2C, CCEPPO, CCESAC, CCETD3
from cce_wrappers import (
    POLICY_ENTROPY,
    TRAJECTORY_BOUNDARY,
    TRAJECTORY_LENGTH,
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    clipped_gaussian_entropy,
)

T = 200  # Pendulum-v1's time limit
SHORT_T = 50  # a shorter limit, for the tests that need many episodes


def net() -> dict:
    # A fresh dict each time: SB3 writes into the policy_kwargs it is given (SAC adds use_sde).
    return {"net_arch": [16, 16]}


def pendulum(max_episode_steps: int = T) -> gym.Env:
    return gym.make("Pendulum-v1", max_episode_steps=max_episode_steps)


def parameters(model) -> list[th.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


def assert_bit_identical(plain, cce) -> None:
    ours, theirs = parameters(cce), parameters(plain)
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs, strict=True):
        assert th.equal(a, b)
    # ... and not trivially so: training moved the parameters.
    fresh = type(plain)("MlpPolicy", pendulum(), seed=0, device="cpu", policy_kwargs=net(),
                        **({"action_noise": plain.action_noise} if plain.action_noise else {}))
    assert any(not th.equal(a, b) for a, b in zip(ours, parameters(fresh), strict=True))


def noise() -> NormalActionNoise:
    return NormalActionNoise(np.zeros(1), np.full(1, 0.3))


# -- bit-identity with plain SB3 at a fixed length -----------------------------------------
@pytest.mark.parametrize("normalize_advantage", [False, True])
def test_ppo_at_fixed_k_is_bit_identical_to_sb3(normalize_advantage: bool) -> None:
    k, settings = 50, {"batch_size": 25, "n_epochs": 2, "seed": 0, "device": "cpu",
                       "policy_kwargs": net(), "normalize_advantage": normalize_advantage}
    plain = PPO("MlpPolicy", pendulum(), n_steps=k, **settings).learn(400)
    cce = CCEPPO("MlpPolicy", FixedTrajectoryLength(pendulum(), k), **settings).learn(400)
    assert cce.cce_updates == 400 // k
    assert_bit_identical(plain, cce)


def test_a2c_at_fixed_k_is_bit_identical_to_sb3() -> None:
    k, settings = 25, {"seed": 0, "device": "cpu", "policy_kwargs": net()}
    plain = A2C("MlpPolicy", pendulum(), n_steps=k, **settings).learn(400)
    cce = CCEA2C("MlpPolicy", FixedTrajectoryLength(pendulum(), k), **settings).learn(400)
    assert_bit_identical(plain, cce)


def test_sac_at_fixed_k_is_bit_identical_to_sb3() -> None:
    k, settings = 50, {"batch_size": 16, "learning_starts": 100, "seed": 0, "device": "cpu",
                       "policy_kwargs": net()}
    plain = SAC("MlpPolicy", pendulum(), train_freq=k, gradient_steps=-1, **settings)
    plain.learn(300)
    cce = CCESAC("MlpPolicy", FixedTrajectoryLength(pendulum(), k), **settings).learn(300)
    assert cce._n_updates == plain._n_updates == 200  # a gradient step per step after 100
    assert_bit_identical(plain, cce)
    assert th.equal(cce.log_ent_coef, plain.log_ent_coef)


def test_td3_at_fixed_k_is_bit_identical_to_sb3() -> None:
    k, settings = 50, {"batch_size": 16, "learning_starts": 100, "seed": 0, "device": "cpu",
                       "policy_kwargs": net()}
    plain = TD3("MlpPolicy", pendulum(), train_freq=k, gradient_steps=-1,
                action_noise=noise(), **settings).learn(300)
    cce = CCETD3("MlpPolicy", FixedTrajectoryLength(pendulum(), k), action_noise=noise(),
                 **settings).learn(300)
    assert_bit_identical(plain, cce)


# -- boundary timing under CCE -------------------------------------------------------------
class Recorder(BaseCallback):
    """Per step: the boundary flag, the K in force and the step within the episode; per
    rollout: its size; per episode start: the entropy and K in force against the last report."""

    def __init__(self) -> None:
        super().__init__()
        self.flags, self.lengths, self.steps_in_episode, self.rollouts = [], [], [], []
        self.episode_starts: list[tuple[float | None, float | None, int, int | None]] = []
        self._step_in_episode = 0

    def _on_step(self) -> bool:
        info, done = self.locals["infos"][0], bool(self.locals["dones"][0])
        self._step_in_episode += 1
        if self._step_in_episode == 1:  # the episode's first step
            self.episode_starts.append((info.get(POLICY_ENTROPY), self.model.last_entropy,
                                        info[TRAJECTORY_LENGTH],
                                        self.model.next_trajectory_length))
        self.flags.append(info[TRAJECTORY_BOUNDARY])
        self.lengths.append(info[TRAJECTORY_LENGTH])
        self.steps_in_episode.append(self._step_in_episode)
        if done:
            self._step_in_episode = 0
        return True

    def _on_rollout_end(self) -> None:
        self.rollouts.append(self.model.last_rollout_size)


def expected_rollouts(recorder: Recorder) -> list[int]:
    """Rollout sizes from the flags: min(K in force, the episode's remaining steps)."""
    sizes, start = [], 0
    for index, flag in enumerate(recorder.flags):
        if flag:
            size = index + 1 - start
            k, step = recorder.lengths[index], recorder.steps_in_episode[index]
            # A cut at K, or the episode's end (at the time limit: Pendulum never terminates).
            assert size == k or (step == SHORT_T and size < k)
            sizes.append(size)
            start = index + 1
    return sizes


def cce_env(k0: int = 5, alpha: float = 40, **kwargs) -> ConfidenceControlledExploration:
    return ConfidenceControlledExploration(pendulum(SHORT_T), k0=k0, alpha=alpha, **kwargs)


@pytest.mark.parametrize("learner", ["ppo", "sac"])
def test_updates_happen_exactly_at_the_flags(learner: str) -> None:
    # initial_entropy far above the policy's: K_c jumps to ~(k0 + alpha) / 2 at the first
    # episode start after a report, so lengths that do not divide T are exercised.
    env = cce_env(initial_entropy=3.0, entropy_floor=-1.0)
    if learner == "ppo":
        model = CCEPPO("MlpPolicy", env, n_epochs=1, seed=0, device="cpu", policy_kwargs=net())
    else:
        model = CCESAC("MlpPolicy", env, learning_starts=0, batch_size=8, seed=0,
                       device="cpu", policy_kwargs=net())
    recorder = Recorder()
    model.learn(4 * SHORT_T, callback=recorder)
    sizes = expected_rollouts(recorder)
    assert recorder.rollouts == sizes
    assert model.cce_updates == sum(recorder.flags) == len(sizes)
    assert len(set(recorder.lengths)) > 1, "K_c never changed: the test exercises nothing"
    assert any(size not in (5, SHORT_T) for size in sizes)
    if learner == "sac":
        assert model._n_updates == sum(sizes)  # gradient_steps=1 per env step


def test_first_report_is_h0_and_k_stays_in_k0_alpha() -> None:
    model = CCEPPO("MlpPolicy", cce_env(), n_epochs=4, learning_rate=3e-3, seed=0,
                   device="cpu", policy_kwargs=net())
    recorder = Recorder()
    model.learn(4 * SHORT_T, callback=recorder)
    schedule = model.env.get_attr("schedule")[0]
    # H_0 is the initial policy's entropy: a Gaussian of log-std 0 and mean ~0, clipped to
    # the box [-2, 2].
    assert schedule.initial_entropy == pytest.approx(
        clipped_gaussian_entropy(np.zeros(1), np.zeros(1), low=-2.0, high=2.0), abs=0.01)
    assert all(5 <= k <= 40 for k in recorder.lengths)


@pytest.mark.parametrize("initial_entropy, floor, expected", [(0.5, 0.0, 5), (9.0, 8.0, 40)])
def test_entropy_outside_h0_and_floor_keeps_k_in_k0_alpha(initial_entropy: float, floor: float,
                                                          expected: int) -> None:
    # Entropy ~1.42 above H_0 = 0.5: eq. 5 would give K below k0; below the floor 8: past alpha.
    env = cce_env(initial_entropy=initial_entropy, entropy_floor=floor)
    model = CCEPPO("MlpPolicy", env, n_epochs=1, seed=0, device="cpu", policy_kwargs=net())
    model.learn(SHORT_T)
    assert model.next_trajectory_length == expected


# -- the entropy that sets an episode's K is the one after the last update ------------------
@pytest.mark.parametrize("learner", ["ppo", "sac"])
def test_episode_k_comes_from_the_entropy_after_the_last_update(learner: str) -> None:
    """Under SB3's autoreset the episode is reset inside the step that ends it, before the
    update; the report after the update must still set that episode's K (the wrapper's rule:
    an entropy reported after reset but before the episode's first step sets its K)."""
    # initial_entropy above the policy's: the ratio stays inside (0, 1), so K_c follows every
    # change of entropy.
    env = cce_env(k0=5, alpha=100, initial_entropy=3.0, entropy_floor=-1.0)
    if learner == "ppo":
        model = CCEPPO("MlpPolicy", env, n_epochs=4, learning_rate=3e-3, seed=0,
                       device="cpu", policy_kwargs=net())
    else:
        model = CCESAC("MlpPolicy", env, learning_starts=0, batch_size=8, seed=0,
                       device="cpu", policy_kwargs=net())
    recorder = Recorder()
    model.learn(4 * SHORT_T, callback=recorder)
    later = recorder.episode_starts[1:]  # the first episode starts before any report
    assert len(later) == 3
    for entropy_in_force, last_reported, k_in_force, k_answered in later:
        assert entropy_in_force == last_reported
        assert k_in_force == k_answered
    # A stale entropy differs from the fresh one: the entropy moved at every update.
    assert len({entropy for entropy, _, _, _ in later}) == len(later)


# -- refusals --------------------------------------------------------------------------------
def test_refuses_an_env_without_a_boundary_wrapper() -> None:
    with pytest.raises(TypeError, match="ConfidenceControlledExploration or FixedTrajectory"):
        CCEPPO("MlpPolicy", pendulum(), device="cpu")
    with pytest.raises(TypeError, match="no such wrapper"):
        CCESAC("MlpPolicy", "Pendulum-v1", device="cpu")


def test_refuses_options_the_boundary_replaces() -> None:
    env = FixedTrajectoryLength(pendulum(), 10)
    with pytest.raises(TypeError, match="n_steps"):
        CCEPPO("MlpPolicy", env, n_steps=64, device="cpu")
    with pytest.raises(TypeError, match="train_freq"):
        CCESAC("MlpPolicy", env, train_freq=4, device="cpu")
    with pytest.raises(ValueError, match="NormalActionNoise"):
        CCETD3("MlpPolicy", env, device="cpu")


def test_rollouts_longer_than_the_initial_buffer_grow_it() -> None:
    model = CCEPPO("MlpPolicy", FixedTrajectoryLength(pendulum(), 150), batch_size=16,
                   n_epochs=1, seed=0, device="cpu", policy_kwargs=net())
    model.learn(150)
    assert model.last_rollout_size == 150 and model.rollout_buffer.buffer_size == 150
    assert model.rollout_buffer.capacity >= 150


@pytest.mark.parametrize("module", ["cce_sb3", "cce_sb3.on_policy", "cce_sb3.off_policy"])
def test_docstring_examples_run(module: str) -> None:
    result = doctest.testmod(importlib.import_module(module))
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("learner", [CCEPPO, CCESAC])
def test_save_and_load_keep_training_at_the_flags(learner, tmp_path) -> None:
    extra = {"learning_starts": 0, "batch_size": 8} if learner is CCESAC else {"n_epochs": 1}
    model = learner("MlpPolicy", FixedTrajectoryLength(pendulum(SHORT_T), 10), seed=0,
                    device="cpu", policy_kwargs=net(), **extra).learn(20)
    model.save(tmp_path / "model")
    loaded = learner.load(tmp_path / "model", env=FixedTrajectoryLength(pendulum(SHORT_T), 10),
                          device="cpu")
    loaded.learn(20, reset_num_timesteps=False)
    assert loaded.cce_updates == 4 and loaded.last_rollout_size == 10


# -- examples/sb3_learning_suite.py's command line ---------------------------------------------
def test_sb3_suite_lists_its_runs_cheapest_env_first_and_refuses_bad_flags(capsys):
    from tests.scripts import script

    sb3_suite = script("examples/sb3_learning_suite.py")
    assert list(sb3_suite.SUITE_BY_NAME) == ["LineGoal", "PointGoal", "PointGoalAxis",
                                             "PointMazeUMaze"]
    assert sb3_suite.main(["--dry-run", "--algos", "sac", "--envs", "PointGoal",
                           "--seeds", "0"]) == 0
    listed = [line.split()[-1] for line in capsys.readouterr().out.splitlines()]
    assert listed == ["sac__PointGoal__cce__s0", "sac__PointGoal__fixed__s0"]
    assert sb3_suite.run_path("sac", sb3_suite.SUITE_BY_NAME["PointGoal"], "cce", 0).name == (
        "sac__PointGoal__cce__s0.json")
    for bad, message in ((["--max-minutes", "0"], "--max-minutes must be > 0, got 0.0"),
                         (["--seeds", "7"], "invalid choice: 7"),
                         (["--envs", "Pendulum"], "invalid choice: 'Pendulum'")):
        with pytest.raises(SystemExit) as exit_:
            sb3_suite.main([*bad, "--dry-run"])
        assert exit_.value.code == 2 and message in capsys.readouterr().err


# -- SB3's progress bar (tqdm and rich come with the sb3 extra) ------------------------------
@pytest.mark.filterwarnings("ignore:rich is experimental")
@pytest.mark.parametrize("learner", ["ppo", "ppo-2-envs", "sac"])
def test_progress_bar_counts_every_step(learner: str, capsys) -> None:
    if learner == "sac":
        model = CCESAC("MlpPolicy", FixedTrajectoryLength(pendulum(), 50), learning_starts=50,
                       batch_size=8, seed=0, device="cpu", policy_kwargs=net())
    else:
        n_envs = 2 if learner == "ppo-2-envs" else 1
        envs = DummyVecEnv([lambda: FixedTrajectoryLength(
            pendulum(), 50, boundary_at_episode_end=n_envs == 1)] * n_envs)
        model = CCEPPO("MlpPolicy", envs, n_epochs=1, seed=0, device="cpu",
                       policy_kwargs=net())
    model.learn(100, progress_bar=True)
    assert "100/100" in capsys.readouterr().out


def test_quickstart_example_runs_and_prints_each_part(capsys) -> None:
    from tests.scripts import script

    script("examples/sb3_quickstart.py").main(ppo_steps=400, sac_steps=300)
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in lines] == [
        "PPO, 1 env", "PPO, 4 envs", "PPO, loaded", "PPO, loaded and trained on", "SAC, 1 env"]
    # The loaded model goes on at the saved H_0 (the first line's).
    assert lines[0].split("H_0 ")[1][:5] == lines[2].split("H_0 ")[1][:5]


@pytest.mark.parametrize("plain_class, cce_class", [(SAC, CCESAC), (TD3, CCETD3)])
def test_off_policy_spanning_episodes_is_sb3_train_freq_to_the_bit(plain_class, cce_class
                                                                   ) -> None:
    # SB3's train_freq counts steps across episode ends; so does the spanning mode. K = 30
    # does not divide the episodes' 50 steps.
    k, settings = 30, {"batch_size": 16, "learning_starts": 60, "seed": 0, "device": "cpu",
                       "policy_kwargs": net()}
    if plain_class is TD3:
        settings["action_noise"] = noise()
    plain = plain_class("MlpPolicy", pendulum(SHORT_T), train_freq=k, gradient_steps=-1,
                        **settings).learn(240)
    cce = cce_class("MlpPolicy", FixedTrajectoryLength(pendulum(SHORT_T), k,
                                                       boundary_at_episode_end=False),
                    **settings).learn(240)
    assert cce.cce_updates == (240 - 60) // k and cce._n_updates == plain._n_updates == 180
    assert_bit_identical(plain, cce)
