"""Nothing lost, nothing silently wrong (issue 22): the grid stops cleanly, every result file
is written atomically, a damaged ``done`` run is redone, the report names a file it cannot read
and goes on, evaluation refuses a bad checkpoint with one line, and the Ray backend brings a
run's files home to the driver."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from cce_experiments import formats
from cce_experiments import grid as experiment_grid
from cce_experiments.page import build_report
from tests.scripts import script

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = ROOT / "results" / "full" / "runs"
evaluate = script("examples/evaluate.py")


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
    run = experiment_grid.Run("queued", "husky", "x", "cce/HuskyEven-v0", "cce", 0, folder,
                              [[sys.executable, "-c", "open('never', 'w')"]])
    stop = experiment_grid.threading.Event()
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
    runs = {run.name: run for run in experiment_grid.build_runs("full", tmp_path)}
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


@pytest.mark.parametrize(("make", "message"), [
    (garbage, "refused: not a cce-rl/policy-v1 file"),
    (truncated, "truncated"),
    (empty, "not a readable cce-rl/policy-v1 checkpoint"),
    (pickled_object, "refused: not a cce-rl/policy-v1 file"),
    (lambda folder: tampered(folder, nan_weights), "layer 0 holds NaN or infinite weights"),
    (lambda folder: tampered(folder, reversed_bounds), "low <= high"),
    (lambda folder: tampered(folder, wrong_shapes), "layer 1: expected a float weight"),
    (lambda folder: tampered(folder, args_not_a_dict), "args (a Mapping)"),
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
        assert record["commands"][0][1].endswith("algos/reinforce.py")
        assert not record["commands"][0][1].startswith(str(ROOT))  # Ray's copy of the code
