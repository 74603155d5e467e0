"""Nothing lost, nothing silently wrong: the grid stops cleanly, one grid at a time writes a
results folder, its runs die with it, every result file is written atomically, a ``done`` run
whose files are damaged or another run's is redone and never counted, the report names a file
it cannot read and goes on, evaluation refuses a bad checkpoint with one line, and the Ray
backend brings every file of a run home to the driver."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch

from cce_experiments import formats, plan
from cce_experiments import grid as experiment_grid
from cce_experiments import records as records_module
from cce_experiments.page import build_report
from tests.scripts import script

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = ROOT / "results" / "full" / "runs"
evaluate = script("examples/evaluate.py")
reproduce = script("examples/reproduce.py")


# -- stopping the grid ------------------------------------------------------------------------
def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by its parent) counts as gone.
    status = Path(f"/proc/{pid}/status")
    return not (status.exists() and "\nState:\tZ" in status.read_text())


def wait_for(condition, seconds: float = 60.0) -> None:
    deadline = time.time() + seconds
    while not condition():
        assert time.time() < deadline, "timed out"
        time.sleep(0.1)


@pytest.mark.parametrize("signal_number", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_the_grid_its_runs_and_their_children(tmp_path, signal_number):
    driver = subprocess.Popen([sys.executable, "-m", "tests.sleeping_grid", str(tmp_path),
                               "5", "2"], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    runs = tmp_path / "runs"
    wait_for(lambda: len(list(runs.glob("*/pids"))) == 2
             and all(p.read_text().count(" ") == 1 for p in runs.glob("*/pids")))
    pids = [int(pid) for path in runs.glob("*/pids") for pid in path.read_text().split()]
    assert len(pids) == 4 and all(alive(pid) for pid in pids)
    started = time.time()
    driver.send_signal(signal_number)
    _, stderr = driver.communicate(timeout=60)
    assert driver.returncode == 128 + signal_number, stderr
    assert time.time() - started < 30  # the queued runs did not run
    wait_for(lambda: not any(alive(pid) for pid in pids), seconds=15)
    folders = sorted(p.name for p in runs.iterdir())
    assert len(folders) == 2  # the three queued runs never started
    assert not any((runs / name / "done").exists() for name in folders)
    invocation = json.loads((tmp_path / "grid.json").read_text())["invocations"][-1]
    assert invocation["stopped_by"] == signal.Signals(signal_number).name
    assert sorted(invocation["interrupted"]) == folders
    assert invocation["failed"] == [] and invocation["finished"] is not None
    assert invocation["ran"] == 0  # an interrupted run did not run


def test_a_stopped_grid_skips_queued_runs_without_touching_their_folders(tmp_path):
    folder = tmp_path / "queued"
    folder.mkdir()
    (folder / "kept").write_text("an earlier attempt's file")
    run = plan.Run("queued", "husky", "x", "cce/HuskyEven-v0", "cce", 0, folder,
                              [[sys.executable, "-c", "open('never', 'w')"]])
    stop = threading.Event()
    stop.set()
    assert experiment_grid.execute(run, stop)["skipped"]
    assert [p.name for p in folder.iterdir()] == ["kept"]


# -- atomic result files ----------------------------------------------------------------------
def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = formats.atomic_write(tmp_path / "summary.json", "old")

    def crash(*_args):
        raise OSError("disk full")

    monkeypatch.setattr(formats.os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        formats.atomic_write(path, "new")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def tiny_policy(folder: Path, width: int = 4) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    actor = torch.nn.Sequential(torch.nn.Linear(2, width), torch.nn.Tanh(),
                                torch.nn.Linear(width, 1))
    return formats.save_policy(folder, actor, algo="ppo", env_id="cce/HuskyEven-v0",
                               observation_shape=[2], action_low=[-1.0], action_high=[1.0],
                               activation="tanh", squash="clip", args={"seed": 0})


KILLED_WRITER = """
import sys, torch
from pathlib import Path
from cce_experiments import formats
actor = torch.nn.Sequential(torch.nn.Linear(2, 3000), torch.nn.Tanh(), torch.nn.Linear(3000, 1))
print("writing", flush=True)
while True:
    formats.save_policy(Path(sys.argv[1]), actor, algo="ppo", env_id="cce/HuskyEven-v0",
                        observation_shape=[2], action_low=[-1.0], action_high=[1.0],
                        activation="tanh", squash="clip", args={"seed": 0})
