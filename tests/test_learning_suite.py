"""examples/learning_suite.py: the runs it builds, a tiny suite end to end (resumed, then
reported), CleanRL's stdout as a summary, and CleanRL skipped when its venv is missing."""

from __future__ import annotations

import ast
import json
import sys
from dataclasses import asdict
from pathlib import Path

import pytest

from cce_experiments import suite
from cce_experiments.formats import EPISODE_KEYS, SUMMARY_FORMAT, write_run_record
from cce_experiments.suite import SUITE, Selection
from tests.scripts import script

ROOT = Path(__file__).resolve().parent.parent
learning_suite = script("examples/learning_suite.py")


def selection(**changes) -> Selection:
    fields = {"envs": tuple(SUITE), "algos": suite.ALGOS,
              "methods": suite.METHODS, "seeds": (0,), "episodes": None,
              "cleanrl": True, "cleanrl_dir": Path("/opt/cleanrl"),
              "cleanrl_python": suite.CLEANRL_PYTHON}
    return Selection(**(fields | changes))


def test_runs_pass_only_the_documented_flags(tmp_path):
    runs = {run.name: run for run in suite.build_runs(selection(), tmp_path)}
    # 4 envs x 3 algos x 2 methods; the side by side on the three envs CleanRL runs on (ours
    # in both modes, CleanRL's); PPO with N = 1, 4, 8 sub-envs, CCE and fixed, on all four.
    assert len(runs) == 24 + 9 + 24
    command = runs["reinforce__PointGoal__cce__s0"].commands[0]
    assert command[1:3] == ["-m", "algos.reinforce"]  # the script as a module
    assert command[3:] == ["--env-id", "cce/PointGoal-v0", "--total-episodes", "300",
                           "--max-episode-steps", "200", "--k0", "20", "--alpha", "400",
                           "--seed", "0", "--threads", "1", "--no-progress",
                           "--output-dir", str(tmp_path), "--run-name",
                           "reinforce__PointGoal__cce__s0"]
    fixed = runs["sac__PointMazeUMaze__fixed__s0"].commands[0]
    assert fixed[-4:] == ["--trajectory", "fixed", "--fixed-length", "300"]
    assert "--total-episodes" in fixed and fixed[fixed.index("--total-episodes") + 1] == "200"
    earlier = runs["ppo__LineGoal__cleanrl-settings__s0"].commands[0]
    assert earlier[-len(suite.PPO_CLEANRL_EPISODE_END_SETTINGS):] == \
        suite.PPO_CLEANRL_EPISODE_END_SETTINGS
    assert "--no-boundary-at-episode-end" not in earlier  # the committed runs' mode
    ours = runs["ppo__LineGoal__cleanrl-spanning__s0"].commands[0]
    assert ours[-len(suite.PPO_CLEANRL_SETTINGS):] == suite.PPO_CLEANRL_SETTINGS
    assert ours[5:7] == ["--total-timesteps", "60000"]  # CleanRL's budget, in steps
    vector = runs["ppo__PointMazeUMaze__fixed-n8__s0"].commands[0]
    assert vector[5:7] == ["--total-timesteps", "60000"]
    assert vector[-7:] == ["--trajectory", "fixed", "--fixed-length", "300", "--num-envs", "8",
                           "--no-boundary-at-episode-end"]
    assert runs["ppo__PointGoal__cce-n1__s0"].commands[0][-3:] == [
        "--num-envs", "1", "--no-boundary-at-episode-end"]
    assert not any(name.startswith(("reinforce__", "sac__")) and "-n" in name.split("__")[2]
                   for name in runs)
    peer = runs["cleanrl-ppo__LineGoal__cleanrl-settings__s0"].commands[0]
    assert peer[-7:] == ["--env-id", "cce/LineGoal-v0", "--seed", "0",
                         "--total-timesteps", "60000", "--no-cuda"]
    assert not any("PointMazeUMaze__cleanrl" in name for name in runs)


