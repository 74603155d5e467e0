"""Bad input to the grid, the report's loading and evaluation gives one line saying what is
wrong, before any work where the input allows it: never a traceback, never a result file
counted that says something else than it should."""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import pytest
import torch

import cce_envs  # noqa: F401 - registers the Husky ids
from cce_experiments import formats, plan, records
from cce_experiments.page import build_report
from tests.scripts import script

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = ROOT / "results" / "full" / "runs"
RUN = "reinforce__HuskyEvenArrival__cce__s0"
reproduce = script("examples/reproduce.py")
evaluate = script("examples/evaluate.py")


def one_error_line(capsys) -> str:
    """The one ``error:`` line the script printed (and no traceback)."""
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if "error:" in line]
    assert len(errors) == 1 and "Traceback" not in err, err
    return errors[0]


def refused(main, arguments: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(arguments)
    assert exit_info.value.code == 2
    return one_error_line(capsys)


# -- the report: a file that parses but says the wrong kind of thing ---------------------------
def finished_copy(results: Path) -> Path:
    folder = results / "full" / "runs" / RUN
    shutil.copytree(COMMITTED / RUN, folder)
    return folder


def edit(folder: Path, name: str, change) -> None:
    content = json.loads((folder / name).read_text())
    change(content)
    (folder / name).write_text(json.dumps(content))


@pytest.mark.parametrize(("name", "change", "message"), [
    ("summary.json", lambda s: s.update(budget_saved=None),
     "'budget_saved' must be a finite number, got None"),
    ("summary.json", lambda s: s.update(seed="zero"), "'seed' must be an integer, got 'zero'"),
    ("summary.json", lambda s: s.update(budget_saved=10**400),
     "'budget_saved' must be a finite number, got 100000000000000000000000000000... "
     "(401 characters)"),
    ("summary.json", lambda s: s["per_episode"]["return"].__setitem__(3, 10**400),
     "per_episode 'return'[3] must be a finite number or null"),
    ("summary.json", lambda s: s.update(success_rate_last="0.5"),
     "'success_rate_last' must be a finite number or null, got '0.5'"),
    ("summary.json", lambda s: s["per_episode"]["success"].__setitem__(0, "yes"),
     "per_episode 'success'[0] must be true, false or null, got 'yes'"),
    ("summary.json", lambda s: s["args"].update(alpha="big"),
     "args 'alpha' must be a finite number, got 'big'"),
    ("run.json", lambda r: r.update(env_id=5), "'env_id' must be a string, got 5"),
    ("run.json", lambda r: r.update(seed=True), "'seed' must be an integer, got True"),
    ("eval.json", lambda e: e["metrics"].update(success_rate="high"),
     "metrics 'success_rate' must be a finite number or null, got 'high'"),
    ("eval.json", lambda e: e.update(seed=1.5), "'seed' must be an integer, got 1.5"),
])
def test_the_report_names_a_malformed_file_and_leaves_its_run_out(tmp_path, name, change,
                                                                    message):
    folder = finished_copy(tmp_path)
    edit(folder, name, change)
    report = build_report("full", tmp_path)
    assert report.records == []
    assert len(report.unreadable) == 1
    assert report.unreadable[0].startswith(f"{folder}/{name}: ") and message in \
        report.unreadable[0]


def test_a_non_finite_number_in_json_is_malformed(tmp_path):
    folder = finished_copy(tmp_path)
    text = (folder / "summary.json").read_text()
    (folder / "summary.json").write_text(text.replace('"budget_saved": 0.0', '"budget_saved": NaN'))
    records_found, _, unreadable = records.load_runs(folder.parent)
    assert records_found == [] and "'budget_saved' must be a finite number, got nan" in \
        unreadable[0]


# -- reproduce.py: folders of the wrong kind, a read-only tree, a symlinked run folder ------------
def test_a_results_dir_that_is_a_file_is_refused(tmp_path, capsys):
    results = tmp_path / "results"
    results.write_text("not a folder")
    line = refused(reproduce.main, ["--profile", "micro", "--results-dir", str(results)], capsys)
    assert f"--results-dir {results} is a file; it must be a folder" in line
    below = results / "deeper"
    line = refused(reproduce.main, ["--profile", "micro", "--results-dir", str(below)], capsys)
    assert "must be a folder, but it or one above it is a file" in line


@pytest.mark.parametrize(("path", "make", "message"), [
    ("grid.lock", Path.mkdir, "grid.lock is a folder; it must be the grid's lock file"),
    ("grid.json", Path.mkdir, "grid.json must be the grid's log file, but it is a folder"),
    ("runs", lambda path: path.write_text(""), "runs must be a folder, but it is a file"),
])
def test_a_file_where_a_folder_belongs_or_the_reverse_is_refused(tmp_path, capsys, path, make,
                                                                  message):
    (tmp_path / "micro").mkdir()
    make(tmp_path / "micro" / path)
    line = refused(reproduce.main, ["--profile", "micro", "--results-dir", str(tmp_path)], capsys)
    assert message in line
    assert not (tmp_path / "micro" / "runs").is_dir()  # no run started


def test_a_symlinked_pending_run_folder_is_refused_before_any_work(tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    runs = tmp_path / "micro" / "runs"
    runs.mkdir(parents=True)
    name = plan.build_runs("micro", tmp_path)[0].name
    (runs / name).symlink_to(elsewhere)
    line = refused(reproduce.main, ["--profile", "micro", "--results-dir", str(tmp_path)], capsys)
    assert f"{runs / name} is a symbolic link: a run's folder must be a real folder" in line
    assert not (tmp_path / "micro" / "grid.json").exists()  # the grid never started
    assert list(elsewhere.iterdir()) == [] and sorted(p.name for p in runs.iterdir()) == [name]


def without_file_permission_override() -> None:
    """In the child, before it runs: drop root's power to write and read past permissions
    (CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH) from its capability bounding set, so that a
    read-only folder is read-only to it as to any user."""
    libc = ctypes.CDLL(None, use_errno=True)
    for capability in (1, 2):
        if libc.prctl(24, capability, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


@pytest.fixture
def read_only_tree(tmp_path) -> Iterator[tuple[Path, dict]]:
    """A folder to fill, then make read-only with :func:`lock_down`, and the
    ``subprocess.run`` arguments of a child that must respect it (as root too)."""
    folder = tmp_path / "read-only"
    folder.mkdir()
    child: dict = {"env": os.environ | {"OMP_NUM_THREADS": "1"}}
    if os.geteuid() == 0:
        child["preexec_fn"] = without_file_permission_override
    try:
        yield folder, child
    finally:
        for path in (folder, *folder.rglob("*")):
            path.chmod(path.stat().st_mode | stat.S_IWUSR)


def lock_down(folder: Path) -> None:
    for path in (folder, *folder.rglob("*")):
        path.chmod(path.stat().st_mode & ~0o222)


def test_a_read_only_results_tree_is_refused_in_one_line(read_only_tree):
    folder, child = read_only_tree
    (folder / "micro" / "runs").mkdir(parents=True)
    (folder / "micro" / "grid.lock").write_text("")
    (folder / "micro" / "grid.lock").chmod(0o666)  # a lock it may take: the folders refuse
    lock_down(folder)
    result = subprocess.run([sys.executable, "examples/reproduce.py", "--profile", "micro",
                             "--results-dir", str(folder)], capture_output=True, text=True,
                            cwd=ROOT, timeout=300, **child)
    assert result.returncode == 2, result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and "Traceback" not in result.stderr
    assert f"cannot write to {folder / 'micro'}" in errors[0] and "ermission denied" in errors[0]
    assert sorted(p.name for p in (folder / "micro").iterdir()) == ["grid.lock", "runs"]


def husky_policy(folder: Path) -> Path:
    """A policy of the Husky's own observation and action shapes (random weights)."""
    folder.mkdir(parents=True, exist_ok=True)
    env = gym.make("cce/HuskyEven-v0")
    try:
        observation, action = env.observation_space.shape, env.action_space
    finally:
        env.close()
    actor = torch.nn.Sequential(torch.nn.Linear(observation[0], 8), torch.nn.Tanh(),
                                torch.nn.Linear(8, action.shape[0]))
    return formats.save_policy(folder, actor, algo="ppo", env_id="cce/HuskyEven-v0",
                               observation_shape=list(observation), action_low=action.low,
                               action_high=action.high, activation="tanh", squash="clip",
                               args={"seed": 0})


def test_evaluating_into_a_read_only_run_folder_fails_before_any_trial(read_only_tree):
    folder, child = read_only_tree
    run = folder / "run"
    husky_policy(run)
    lock_down(folder)
    result = subprocess.run([sys.executable, "examples/evaluate.py", "--run-dir", str(run),
                             "--episodes", "1"], capture_output=True, text=True, cwd=ROOT,
                            timeout=300, **child)
    assert result.returncode == 2, result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and "Traceback" not in result.stderr
    assert f"--run-dir {run} cannot be written" in errors[0]
    assert "evaluating on" not in result.stderr and result.stdout == ""  # no trial ran


# -- evaluate.py: every argument is checked before the first trial ---------------------------
def tiny_policy(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    actor = torch.nn.Sequential(torch.nn.Linear(2, 4), torch.nn.Tanh(), torch.nn.Linear(4, 1))
    return formats.save_policy(folder, actor, algo="ppo", env_id="cce/HuskyEven-v0",
                               observation_shape=[2], action_low=[-1.0], action_high=[1.0],
                               activation="tanh", squash="clip", args={"seed": 0})


PLANNER = ["--planner", "ego-graph", "--env-id", "cce/HuskyUneven-v0", "--episodes", "1",
           "--output-dir", "{tmp}/out"]


@pytest.mark.parametrize(("arguments", "message"), [
    (PLANNER[:-2], "--planner needs --output-dir (it has no run folder to write into)"),
    ([*PLANNER, "--seed", "-1"], "--seed must be >= 0, got -1"),
    ([*PLANNER, "--terrain-seed", "-5"], "terrain_seed -5 is not a held-out test terrain"),
    ([*PLANNER, "--record-paths", "-2"], "--record-paths must be >= 0, got -2"),
    ([*PLANNER, "--figure", "{tmp}/paths.txt"], "--figure {tmp}/paths.txt: matplotlib writes"),
    ([*PLANNER, "--figure", "{tmp}"], "--figure {tmp} is a folder"),
    ([*PLANNER, "--output-dir", "{tmp}/a-file"], "--output-dir {tmp}/a-file is a file"),
    ([*PLANNER, "--output-dir", "{tmp}/a-file/below"], "cannot be created: a file stands"),
    (["--run-dir", "{tmp}/run/policy.pt"],
     "--run-dir {tmp}/run/policy.pt is a file: pass the run's folder, the one holding "
     "policy.pt (--run-dir {tmp}/run)"),
    (["--run-dir", "{tmp}/run"], "the policy takes observations of shape (2,)"),
])
def test_evaluate_refuses_bad_arguments_before_any_trial(tmp_path, capsys, arguments, message):
    tiny_policy(tmp_path / "run")
    (tmp_path / "a-file").write_text("")
    arguments = [argument.format(tmp=tmp_path) for argument in arguments]
    line = refused(evaluate.main, [*arguments, "--no-progress"], capsys)
    assert message.format(tmp=tmp_path) in line
    assert not list(tmp_path.rglob("eval.json"))


def test_unbounded_action_bounds_are_refused_when_saving_a_policy(tmp_path):
    actor = torch.nn.Sequential(torch.nn.Linear(2, 4), torch.nn.Tanh(), torch.nn.Linear(4, 1))
    with pytest.raises(ValueError, match=r"within float32's range .* an unbounded Box is not "
                                         r"an action range"):
        formats.save_policy(tmp_path, actor, algo="ppo", env_id="cce/HuskyEven-v0",
                            observation_shape=[2], action_low=[-1.7e308],
                            action_high=[1.7e308], activation="tanh", squash="clip",
                            args={})
    assert not (tmp_path / "policy.pt").exists()