"""


def test_sigkill_while_saving_a_policy_never_leaves_a_broken_file(tmp_path):
    tiny_policy(tmp_path)
    for delay in (0.3, 0.7, 1.1):
        writer = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(tmp_path)],
                                  cwd=ROOT, stdout=subprocess.PIPE, text=True)
        assert writer.stdout.readline() == "writing\n"
        time.sleep(delay)
        writer.kill()
        writer.wait()
        policy = formats.load_policy(tmp_path)  # the old file or a new one, never a part
        assert policy(torch.zeros(2).numpy()).shape == (1,)
        json.loads((tmp_path / "args.json").read_text())


def finished_copy(tmp_path: Path, name: str) -> Path:
    """A committed run's folder, copied under tmp_path/full/runs/."""
    folder = tmp_path / "full" / "runs" / name
    shutil.copytree(COMMITTED / name, folder)
    return folder


def test_a_done_run_whose_files_do_not_read_back_is_redone(tmp_path):
    runs = {run.name: run for run in plan.build_runs("full", tmp_path)}
    whole = "reinforce__HuskyEvenArrival__cce__s0"
    truncated = "reinforce__HuskyEvenArrival__fixed-200__s0"
    no_eval = "ppo__HuskyEvenArrival__cce__s0"
    for name in (whole, truncated, no_eval):
        finished_copy(tmp_path, name)
    summary = runs[truncated].folder / "summary.json"
    summary.write_text(summary.read_text()[:1000])
    (runs[no_eval].folder / "eval.json").unlink()
    heard = {}
    pending = experiment_grid.pending_runs(
        [runs[whole], runs[truncated], runs[no_eval]],
        on_damaged=lambda run, problems: heard.update({run.name: problems}))
    assert [run.name for run in pending] == [truncated, no_eval]
    assert "summary.json: not a readable JSON file" in heard[truncated][0]
    assert heard[no_eval] == ["eval.json is missing"]


def test_the_report_names_an_unreadable_file_and_goes_on(tmp_path):
    good = finished_copy(tmp_path, "reinforce__HuskyEvenArrival__cce__s0")
    bad = finished_copy(tmp_path, "reinforce__HuskyEvenArrival__cce__s1")
    (bad / "summary.json").write_text('{"format": "cce-rl/summary-v1", "per_ep')
    (bad / "eval.json").write_text("")
    report = build_report("full", tmp_path)
    assert [record.name for record in report.records] == [good.name]
    assert len(report.unreadable) == 1 and str(bad / "summary.json") in report.unreadable[0]


def test_a_truncated_grid_log_is_kept_aside_and_a_new_one_started(tmp_path, capsys):
    log = tmp_path / "grid.json"
    formats.update_grid_log(log, "full", {"id": "a", "ran": 1})
    log.write_text(log.read_text()[:20])
    with pytest.raises(formats.UnreadableFileError, match=r"grid\.json: not a readable"):
        formats.load_grid_log(log)
    formats.update_grid_log(log, "full", {"id": "b", "ran": 0})
    assert [i["id"] for i in formats.load_grid_log(log)] == ["b"]
    kept = list(tmp_path.glob("grid.json.unreadable-*"))
    assert len(kept) == 1 and "kept it as" in capsys.readouterr().err


# -- evaluation refuses a bad checkpoint with one line ----------------------------------------
class Gadget:
    """Not a tensor or plain data: a weights-only load refuses it."""


def tampered(folder: Path, change) -> Path:
    path = tiny_policy(folder)
    payload = torch.load(path, weights_only=True)
    change(payload)
    torch.save(payload, path)
    return folder


def garbage(folder: Path) -> Path:
    tiny_policy(folder).write_bytes(b"\x00garbage" * 10)
    return folder