def test_tiny_suite_end_to_end_resumes_and_reports(tmp_path, capsys):
    argv = ["--envs", "cce/LineGoal-v0", "--algos", "reinforce", "--seeds", "0",
            "--episodes", "3", "--no-cleanrl", "--results-dir", str(tmp_path / "results"),
            "--report-dir", str(tmp_path / "docs"), "--no-sb3"]
    assert learning_suite.main(argv) == 0
    out = capsys.readouterr().out
    assert "2 runs, 0 already finished, 2 to run" in out
    assert "reinforce__LineGoal__cce__s0: success" in out
    for method in ("cce", "fixed"):
        folder = tmp_path / "results" / "runs" / f"reinforce__LineGoal__{method}__s0"
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["format"] == SUMMARY_FORMAT and summary["episodes"] == 3
        assert summary["trajectory"] == method and summary["args"]["max_episode_steps"] == 100
        assert (folder / "run.json").exists()
        assert not list(folder.rglob("events.out.tfevents.*"))

    assert learning_suite.main(argv) == 0
    assert "2 runs, 2 already finished, 0 to run" in capsys.readouterr().out

    assert learning_suite.main([*argv, "--report"]) == 0
    page = (tmp_path / "docs" / "learning_suite.md").read_text()
    assert page in capsys.readouterr().out
    assert "| LineGoal | REINFORCE | CCE | 1 |" in page
    assert "| LineGoal | REINFORCE | fixed K = T | 1 |" in page
    report = json.loads((tmp_path / "docs" / "learning_suite.json").read_text())
    assert [row["method"] for row in report["rows"]] == ["cce", "fixed"]
    assert report["missing_runs"] == []
    assert 0 <= report["rows"][0]["success_last"]["iqm"] <= 1

    # A wider selection reports what it lacks.
    assert learning_suite.main([*argv, "--seeds", "0", "1", "--report"]) == 0
    report = json.loads((tmp_path / "docs" / "learning_suite.json").read_text())
    assert report["missing_runs"] == ["reinforce__LineGoal__cce__s1",
                                      "reinforce__LineGoal__fixed__s1"]
    assert report["rows"][0]["missing"] == [1]
    assert "Missing runs (2)" in (tmp_path / "docs" / "learning_suite.md").read_text()


def test_sb3_runs_become_rows_beside_ours_with_their_missing_seeds(tmp_path):
    sb3 = tmp_path / "sb3_suite"
    sb3.mkdir()
    for seed, successes in ((0, [False, True, True]), (2, [False, False, True])):
        record = {"algo": "ppo", "env_id": "cce/LineGoal-v0", "method": "cce", "seed": seed,
                  "samples_used": 100 * (seed + 1), "per_episode": {"success": successes}}
        (sb3 / f"ppo__LineGoal__cce__s{seed}.json").write_text(json.dumps(record))
    (sb3 / "ppo__PointGoal__cce__s0.json").write_text(json.dumps(  # not a selected env
        {"algo": "ppo", "env_id": "cce/PointGoal-v0", "method": "cce", "seed": 0,
         "samples_used": 1, "per_episode": {"success": [True]}}))
    runs = suite.build_runs(selection(envs=("cce/LineGoal-v0",), algos=("ppo",),
                                      methods=("cce",)), tmp_path / "runs")
    report = suite.build_report(runs, tmp_path / "runs", sb3)
    rows = {(row["algo"], row["method"]): row for row in report["rows"]}
    assert list(rows) == [("ppo", "cce"), ("sb3-ppo", "cce"), ("sb3-ppo", "fixed"),
                          ("sb3-sac", "cce"), ("sb3-sac", "fixed")]
    found = rows[("sb3-ppo", "cce")]
    assert found["seeds"] == [0, 2] and found["missing"] == [1, 3, 4]
    assert found["per_seed_success_last"] == [2 / 3, 1 / 3]  # over the last 50: all three
    assert found["mean_samples"] == 200.0
    assert rows[("sb3-sac", "fixed")]["seeds"] == [] and rows[("sb3-sac", "fixed")][
        "mean_samples"] is None
    assert "sb3-ppo__LineGoal__cce__s1" in report["missing_runs"]
    assert "sb3-ppo__PointGoal__cce__s1" not in report["missing_runs"]
    page = suite.markdown(report)
    assert "| LineGoal | SB3 PPO | CCE | 2 |" in page
    assert "| LineGoal | SB3 SAC | fixed K = T | 0 | n/a" in page
    assert "SB3 PPO, SB3 SAC: Stable-Baselines3" in page


