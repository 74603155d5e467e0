"""Goal envs in all three scripts: Dict observations, the success key, gymnasium-robotics.

- ``--flatten-obs`` flattens a Dict (or any structured) observation with gymnasium's
  ``FlattenObservation``, inside the boundary wrapper and before any normalisation; without
  it a Dict observation is refused before any work, in one line that names the flag.
- An episode's success is read from its last step's info by the wrappers' ``success_key``:
  ``is_success``, then ``success`` (gymnasium-robotics' mazes) by default; ``--success-key``
  names another key.
- ``gymnasium_robotics:PointMaze_UMaze-v3 --flatten-obs`` trains with each script: the
  scripts pass the mazes ``continuing_task=False`` (recorded in the run's args), so that the
  goal ends the episode, and its successes count as successes.
- An unknown id is answered with the registered ids of that name (``--env-id
  PointMaze_UMaze-v3``: ``gymnasium_robotics:PointMaze_UMaze-v3``).
"""

from __future__ import annotations

import functools
import json
import subprocess
from pathlib import Path

import pytest

from cce_experiments import training
from tests.test_algos import ALGOS, ROOT, command, run, subprocess_env
from tests.test_cli_errors import refused

GOAL_DICT = json.dumps({"goal_dict": True})
MAZE = "gymnasium_robotics:PointMaze_UMaze-v3"
# A maze of two open cells, the start beside the goal: the initial policies reach it in most
# episodes (seeds 0-4: at least 1 success in 4 episodes for each script).
SMALL_MAZE = json.dumps({"maze_map": [[1, 1, 1, 1], [1, "r", "g", 1], [1, 1, 1, 1]]})


@pytest.mark.parametrize("name", ALGOS)
def test_a_dict_observation_needs_flatten_obs(name: str, tmp_path: Path) -> None:
    message = refused(name, tmp_path, env_kwargs=GOAL_DICT)
    assert "must have a Box observation space of shape (N,) (pass --flatten-obs" in message
    assert "Dict('achieved_goal'" in message


@pytest.mark.parametrize("name", ALGOS)
def test_flatten_obs_trains_on_a_goal_dict(name: str, tmp_path: Path) -> None:
    summary = run(name, tmp_path, env_kwargs=GOAL_DICT, flatten_obs=True, save_model=True,
                  total_episodes=4)
    assert summary["episodes"] == 4 and summary["updates"] == summary["trajectories"] >= 4
    from cce_experiments.formats import load_policy

    assert load_policy(tmp_path / "run").meta["observation_shape"] == [2]  # x and the goal


@pytest.mark.parametrize("name", ALGOS)
def test_success_key_names_the_envs_own_key(name: str, tmp_path: Path) -> None:
    renamed = json.dumps({"success_key": "goal_reached"})
    settings = {"env_kwargs": renamed, "total_episodes": 12, "learning_rate": 0.01}
    unread = run(name, tmp_path, run_name="unread", **settings)
    assert set(unread["per_episode"]["success"]) == {None}  # not a failure: unknown
    read = run(name, tmp_path, run_name="read", success_key="goal_reached", **settings)
    episodes = read["per_episode"]
    # SparseGoal terminates exactly at a success, before its T = 25 steps.
    assert episodes["success"] == [length < 25 for length in episodes["length"]]
    assert any(episodes["success"])  # seeds 0-4: at least one (test_same_seed_same_returns)
    assert read["budget_saved_success"] == pytest.approx(read["budget_saved"])


@pytest.mark.parametrize("name", ALGOS)
def test_pointmaze_trains_and_its_successes_count(name: str, tmp_path: Path) -> None:
    summary = run(name, tmp_path, env_id=MAZE, flatten_obs=True, env_kwargs=SMALL_MAZE,
                  max_episode_steps=None, k0=None, alpha=None, total_episodes=4)
    episodes = summary["per_episode"]
    assert summary["args"]["max_episode_steps"] == 300
    # continuing_task=False: the maze ends its episode at the goal, so an episode shorter
    # than T is a success, read from info["success"] (before: counted as a failure).
    assert json.loads(summary["args"]["env_kwargs"])["continuing_task"] is False
    assert episodes["success"] == [length < 300 for length in episodes["length"]]
    assert any(episodes["success"])
    assert summary["success_rate_last"] == pytest.approx(sum(episodes["success"]) / 4)


def test_a_mazes_continuing_task_is_left_as_the_user_sets_it() -> None:
    args = training.RunArgs(env_id=MAZE, env_kwargs='{"continuing_task": true}')
    assert training.resolved_env_kwargs(args) == '{"continuing_task": true}'
    other = training.RunArgs(env_id="Pendulum-v1", env_kwargs='{"g": 9.81}')
    assert training.resolved_env_kwargs(other) == '{"g": 9.81}'  # not a maze: unchanged


def test_an_id_without_its_package_prefix_is_answered_with_it(tmp_path: Path) -> None:
    """A fresh interpreter, as a user's: the id is registered only once gymnasium_robotics
    is imported, which the ``module:`` prefix does."""
    result = subprocess.run(
        [*command("ppo", "module"), "--env-id", "PointMaze_UMaze-v3", "--flatten-obs",
         "--output-dir", str(tmp_path)], capture_output=True, text=True,
        env=subprocess_env(), timeout=300, cwd=ROOT)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith("ppo.py: error: unknown --env-id 'PointMaze_UMaze-v3': ")
    assert "did you mean --env-id gymnasium_robotics:PointMaze_UMaze-v3?" in line
    assert not any(tmp_path.iterdir())


def test_an_id_without_its_namespace_is_answered_with_it(tmp_path: Path) -> None:
    message = refused("reinforce", tmp_path, env_id="HuskyEven-v0")
    assert "did you mean --env-id cce/HuskyEven-v0?" in message
    assert training.env_id_suggestions("NoSuchEnv-v0") == []


def test_an_id_that_a_package_registers_through_a_partial_is_answered_with_the_package() -> None:
    """Shimmy registers DeepMind Control's ids with ``functools.partial`` entry points: the
    prefix to suggest is the wrapped function's package, never ``functools``."""
    assert training.entry_point_package("gymnasium_robotics.envs.maze:PointMazeEnv") == \
        "gymnasium_robotics"
    assert training.entry_point_package(functools.partial(training.env_id_suggestions)) == \
        "cce_experiments"
    pytest.importorskip("shimmy")
    pytest.importorskip("dm_control")
    assert training.env_id_suggestions("dm_control/cartpole-swingup_sparse-v0") == [
        "shimmy:dm_control/cartpole-swingup_sparse-v0"]