def truncated(folder: Path) -> Path:
    path = tiny_policy(folder)
    path.write_bytes(path.read_bytes()[:200])
    return folder


def empty(folder: Path) -> Path:
    tiny_policy(folder).write_bytes(b"")
    return folder


def pickled_object(folder: Path) -> Path:
    with open(tiny_policy(folder), "wb") as handle:
        pickle.dump({"format": formats.POLICY_FORMAT, "gadget": Gadget()}, handle)
    return folder


def nan_weights(payload: dict) -> None:
    payload["weights"][0][0, 0] = float("nan")


def reversed_bounds(payload: dict) -> None:
    payload["action_low"], payload["action_high"] = [1.0], [-1.0]


def wrong_shapes(payload: dict) -> None:
    payload["weights"][1] = torch.zeros(1, 7)


def args_not_a_dict(payload: dict) -> None:
    payload["args"] = "tampered"


def unbounded_actions(payload: dict) -> None:
    payload["action_low"], payload["action_high"] = [-1.7e308], [1.7e308]


@pytest.mark.parametrize(("make", "message"), [
    (garbage, "refused: not a cce-rl/policy-v1 file"),
    (truncated, "truncated"),
    (empty, "not a readable cce-rl/policy-v1 checkpoint"),
    (pickled_object, "refused: not a cce-rl/policy-v1 file"),
    (lambda folder: tampered(folder, nan_weights), "layer 0 holds NaN or infinite weights"),
    (lambda folder: tampered(folder, reversed_bounds), "low <= high"),
    (lambda folder: tampered(folder, wrong_shapes), "layer 1: expected a float weight"),
    (lambda folder: tampered(folder, args_not_a_dict), "args (a Mapping)"),
    (lambda folder: tampered(folder, unbounded_actions), "within float32's range"),
])
def test_evaluation_refuses_a_bad_checkpoint_with_one_line(tmp_path, capsys, make, message):
    folder = make(tmp_path / "run")
    with pytest.raises(formats.UnreadableFileError, match=r"policy\.pt") as error:
        formats.load_policy(folder)
    assert message in str(error.value)
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main(["--run-dir", str(folder), "--episodes", "1", "--no-progress"])
    assert exit_info.value.code == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
    assert len(errors) == 1 and message in errors[0]
    assert "weights_only=False" not in errors[0] and "Traceback" not in errors[0]


# -- the Ray backend --------------------------------------------------------------------------
@pytest.mark.slow
def test_ray_runs_on_another_node_and_its_files_arrive_in_the_drivers_results(tmp_path):
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    # The head node has no CPU for tasks: every run executes on the second node, in a
    # scratch folder of that node's, and only what it sends back reaches tmp_path.
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    worker = cluster.add_node(num_cpus=1)
    try:
        result = subprocess.run(
            [sys.executable, "examples/reproduce.py", "--profile", "micro", "--backend", "ray",
             "--ray-address", cluster.address, "--results-dir", str(tmp_path)],
            capture_output=True, text=True, cwd=ROOT, timeout=600)
    finally:
        ray.shutdown()
        cluster.shutdown()
    assert result.returncode == 0, result.stdout + result.stderr
    runs = sorted((tmp_path / "micro" / "runs").iterdir())
    assert len(runs) == 2
    for folder in runs:
        assert formats.is_done(folder)
        assert formats.load_summary(folder)["episodes"] == 2
        assert formats.load_evaluation(folder)["metrics"]["episodes"] == 2
        record = formats.load_run_record(folder)
        assert record["worker"]["node_id"] == worker.node_id
        assert not Path(record["worker"]["folder"]).is_relative_to(tmp_path)
        assert not Path(record["worker"]["folder"]).exists()  # the scratch folder is gone
        assert record["commands"][0][1:3] == ["-m", "algos.reinforce"]
        assert not record["commands"][0][1].startswith(str(ROOT))  # Ray's copy of the code


# -- a finished run's files must be its own ----------------------------------------------------
CCE_RUN = "reinforce__HuskyEvenArrival__cce__s0"
FIXED_RUN = "reinforce__HuskyEvenArrival__fixed-300__s0"


