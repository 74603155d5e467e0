"""The arrival bonus counts to the time limit the env runs under, whatever T is.

The bonus at the step that succeeds is ``(T - t) * r_max`` (``HuskyNavigationEnv``'s
docstring): ``t`` the step's index in the episode, ``r_max = max r_dist + r_head``. Before the
env learnt T from its ``TimeLimit``, it always counted to 400: ``gym.make(id,
max_episode_steps=50)`` paid 1213.7 for a first-step arrival instead of 149.1, and
``max_episode_steps=500`` raised at step 401.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cce_envs  # noqa: F401  (registers the ids)
from cce_envs.husky import HuskyNavigationEnv

ROOT = Path(__file__).resolve().parents[1]
START, NEAR_GOAL = (0.0, 0.0, 0.0), (0.9, 0.0)  # inside goal_radius = 1 after one step


def r_dist(d: np.ndarray, beta: float = 1.0, sigma: float = 0.2) -> np.ndarray:
    """The paper's r_dist, ``beta/2 N(d; 0.5, sigma^2) + beta N(d; 0, sigma^2)``, written out
    here independently of the env's code."""
    peak = 1.0 / (sigma * math.sqrt(2.0 * math.pi))
    return beta * peak * (0.5 * np.exp(-0.5 * ((d - 0.5) / sigma) ** 2)
                          + np.exp(-0.5 * (d / sigma) ** 2))


# r_max: r_dist's maximum over a dense grid, plus r_head = 1 (facing the goal).
R_MAX = float(r_dist(np.linspace(0.0, 2.0, 2_000_001)).max()) + 1.0


def expected_bonus(horizon: int, step: int) -> float:
    return (horizon - step) * R_MAX


def teleport_to_goal(env: HuskyNavigationEnv) -> None:
    """Put the robot 0.5 m from the goal, at rest: the next step succeeds."""
    gx, gy = env.goal
    z = env.robot_pose()[0][2]
    env.bullet_client.resetBasePositionAndOrientation(env.robot_id, (gx + 0.5, gy, z),
                                                      (0, 0, 0, 1))
    env.bullet_client.resetBaseVelocity(env.robot_id, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("env_id", ["cce/HuskyEvenArrival-v0", "cce/HuskyUnevenArrival-v0"])
@pytest.mark.parametrize("horizon", [50, 400, 500])
def test_first_step_arrival_pays_for_the_time_limits_steps(env_id: str, horizon: int) -> None:
    env = gym.make(env_id, max_episode_steps=horizon)
    assert env.unwrapped.horizon == horizon
    env.reset(seed=0, options={"start": START, "goal": NEAR_GOAL})
    if env_id == "cce/HuskyUnevenArrival-v0":  # explicit start and goal: at the goal already
        teleport_to_goal(env.unwrapped)
    _, _, terminated, truncated, info = env.step([0.5, 0.0])
    assert terminated and not truncated and info["navigation"]["success"]
    assert info["arrival_bonus"] == pytest.approx(expected_bonus(horizon, 1), rel=1e-9)
    env.close()


def test_the_issues_numbers() -> None:
    """T = 50: 49 * 3.04195 = 149.06, not the 399 * 3.04195 = 1213.7 paid before."""
    env = gym.make("cce/HuskyEvenArrival-v0", max_episode_steps=50)
    env.reset(seed=0, options={"start": START, "goal": NEAR_GOAL})
    bonus = env.step([0.5, 0.0])[4]["arrival_bonus"]
    assert bonus == pytest.approx(149.06, abs=0.01)
    env.close()


def test_a_limit_above_400_runs_to_its_end_and_pays_after_step_400() -> None:
    env = gym.make("cce/HuskyEvenArrival-v0", max_episode_steps=500)
    env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (12.0, 0.0)})
    for step in range(1, 451):  # standing still: no success, no end, past step 400
        _, _, terminated, truncated, info = env.step([0.0, 0.0])
        assert not (terminated or truncated) and info["arrival_bonus"] == 0.0, step
    teleport_to_goal(env.unwrapped)
    _, _, terminated, _, info = env.step([0.0, 0.0])
    assert terminated and info["navigation"]["success"]
    assert info["arrival_bonus"] == pytest.approx(expected_bonus(500, 451), rel=1e-9)
    # And without a success, the episode runs to T = 500 and is truncated there.
    env.reset(seed=1, options={"start": (0.0, 0.0, 0.0), "goal": (12.0, 0.0)})
    for step in range(1, 501):
        _, _, terminated, truncated, _ = env.step([0.0, 0.0])
        assert not terminated and truncated == (step == 500)
    env.close()


def test_a_horizon_that_disagrees_with_the_time_limit_is_refused_at_make() -> None:
    with pytest.raises(ValueError, match=r"horizon=400 disagrees with the time limit "
                                         r"max_episode_steps=50"):
        gym.make("cce/HuskyEvenArrival-v0", max_episode_steps=50, horizon=400)
    env = gym.make("cce/HuskyEvenArrival-v0", max_episode_steps=50, horizon=50)  # agrees
    assert env.unwrapped.horizon == 50
    env.close()


def test_rebuilding_from_the_spec_keeps_the_limit() -> None:
    env = gym.make("cce/HuskyEvenArrival-v0", max_episode_steps=50)
    again = gym.make(env.spec)
    assert again.spec.max_episode_steps == 50 and again.unwrapped.horizon == 50
    env.close()
    again.close()


def test_without_gym_make_the_horizon_is_the_kwarg_or_the_papers() -> None:
    assert HuskyNavigationEnv(reward="arrival").horizon == 400
    env = HuskyNavigationEnv(reward="arrival", horizon=7)
    assert env.horizon == 7
    env.reset(seed=0, options={"start": START, "goal": NEAR_GOAL})
    assert env.step([0.5, 0.0])[4]["arrival_bonus"] == pytest.approx(expected_bonus(7, 1))
    env.close()
    # gym.make without a time limit: nothing to learn from, the paper's T.
    unlimited = gym.make("cce/HuskyEvenArrival-v0", max_episode_steps=-1)
    assert unlimited.unwrapped.horizon == 400
    unlimited.close()


def load_script(name: str):
    """Import ``algos/<name>.py`` (the scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(f"algos_{name}", ROOT / "algos" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["reinforce", "ppo", "sac"])
def test_the_training_scripts_env_counts_to_max_episode_steps(name: str) -> None:
    module = sys.modules.get(f"algos_{name}") or load_script(name)
    env = module.make_env(module.Args(max_episode_steps=50))
    assert env.unwrapped.horizon == 50
    env.close()
