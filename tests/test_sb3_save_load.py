"""cce_sb3: CCE's state survives Stable-Baselines3's ``save`` and ``load``.

A model saved mid-training and loaded with a fresh CCE env goes on at the saved K and H_0
(the fresh wrapper would otherwise start again at k0 and take the trained policy's entropy as
H_0), and a model loaded without an env predicts.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.noise import NormalActionNoise

from cce_sb3 import CCEA2C, CCEPPO, CCESAC, CCETD3
from cce_wrappers import ConfidenceControlledExploration, FixedTrajectoryLength
from tests.test_sb3 import SHORT_T, Recorder, net, pendulum

K0, ALPHA = 5, 40


def cce_env(**kwargs) -> ConfidenceControlledExploration:
    """H_0 is measured (no initial_entropy): the state a fresh wrapper lacks."""
    settings = {"k0": K0, "alpha": ALPHA, "entropy_floor": 1.0, **kwargs}
    return ConfidenceControlledExploration(pendulum(SHORT_T), **settings)


def trained(learner: str, env) -> CCEPPO | CCESAC:
    # Settings under which the entropy falls on every seed, so that K leaves k0: PPO rewards
    # a low entropy (ent_coef < 0); SAC has no entropy bonus at all.
    if learner == "ppo":
        model = CCEPPO("MlpPolicy", env, n_epochs=4, learning_rate=3e-3, ent_coef=-1.0,
                       normalize_advantage=True, seed=0, device="cpu", policy_kwargs=net())
    else:
        model = CCESAC("MlpPolicy", env, learning_starts=0, batch_size=8, ent_coef=0.0,
                       learning_rate=3e-3, seed=0, device="cpu", policy_kwargs=net())
    return model.learn(3 * SHORT_T)


def initial_entropy(model) -> float | None:
    return model.env.get_attr("schedule")[0].initial_entropy


@pytest.mark.parametrize("learner", ["ppo", "sac"])
def test_load_with_a_fresh_env_continues_at_the_saved_k_and_h0(learner: str, tmp_path) -> None:
    model = trained(learner, cce_env())
    h0, k, updates = initial_entropy(model), model.next_trajectory_length, model.cce_updates
    probe_states = model._cce.probe.states().copy()
    assert k > K0, "K never left k0: the test exercises nothing"
    model.save(tmp_path / "model")

    loaded = type(model).load(tmp_path / "model", env=cce_env(), device="cpu")
    assert initial_entropy(loaded) == h0
    assert loaded.env.get_attr("next_trajectory_length")[0] == k == loaded.next_trajectory_length
    assert loaded.cce_updates == updates
    np.testing.assert_array_equal(loaded._cce.probe.states(), probe_states)

    recorder = Recorder()
    loaded.learn(SHORT_T, reset_num_timesteps=False, callback=recorder)
    assert recorder.lengths[0] == k  # the first trajectory after the load runs at the saved K
    assert initial_entropy(loaded) == h0  # never re-anchored to the trained policy
    assert loaded.cce_updates > updates


def test_set_env_carries_the_state_into_a_fresh_env() -> None:
    model = trained("ppo", cce_env())
    h0, k = initial_entropy(model), model.next_trajectory_length
    model.set_env(cce_env())
    assert initial_entropy(model) == h0
    assert model.env.get_attr("next_trajectory_length")[0] == k


def test_load_refuses_an_env_whose_wrapper_differs(tmp_path) -> None:
    trained("ppo", cce_env()).save(tmp_path / "model")
    with pytest.raises(ValueError, match=r"k0=7 \(saved: 5\).*restore_cce_state=False"):
        CCEPPO.load(tmp_path / "model", env=cce_env(k0=7), device="cpu")
    with pytest.raises(ValueError, match=r"initial_entropy=3.0 \(saved H_0: 1\.41"):
        CCEPPO.load(tmp_path / "model", env=cce_env(initial_entropy=3.0), device="cpu")
    with pytest.raises(ValueError, match="wrapper='FixedTrajectoryLength'"):
        CCEPPO.load(tmp_path / "model", env=FixedTrajectoryLength(pendulum(SHORT_T), K0),
                    device="cpu")


def test_load_without_restoring_starts_the_schedule_afresh(tmp_path) -> None:
    trained("ppo", cce_env()).save(tmp_path / "model")
    loaded = CCEPPO.load(tmp_path / "model", env=cce_env(k0=7), device="cpu",
                         restore_cce_state=False)
    assert initial_entropy(loaded) is None and loaded.next_trajectory_length is None
    loaded.learn(7, reset_num_timesteps=False)  # one trajectory of k0 = 7, one update
    # H_0 is the loaded policy's entropy before that update, not the one after it.
    assert loaded.cce_updates > 0 and initial_entropy(loaded) != loaded.last_entropy


def noise() -> NormalActionNoise:
    return NormalActionNoise(np.zeros(1), np.full(1, 0.3))


@pytest.mark.parametrize("learner, extra", [
    (CCEPPO, {"n_epochs": 1}),
    (CCEA2C, {}),
    (CCESAC, {"learning_starts": 0, "batch_size": 8}),
    (CCETD3, {"learning_starts": 0, "batch_size": 8, "action_noise": noise()}),
])
def test_load_without_an_env_predicts(learner, extra, tmp_path) -> None:
    model = learner("MlpPolicy", FixedTrajectoryLength(pendulum(SHORT_T), 10), seed=0,
                    device="cpu", policy_kwargs=net(), **extra).learn(20)
    model.save(tmp_path / "model")
    loaded = learner.load(tmp_path / "model", device="cpu")
    assert loaded.env is None
    observations = np.stack([pendulum().reset(seed=seed)[0] for seed in range(5)])
    np.testing.assert_array_equal(loaded.predict(observations, deterministic=True)[0],
                                  model.predict(observations, deterministic=True)[0])
    # ... and an env given later gets the state as load(env=...) would.
    loaded.set_env(FixedTrajectoryLength(pendulum(SHORT_T), 10))
    loaded.learn(10, reset_num_timesteps=False)
    assert loaded.cce_updates == model.cce_updates + 1