def planned(tmp_path: Path, name: str) -> plan.Run:
    return next(run for run in plan.build_runs("full", tmp_path) if run.name == name)


def redone(tmp_path: Path, name: str) -> list[str]:
    """What the grid says when it redoes the planned run ``name`` ([] if it would not)."""
    heard: dict[str, list[str]] = {}
    pending = experiment_grid.pending_runs(
        [planned(tmp_path, name)], on_damaged=lambda run, problems: heard.update(
            {run.name: problems}))
    assert [run.name for run in pending] == ([name] if heard else [])
    return heard.get(name, [])


def dry_run(tmp_path: Path, capsys, *only: str) -> tuple[str, str]:
    assert reproduce.main(["--profile", "full", "--dry-run", "--results-dir", str(tmp_path),
                           "--algos", "reinforce", "--only", *only]) == 0
    captured = capsys.readouterr()
    return captured.out, captured.err


def test_a_summary_copied_from_another_run_is_redone_and_never_counted(tmp_path, capsys):
    folder = finished_copy(tmp_path, CCE_RUN)
    shutil.copy(COMMITTED / FIXED_RUN / "summary.json", folder / "summary.json")
    problems = redone(tmp_path, CCE_RUN)
    assert f"summary.json: run_name is '{FIXED_RUN}', but this folder's run has " \
           f"'{CCE_RUN}'" in problems
    assert "summary.json: trajectory is 'fixed', but this folder's run has 'cce'" in problems
    out, _ = dry_run(tmp_path, capsys, CCE_RUN)
    assert f"redoing {CCE_RUN}: it is marked done but summary.json: run_name" in out
    assert "profile full: 1 runs to do" in out
    report = build_report("full", tmp_path)
    assert report.records == []
    assert len(report.unreadable) == 1 and f"{folder}/summary.json: run_name" in \
        report.unreadable[0]


def test_a_copy_of_a_run_folder_is_named_and_never_counted_twice(tmp_path, capsys):
    copy = finished_copy(tmp_path, CCE_RUN).with_name(f"{CCE_RUN} (copy)")
    shutil.copytree(COMMITTED / CCE_RUN, copy)
    report = build_report("full", tmp_path)
    assert [record.name for record in report.records] == [CCE_RUN]  # n = 1, not 2
    assert len(report.unreadable) == 1 and report.unreadable[0].startswith(
        f"{copy}: not a run of the 'full' profile's plan")
    assert redone(tmp_path, CCE_RUN) == []
    out, err = dry_run(tmp_path, capsys, CCE_RUN)
    assert "profile full: 0 runs to do" in out
    assert f"warning: {copy} is no planned run's folder" in err
    # Without a plan (a profile the grid does not know) the folder's name must be its run's.
    custom = tmp_path / "custom" / "runs"
    shutil.copytree(copy, custom / copy.name)
    records, _, unreadable = records_module.load_runs(custom)
    assert records == [] and unreadable == [
        f"{custom / copy.name}/run.json: name is '{CCE_RUN}', but its folder is named "
        f"'{copy.name}'"]


def test_a_run_record_edited_to_another_method_is_redone_and_never_counted(tmp_path, capsys):
    folder = finished_copy(tmp_path, FIXED_RUN)
    record = json.loads((folder / "run.json").read_text())
    (folder / "run.json").write_text(json.dumps(record | {"method": "cce"}))
    assert redone(tmp_path, FIXED_RUN) == [
        "run.json: method is 'cce', but this folder's run has 'fixed-300'"]
    report = build_report("full", tmp_path)
    assert report.records == []  # counted neither as fixed 300 nor as CCE
    assert "run.json: method is 'cce'" in report.unreadable[0]


def test_a_done_training_run_without_its_summary_is_redone_and_never_counted(tmp_path):
    folder = finished_copy(tmp_path, CCE_RUN)
    (folder / "summary.json").unlink()
    assert redone(tmp_path, CCE_RUN) == ["summary.json is missing"]
    report = build_report("full", tmp_path)
    assert report.records == [] and report.unreadable == [
        f"{folder}/summary.json is missing"]


