"""cce_sb3 on the action and observation spaces plain Stable-Baselines3 supports.

SB3's distributions treat a ``Box`` action of any shape as ``prod(shape)`` independent
dimensions (the policy's outputs are flat, reshaped to the box only for the env), so the
entropy that sets K is the sum over the flattened dimensions, with the box's bounds flattened
in the same (C) order.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from gymnasium import spaces
from stable_baselines3.common.envs import FakeImageEnv, IdentityEnv
from stable_baselines3.common.noise import NormalActionNoise

from cce_sb3 import CCEA2C, CCEPPO, CCESAC, CCETD3
from cce_wrappers import ConfidenceControlledExploration
from tests.test_sb3 import net

# Bounds that differ per element, so that a transposed or misaligned flattening shows.
LOW = np.array([[-1.0, -2.0], [0.0, -0.5]], dtype=np.float32)
HIGH = np.array([[1.0, 2.0], [3.0, 0.5]], dtype=np.float32)


def identity_env(shape: tuple[int, ...]) -> ConfidenceControlledExploration:
    """SB3's identity task (observe a point of the box, act it back) on a box of ``shape``."""
    box = spaces.Box(LOW.reshape(shape), HIGH.reshape(shape), dtype=np.float32)
    # A squashed Gaussian on the narrow dimensions has a negative entropy: a floor below it.
    return ConfidenceControlledExploration(IdentityEnv(space=box, ep_length=20), k0=5, alpha=40,
                                           entropy_floor=-20.0)


def noise(shape: tuple[int, ...]) -> NormalActionNoise:
    return NormalActionNoise(np.zeros(shape), np.linspace(0.1, 0.4, np.prod(shape)).reshape(shape))


LEARNERS = {
    "ppo": (CCEPPO, lambda shape: {"n_epochs": 1, "batch_size": 10}),
    "ppo-gsde-squashed": (CCEPPO, lambda shape: {
        "n_epochs": 1, "batch_size": 10, "use_sde": True,
        "policy_kwargs": {**net(), "squash_output": True}}),
    "a2c": (CCEA2C, lambda shape: {}),
    "sac": (CCESAC, lambda shape: {"learning_starts": 5, "batch_size": 8}),
    "sac-gsde": (CCESAC, lambda shape: {"learning_starts": 5, "batch_size": 8,
                                        "use_sde": True}),
    "td3": (CCETD3, lambda shape: {"learning_starts": 5, "batch_size": 8,
                                   "action_noise": noise(shape)}),
}


def build(name: str, shape: tuple[int, ...]):
    learner, extra = LEARNERS[name]
    settings = {"seed": 0, "device": "cpu", "policy_kwargs": net(), **extra(shape)}
    return learner("MlpPolicy", identity_env(shape), **settings)


@pytest.mark.parametrize("name", list(LEARNERS))
def test_a_box_action_of_any_shape_is_its_flattened_dimensions(name: str) -> None:
    matrix, flat = build(name, (2, 2)), build(name, (4,))
    # Same seed, same flattened sizes: the same networks (checked), so the entropies of the
    # 2 x 2 box must be those of the flat one.
    for a, b in zip(matrix.policy.parameters(), flat.policy.parameters(), strict=True):
        assert np.array_equal(a.detach().numpy(), b.detach().numpy())
    states = np.stack([flat.observation_space.sample() for _ in range(6)])
    entropies = matrix.policy_entropy(states.reshape(-1, 2, 2))
    assert entropies.shape == (6,)
    np.testing.assert_array_equal(entropies, flat.policy_entropy(states))
    matrix.learn(40)  # and it trains, as plain SB3 does on this space
    assert matrix.cce_updates > 0 and np.isfinite(matrix.last_entropy)


@pytest.mark.parametrize("space, uniform_entropy", [
    (spaces.MultiDiscrete([3, 2]), np.log(3) + np.log(2)), (spaces.MultiBinary(3), 3 * np.log(2)),
], ids=["multidiscrete", "multibinary"])
def test_discrete_action_vectors_report_the_joint_entropy(space, uniform_entropy) -> None:
    env = ConfidenceControlledExploration(IdentityEnv(space=space, ep_length=20), k0=5, alpha=40)
    model = CCEPPO("MlpPolicy", env, n_epochs=1, batch_size=10, seed=0, device="cpu",
                   policy_kwargs=net())
    # SB3 initialises the action head with gain 0.01: nearly uniform over every component.
    states = np.stack([space.sample() for _ in range(3)])
    np.testing.assert_allclose(model.policy_entropy(states), uniform_entropy, atol=1e-3)
    model.learn(40)
    assert model.cce_updates > 0


def test_dict_observations_are_refused_with_the_fix_for_every_learner() -> None:
    box = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
    env = ConfidenceControlledExploration(
        IdentityEnv(space=box, ep_length=20), k0=5, alpha=40)
    env = gym.wrappers.TransformObservation(env, lambda obs: {"x": obs},
                                            gym.spaces.Dict({"x": box}))
    for learner, extra in ((CCEPPO, {}), (CCEA2C, {}), (CCESAC, {}),
                           (CCETD3, {"action_noise": noise((2,))})):
        with pytest.raises(NotImplementedError, match="FlattenObservation"):
            learner("MultiInputPolicy", env, device="cpu", **extra)


def test_image_observations_probe_what_the_cnn_sees() -> None:
    # SB3 puts VecTransposeImage around a channel-last image env: the probe states must be
    # the transposed (channel-first) observations the policy acts on.
    env = ConfidenceControlledExploration(FakeImageEnv(screen_height=36, screen_width=36),
                                          k0=5, alpha=40)
    model = CCEPPO("CnnPolicy", env, n_epochs=1, batch_size=10, seed=0, device="cpu",
                   policy_kwargs={"features_extractor_kwargs": {"features_dim": 8}})
    model.learn(20)
    assert model.cce_updates > 0
    assert model._cce.probe.states().shape[1:] == (1, 36, 36)
