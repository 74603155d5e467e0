"""cce_sb3 with several sub-envs: SB3's own ``n_steps`` semantics, with a variable length.

The sub-envs' wrappers span episodes (``boundary_at_episode_end=False``): one K_c from the
latest entropy, all N sub-envs step K_c times together, one update on the N x K_c
transitions, each sub-env bootstrapped at the cut; episodes end inside the rollout and
autoreset. At a fixed K that is plain SB3 with ``n_steps=K``, to the bit.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import A2C, PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from cce_sb3 import CCEA2C, CCEPPO, CCESAC
from cce_wrappers import (
    TRAJECTORY_LENGTH,
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
)
from tests.test_sb3 import SHORT_T, assert_bit_identical, net, pendulum

N_ENVS = 4
K = 32  # does not divide SHORT_T = 50: rollouts cross episode ends at different places
ROLLOUT_ARRAYS = ("observations", "actions", "rewards", "episode_starts", "values",
                  "log_probs", "returns", "advantages")


class RolloutData(BaseCallback):
    """Every rollout's buffer, as train() will see it; per step, the K of every sub-env."""

    def __init__(self) -> None:
        super().__init__()
        self.rollouts: list[dict[str, np.ndarray]] = []
        self.lengths: list[list[int]] = []  # per step, per sub-env (CCE runs only)
        self.dones: list[np.ndarray] = []

    def _on_step(self) -> bool:
        self.lengths.append([info.get(TRAJECTORY_LENGTH) for info in self.locals["infos"]])
        self.dones.append(self.locals["dones"].copy())
        return True

    def _on_rollout_end(self) -> None:
        buffer = self.model.rollout_buffer
        self.rollouts.append({name: getattr(buffer, name)[: buffer.buffer_size].copy()
                              for name in ROLLOUT_ARRAYS})


def spanning_fixed(k: int = K):
    return FixedTrajectoryLength(pendulum(SHORT_T), k, boundary_at_episode_end=False)


def spanning_cce(**kwargs) -> ConfidenceControlledExploration:
    # H_0 above and the floor below the policy's entropy (~1.42 at the start), close to it:
    # K_c follows every change of the entropy.
    settings = {"k0": 5, "alpha": 40, "initial_entropy": 2.0, "entropy_floor": 1.0,
                "boundary_at_episode_end": False, **kwargs}
    return ConfidenceControlledExploration(pendulum(SHORT_T), **settings)


def vec(make, n_envs: int = N_ENVS):
    return make_vec_env(make, n_envs=n_envs)


LEARNERS = {  # (CCEPPO's default normalize_advantage differs from PPO's: passed to both)
    "ppo": (PPO, CCEPPO, {"batch_size": 32, "n_epochs": 2, "normalize_advantage": False}),
    "ppo-normalized": (PPO, CCEPPO, {"batch_size": 32, "n_epochs": 2,
                                     "normalize_advantage": True}),
    "a2c": (A2C, CCEA2C, {}),
}


@pytest.mark.parametrize("n_envs", [1, N_ENVS])
@pytest.mark.parametrize("name", list(LEARNERS))
def test_at_a_fixed_k_it_is_bit_identical_to_sb3_n_steps(name: str, n_envs: int) -> None:
    plain_class, cce_class, extra = LEARNERS[name]
    settings = {"seed": 0, "device": "cpu", "policy_kwargs": net(), **extra}
    steps = 5 * K * n_envs  # five rollouts, three of them across an episode end
    plain_data, cce_data = RolloutData(), RolloutData()
    plain = plain_class("MlpPolicy", vec(lambda: pendulum(SHORT_T), n_envs), n_steps=K,
                        **settings).learn(steps, callback=plain_data)
    cce = cce_class("MlpPolicy", vec(spanning_fixed, n_envs), **settings).learn(
        steps, callback=cce_data)
    assert cce.cce_updates == 5 and cce.num_timesteps == plain.num_timesteps == steps
    assert len(cce_data.rollouts) == len(plain_data.rollouts) == 5
    for ours, theirs in zip(cce_data.rollouts, plain_data.rollouts, strict=True):
        for name_ in ROLLOUT_ARRAYS:
            assert ours[name_].shape == theirs[name_].shape == (K, n_envs,
                                                                 *theirs[name_].shape[2:])
            np.testing.assert_array_equal(ours[name_], theirs[name_], err_msg=name_)
    assert np.any(np.concatenate(plain_data.dones)), "no episode ended inside a rollout"
    assert_bit_identical(plain, cce)