def test_every_committed_run_agrees_with_its_plan():
    runs = plan.build_runs("full")
    assert len(runs) == 570
    problems = {run.name: plan.finished_run_problems(run) for run in runs}
    assert {name: found for name, found in problems.items() if found} == {}
    records, failed, unreadable = records_module.load_runs(COMMITTED)
    assert (len(records), failed, unreadable) == (570, [], [])


# -- one grid per results folder; its runs die with it -----------------------------------------
def sleeping_grid(folder: Path, runs: int = 2) -> subprocess.Popen:
    """tests/sleeping_grid.py on ``folder``, once its runs have written their pids."""
    driver = subprocess.Popen([sys.executable, "-m", "tests.sleeping_grid", str(folder),
                               str(runs), str(runs)], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    pid_files = folder / "runs"
    wait_for(lambda: len(list(pid_files.glob("*/pids"))) == runs
             and all(p.read_text().count(" ") == 1 for p in pid_files.glob("*/pids")))
    return driver


def run_pids(folder: Path) -> list[int]:
    return [int(pid) for path in (folder / "runs").glob("*/pids")
            for pid in path.read_text().split()]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(path.relative_to(folder)): path.read_bytes()
            for path in sorted(folder.rglob("*")) if path.is_file()}


def test_a_second_grid_on_a_results_folder_refuses_and_leaves_the_first_alone(tmp_path):
    folder = tmp_path / "micro"
    driver = sleeping_grid(folder)
    try:
        before = snapshot(folder)
        second = subprocess.run(
            [sys.executable, "examples/reproduce.py", "--profile", "micro", "--results-dir",
             str(tmp_path)], capture_output=True, text=True, cwd=ROOT, timeout=300)
        assert second.returncode == 1, second.stdout + second.stderr
        assert second.stdout == "" and len(second.stderr.strip().splitlines()) == 1
        assert f"is in use by another grid (pid {driver.pid} on " in second.stderr
        assert "python -m tests.sleeping_grid" in second.stderr
        assert snapshot(folder) == before  # not one file of the first grid changed
        assert all(alive(pid) for pid in run_pids(folder))
        assert len(json.loads((folder / "grid.json").read_text())["invocations"]) == 1
    finally:
        driver.terminate()
        driver.communicate(timeout=120)
    assert driver.returncode == 128 + signal.SIGTERM


def test_a_killed_grid_takes_its_runs_with_it_and_the_resume_closes_its_entry(tmp_path):
    driver = sleeping_grid(tmp_path)
    pids = run_pids(tmp_path)
    assert len(pids) == 4 and all(alive(pid) for pid in pids)
    driver.kill()  # SIGKILL: the grid cannot stop its runs itself
    driver.communicate(timeout=60)
    wait_for(lambda: not any(alive(pid) for pid in pids), seconds=5)
    killed = json.loads((tmp_path / "grid.json").read_text())["invocations"][0]
    assert killed["finished"] is None
    with experiment_grid.hold_results_folder(tmp_path, "resume") as lock:  # the lock is free
        outcome = experiment_grid.run_grid("sleep", [], [], lock=lock, backend="local",
                                           workers=1, ray_address=None, command="resume")
    assert outcome.abandoned == [killed["id"]]
    first, resume = json.loads((tmp_path / "grid.json").read_text())["invocations"]
    assert first["id"] == killed["id"] and first["abandoned"] is True
    assert first["closed_by"] == resume["id"] and first["finished"] is not None
    assert resume["finished"] is not None and "abandoned" not in resume
    assert not any(formats.is_done(path) for path in (tmp_path / "runs").iterdir())


# -- what execute leaves ----------------------------------------------------------------------
def test_a_failed_run_that_wrote_a_done_marker_is_not_done(tmp_path):
    run = plan.Run("liar", "husky", "x", "cce/HuskyEven-v0", "cce", 0, tmp_path / "liar",
                   [[sys.executable, "-c", "import sys; open(sys.argv[1] + '/done', 'w'); "
                     "raise SystemExit(3)", plan.FOLDER]])
    result = experiment_grid.execute(run)
    assert not result["ok"] and not formats.is_done(run.folder)
    assert (run.folder / "error.txt").read_text().startswith("exit code 3")


