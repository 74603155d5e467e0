"""The evaluation harness and the Ego-graph planner."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cce_envs.ego_graph import EgoGraphParameters, EgoGraphPlanner
from cce_envs.evaluation import (
    EpisodeResult,
    evaluate,
    evaluation_trials,
    held_out_terrain_seed,
    summarize,
)
from cce_envs.terrain import TEST_TERRAIN_SEEDS, TRAIN_TERRAIN_SEEDS

ROOT = Path(__file__).resolve().parent.parent


def random_policy(env):
    env.action_space.seed(0)
    return lambda observation: env.action_space.sample()


def test_trials_are_held_out_and_the_same_for_every_caller():
    tasks = evaluation_trials("cce/HuskyUneven-v0", episodes=5, seed=10_003)
    assert tasks == evaluation_trials("cce/HuskyUneven-v0", episodes=5, seed=10_003)
    terrains = [task["options"]["terrain_seed"] for task in tasks]
    assert all(t in TEST_TERRAIN_SEEDS and t not in TRAIN_TERRAIN_SEEDS for t in terrains)
    assert len(set(terrains)) == 5
    assert evaluation_trials("cce/HuskyEven-v0", episodes=2, seed=1)[0]["options"] == {}


@pytest.mark.parametrize("env_id", ["cce/HuskyUneven-v0", "cce/HuskyUnevenArrival-v0"])
def test_ten_evaluation_seeds_of_100_trials_use_every_test_terrain_once(env_id):
    """The grid evaluates seed s on seed 10000 + s: every (seed, trial) has its own terrain."""
    terrains = [task["options"]["terrain_seed"]
                for seed in range(10_000, 10_010)
                for task in evaluation_trials(env_id, episodes=100, seed=seed)]
    assert sorted(terrains) == list(TEST_TERRAIN_SEEDS)


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 10**6), trials=st.integers(1, 1000))
def test_consecutive_seeds_meet_disjoint_terrains_until_they_wrap(seed, trials):
    seeds = max(1, len(TEST_TERRAIN_SEEDS) // trials)
    terrains = [held_out_terrain_seed(s, t, trials)
                for s in range(seed, seed + seeds) for t in range(trials)]
    assert len(set(terrains)) == len(terrains) and set(terrains) <= set(TEST_TERRAIN_SEEDS)
    if len(TEST_TERRAIN_SEEDS) % trials == 0:  # 1000 pairs used up: the numbering wraps
        assert held_out_terrain_seed(seed + seeds, 0, trials) == terrains[0]


def test_a_trial_index_outside_the_trials_is_refused():
    with pytest.raises(ValueError, match=r"trial must be in \[0, trials=100\), got 100"):
        held_out_terrain_seed(10_000, 100, 100)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"env_id": "cce/PointMazeMedium-v0"}, r"evaluation runs on"),
        ({"episodes": 0}, r"episodes must be >= 1"),
        ({"terrain_seed": 3}, r"terrain_seed 3 is not a held-out test terrain"),
        ({"env_id": "cce/HuskyEven-v0", "terrain_seed": 10_000}, r"applies to "
         r"cce/HuskyUneven-v0 or cce/HuskyUnevenArrival-v0 only, got 10000 with "
         r"cce/HuskyEven-v0"),
    ],
)
def test_bad_trial_requests(kwargs, message):
    arguments = {"env_id": "cce/HuskyUneven-v0", "episodes": 2, "seed": 0} | kwargs
    with pytest.raises(ValueError, match=message):
        evaluation_trials(**arguments)


def test_summary_takes_path_length_over_successes_only():
    def result(success: bool, flipped: bool, path: float, elevation: float) -> EpisodeResult:
        return EpisodeResult(success, flipped, False, path, elevation, 10, None, [0, 0, 0],
                             [1, 1], None)

    summary = summarize([result(True, False, 10.0, 1.0), result(True, False, 14.0, 2.0),
                         result(False, True, 3.0, 6.0), result(False, False, 30.0, 3.0)])
    assert summary["success_rate"] == 0.5
    assert summary["path_length"] == 12.0
    assert summary["elevation_cost"] == 3.0
    assert summary["elevation_cost_successful"] == 1.5
    assert summary["flip_rate"] == 0.25
    assert summarize([result(False, False, 5.0, 1.0)])["path_length"] is None


@pytest.mark.slow
def test_ego_graph_beats_a_random_policy_on_a_fixed_test_terrain():
    trials = {"env_id": "cce/HuskyUneven-v0", "episodes": 4, "seed": 7,
              "terrain_seed": TEST_TERRAIN_SEEDS[0], "record_paths": 1}
    planner = summarize(evaluate(lambda env: EgoGraphPlanner(env.unwrapped), **trials))
    random = summarize(evaluate(random_policy, **trials))
    assert planner["success_rate"] >= 0.75
    assert planner["success_rate"] > random["success_rate"]
    assert planner["path_length"] < 1.5 * 10.0  # goals are 10 m away


def test_planner_prefers_flat_ground_to_a_steep_arc():
    import gymnasium as gym

    env = gym.make("cce/HuskyUneven-v0", terrain_seed=TEST_TERRAIN_SEEDS[0])
    try:
        env.reset(seed=0)
        planner = EgoGraphPlanner(env.unwrapped)
        (x, y, _), _ = env.unwrapped.robot_pose()
        costs = planner.arc_costs(x, y, 0.0)
        assert costs.shape == (len(planner.arcs),)
        assert np.all(np.isfinite(costs))
        flat = EgoGraphPlanner(env.unwrapped, EgoGraphParameters(gradient_weight=0.0,
                                                                  slope_weight=0.0))
        # Without terrain terms only progress and heading count: never more costly.
        assert np.all(flat.arc_costs(x, y, 0.0) <= costs + 1e-12)
    finally:
        env.close()


def test_planner_rejects_other_envs_and_bad_parameters():
    import gymnasium as gym

    with pytest.raises(TypeError, match=r"pass env.unwrapped"):
        EgoGraphPlanner(gym.make("cce/HuskyEven-v0"))
    with pytest.raises(ValueError, match=r"angular_rates must be odd"):
        EgoGraphPlanner(gym.make("cce/HuskyEven-v0").unwrapped,
                        EgoGraphParameters(angular_rates=4))


def test_evaluate_cli_writes_json_and_markdown(tmp_path):
    result = subprocess.run(
        [sys.executable, "examples/evaluate.py", "--planner", "ego-graph", "--env-id",
         "cce/HuskyEven-v0", "--episodes", "2", "--output-dir", str(tmp_path), "--no-progress"],
        capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "eval.json").read_text())
    assert report["metrics"]["episodes"] == 2
    assert len(report["episodes"][0]["path"]) == report["episodes"][0]["steps"] + 1
    assert report["episodes"][1]["path"] is not None  # the first 3 trials keep their path
    assert "| Ego-graph planner | 2 |" in (tmp_path / "eval.md").read_text()
    assert math.isclose(math.dist(report["episodes"][0]["start"][:2],
                                  report["episodes"][0]["goal"]), 10.0, rel_tol=1e-6)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--planner", "ego-graph"], "--planner needs --env-id"),
        (["--run-dir", "/nonexistent/run"], "no policy checkpoint"),
        (["--planner", "ego-graph", "--env-id", "cce/HuskyEven-v0", "--episodes", "0"],
         "--episodes must be >= 1"),
    ],
)
def test_evaluate_cli_rejects_bad_input(arguments, message, tmp_path):
    result = subprocess.run([sys.executable, "examples/evaluate.py", *arguments,
                             "--output-dir", str(tmp_path)],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 2
    assert message in result.stderr