@pytest.mark.parametrize("learner", [CCEPPO, CCEA2C])
def test_cce_with_four_envs_trains_and_k_moves(learner) -> None:
    # A reward for low entropy (ent_coef < 0): the entropy falls on every seed, K_c rises.
    extra = {"learning_rate": 3e-3, "ent_coef": -1.0, "normalize_advantage": True,
             **({"n_epochs": 4} if learner is CCEPPO else {})}
    model = learner("MlpPolicy", vec(spanning_cce), seed=0, device="cpu", policy_kwargs=net(),
                    **extra)
    answers: list[int | None] = []  # the K the wrapper answered before each rollout

    class Check(RolloutData):
        def _on_rollout_start(self) -> None:
            answers.append(self.model.next_trajectory_length)

    data = Check()
    model.learn(800, callback=data)
    # Every step: the same K in every sub-env.
    assert all(len(set(per_env)) == 1 for per_env in data.lengths)
    sizes = [len(rollout["rewards"]) for rollout in data.rollouts]
    starts = np.cumsum([0, *sizes[:-1]])
    in_force = [data.lengths[start][0] for start in starts]
    assert sizes == in_force  # each rollout is K_c steps of every sub-env ...
    assert in_force[0] == 5 and in_force[1:] == answers[1:]  # ... K_c from the latest entropy
    assert sizes[-1] > sizes[1], "K_c never moved: the test exercises nothing"
    assert all(rollout["rewards"].shape == (size, N_ENVS)
               for rollout, size in zip(data.rollouts, sizes, strict=True))
    assert model.num_timesteps == N_ENVS * sum(sizes) and model.cce_updates == len(sizes)
    # Episodes (T = 50) ended inside rollouts and autoreset, without cutting them.
    dones = np.array(data.dones)
    ends = np.cumsum(sizes) - 1
    assert np.any(np.delete(dones, ends, axis=0))


def test_subprocess_envs_get_the_pushed_entropy() -> None:
    envs = SubprocVecEnv([spanning_cce, spanning_cce])
    try:
        model = CCEPPO("MlpPolicy", envs, n_epochs=4, learning_rate=3e-3, seed=0,
                       device="cpu", policy_kwargs=net()).learn(4 * SHORT_T)
        answered = model.next_trajectory_length
        assert answered != 5, "K_c never left k0: the push exercises nothing"
        assert envs.get_attr("next_trajectory_length") == [answered, answered]
        assert envs.get_attr("policy_entropy") == [model.last_entropy] * 2
    finally:
        envs.close()


def test_save_and_load_restore_every_sub_env(tmp_path) -> None:
    model = CCEPPO("MlpPolicy", vec(lambda: spanning_cce(initial_entropy=None)), n_epochs=4,
                   learning_rate=3e-3, ent_coef=-1.0, normalize_advantage=True, seed=0,
                   device="cpu", policy_kwargs=net()).learn(400)
    h0 = model.env.get_attr("schedule")[0].initial_entropy
    assert model.next_trajectory_length > 5, "K_c never left k0: the test exercises nothing"
    model.save(tmp_path / "model")
    loaded = CCEPPO.load(tmp_path / "model", device="cpu",
                         env=vec(lambda: spanning_cce(initial_entropy=None)))
    assert [schedule.initial_entropy for schedule in loaded.env.get_attr("schedule")] == [h0] * 4
    assert loaded.env.get_attr("next_trajectory_length") == [model.next_trajectory_length] * 4
    data = RolloutData()
    loaded.learn(4 * 40, reset_num_timesteps=False, callback=data)
    assert data.lengths[0] == [model.next_trajectory_length] * 4


# -- refusals --------------------------------------------------------------------------------
def test_several_envs_in_the_episode_end_mode_are_refused_with_the_spanning_mode() -> None:
    envs = DummyVecEnv([lambda: FixedTrajectoryLength(pendulum(), 10)] * 2)
    with pytest.raises(ValueError, match="n_envs=2 needs trajectories that span episodes: "
                                         "build every sub-env's wrapper with "
                                         "boundary_at_episode_end=False"):
        CCEPPO("MlpPolicy", envs, device="cpu")


def test_sub_envs_with_different_settings_are_refused() -> None:
    envs = DummyVecEnv([lambda: spanning_fixed(10), lambda: spanning_fixed(12)])
    with pytest.raises(ValueError, match=r"sub-env 1 has k=12 \(sub-env 0: 10\)"):
        CCEA2C("MlpPolicy", envs, device="cpu")
    envs = DummyVecEnv([spanning_cce, lambda: spanning_cce(alpha=50)])
    with pytest.raises(ValueError, match=r"sub-env 1 has alpha=50.0 \(sub-env 0: 40.0\)"):
        CCEPPO("MlpPolicy", envs, device="cpu")


def test_sub_envs_whose_boundaries_drift_apart_stop_training() -> None:
    envs = DummyVecEnv([spanning_cce, spanning_cce])
    model = CCEPPO("MlpPolicy", envs, n_epochs=1, seed=0, device="cpu", policy_kwargs=net())
    envs.env_method("report_entropy", -1.0, indices=[1])  # one sub-env told another entropy
    with pytest.raises(RuntimeError, match=r"sub-envs disagree .* sub-envs \[0\] flag one"):
        model.learn(200)


def test_off_policy_learners_refuse_several_envs_and_say_why() -> None:
    envs = DummyVecEnv([spanning_fixed, spanning_fixed])
    with pytest.raises(ValueError, match=r"supports one environment \(n_envs=1\).*replay "
                                         r"buffer.*CCEPPO and CCEA2C train on several"):
        CCESAC("MlpPolicy", envs, device="cpu")


def test_one_env_in_the_default_mode_still_cuts_at_episode_ends() -> None:
    # n_envs = 1 keeps Algorithm 1: a rollout never spans an episode end.
    data = RolloutData()
    model = CCEPPO("MlpPolicy", FixedTrajectoryLength(pendulum(SHORT_T), K), n_epochs=1,
                   seed=0, device="cpu", policy_kwargs=net()).learn(2 * SHORT_T, callback=data)
    assert [len(rollout["rewards"]) for rollout in data.rollouts] == [K, SHORT_T - K] * 2
    assert model.cce_updates == 4