def test_a_results_folder_named_with_a_token_is_substituted_once(tmp_path):
    runs_dir = tmp_path / "out{runs}x" / "runs"
    run = plan.Run("r", "husky", "x", "cce/HuskyEven-v0", "cce", 0, runs_dir / "r",
                   [[plan.PYTHON, "-c", "import sys; open(sys.argv[1] + '/made', 'w')"
                     ".write(sys.argv[2])", plan.FOLDER, plan.RUNS_DIR]])
    assert experiment_grid.execute(run)["ok"]
    assert (runs_dir / "r" / "made").read_text() == str(runs_dir)


def test_a_symlinked_run_folder_fails_the_run_and_is_left_alone(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep").write_text("not the grid's")
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "r").symlink_to(elsewhere)
    run = plan.Run("r", "husky", "x", "cce/HuskyEven-v0", "cce", 0, tmp_path / "runs" / "r",
                   [[sys.executable, "-c", "print('never')"]])
    result = experiment_grid.execute(run)  # never raises: the grid goes on
    assert not result["ok"] and "is a symbolic link" in result["error"]
    assert [p.name for p in elsewhere.iterdir()] == ["keep"]


def test_run_json_names_the_cpu_the_run_ran_on(tmp_path):
    trains = plan.Run("t", "husky", "reinforce", "cce/HuskyEven-v0", "cce", 0, tmp_path / "t",
                      [[sys.executable, "-c", "pass"]])
    planner = plan.Run("p", "husky", plan.PLANNER, "cce/HuskyEven-v0", plan.PLANNER, 0,
                       tmp_path / "p", [[sys.executable, "-c", "pass"]])
    for run in (trains, planner):
        assert experiment_grid.execute(run)["ok"]
    model = next(line.split(":", 1)[1].strip() for line in
                 Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("model name"))
    assert formats.load_run_record(trains.folder)["cpu"] == {
        "model": model, "torch_capability": torch.backends.cpu.get_cpu_capability()}
    assert formats.load_run_record(planner.folder)["cpu"] == {"model": model,
                                                              "torch_capability": None}


# -- the Ray path drops nothing -----------------------------------------------------------------
def returned(run: plan.Run, *pieces: tuple, ok: bool = True) -> dict:
    arrivals = experiment_grid.ReturnedRun(run)
    for piece in pieces:
        assert arrivals.receive(piece) is None
    return arrivals.receive(("result", {"name": run.name, "ok": ok, "seconds": 1.0,
                                        "interrupted": False, "skipped": False,
                                        "commands": [], "worker": {"host": "w"}}))


def test_a_returned_file_outside_the_run_folder_fails_the_run_not_the_grid(tmp_path):
    run = plan.Run("r", "husky", "x", "cce/HuskyEven-v0", "cce", 0, tmp_path / "runs" / "r", [])
    result = returned(run, ("file", "log.txt", b"ran\n"), ("file", "../escape", b"x"))
    assert not result["ok"] and "outside the run's folder: '../escape'" in result["error"]
    assert not (tmp_path / "runs" / "escape").exists() and not formats.is_done(run.folder)
    assert "outside the run's folder" in (run.folder / "error.txt").read_text()
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["r"]  # no .r.incoming


def test_returned_pieces_make_whole_files_and_a_returned_done_is_not_taken(tmp_path):
    run = plan.Run("r", "husky", "x", "cce/HuskyEven-v0", "cce", 0, tmp_path / "r", [])
    failed = returned(run, ("file", "done", b""), ("file", "error.txt", b"exit code 1\n"),
                      ok=False)
    assert not failed["ok"] and not formats.is_done(run.folder)
    result = returned(run, ("file", "sub/a.bin", b"12"), ("file", "sub/a.bin", b"34"),
                      ("file", "empty", b""))
    assert result["ok"] and formats.is_done(run.folder)
    assert (run.folder / "sub" / "a.bin").read_bytes() == b"1234"
    assert (run.folder / "empty").read_bytes() == b""
    assert not (run.folder / "error.txt").exists()  # the failed attempt's files are gone


