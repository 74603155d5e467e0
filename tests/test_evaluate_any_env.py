"""examples/evaluate.py on any env: the env rebuilt from the run's args.json as training built
it, seeded episodes of the deterministic policy, their return, length and success in
eval.json; the Husky's navigation evaluation as it was."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

import algos.ppo
import algos.sac
from cce_envs.evaluation import EpisodeResult, summarize, summarize_episodes
from cce_experiments import formats
from tests.scripts import script

ROOT = Path(__file__).resolve().parent.parent
evaluate = script("examples/evaluate.py")


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """Two short real runs with --save-model: PPO on MountainCarContinuous-v0 (normalised
    observations, the clipped mean) with T = 100 (its registered limit is 999), and SAC on
    Pendulum-v1 (raw observations, the tanh mean) with T = 50."""
    folder = tmp_path_factory.mktemp("runs")
    common = {"output_dir": str(folder), "save_model": True, "progress": False,
              "total_episodes": 2, "hidden_sizes": (16, 16)}
    algos.ppo.main(algos.ppo.Args(env_id="MountainCarContinuous-v0", max_episode_steps=100,
                                  run_name="mountain-car", **common))
    algos.sac.main(algos.sac.Args(env_id="Pendulum-v1", max_episode_steps=50, batch_size=16,
                                  run_name="pendulum", **common))
    return folder


def rollouts(env: gym.Env, policy: Any, seed: int, episodes: int, key: str | None = None
             ) -> list[dict[str, Any]]:
    """Episode i of ``policy`` in ``env`` from reset(seed=seed * 1000 + i), to its end."""
    records = []
    for i in range(episodes):
        observation, _ = env.reset(seed=seed * 1000 + i)
        total, length, done = 0.0, 0, False
        while not done:
            observation, reward, terminated, truncated, info = env.step(policy(observation))
            total, length, done = total + float(reward), length + 1, terminated or truncated
        success = info.get(key) if key else info.get("is_success", info.get("success"))
        records.append({"seed": seed * 1000 + i, "return": total, "length": length,
                        "success": None if success is None else bool(success),
                        "terminated": bool(terminated), "truncated": bool(truncated)})
    return records


def evaluated(run: Path, *arguments: str) -> dict[str, Any]:
    assert evaluate.main(["--run-dir", str(run), "--no-progress", *arguments]) == 0
    return formats.load_evaluation(run)


@pytest.mark.parametrize(("name", "env_id", "horizon", "algo"), [
    ("mountain-car", "MountainCarContinuous-v0", 100, "ppo"),
    ("pendulum", "Pendulum-v1", 50, "sac"),
])
def test_a_run_is_evaluated_on_the_env_it_trained_on(runs, capsys, name, env_id, horizon, algo):
    evaluation = evaluated(runs / name, "--episodes", "3", "--seed", "7")
    env = gym.make(env_id, max_episode_steps=horizon)  # the run's T, not the registered one
    expected = rollouts(env, formats.load_policy(runs / name), seed=7, episodes=3)
    assert evaluation["episodes"] == expected
    assert all(episode["length"] == horizon for episode in expected)  # neither env ends early
    assert evaluation["metrics"] == summarize_episodes_of(expected)
    assert evaluation["metrics"]["success_rate"] is None  # neither env reports success
    assert (evaluation["env_id"], evaluation["policy"], evaluation["seed"],
            evaluation["terrain_seed"]) == (env_id, f"{algo} ({name})", 7, None)
    assert evaluation["env"] == {"max_episode_steps": horizon, "env_kwargs": {},
                                 "flatten_obs": False, "success_key": ["is_success", "success"]}
    table = capsys.readouterr().out
    assert f"| {algo} ({name}) | 3 | " in table and "n/a (not reported)" in table
    assert table.strip() in (runs / name / "eval.md").read_text()


def summarize_episodes_of(records: list[dict[str, Any]]) -> dict[str, Any]:
    from cce_envs.evaluation import EpisodeOutcome

    return summarize_episodes([EpisodeOutcome(
        r["seed"], r["return"], r["length"], r["success"], r["terminated"], r["truncated"])
        for r in records])


def test_the_deterministic_policy_gives_the_same_evaluation_twice(runs):
    first = evaluated(runs / "mountain-car", "--episodes", "2")
    second = evaluated(runs / "mountain-car", "--episodes", "2")
    assert first["episodes"] == second["episodes"]
    other_seed = evaluated(runs / "mountain-car", "--episodes", "2", "--seed", "3")
    assert other_seed["episodes"] != first["episodes"]


# -- success, env kwargs and flattened observations, as the run recorded them ------------------
class Reach(gym.Env):
    """Three steps; the last step's info holds ``info[key]``: whether the action was > 0.
    Observations: a 3-vector, or (``dict_obs``) a Dict of a 2- and a 1-vector."""

    metadata: dict = {"render_modes": []}
    action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def __init__(self, key: str = "success", dict_obs: bool = False) -> None:
        self.key, self.dict_obs, self.steps = key, dict_obs, 0
        box = spaces.Box(-10.0, 10.0, shape=(3,), dtype=np.float32)
        self.observation_space = spaces.Dict({
            "a": spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float32),
            "b": spaces.Box(-10.0, 10.0, shape=(1,), dtype=np.float32)}) if dict_obs else box

    def observe(self) -> Any:
        values = self.np_random.uniform(-1, 1, size=3).astype(np.float32)
        return {"a": values[:2], "b": values[2:]} if self.dict_obs else values

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.steps = 0
        return self.observe(), {}

    def step(self, action):
        self.steps += 1
        info = {self.key: bool(action[0] > 0)} if self.steps == 3 else {}
        return self.observe(), float(action[0]), self.steps == 3, False, info


gym.register("DeployTest/Reach-v0", entry_point=Reach, max_episode_steps=20)


def reach_run(folder: Path, args: dict[str, Any], action: float = 0.5,
              observation_shape: tuple[int, ...] = (3,)) -> Path:
    """A policy whose action is ``action`` whatever it observes."""
    actor = torch.nn.Sequential(torch.nn.Linear(int(np.prod(observation_shape)), 1))
    with torch.no_grad():
        actor[0].weight.zero_()
        actor[0].bias.fill_(action)
    folder.mkdir(parents=True, exist_ok=True)
    formats.save_policy(folder, actor, algo="ppo", env_id="DeployTest/Reach-v0",
                        observation_shape=list(observation_shape), action_low=[-1.0],
                        action_high=[1.0], activation="tanh", squash="clip",
                        args={"env_id": "DeployTest/Reach-v0", "max_episode_steps": 20} | args)
    return folder


@pytest.mark.parametrize(("args", "flags", "rate", "keys"), [
    ({}, [], 1.0, ["is_success", "success"]),  # gymnasium-robotics' Maze key
    ({"env_kwargs": '{"key": "is_success"}'}, [], 1.0, ["is_success", "success"]),
    ({"env_kwargs": '{"key": "reached"}'}, [], None, ["is_success", "success"]),
    ({"env_kwargs": '{"key": "reached"}', "success_key": "reached"}, [], 1.0, ["reached"]),
    ({"env_kwargs": '{"key": "reached"}'}, ["--success-key", "reached"], 1.0, ["reached"]),
])
def test_success_is_read_where_the_env_or_the_run_reports_it(tmp_path, args, flags, rate, keys):
    evaluation = evaluated(reach_run(tmp_path, args), "--episodes", "4", *flags)
    assert evaluation["metrics"]["success_rate"] == rate
    assert evaluation["metrics"]["success_reported"] == (0 if rate is None else 4)
    assert evaluation["env"]["success_key"] == keys
    assert [episode["length"] for episode in evaluation["episodes"]] == [3] * 4


def test_a_failing_policy_is_counted_as_failing(tmp_path):
    evaluation = evaluated(reach_run(tmp_path, {}, action=-0.5), "--episodes", "2")
    assert evaluation["metrics"]["success_rate"] == 0.0
    assert evaluation["metrics"]["mean_return"] == pytest.approx(-1.5)


def test_observations_are_flattened_when_the_run_flattened_them(tmp_path, capsys):
    args = {"env_kwargs": '{"dict_obs": true}', "flatten_obs": True}
    evaluation = evaluated(reach_run(tmp_path / "flat", args), "--episodes", "2")
    assert evaluation["env"]["flatten_obs"] is True
    assert evaluation["metrics"]["success_rate"] == 1.0
    unflattened = reach_run(tmp_path / "raw", args | {"flatten_obs": False})
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main(["--run-dir", str(unflattened), "--no-progress"])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err.splitlines()[-1]
    assert "the env's observations are Dict(" in error and "(flatten_obs)" in error
    assert not (unflattened / "eval.json").exists()


def test_a_discrete_policy_is_evaluated_on_its_discrete_env(tmp_path):
    torch.manual_seed(0)
    actor = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 2))
    formats.save_policy(tmp_path, actor, algo="ppo", env_id="CartPole-v1",
                        observation_shape=[4], activation="tanh", squash="argmax",
                        args={"env_id": "CartPole-v1", "max_episode_steps": 30})
    evaluation = evaluated(tmp_path, "--episodes", "3", "--seed", "2")
    expected = rollouts(gym.make("CartPole-v1", max_episode_steps=30),
                        formats.load_policy(tmp_path), seed=2, episodes=3)
    assert evaluation["episodes"] == expected
    assert max(episode["length"] for episode in expected) <= 30


# -- refused before any episode ---------------------------------------------------------------
@pytest.mark.parametrize(("arguments", "message"), [
    (["--terrain-seed", "10000"], "--terrain-seed applies to the Husky's navigation trials "
                                  "only (cce/HuskyEven-v0, "),
    (["--record-paths", "2", "--figure", "{tmp}/x.png"],
     "--record-paths, --figure apply to the Husky's navigation trials only"),
    (["--env-id", "MountainCar-v0"], "the policy acts in a Box space but the env's actions are "
                                     "Discrete(3)"),
    (["--env-id", "Pendulum-v1"], "the policy takes observations of shape (2,) but the env "
                                  "gives (3,): it was trained on another env"),
    (["--env-id", "NoSuchEnv-v0"], "cannot build NoSuchEnv-v0 as the run did (env kwargs {{}}, "
                                   "T 100): NameNotFound"),
    (["--output-dir", "{tmp}/a-file"], "--output-dir {tmp}/a-file is a file"),
])
def test_bad_arguments_for_another_env_are_refused_before_any_episode(
        runs, tmp_path, capsys, arguments, message):
    (tmp_path / "a-file").write_text("")
    arguments = [argument.format(tmp=tmp_path) for argument in arguments]
    before = (runs / "mountain-car" / "eval.json").read_bytes() if (
        runs / "mountain-car" / "eval.json").exists() else None
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main(["--run-dir", str(runs / "mountain-car"), "--no-progress", *arguments])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if "error:" in line]
    assert len(errors) == 1 and "Traceback" not in err and "evaluating on" not in err
    assert message.format(tmp=tmp_path) in errors[0]
    after = (runs / "mountain-car" / "eval.json").read_bytes() if (
        runs / "mountain-car" / "eval.json").exists() else None
    assert after == before and not (tmp_path / "x.png").exists()


@pytest.mark.parametrize(("arguments", "message"), [
    (["--planner", "ego-graph", "--env-id", "Pendulum-v1", "--output-dir", "{tmp}"],
     "--planner ego-graph plans on the Husky: --env-id must be one of cce/HuskyEven-v0, "),
    (["--planner", "ego-graph", "--env-id", "cce/HuskyEven-v0", "--output-dir", "{tmp}",
      "--success-key", "reached"], "--success-key does not apply to the Husky"),
])
def test_the_planner_and_the_husky_refuse_what_is_not_theirs(tmp_path, capsys, arguments,
                                                             message):
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main([argument.format(tmp=tmp_path) for argument in arguments])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err.splitlines()[-1]


# -- the Husky's evaluations keep their format -------------------------------------------------
def test_the_husky_evaluation_keeps_the_format_of_the_committed_ones(tmp_path):
    committed_path = next((ROOT / "results" / "full" / "runs").glob("*/eval.json"))
    committed = json.loads(committed_path.read_text())
    trial = EpisodeResult(True, False, False, 11.0, 0.5, 40, None, [0, 0, 0], [10, 0], None)
    formats.write_evaluation(tmp_path, env_id="cce/HuskyEven-v0", policy="p", seed=1,
                             terrain_seed=None, metrics=summarize([trial]), wall_time_s=1.0,
                             episodes=[])
    written = json.loads((tmp_path / "eval.json").read_text())
    assert list(written) == list(committed)  # no field added (no "env" block) nor lost
    assert list(written["metrics"]) == list(committed["metrics"])


# -- the env evaluation rebuilds is the one training built --------------------------------------
def env_cases() -> list[dict[str, Any]]:
    cases = [{"env_id": "Pendulum-v1", "max_episode_steps": 50, "env_kwargs": '{"g": 9.0}'},
             {"env_id": "DeployTest/Reach-v0", "env_kwargs": '{"key": "reached"}'}]
    if "flatten_obs" in {field.name for field in dataclasses.fields(algos.ppo.Args)}:
        cases.append({"env_id": "DeployTest/Reach-v0", "env_kwargs": '{"dict_obs": true}',
                      "flatten_obs": True})
    return cases


@pytest.mark.parametrize("overrides", env_cases())
def test_the_rebuilt_env_is_the_env_training_built(overrides):
    """make_run_env(args.json) against the training scripts' own make_base_env: the same
    spaces, step limit, kwargs and seeded observations (so evaluation meets the training
    env, flattening included once the scripts have --flatten-obs)."""
    from cce_experiments import training

    args = algos.ppo.Args(**overrides)
    if args.max_episode_steps is None:
        args = dataclasses.replace(args, max_episode_steps=gym.spec(args.env_id).max_episode_steps)
    trained, rebuilt = training.make_base_env(args), formats.make_run_env(
        json.loads(json.dumps(dataclasses.asdict(args), default=str)))
    assert rebuilt.observation_space == trained.observation_space
    assert rebuilt.action_space == trained.action_space
    assert rebuilt.spec.max_episode_steps == trained.spec.max_episode_steps == \
        args.max_episode_steps
    assert rebuilt.unwrapped.spec.kwargs == trained.unwrapped.spec.kwargs
    np.testing.assert_array_equal(rebuilt.reset(seed=3)[0], trained.reset(seed=3)[0])