def test_cleanrl_stdout_becomes_a_summary(tmp_path):
    run = suite.cleanrl_run(SUITE["cce/PointGoal-v0"], 3, selection(), tmp_path)
    run.folder.mkdir(parents=True)
    (run.folder / "log.txt").write_text(
        "$ python -c ...\nglobal_step=200, episodic_return=[0.]\nSPS: 700\n"
        "global_step=230, episodic_return=[1.]\nglobal_step=250, episodic_return=[1.]\n")
    write_run_record(run.folder, asdict(run), seconds=10.0)
    summary = suite.summarize_cleanrl(run, SUITE["cce/PointGoal-v0"], 6000)
    assert summary["algo"] == "cleanrl-ppo" and summary["seed"] == 3
    assert summary["per_episode"]["length"] == [200, 30, 20]
    assert summary["per_episode"]["success"] == [False, True, True]
    assert summary["per_episode"]["samples_used"] == [200, 230, 250]
    assert summary["samples_used"] == 4096  # two whole 2048-step rollouts of 6000 steps
    assert suite.success_rates(summary) == (2 / 3, 2 / 3)


def test_cleanrl_is_skipped_with_a_message_without_its_venv(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv(suite.CLEANRL_DIR_VARIABLE, raising=False)
    argv = ["--envs", "cce/PointGoal-v0", "--algos", "ppo", "--seeds", "0", "--dry-run",
            "--cleanrl-python", str(tmp_path / "missing" / "python"),
            "--results-dir", str(tmp_path)]
    assert learning_suite.main(argv) == 0
    out = capsys.readouterr().out
    assert "skipping CleanRL's runs" in out and "does not exist" in out
    assert "ppo__PointGoal__cleanrl-settings__s0" in out and "cleanrl-ppo__" not in out
    # cce, fixed, our PPO at CleanRL's settings in both modes, and N = 1, 4, 8 x cce, fixed
    assert f"to run: {(4 + 6) * 60000} steps" in out


def test_ppo_cleanrl_settings_are_those_of_the_ppo_docstring():
    docstring = ast.get_docstring(ast.parse((ROOT / "algos" / "ppo.py").read_text()))
    block = docstring.split("CleanRL's ppo_continuous_action settings")[1].split("::")[1]
    flags = " ".join(line for line in block.split("\n\n")[1].splitlines()
                     if line.strip().startswith("--"))
    assert flags.split() == suite.PPO_CLEANRL_SETTINGS


def test_report_puts_our_ppo_and_cleanrls_side_by_side(tmp_path):
    runs = suite.build_runs(selection(envs=("cce/PointGoal-v0",), algos=("ppo",),
                                               methods=("cleanrl-settings",), seeds=(0, 1)),
                                     tmp_path)
    successes = {"ppo": [True] * 60, "cleanrl-ppo": [False] * 20 + [True] * 40}
    for run in runs:
        run.folder.mkdir(parents=True)
        episodes = len(successes[run.algo])
        per_episode = {key: [None] * episodes for key in EPISODE_KEYS}
        summary = {"format": SUMMARY_FORMAT,
                   "per_episode": per_episode | {"success": successes[run.algo]},
                   "samples_used": 1000}
        (run.folder / "summary.json").write_text(json.dumps(summary))
    report = suite.build_report(runs, tmp_path)
    [pair] = report["side_by_side"]
    assert pair["ours"]["iqm"] == 1.0 and pair["cleanrl"]["iqm"] == 0.8
    assert pair["difference"] == pytest.approx(0.2) and pair["meets_bar"] is True
    page = suite.markdown(report)
    assert ("| PointGoal | an update at every episode end too (earlier runs) | 100 [100, 100] | "
            "80 [80, 80] | 1000 | 1000 | yes |") in page
    # CleanRL's rollouts span episode ends: its row never says it updates at them.
    assert "| PointGoal | CleanRL's PPO | CleanRL's settings | 2 |" in page


def fake_runs(tmp_path: Path, methods: tuple[str, ...], success: dict[str, list[float]]):
    """Runs of PointGoal with summary.json files whose last-50 success is success[method]
    (one value per seed)."""
    runs = suite.build_runs(selection(envs=("cce/PointGoal-v0",), algos=("ppo",),
                                      methods=methods, seeds=(0, 1, 2, 3, 4)), tmp_path)
    for run in runs:
        rate = success[run.method][run.seed]
        run.folder.mkdir(parents=True)
        per_episode = {key: [None] * 50 for key in EPISODE_KEYS}
        per_episode["success"] = [i < round(50 * rate) for i in range(50)]
        (run.folder / "summary.json").write_text(json.dumps(
            {"format": SUMMARY_FORMAT, "per_episode": per_episode, "samples_used": 60000}))
    return runs


def test_vector_verdicts_are_holm_adjusted_over_every_n_of_the_env(tmp_path):
    """CCE far above fixed K at N = 4 on all five seeds: the bootstrap p is 0 before and after
    Holm's correction; N = 1 and 8 have no runs, so they count as p = 1 in the family of three
    and get no row."""
    runs = fake_runs(tmp_path, ("cce-n4", "fixed-n4"),
                     {"cce-n4": [1.0, 0.9, 1.0, 0.96, 0.98], "fixed-n4": [0.0, 0.1, 0.0, 0.2, 0.1]})
    [row] = suite.build_report(runs, tmp_path)["vector"]
    assert (row["num_envs"], row["verdict"]) == (4, "helped")
    assert row["p"] == 0.0 and row["p_holm"] == 0.0
    assert row["improvement"][0] == 1.0  # every CCE seed beats every fixed seed


def test_vector_verdict_needs_the_corrected_p_below_005(tmp_path):
    runs = fake_runs(tmp_path, ("cce-n1", "fixed-n1"),
                     {"cce-n1": [1.0, 0.0, 1.0, 0.0, 0.5], "fixed-n1": [0.0, 1.0, 0.5, 0.0, 1.0]})
    report = suite.build_report(runs, tmp_path)
    [row] = report["vector"]
    assert row["verdict"] == "no difference detected" and row["p_holm"] >= 0.05
    assert "| PointGoal | 1 |" in suite.markdown(report)


def test_random_policy_success_counts_successful_episodes(capsys):
    # LineGoal at T = 100: about 1 % of the initial policy's episodes reach the goal.
    assert suite.random_policy_success("cce/LineGoal-v0", 20) <= 0.2
    assert learning_suite.main(["--random-policy", "5", "--envs", "cce/PointGoal-v0"]) == 0
    assert "cce/PointGoal-v0: 0.00 % +- 0.00 of 5 episodes (documented: 0.7 %)" in (
        capsys.readouterr().out)


def test_cleanrl_needs_its_checkout_from_the_flag_or_the_environment(tmp_path, capsys,
                                                                      monkeypatch):
    """With CleanRL's venv there, a command that would run CleanRL needs its checkout: the
    flag, else CLEANRL_DIR; without either, one error names both; --report needs neither."""
    monkeypatch.delenv(suite.CLEANRL_DIR_VARIABLE, raising=False)
    argv = ["--envs", "cce/PointGoal-v0", "--algos", "ppo", "--seeds", "0", "--dry-run",
            "--cleanrl-python", sys.executable, "--results-dir", str(tmp_path / "results")]
    with pytest.raises(SystemExit):
        learning_suite.main(argv)
    error = capsys.readouterr().err
    assert "pass --cleanrl-dir DIR or set the environment variable CLEANRL_DIR" in error
    checkout = tmp_path / "cleanrl"
    checkout.mkdir()
    monkeypatch.setenv(suite.CLEANRL_DIR_VARIABLE, str(checkout))
    with pytest.raises(SystemExit):  # a folder without CleanRL's script
        learning_suite.main(argv)
    assert f"holds no {suite.CLEANRL_SCRIPT}" in capsys.readouterr().err
    (checkout / suite.CLEANRL_SCRIPT).write_text("")
    assert learning_suite.main(argv) == 0
    assert "cleanrl-ppo__PointGoal__cleanrl-settings__s0" in capsys.readouterr().out
    monkeypatch.setenv(suite.CLEANRL_DIR_VARIABLE, str(tmp_path / "elsewhere"))  # the flag wins
    assert learning_suite.main([*argv, "--cleanrl-dir", str(checkout)]) == 0
    monkeypatch.delenv(suite.CLEANRL_DIR_VARIABLE)
    assert learning_suite.main(["--envs", "cce/PointGoal-v0", "--algos", "ppo", "--report",
                                "--cleanrl-python", sys.executable, "--no-sb3",
                                "--results-dir", str(tmp_path / "r"),
                                "--report-dir", str(tmp_path / "docs")]) == 0


def test_readme_is_refused_the_table_lives_in_docs_only(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("untouched\n")
    with pytest.raises(SystemExit):
        learning_suite.main(["--readme", str(readme)])
    assert "use --report" in capsys.readouterr().err
    assert readme.read_text() == "untouched\n"