@pytest.mark.slow
def test_ray_returns_large_files_whole_and_never_marks_a_bad_run_done(tmp_path):
    pytest.importorskip("ray")
    payload = bytes(range(256)) * 40  # 10240 bytes: 11 pieces of 1000
    writer = ("import sys; open(sys.argv[1] + '/policy.pt', 'wb').write(bytes(range(256)) * 40)"
              "; open(sys.argv[1] + '/empty', 'w')")
    runs_dir = tmp_path / "runs"
    big = plan.Run("big", "husky", "x", "cce/HuskyEven-v0", "cce", 0, runs_dir / "big",
                   [[plan.PYTHON, "-c", writer, plan.FOLDER]])
    liar = plan.Run("liar", "husky", "x", "cce/HuskyEven-v0", "cce", 0, runs_dir / "liar",
                    [[plan.PYTHON, "-c", "import sys; open(sys.argv[1] + '/done', 'w'); "
                      "raise SystemExit(3)", plan.FOLDER]])
    linked = plan.Run("linked", "husky", "x", "cce/HuskyEven-v0", "cce", 0, runs_dir / "linked",
                      [[plan.PYTHON, "-c", "print('ran')"]])
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir(parents=True)
    runs_dir.mkdir()
    linked.folder.symlink_to(elsewhere)
    results: list[dict] = []
    experiment_grid.run_ray([big, liar, linked], None, 2, results.append, chunk_bytes=1000)
    by_name = {result["name"]: result for result in results}
    assert by_name["big"]["ok"] and formats.is_done(big.folder)
    assert (big.folder / "policy.pt").read_bytes() == payload
    assert (big.folder / "empty").read_bytes() == b""
    assert formats.load_run_record(big.folder)["worker"]["host"]
    assert not by_name["liar"]["ok"] and not formats.is_done(liar.folder)
    assert (liar.folder / "error.txt").read_text().startswith("exit code 3")
    # A folder the driver refuses fails its run; the loop, and the other runs, go on.
    assert not by_name["linked"]["ok"] and "is a symbolic link" in by_name["linked"]["error"]
    assert list(elsewhere.iterdir()) == []
    assert sorted(p.name for p in runs_dir.iterdir()) == ["big", "liar", "linked"]


@pytest.mark.slow
def test_stopping_a_ray_grid_cancels_its_tasks_and_their_processes(tmp_path, monkeypatch):
    """Also: without --ray-address the grid starts a cluster of its own, even where RAY_ADDRESS
    (or the last cluster started on the machine) names another one."""
    pytest.importorskip("ray")
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:9")  # nothing listens there
    from tests.sleeping_grid import SLEEPER

    run = plan.Run("sleeper", "husky", "x", "cce/HuskyEven-v0", "cce", 0,
                   tmp_path / "runs" / "sleeper",
                   [[plan.PYTHON, "-c", SLEEPER, str(tmp_path / "pids")]])
    stop, results = threading.Event(), []
    driver = threading.Thread(target=experiment_grid.run_ray,
                              args=([run], None, 1, results.append, stop))
    driver.start()
    try:
        wait_for(lambda: not driver.is_alive() or ((tmp_path / "pids").exists()
                 and (tmp_path / "pids").read_text().count(" ") == 1), seconds=300)
        assert driver.is_alive(), "the grid ended before its run started (see its traceback)"
        pids = [int(pid) for pid in (tmp_path / "pids").read_text().split()]
        stop.set()
        driver.join(timeout=120)
        assert not driver.is_alive()
    finally:
        stop.set()
    assert [(r["name"], r["ok"], r["interrupted"]) for r in results] == [("sleeper", False, True)]
    wait_for(lambda: not any(alive(pid) for pid in pids), seconds=60)
    assert not formats.is_done(run.folder)
    assert not list((tmp_path / "runs").glob(".*.incoming"))
