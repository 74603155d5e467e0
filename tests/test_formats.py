"""cce_experiments.formats: each file a run leaves has one writer and one reader, and the
summary's split of the saved budget is the wrappers' own."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from cce_experiments import formats
from cce_wrappers import FixedTrajectoryLength, episode_success


class PlannedEnv(gym.Env):
    """Episode ``e`` ends after ``plan[e][0]`` steps with ``is_success = plan[e][1]``."""

    metadata: dict = {"render_modes": []}
    observation_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def __init__(self, plan: list[tuple[int, bool]]) -> None:
        self.plan, self.episode, self.steps = plan, -1, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode, self.steps = self.episode + 1, 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.steps += 1
        length, success = self.plan[self.episode]
        terminated = self.steps >= length
        return np.zeros(1, np.float32), 0.0, terminated, False, {"is_success": success}


def test_the_summary_splits_the_budget_as_the_wrapper_does():
    plan = [(4, True), (2, False), (10, False), (7, True)]
    env = FixedTrajectoryLength(gym.wrappers.TimeLimit(PlannedEnv(plan), 10), k=3,
                                max_episode_steps=10)
    lengths, successes = [], []
    for _ in plan:
        env.reset()
        steps = 0
        while True:
            steps += 1
            *_, terminated, truncated, info = env.step(env.action_space.sample())
            if terminated or truncated:
                break
        lengths.append(steps)
        successes.append(episode_success(info))
    per_episode = {"return": [0.0] * 4, "length": lengths, "success": successes,
                   "trajectory_length": [3] * 4, "policy_entropy": [None] * 4,
                   "samples_used": np.cumsum(lengths).tolist()}
    summary = formats.build_summary(
        algo="x", args={"env_id": "e", "trajectory": "fixed", "seed": 0, "run_name": "r",
                        "max_episode_steps": 10},
        per_episode=per_episode, samples_used=env.samples_used, budget=4 * 10, updates=0,
        trajectories=env.trajectories_completed, wall_time_s=1.0, initial_entropy=None,
        entropy_floor=None)
    assert summary["budget_saved"] == pytest.approx(env.budget_saved)
    assert summary["budget_saved_success"] == pytest.approx(env.budget_saved_by_success)
    assert summary["budget_saved_failure"] == pytest.approx(env.budget_saved_by_failure)
    assert summary["budget_saved_success"] == pytest.approx((6 + 3) / 40)


def test_the_summary_needs_the_runs_step_limit():
    per_episode = {key: [] for key in formats.EPISODE_KEYS}
    with pytest.raises(ValueError, match="max_episode_steps"):
        formats.build_summary(algo="x", args={"env_id": "e", "trajectory": "fixed", "seed": 0,
                                              "run_name": "r"},
                              per_episode=per_episode, samples_used=0, budget=0, updates=0,
                              trajectories=0, wall_time_s=0.0, initial_entropy=None,
                              entropy_floor=None)


def test_every_run_file_reads_back_what_was_written(tmp_path: Path):
    episodes = [{"success": True, "path": [[0.0, 0.0, 0.0]]}]
    formats.write_evaluation(tmp_path, env_id="cce/HuskyEven-v0", policy="p", seed=3,
                             terrain_seed=None, metrics={"episodes": 1}, wall_time_s=0.5,
                             episodes=episodes)
    assert formats.has_evaluation(tmp_path)
    assert formats.load_evaluation(tmp_path) == {
        "env_id": "cce/HuskyEven-v0", "policy": "p", "seed": 3, "terrain_seed": None,
        "metrics": {"episodes": 1}, "wall_time_s": 0.5, "episodes": episodes}
    assert "\n" not in (tmp_path / "eval.json").read_text()  # compact: one per committed run
    run = {"name": "r", "group": "husky", "algo": "ppo", "env_id": "cce/HuskyEven-v0",
           "method": "cce", "seed": 1, "folder": tmp_path}
    formats.write_run_record(tmp_path, run, 2.0)
    assert formats.load_run_record(tmp_path) == run | {"folder": str(tmp_path), "seconds": 2.0}
    (tmp_path / "run.json").write_text('{"name": "r"}')  # a run record lacks what it names
    with pytest.raises(formats.UnreadableFileError, match=r"run\.json: not a run record"):
        formats.load_run_record(tmp_path)
    formats.write_run_record(tmp_path, run, 2.0)
    assert not formats.is_done(tmp_path)
    formats.mark_done(tmp_path)
    assert formats.is_done(tmp_path)
    formats.write_error(tmp_path, "exit code 1")
    assert formats.has_error(tmp_path)
    formats.clear_error(tmp_path)
    assert not formats.has_error(tmp_path)
    log = tmp_path / "grid.json"
    assert formats.load_grid_log(log) == [] and formats.load_grid_log(None) == []
    formats.update_grid_log(log, "quick", {"id": "a", "ran": 1})
    assert formats.load_grid_log(log) == [{"id": "a", "ran": 1}]
    assert json.loads(log.read_text())["profile"] == "quick"


def test_an_invocation_that_never_finished_is_closed_by_the_next_one(tmp_path: Path):
    log = tmp_path / "grid.json"
    assert formats.close_abandoned_invocations(log, "full", "b") == []  # no log yet
    killed = {"id": "a", "started": "2026-01-02 03:04:05", "wall_seconds": 60.0,
              "finished": None}
    formats.update_grid_log(log, "full", killed)
    formats.update_grid_log(log, "full", {"id": "done", "finished": "2026-01-01 00:00:00"})
    formats.update_grid_log(log, "full", {"id": "b", "finished": None})  # the closing one
    closed = formats.close_abandoned_invocations(log, "full", "b")
    assert [entry["id"] for entry in closed] == ["a"]
    a, done, b = formats.load_grid_log(log)
    assert a == killed | {"finished": "2026-01-02 03:05:05", "abandoned": True,
                          "closed_by": "b"}
    assert "abandoned" not in done and b == {"id": "b", "finished": None}
    # b had no start logged: closed as of the time it was found.
    assert [entry["id"] for entry in formats.close_abandoned_invocations(log, "full", "c")] \
        == ["b"]


@pytest.mark.parametrize(("value", "integer", "number"), [
    (3, True, True), (0.5, False, True), (True, False, False), ("1", False, False),
    (None, False, False), (float("nan"), False, False), (float("inf"), False, False),
    (10**400, False, False),
])
def test_what_counts_as_a_number_in_a_result_file(value, integer, number):
    assert formats.is_finite_number(value) == number
    path = Path("summary.json")
    if integer:
        formats._check_fields(path, {"seed": value}, {"seed": formats._INTEGER})
    else:
        with pytest.raises(formats.UnreadableFileError, match=r"'seed' must be an integer"):
            formats._check_fields(path, {"seed": value}, {"seed": formats._INTEGER})


def test_a_directory_where_a_result_file_belongs_is_unreadable_not_a_crash(tmp_path: Path):
    (tmp_path / "summary.json").mkdir()
    with pytest.raises(formats.UnreadableFileError, match=r"is a directory, not a JSON file"):
        formats.load_summary(tmp_path)


def summary_of(lengths: list[int], samples_used: int, **kwargs):
    """build_summary of episodes of ``lengths`` (T = 10), none successful."""
    per_episode = {"return": [0.0] * len(lengths), "length": lengths,
                   "success": [False] * len(lengths), "trajectory_length": [5] * len(lengths),
                   "policy_entropy": [None] * len(lengths),
                   "samples_used": np.cumsum(lengths).tolist()}
    return formats.build_summary(
        algo="x", args={"env_id": "e", "trajectory": "fixed", "seed": 0, "run_name": "r",
                        "max_episode_steps": 10},
        per_episode=per_episode, samples_used=samples_used, budget=10 * len(lengths),
        updates=0, trajectories=0, wall_time_s=1.0, initial_entropy=None, entropy_floor=None,
        **kwargs)


def test_a_summary_counts_no_sample_outside_its_episodes():
    """budget_saved = 1 - samples_used / budget: samples of an episode that never finished
    (and so is in no per-episode entry) would lower it unseen."""
    assert summary_of([4, 2, 10], 16)["unfinished_samples"] == 0
    with pytest.raises(ValueError, match=r"samples_used \(21\) must be the samples of the "
                                         r"episodes recorded \(16, the sum of their lengths\): "
                                         r"\+5 samples are in no episode"):
        summary_of([4, 2, 10], 21)
    with pytest.raises(ValueError, match=r"\(16, the sum of their lengths\): -2 samples"):
        summary_of([4, 2, 10], 14)


def test_a_learner_that_stops_mid_episode_says_so():
    summary = summary_of([4, 2, 10], 21, unfinished_samples=5)
    assert summary["unfinished_samples"] == 5
    assert summary["budget_saved"] == pytest.approx(1 - 21 / 30)  # they were used
    with pytest.raises(ValueError, match=r"\(16, the sum of their lengths\) \+ 4 unfinished: "
                                         r"\+1 samples are in no episode"):
        summary_of([4, 2, 10], 21, unfinished_samples=4)
    with pytest.raises(ValueError, match=r"unfinished_samples must be an integer >= 0, got -1"):
        summary_of([4, 2, 10], 15, unfinished_samples=-1)
