"""examples/sb3_train.py: every method trains end to end in the run format, the fixed methods
are SB3's own rollouts, and bad input is refused before any work."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from cce_experiments.formats import load_evaluation, load_summary
from tests.scripts import script

ROOT = Path(__file__).resolve().parent.parent
sb3_train = script("examples/sb3_train.py")
# MountainCarContinuous cut to 100 steps a episode, so that a tiny budget finishes episodes.
SHORT_CAR = ["--env-id", "MountainCarContinuous-v0", "--max-episode-steps", "100"]


def train(tmp_path: Path, *flags: str, name: str = "run") -> tuple[dict, dict]:
    sb3_train.main([*flags, "--output-dir", str(tmp_path), "--run-name", name,
                    "--eval-episodes", "2", "--progress-seconds", "0"])
    return load_summary(tmp_path / name), load_evaluation(tmp_path / name)


@pytest.mark.parametrize("method", sb3_train.METHODS)
def test_every_method_trains_ppo_with_the_zoo_settings_and_writes_the_run_format(
        tmp_path, method):
    summary, evaluation = train(tmp_path, "--algo", "ppo", *SHORT_CAR, "--method", method,
                                "--total-timesteps", "400", "--seed", "3")
    assert summary["algo"] == "sb3-ppo" and summary["seed"] == 3
    assert summary["trajectory"] == {"cce": "cce", "random": "random"}.get(method, "fixed")
    args = summary["args"]
    assert (args["k0"], args["alpha"], args["fixed_length"]) == (10, 200.0, 8)  # T = 100
    assert args["zoo"] and args["learner"] == "CCEPPO" and args["normalize"]
    expected_ent = 0.00429 + (0.01 if method == "fixed-maxent" else 0.0)
    assert args["learner_kwargs"]["ent_coef"] == pytest.approx(expected_ent)
    assert summary["samples_used"] >= 400 and summary["episodes"] >= 4
    assert summary["updates"] == summary["trajectories"] >= 1
    if method == "fixed":  # the zoo's n_steps = 8, spanning episodes
        assert summary["updates"] == summary["samples_used"] // 8
    assert evaluation["metrics"]["episodes"] == 2
    assert evaluation["policy"] == "sb3-ppo (run)" and evaluation["seed"] == 10_003
    # examples/evaluate.py's format for any env: episode i resets with seed 10003 * 1000 + i.
    assert [episode["seed"] for episode in evaluation["episodes"]] == [10_003_000, 10_003_001]
    assert evaluation["metrics"]["success_reported"] == 0
    assert evaluation["env"]["max_episode_steps"] == 100


@pytest.mark.parametrize(("algo", "steps"), [("ppo", "400"), ("sac", "256")])
def test_plain_sb3_and_the_cce_learner_at_the_fixed_k_train_the_same_policy(tmp_path, algo,
                                                                          steps):
    flags = ["--algo", algo, *SHORT_CAR, "--method", "fixed", "--total-timesteps", steps]
    cce, cce_eval = train(tmp_path, *flags, name="cce")
    plain, plain_eval = train(tmp_path, *flags, "--plain-sb3", name="plain")
    assert plain["args"]["learner"] in ("PPO", "SAC")
    # The same episodes; only the CCE learner measures the entropy (logged, K stays fixed).
    assert {**cce["per_episode"], "policy_entropy": None} == {**plain["per_episode"],
                                                              "policy_entropy": None}
    assert set(plain["per_episode"]["policy_entropy"]) == {None}
    assert cce_eval["episodes"] == plain_eval["episodes"]


def test_random_lengths_agree_across_the_zoos_eight_doorkey_envs(tmp_path):
    pytest.importorskip("minigrid")
    summary, _ = train(tmp_path, "--algo", "ppo", "--env-id", "cce/DoorKey5x5Flat-v0",
                       "--method", "random", "--total-timesteps", "1500")
    assert summary["args"]["n_envs"] == 8
    # 8 envs step K together: every update is K vector steps, the samples a multiple of 8.
    assert summary["samples_used"] % 8 == 0 and summary["updates"] >= 2
    assert set(summary["per_episode"]["trajectory_length"]) <= {2, 4, 8, 16, 32, 64, 128}


@pytest.mark.parametrize(("flags", "message"), [
    (["--algo", "ppo", *SHORT_CAR, "--method", "cce", "--plain-sb3"],
     "--plain-sb3 trains SB3's own fixed-length rollouts"),
    (["--algo", "ppo", "--env-id", "NoSuchEnv-v0"], "unknown --env-id 'NoSuchEnv-v0'"),
    (["--algo", "sac", "--env-id", "gymnasium_robotics:PointMaze_UMaze-v3"],
     "has Dict observations"),
    (["--algo", "ppo", *SHORT_CAR, "--k0", "300", "--alpha", "200"], "must be <= --alpha"),
    (["--algo", "ppo", *SHORT_CAR, "--env-kwargs", "[1]"], "--env-kwargs must be a JSON"),
])
def test_bad_input_is_refused_in_one_line_before_any_work(tmp_path, capsys, flags, message):
    with pytest.raises(SystemExit) as stopped:
        sb3_train.main([*flags, "--output-dir", str(tmp_path), "--run-name", "run"])
    assert stopped.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_an_earlier_run_is_kept_unless_overwrite(tmp_path, capsys):
    flags = ["--algo", "ppo", *SHORT_CAR, "--method", "fixed", "--total-timesteps", "100"]
    train(tmp_path, *flags)
    with pytest.raises(SystemExit):
        sb3_train.main([*flags, "--output-dir", str(tmp_path), "--run-name", "run"])
    assert "names an earlier run" in capsys.readouterr().err
    train(tmp_path, *flags, "--overwrite")


def test_progress_lines_reach_a_log_file(tmp_path):
    log = tmp_path / "log.txt"
    with open(log, "w") as handle:
        subprocess.run([sys.executable, "examples/sb3_train.py", "--algo", "ppo", *SHORT_CAR,
                        "--method", "cce", "--total-timesteps", "300", "--eval-episodes", "1",
                        "--progress-seconds", "0.01", "--output-dir", str(tmp_path),
                        "--run-name", "run"], stdout=handle, stderr=subprocess.STDOUT,
                       cwd=ROOT, timeout=900, check=True,
                       env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    lines = log.read_text().splitlines()
    assert any(line.startswith("samples ") and "ETA" in line for line in lines)
    assert lines[-1].startswith("summary: algo=sb3-ppo")
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["episodes"] >= 2
