"""Specification of the Husky reward variant ``reward="arrival"``: arriving pays."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cce_envs
from cce_envs.husky import HuskyNavigationEnv
from cce_experiments.scripted import POLICIES, episode_return


def paper_r_dist(d: np.ndarray, beta: float = 1.0, sigma: float = 0.2) -> np.ndarray:
    """The paper's r_dist, written out independently of the env's code."""
    peak = 1.0 / (sigma * math.sqrt(2.0 * math.pi))
    return beta * peak * (0.5 * np.exp(-0.5 * ((d - 0.5) / sigma) ** 2)
                          + np.exp(-0.5 * (d / sigma) ** 2))


# The most any state pays per step: r_dist's maximum (a dense grid) + r_head; r_elev = 0.
R_MAX = float(paper_r_dist(np.linspace(0.0, 2.0, 2_000_001)).max()) + 1.0
VARIANT_IDS = {"cce/HuskyEvenArrival-v0": "even", "cce/HuskyUnevenArrival-v0": "uneven"}


def teleport_to_goal(env: HuskyNavigationEnv) -> None:
    gx, gy = env.goal
    z = env.robot_pose()[0][2]
    client = env.bullet_client
    client.resetBasePositionAndOrientation(env.robot_id, (gx + 0.5, gy, z), (0, 0, 0, 1))
    client.resetBaseVelocity(env.robot_id, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize(("env_id", "terrain"), sorted(VARIANT_IDS.items()))
def test_variant_ids_are_registered_with_the_papers_limit(env_id, terrain):
    assert env_id in cce_envs.ENV_IDS
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == 400
    assert (env.unwrapped.terrain, env.unwrapped.reward_mode) == (terrain, "arrival")
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize(("beta", "sigma"), [(1.0, 0.2), (2.0, 0.3), (1.0, 1.0), (0.5, 0.05)])
def test_goal_reward_is_the_rewards_maximum(beta, sigma):
    env = HuskyNavigationEnv(terrain="even", reward="arrival", beta=beta, sigma=sigma)
    grid_max = float(paper_r_dist(np.linspace(0.0, 2.0, 2_000_001), beta, sigma).max())
    assert grid_max - 1e-12 <= env.goal_reward - 1.0 <= grid_max + 1e-9
    env.close()
    # With the paper's values: a hair above r_dist(0) + 1 = 3.0385.
    assert R_MAX == pytest.approx(3.04195, abs=1e-5)


@pytest.mark.parametrize("steps_before", [0, 9])
def test_success_pays_the_goal_reward_for_every_step_left(steps_before):
    paper = HuskyNavigationEnv(terrain="even")
    arrival = HuskyNavigationEnv(terrain="even", reward="arrival", horizon=400)
    rewards = {}
    for name, env in (("paper", paper), ("arrival", arrival)):
        env.reset(seed=5)
        for _ in range(steps_before):
            env.step([0.0, 0.3])
        teleport_to_goal(env)
        _, rewards[name], terminated, _, info = env.step([0.0, 0.0])
        assert terminated and info["navigation"]["success"]
        env.close()
    bonus = (400 - (steps_before + 1)) * R_MAX
    assert rewards["arrival"] - rewards["paper"] == pytest.approx(bonus, rel=1e-9)
    assert info["arrival_bonus"] == pytest.approx(bonus, rel=1e-9)
    assert type(info["arrival_bonus"]) is float


def test_before_success_and_on_failure_the_rewards_are_the_papers():
    paper = gym.make("cce/HuskyEven-v0")
    arrival = gym.make("cce/HuskyEven-v0", reward="arrival")
    paper.reset(seed=0, options={"start": (48.0, 0.0, 0.0), "goal": (36.0, 0.0)})
    arrival.reset(seed=0, options={"start": (48.0, 0.0, 0.0), "goal": (36.0, 0.0)})
    for _ in range(40):  # drives out of the region: a failure
        obs_p, r_p, term_p, _, info_p = paper.step([1.0, 0.0])
        obs_a, r_a, term_a, _, info_a = arrival.step([1.0, 0.0])
        assert r_a == r_p and np.array_equal(obs_a, obs_p) and term_a == term_p
        assert info_a["arrival_bonus"] == 0.0 and "arrival_bonus" not in info_p
        if term_p:
            break
    assert term_p and info_p["navigation"]["out_of_bounds"]
    paper.close()
    arrival.close()


def test_bad_reward_and_horizon_raise():
    with pytest.raises(ValueError, match=r"reward must be one of \('paper', 'arrival'\), "
                                         r"got 'sparse'"):
        gym.make("cce/HuskyEven-v0", reward="sparse")
    with pytest.raises(ValueError, match=r"horizon must be an int >= 1 .*, got 0"):
        HuskyNavigationEnv(reward="arrival", horizon=0)


def test_a_time_limit_longer_than_the_horizon_is_refused():
    # Under gym.make the horizon follows the time limit (tests/test_arrival_horizon.py); an
    # env constructed directly counts to its horizon kwarg and refuses to step past it.
    with pytest.raises(ValueError, match=r"horizon=5 disagrees with the time limit "
                                         r"max_episode_steps=10"):
        gym.make("cce/HuskyEven-v0", reward="arrival", horizon=5, max_episode_steps=10)
    env = HuskyNavigationEnv(reward="arrival", horizon=5)
    env.reset(seed=0)
    for _ in range(5):
        env.step([0.0, 0.0])
    with pytest.raises(RuntimeError, match=r"step 6 of an episode with horizon=5: .* "
                                           r"gym.make\(id, max_episode_steps=n\)"):
        env.step([0.0, 0.0])
    env.close()


@pytest.mark.parametrize("terrain", ["even", "uneven"])
def test_scripted_returns_put_arriving_first_only_under_the_variant(terrain):
    """Drive to the goal vs park at the half-way peak facing it vs turn to face it and stand,
    on the same starts and goals (seeds 0-3; the straight-line driver arrives in all)."""
    returns = {}
    for reward in ("paper", "arrival"):
        env = gym.make(f"cce/Husky{terrain.capitalize()}-v0", reward=reward)
        returns[reward] = {name: [episode_return(env, policy, seed) for seed in range(4)]
                           for name, policy in POLICIES.items()}
        env.close()
    for reward in ("paper", "arrival"):
        assert all(success for _, success in returns[reward]["drive"])
        assert not any(success for name in ("park", "turn")
                       for _, success in returns[reward][name])
    for seed in range(4):
        drive, park, turn = (returns["arrival"][name][seed][0] for name in ("drive", "park",
                                                                             "turn"))
        assert drive > 1.2 * park and drive > 1.2 * turn  # the margin
        assert park > turn
        # The paper's reward as written: parking half-way beats arriving.
        paper = {name: returns["paper"][name][seed][0] for name in POLICIES}
        assert paper["park"] > paper["turn"] > paper["drive"]
        # Parking and turning never succeed: the variant pays them exactly the paper's reward.
        assert returns["arrival"]["park"][seed][0] == paper["park"]
