"""Running the experiment grid: local processes or a Ray cluster, one grid per results folder.

The runs themselves (what each one runs, and what a finished one holds) are the plan's,
:mod:`cce_experiments.plan`. This module executes them: :func:`execute` one run in its
folder, :func:`run_local` (one process per worker), :func:`run_ray` (each run a one-CPU Ray
task whose files come back to the driver), and :func:`run_grid`, which logs every invocation
in ``grid.json`` (format: :mod:`cce_experiments.formats`). The user's entry point is
``examples/reproduce.py``; what a user needs to know is on docs/reproducing.md.

- A finished run (its ``done`` file exists, and its files agree with the plan) is skipped
  when the grid is started again; any other run starts again from an empty folder; a
  crashed run is reported at the end (``error.txt`` holds its log tail) and does not stop
  the others.
- One grid writes a results folder at a time: :func:`hold_results_folder` (``grid.lock``)
  refuses a second one at once, naming the holder's pid.
- Every run's processes die with the grid: SIGINT or SIGTERM terminate them, and a
  watchdog in each run's process group kills the group when the grid itself is killed
  (SIGKILL included).
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import json
import os
import platform
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any

from cce_experiments import ROOT, formats
from cce_experiments.formats import TIMESTAMP_FORMAT, update_grid_log
from cce_experiments.plan import (
    BEYOND_ENVS,
    BEYOND_GROUP,
    FOLDER,
    PYTHON,
    ROOT_DIR,
    RUNS_DIR,
    Run,
    finished_run_problems,
    short_env,
    training_script,
)

# Training samples per second per run, one thread, measured on this 2-core machine, for
# --dry-run's projection. Husky, at the paper's settings on HuskyEven: REINFORCE and PPO, the
# scripts' own SPS while two other runs shared the cores; SAC, per CPU second
# (benchmarks/sac_speed.py --husky). PointMaze: the median SPS of the grid's 40 PointMaze
# runs, two at a time (their summary.json).
SAMPLES_PER_SECOND = {("reinforce", "husky"): 550.0, ("ppo", "husky"): 450.0,
                      ("sac", "husky"): 39.4, ("reinforce", "pointmaze"): 1450.0}
# The round beyond the paper, per (learner, env of plan.BEYOND_ENVS): what
# `python benchmarks/beyond_speed.py --seconds 15` printed on 2026-12-17 on this 2-core
# machine (load about 2 from other jobs, nice 10), one thread. Proxies (the benchmark's
# docstring), until the features branch's flags exist here: our ppo, ppo-cleanrl-settings and
# sac (the same script at the same fixed K, Algorithm 1 mode, the env flattened by a
# registration); ppo-8-envs on DoorKey (our discrete PPO) takes SB3's DoorKey rate.
BEYOND_SAMPLES_PER_SECOND = {
    ("sb3-ppo", "DoorKey5x5"): 471.0, ("ppo-8-envs", "DoorKey5x5"): 471.0,
    ("sb3-ppo", "MountainCarContinuous"): 184.0, ("ppo", "MountainCarContinuous"): 1076.0,
    ("sb3-sac", "MountainCarContinuous"): 89.0, ("sac", "MountainCarContinuous"): 127.0,
    ("ppo", "PointMazeUMaze"): 717.0, ("sac", "PointMazeUMaze"): 90.0,
    ("ppo-cleanrl-settings", "CartpoleSwingupSparse"): 748.0,
    ("actor-critic", "GridWorld5x5"): 2593.0,
}
# Evaluation steps per second, from the same benchmark (examples/sb3_train.py's deterministic
# evaluation: DoorKey 681, MountainCarContinuous 1976 and 2326); the envs it does not run on
# take the MountainCarContinuous figure's lower one.
BEYOND_EVAL_STEPS_PER_SECOND = {"DoorKey5x5": 681.0, "MountainCarContinuous": 1976.0,
                                "PointMazeUMaze": 1976.0, "CartpoleSwingupSparse": 1976.0}
HUSKY_EVALUATION_SECONDS = 20.0  # 100 test trials of a trained policy
# How long a run's process group has after SIGTERM before it is killed.
TERMINATE_GRACE_SECONDS = 10.0
# A Ray worker sends a run's files back in pieces of at most this size, so that neither
# side holds a large file (a long run's TensorBoard file, a policy) in memory at once.
RETURNED_CHUNK_BYTES = 16 * 2**20
# What Ray's working_dir leaves out when it ships the code to the workers.
RAY_EXCLUDES = ["/.git/", "/.venv/", "/.venv-cleanrl/", "/results/", "/runs/", "/docs/",
                "/.hypothesis/", "__pycache__/", "*.pt", "events.out.tfevents.*"]
#: The lock file of a results folder (:func:`hold_results_folder`).
LOCK_FILE = "grid.lock"
# Files of a run folder that only the grid writes: one a command left behind is not taken.
GRID_MARKERS = ("done", "run.json")


class GridError(Exception):
    """A results folder the grid cannot use; the message says what is wrong and what to do."""


class FolderInUseError(GridError):
    """Another grid holds the results folder's lock."""


# -- one grid per results folder --------------------------------------------------------------
@dataclass(frozen=True)
class ResultsFolderLock:
    """Proof that this process holds ``folder``'s lock (:func:`hold_results_folder`)."""

    folder: Path
    invocation: str  # the id of this invocation in grid.json


def _holder(lock_path: Path) -> str:
    """Who holds ``lock_path``, from what the holder wrote into it."""
    for _ in range(20):  # the holder writes its details just after taking the lock
        with contextlib.suppress(OSError, ValueError):
            holder = json.loads(lock_path.read_text())
            return (f"pid {holder['pid']} on {holder['host']}, started {holder['started']}: "
                    f"{holder['command']}")
        time.sleep(0.05)
    return "pid unknown: it has only just started"


@contextlib.contextmanager
def hold_results_folder(folder: Path, command: str) -> Iterator[ResultsFolderLock]:
    """Hold ``folder``'s lock (``flock`` on ``<folder>/grid.lock``) while inside, so that one
    grid at a time writes the folder's runs and ``grid.json``.

    A second grid on the folder gets a :class:`FolderInUseError` at once, naming the
    holder's pid, host, start and command. The kernel releases the lock when the holder's
    process ends, however it ends (SIGKILL included), so a stale lock never blocks a
    resume. The folder is created if need be; a :class:`GridError` says why it cannot be
    used (a file where a folder belongs, or the reverse, or no permission to write).
    """
    lock_path = folder / LOCK_FILE
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle = open(lock_path, "a+")  # never truncated before the lock is ours
    except (FileExistsError, NotADirectoryError):
        raise GridError(f"{folder} must be a folder, but it or one above it is a file") from None
    except IsADirectoryError:
        raise GridError(f"{lock_path} is a folder; it must be the grid's lock file: remove "
                        "it") from None
    except PermissionError as error:
        raise GridError(f"cannot write to {folder} ({error.strerror}): the grid writes its "
                        "runs and grid.json there") from None
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderInUseError(
                f"{folder} is in use by another grid ({_holder(lock_path)}); one grid at a "
                "time writes a results folder: wait for it to end or stop it") from None
        except OSError as error:  # e.g. a network file system without locks
            raise GridError(f"cannot lock {lock_path} ({error.strerror}): the grid needs a "
                            "file system with flock to keep a second grid out") from None
        started = time.strftime(TIMESTAMP_FORMAT)
        invocation = f"{socket.gethostname()}:{os.getpid()}:{time.time():.3f}"
        handle.seek(0)
        handle.truncate()
        handle.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                 "started": started, "command": command}) + "\n")
        handle.flush()
        try:
            yield ResultsFolderLock(folder, invocation)
        finally:
            handle.truncate(0)


def unusable_folders(lock: ResultsFolderLock, pending: list[Run]) -> list[str]:
    """What stops the grid from writing ``pending``'s runs, each a line (none: all is well):
    ``grid.json`` or ``runs/`` of the wrong kind, a folder it cannot write, a run folder that
    is a symbolic link or a file (the grid empties a run's folder before the run)."""
    folder = lock.folder
    problems = []
    log, runs = folder / "grid.json", folder / "runs"
    if log.exists() and not log.is_file():
        problems.append(f"{log} must be the grid's log file, but it is a folder: move it away")
    if runs.exists() and not runs.is_dir():
        problems.append(f"{runs} must be a folder, but it is a file: move it away")
    elif why := formats.why_unwritable(folder):
        problems.append(f"cannot write to {folder} ({why})")
    for run in pending:
        if refusal := _folder_refusal(run.folder):
            problems.append(f"{refusal} (the grid empties a run's folder before the run): "
                            "remove it or move it away")
    existing = [run.folder for run in pending if run.folder.is_dir()]
    folders = {run.folder.parent for run in pending} | ({runs} if runs.is_dir() else set())
    for path in [*sorted(folders), *existing]:
        if path.is_dir() and not path.is_symlink() and (why := formats.why_unwritable(path)):
            problems.append(f"cannot write to {path} ({why})")
    return problems


# -- the CPU a run ran on ---------------------------------------------------------------------
@functools.cache
def cpu_model() -> str | None:
    """The CPU's model name (Linux: ``/proc/cpuinfo``; elsewhere the platform's)."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or None


@functools.cache
def torch_cpu_capability(python: str) -> str | None:
    """The vector instructions torch uses under ``python`` (``"AVX2"``, ``"AVX512"``, ...),
    asked of that interpreter once per process; None if it cannot say."""
    code = "import torch; print(torch.backends.cpu.get_cpu_capability())"
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        answer = subprocess.run([python, "-c", code], capture_output=True, text=True,
                                timeout=300, env=os.environ | {"OMP_NUM_THREADS": "1"})
        if answer.returncode == 0 and answer.stdout.strip():
            return answer.stdout.strip().splitlines()[-1]
    return None


def cpu_description(run: Run, python: str) -> dict[str, str | None]:
    """``run.json``'s ``cpu``: the model, and torch's capability for a run that trains."""
    return {"model": cpu_model(),
            "torch_capability": torch_cpu_capability(python) if training_script(run) else None}


# -- executing runs ---------------------------------------------------------------------------
_TOKENS = re.compile("|".join(re.escape(token) for token in (PYTHON, ROOT_DIR, FOLDER, RUNS_DIR)))


def resolve(command: list[str], *, python: str, root: Path, folder: Path) -> list[str]:
    """``command`` with the tokens of :data:`~cce_experiments.plan.PYTHON`, ``ROOT_DIR``,
    ``FOLDER`` and ``RUNS_DIR`` replaced, each once: a path that itself holds a token's text
    (``out{runs}x``) is not substituted again.

    >>> resolve(["{python}", "{root}/algos/ppo.py", "--output-dir", "{runs}", "--run-dir",
    ...          "{folder}"], python="py", root=Path("/repo"), folder=Path("/out/runs/a"))
    ['py', '/repo/algos/ppo.py', '--output-dir', '/out/runs', '--run-dir', '/out/runs/a']
    >>> resolve(["{folder}"], python="py", root=Path("/r"), folder=Path("/o{runs}x/runs/a"))
    ['/o{runs}x/runs/a']
    """
    values = {PYTHON: python, ROOT_DIR: str(root), FOLDER: str(folder),
              RUNS_DIR: str(folder.parent)}
    return [_TOKENS.sub(lambda match: values[match.group(0)], argument) for argument in command]


# The first process of every run: it runs the command in the run's process group and, should
# the grid's process die (its parent pid changes), kills the group, so that no run outlives
# a grid killed with SIGKILL. SIGTERM and SIGINT reach the command through the group: the
# watchdog waits for it to end and exits with its code (128 + N for signal N).
WATCHDOG = """
import os, signal, subprocess, sys
parent = int(sys.argv[1])
for number in (signal.SIGTERM, signal.SIGINT):
    signal.signal(number, lambda *_: None)
if os.getppid() != parent:
    os.killpg(0, signal.SIGKILL)
child = subprocess.Popen(sys.argv[2:])
while True:
    try:
        code = child.wait(timeout=0.2)
        break
    except subprocess.TimeoutExpired:
        if os.getppid() != parent:
            os.killpg(0, signal.SIGKILL)
sys.exit(code if code >= 0 else 128 - code)
"""


def _terminate(process: subprocess.Popen) -> None:
    """Stop a run's process and everything it started (its own process group): SIGTERM,
    then SIGKILL after :data:`TERMINATE_GRACE_SECONDS`."""
    for signal_number, grace in ((signal.SIGTERM, TERMINATE_GRACE_SECONDS),
                                 (signal.SIGKILL, None)):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal_number)
        try:
            process.wait(timeout=grace)
            return
        except subprocess.TimeoutExpired:
            continue


def _run_process(command: list[str], log: IO[str], cwd: Path, stop: threading.Event | None
                 ) -> int | None:
    """Run ``command`` to its end (its exit code) or until ``stop`` is set (``None``).

    The process leads a process group of its own, so that a Ctrl-C at the terminal reaches
    the grid alone, and stopping the grid reaches the run's every process; its first process
    is :data:`WATCHDOG`, which kills the group should this process die. Any exception while
    waiting (KeyboardInterrupt, Ray's cancellation of the task) stops the run too.
    """
    environment = os.environ | {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                                "PYTHONUNBUFFERED": "1"}
    process = subprocess.Popen([sys.executable, "-c", WATCHDOG, str(os.getpid()), *command],
                               stdout=log, stderr=subprocess.STDOUT, cwd=cwd, env=environment,
                               start_new_session=True)
    try:
        while True:
            try:
                return process.wait(timeout=0.2)
            except subprocess.TimeoutExpired:
                if stop is not None and stop.is_set():
                    _terminate(process)
                    return None
    except BaseException:
        _terminate(process)
        raise


def _run_result(run: Run, started: float, *, ok: bool, **extra: Any) -> dict[str, Any]:
    """What :func:`execute` returns of a run (``extra``: ``commands``, ``error``, ...)."""
    return {"name": run.name, "ok": ok, "seconds": time.time() - started,
            "interrupted": False, "skipped": False} | extra


def _folder_refusal(folder: Path) -> str | None:
    """Why the grid will not empty and write ``folder`` (None: it will)."""
    if folder.is_symlink():
        return f"{folder} is a symbolic link: a run's folder must be a real folder"
    if folder.exists() and not folder.is_dir():
        return f"{folder} is a file, where the run's folder belongs"
    return None


def _run_commands(run: Run, folder: Path, *, python: str, root: Path,
                  stop: threading.Event | None) -> dict[str, Any]:
    """Run ``run``'s commands in turn in an empty ``folder`` (``log.txt`` takes their output,
    ``error.txt`` why one failed). The result's ``commands`` are the command lines as run; a
    run that succeeded has ``cpu`` (:func:`cpu_description`). A ``done`` or ``run.json`` a
    command wrote is removed: only the grid marks a run finished."""
    started = time.time()
    if refusal := _folder_refusal(folder):
        return _run_result(run, started, ok=False, error=refusal, commands=[])
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    executed: list[list[str]] = []
    with open(folder / "log.txt", "w") as log:
        for command in run.commands:
            command = resolve(command, python=python, root=root, folder=folder)
            executed.append(command)
            log.write("$ " + " ".join(command) + "\n")
            log.flush()
            code = _run_process(command, log, root, stop)
            if code is None:
                log.write("stopped: the grid was interrupted; the run is not done\n")
                _remove_markers(folder)
                return _run_result(run, started, ok=False, interrupted=True, commands=executed)
            if code != 0:
                log.flush()
                tail = (folder / "log.txt").read_text().splitlines()[-40:]
                _remove_markers(folder)
                formats.write_error(folder, f"exit code {code}\n" + "\n".join(tail))
                return _run_result(run, started, ok=False, commands=executed)
    _remove_markers(folder)
    formats.clear_error(folder)
    return _run_result(run, started, ok=True, commands=executed,
                       cpu=cpu_description(run, python))


def _remove_markers(folder: Path) -> None:
    for name in GRID_MARKERS:
        (folder / name).unlink(missing_ok=True)


def _mark_finished(run: Run, result: dict[str, Any], **where: Any) -> None:
    """``run.json`` and then, last, ``done`` for a run whose commands all succeeded."""
    formats.write_run_record(run.folder, asdict(run) | {"commands": result["commands"],
                                                        "cpu": result.get("cpu")}
                             | where, result["seconds"])
    formats.mark_done(run.folder)


def _record_failure(folder: Path, message: str) -> None:
    """Leave ``error.txt`` saying ``message`` in a run's folder, if the folder is one the
    grid may write (a symbolic link or a file is left alone)."""
    if _folder_refusal(folder) is None:
        with contextlib.suppress(OSError):
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "done").unlink(missing_ok=True)
            formats.write_error(folder, message + "\n")


def execute(run: Run, stop: threading.Event | None = None) -> dict[str, Any]:
    """Run a grid cell's commands in turn in its folder; never raises (the grid goes on).

    A run that was stopped part-way starts again from an empty folder, so no TensorBoard file
    or log of the stopped attempt is mixed into the new one; ``done`` is written last. Once
    ``stop`` is set a run that has not started is skipped (its folder untouched) and one in
    flight is terminated and left not done. A folder the grid cannot use (a symbolic link, a
    file, no permission) fails the run with ``error`` saying why. Returns ``{"name", "ok",
    "seconds", "interrupted", "skipped", "commands"}`` and ``error`` when there is one.
    """
    started = time.time()
    if stop is not None and stop.is_set():
        return _run_result(run, started, ok=False, skipped=True)
    try:
        result = _run_commands(run, run.folder, python=sys.executable, root=ROOT, stop=stop)
        if result["ok"]:
            _mark_finished(run, result)
    except OSError as error:
        message = f"the grid could not write {run.folder}: {error}"
        _record_failure(run.folder, message)
        return _run_result(run, started, ok=False, error=message, commands=[])
    return result


def run_local(pending: list[Run], workers: int, report: Callable[[dict], None],
              stop: threading.Event | None = None) -> None:
    """Each run of ``pending`` by :func:`execute`, ``workers`` at a time; ``report`` hears of
    each result as it comes."""
    # Threads only wait on the runs' subprocesses: one process per worker does the work.
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(execute, run, stop) for run in pending]
        for future in as_completed(futures):
            report(future.result())


# -- Ray --------------------------------------------------------------------------------------
def execute_remote(run: Run, chunk_bytes: int = RETURNED_CHUNK_BYTES) -> Iterator[tuple]:
    """A run as a Ray task (a generator: the driver receives each piece as it comes).

    The run's commands run in a scratch folder of the worker's own, with the code from Ray's
    ``working_dir`` (the task's working directory). Then it yields every file of the folder
    in pieces of at most ``chunk_bytes`` (``("file", name, bytes)``, a file's pieces in
    order, an empty file as one empty piece), and last ``("result", result)``, where it ran
    added as ``worker``. The scratch folder is deleted after every piece has gone (so no
    file is lost however large) and before the result; ``done`` and ``run.json`` are the
    driver's to write.
    """
    import ray

    root = Path.cwd()
    with tempfile.TemporaryDirectory(prefix="cce-grid-") as scratch:
        folder = Path(scratch) / run.name
        result = _run_commands(run, folder, python=sys.executable, root=root, stop=None)
        for path in sorted(p for p in folder.rglob("*") if p.is_file()):
            name = path.relative_to(folder).as_posix()
            if name in GRID_MARKERS:
                continue
            with open(path, "rb") as handle:
                piece = handle.read(chunk_bytes)
                yield ("file", name, piece)
                while piece := handle.read(chunk_bytes):
                    yield ("file", name, piece)
    # The scratch folder is gone before the result goes: a driver that has the result can
    # end (and its cluster shut down) without leaving the folder behind on the worker.
    yield ("result", result | {"worker": {
        "node_id": ray.get_runtime_context().get_node_id(), "host": socket.gethostname(),
        "folder": str(folder)}})


class ReturnedRun:
    """The files of one Ray run as they arrive at the driver (:func:`execute_remote`'s
    pieces), gathered in a hidden folder beside the run's (``.<name>.incoming``) and moved
    into place when the result comes; then, for a run that succeeded, ``run.json`` and
    ``done`` (a ``done`` or ``run.json`` among the pieces is not taken). A piece that cannot
    be stored (a name outside the run's folder, a folder the grid may not write, a full
    disk) fails the run, with ``error.txt`` saying why: it never stops the grid, and a run
    that failed, or lost a file, is never marked done."""

    def __init__(self, run: Run) -> None:
        self.run = run
        self.incoming = run.folder.parent / f".{run.name}.incoming"
        self.started = time.time()
        self.problem: str | None = None
        self._open: set[str] = set()

    def _prepare(self) -> None:
        if refusal := _folder_refusal(self.run.folder):
            raise ValueError(refusal)
        if self.incoming.is_symlink() or self.incoming.is_file():
            self.incoming.unlink()
        elif self.incoming.exists():
            shutil.rmtree(self.incoming)  # a driver killed mid-transfer left it
        self.incoming.mkdir(parents=True)

    def _store(self, name: str, piece: bytes) -> None:
        if name in GRID_MARKERS:  # only the driver marks a run finished
            return
        if not self._open:
            self._prepare()
        target = (self.incoming / name).resolve()
        if not target.is_relative_to(self.incoming.resolve()):
            raise ValueError(f"the worker returned a file outside the run's folder: {name!r}")
        target.parent.mkdir(parents=True, exist_ok=True)
        with open(target, "ab" if name in self._open else "wb") as handle:
            handle.write(piece)
        self._open.add(name)

    def receive(self, item: tuple) -> dict[str, Any] | None:
        """Take one piece; for the last (the result), store the run and return the result
        to report (without its pieces)."""
        kind, *content = item
        if kind == "file":
            if self.problem is None:
                try:
                    self._store(*content)
                except (OSError, ValueError) as error:
                    self.problem = str(error)
            return None
        return self.finish(content[0])

    def finish(self, result: dict[str, Any]) -> dict[str, Any]:
        """Move the gathered files into the run's folder and mark it as ``result`` says."""
        if self.problem is None:
            try:
                if refusal := _folder_refusal(self.run.folder):
                    raise ValueError(refusal)
                if self.run.folder.exists():
                    shutil.rmtree(self.run.folder)
                if self._open:
                    os.replace(self.incoming, self.run.folder)
                else:
                    self.run.folder.mkdir(parents=True)
                if result["ok"]:
                    _mark_finished(self.run, result, worker=result["worker"])
            except (OSError, ValueError) as error:
                self.problem = str(error)
        if self.problem is None:
            return result
        return self.fail(f"its files could not be stored: {self.problem}", result)

    def fail(self, message: str, result: dict[str, Any] | None = None) -> dict[str, Any]:
        """The run failed: record why in its folder, drop what arrived, report it."""
        with contextlib.suppress(OSError):
            shutil.rmtree(self.incoming)
        _record_failure(self.run.folder, message)
        return (result or {}) | _run_result(self.run, self.started, ok=False, error=message)


def run_ray(pending: list[Run], address: str | None, workers: int,
            report: Callable[[dict], None], stop: threading.Event | None = None,
            chunk_bytes: int = RETURNED_CHUNK_BYTES) -> None:
    """Each run as a one-CPU Ray task (:func:`execute_remote`); the driver writes what comes
    back under ``results/`` (:class:`ReturnedRun`). The code reaches the workers in Ray's
    ``working_dir`` (this checkout, less :data:`RAY_EXCLUDES`); every node needs the
    project's dependencies installed (``pip install -e ".[all]"``), as for any Ray cluster."""
    import ray  # optional extra: pip install -e ".[ray]"

    runtime_env = {"working_dir": str(ROOT), "excludes": RAY_EXCLUDES}
    if address is None:
        # "local": a cluster of its own, even where another local one runs (without it,
        # ray.init() joins the last one started on this machine and refuses num_cpus).
        ray.init(address="local", num_cpus=workers, include_dashboard=False,
                 log_to_driver=False, runtime_env=runtime_env)
    else:
        ray.init(address=address, log_to_driver=False, runtime_env=runtime_env)
    try:
        remote_execute = ray.remote(num_cpus=1, max_retries=0,
                                    num_returns="streaming")(execute_remote)
        waiting = {remote_execute.remote(run, chunk_bytes): ReturnedRun(run) for run in pending}
        while waiting:
            if stop is not None and stop.is_set():
                # A cancelled task gets a KeyboardInterrupt, on which _run_process stops the
                # run's processes; queued tasks never start.
                for pieces, returned in waiting.items():
                    ray.cancel(pieces)
                    with contextlib.suppress(OSError):
                        shutil.rmtree(returned.incoming)
                    report(_run_result(returned.run, returned.started, ok=False,
                                       interrupted=True))
                return
            ready, _ = ray.wait(list(waiting), num_returns=1, timeout=0.5)
            for pieces in ready:
                returned = waiting[pieces]
                try:
                    result = returned.receive(ray.get(next(pieces)))
                except StopIteration:
                    result = returned.fail("the worker ended without a result")
                except ray.exceptions.RayError as error:
                    result = returned.fail(f"the Ray task failed: {error}")
                if result is not None:
                    del waiting[pieces]
                    report(result)
    finally:
        ray.shutdown()


# -- the grid ---------------------------------------------------------------------------------
def pending_runs(runs: list[Run],
                 on_damaged: Callable[[Run, list[str]], None] | None = None) -> list[Run]:
    """The runs not yet done, and the done ones whose files do not read back or do not
    agree with the plan (:func:`~cce_experiments.plan.finished_run_problems`; ``on_damaged``
    hears of each), seed-major: a grid stopped part-way leaves every cell with the same
    seeds done (the build order within a seed)."""
    pending = []
    for run in runs:
        if not formats.is_done(run.folder):
            pending.append(run)
        elif problems := finished_run_problems(run):
            if on_damaged is not None:
                on_damaged(run, problems)
            pending.append(run)
    return sorted(pending, key=lambda run: run.seed)


def stray_folders(runs_dir: Path, planned: list[Run]) -> list[Path]:
    """The folders in ``runs_dir`` that are no planned run's (a copy, a renamed run): the
    grid leaves them alone, and the report leaves them out. Hidden ones (the grid's
    ``.<name>.incoming``) are not listed."""
    if not runs_dir.is_dir():
        return []
    names = {run.name for run in planned}
    return sorted(path for path in runs_dir.iterdir()
                  if path.is_dir() and not path.name.startswith(".") and path.name not in names)


def run_samples(run: Run) -> int:
    """The training samples a run can take at most: its ``--total-timesteps``, or its
    ``--total-episodes`` x T (``--max-episode-steps``, else the env's registered limit)."""
    if training_script(run) is None:
        return 0
    train = run.commands[0]
    if "--total-timesteps" in train:
        return int(train[train.index("--total-timesteps") + 1])
    episodes = int(train[train.index("--total-episodes") + 1])
    if "--max-episode-steps" in train:
        return episodes * int(train[train.index("--max-episode-steps") + 1])
    return episodes * int(gym_spec_steps(run.env_id))


def gym_spec_steps(env_id: str) -> int:
    import gymnasium as gym

    import cce_envs  # noqa: F401 - registers the ids

    return gym.spec(env_id).max_episode_steps


def print_projection(profile: str, pending: list[Run], workers: int,
                     finished: list[Run] = ()) -> None:
    """Projected training cost of the pending runs, per algorithm, from measured rates (per
    env and learner, evaluation included, when the profile has runs beyond the paper; there
    the rate of a cell whose runs have already finished is theirs, see
    :func:`finished_rates`)."""
    if any(run.group == BEYOND_GROUP for run in pending):
        print_env_projection(profile, pending, workers, finished_rates(finished))
        return
    print(f"profile {profile}: {len(pending)} runs to do (an upper bound: runs that reach "
          "goals use fewer samples; evaluation adds ~20 s a run)")
    total_hours = 0.0
    for algo, group in sorted({(run.algo, run.group) for run in pending}):
        runs = [run for run in pending if (run.algo, run.group) == (algo, group)]
        samples = sum(run_samples(run) for run in runs)
        rate = SAMPLES_PER_SECOND.get((training_script(runs[0]), group))
        hours = samples / rate / 3600 if rate else 0.0
        total_hours += hours
        name = algo if group == "husky" else f"{algo} ({group})"
        print(f"  {name:21s} {len(runs):4d} runs {samples:>12,d} samples "
              f"~{hours:7.1f} core-hours" + (f" ({rate:g} samples/s)" if rate else ""))
    print(f"  total ~{total_hours:.1f} core-hours: ~{total_hours / workers:.1f} h on {workers} "
          f"workers, ~{total_hours / 16:.1f} h on 16 (e.g. a Ray cluster, --backend ray)")


def cell_key(run: Run) -> tuple[str, str, str]:
    """(learner, env, method): the runs that share a rate."""
    return run.algo, run_env_label(run), run.method


def finished_rates(finished: list[Run]) -> dict[tuple[str, str, str], tuple[float, int]]:
    """Training samples per second of the finished runs of each cell (:func:`cell_key`): the
    median over its runs of samples used / training wall time, and how many runs.

    A cell's own runs are the better guide to its pending ones than the benchmark's rate per
    learner and env: the benchmark runs one method, under its own load, while a short K (random
    K's mostly tiny rollouts, CCE's early ones) makes many more updates per sample."""
    rates: dict[tuple[str, str, str], list[float]] = {}
    for run in finished:
        try:
            summary = formats.load_summary(run.folder / "summary.json")
        except (OSError, ValueError):
            continue  # a damaged run is redone; its rate tells nothing
        if summary["wall_time_s"] > 0 and summary["samples_used"] > 0:
            rates.setdefault(cell_key(run), []).append(
                summary["samples_used"] / summary["wall_time_s"])
    return {key: (statistics.median(values), len(values)) for key, values in rates.items()}


def projected_hours(run: Run, measured: dict[tuple[str, str, str], tuple[float, int]]
                    | None = None) -> tuple[float | None, float]:
    """Core-hours of a run's training (None: no measured rate) and of its evaluation, at
    most: its samples at the rate of its cell's finished runs (``measured``, from
    :func:`finished_rates`) or else the benchmark's, and every test episode lasting T."""
    cell_rate = (measured or {}).get(cell_key(run))
    if run.group != BEYOND_GROUP:
        rate = (cell_rate[0] if cell_rate else
                SAMPLES_PER_SECOND.get((training_script(run), run.group)))
        training = run_samples(run) / rate / 3600 if rate else None
        evaluates = run.group == "husky" and training_script(run) is not None
        return training, HUSKY_EVALUATION_SECONDS / 3600 if evaluates else 0.0
    env = next(env for env in BEYOND_ENVS.values() if env.env_id == run.env_id)
    rate = cell_rate[0] if cell_rate else BEYOND_SAMPLES_PER_SECOND.get((run.algo, env.short))
    training = run_samples(run) / rate / 3600 if rate else None
    evaluation = (env.eval_episodes * env.horizon / BEYOND_EVAL_STEPS_PER_SECOND[env.short]
                  / 3600 if env.eval_episodes else 0.0)
    return training, evaluation


def run_env_label(run: Run) -> str:
    """The env a projection row is about: the round's short names, the Husky's as in run
    names."""
    if run.group == BEYOND_GROUP:
        return next(env.short for env in BEYOND_ENVS.values() if env.env_id == run.env_id)
    return short_env(run.env_id)


def print_env_projection(profile: str, pending: list[Run], workers: int,
                         measured: dict[tuple[str, str, str], tuple[float, int]]
                         | None = None) -> None:
    """The projection per env and learner: runs, samples, the rate (the samples over the
    projected training time), training and evaluation core-hours; a subtotal per env and the
    total. ``measured``: the rates of cells with finished runs (:func:`finished_rates`)."""
    measured = measured or {}
    print(f"profile {profile}: {len(pending)} runs to do (upper bounds: a run whose episodes "
          "end early at a goal uses fewer samples when its budget is in episodes, and a test "
          "episode lasts at most T)")
    print("  rates: a cell's (learner, env, method) finished runs where it has any (the median "
          "of their samples / training time, under the load they ran with), otherwise "
          "benchmarks/beyond_speed.py's for the learner and env")
    print(f"  {'env':23s} {'learner':21s} {'runs':>4s} {'samples':>12s} {'samples/s':>9s} "
          f"{'training':>9s} {'evaluation':>10s}")
    total = 0.0
    labels = [run_env_label(run) for run in pending]
    order = [env.short for env in BEYOND_ENVS.values()]  # the round's envs, then the Husky's
    for env in sorted(set(labels), key=lambda label: (label not in order, order.index(label)
                                                      if label in order else labels.index(label))):
        in_env = [run for run in pending if run_env_label(run) == env]
        env_hours = 0.0
        for learner in dict.fromkeys(run.algo for run in in_env):
            runs = [run for run in in_env if run.algo == learner]
            hours = [projected_hours(run, measured) for run in runs]
            training = sum(h for h, _ in hours if h is not None)
            evaluation = sum(e for _, e in hours)
            unknown = sum(h is None for h, _ in hours)
            known_samples = sum(run_samples(run) for run, (h, _) in zip(runs, hours,
                                                                         strict=True)
                                if h is not None)
            rate = known_samples / (training * 3600) if training > 0 else None
            from_runs = sorted({cell_key(run)[2] for run in runs if cell_key(run) in measured})
            env_hours += training + evaluation
            print(f"  {env:23s} {learner:21s} {len(runs):4d} "
                  f"{sum(run_samples(run) for run in runs):>12,d} "
                  f"{'n/a' if rate is None else f'{rate:.0f}':>9s} {training:8.2f}h "
                  f"{evaluation:9.2f}h"
                  + (f" ({unknown} runs without a rate)" if unknown else "")
                  + (f" (measured: {', '.join(from_runs)})" if from_runs else ""))
        total += env_hours
        print(f"  {env + ' in all':45s} {len(in_env):4d} {'':32s} ~{env_hours:.1f} core-hours")
    print(f"  total ~{total:.1f} core-hours: ~{total / workers:.1f} h on {workers} workers, "
          f"~{total / 16:.1f} h on 16 (e.g. a Ray cluster, --backend ray)")


@dataclass
class GridOutcome:
    """What one invocation of :func:`run_grid` did."""

    failed: list[str]  # runs whose commands failed (error.txt)
    interrupted: list[str]  # runs stopped part-way, left not done
    not_started: int  # queued runs a stop left out
    stopped_by: str | None  # "SIGINT" or "SIGTERM", or None
    wall_seconds: float
    abandoned: list[str]  # earlier invocations found unfinished in grid.json, now closed

    @property
    def exit_code(self) -> int:
        """0, 1 (a run failed), or 128 + the signal's number, as a shell reports a stop."""
        if self.stopped_by is not None:
            return 128 + signal.Signals[self.stopped_by].value
        return 1 if self.failed else 0


@contextlib.contextmanager
def stop_on_signals() -> Iterator[tuple[threading.Event, list[str]]]:
    """While inside: SIGINT (Ctrl-C) and SIGTERM (``kill``) set the event (and name the
    signal) instead of ending the process, so that the grid stops its runs itself. Installed
    only in the main thread (where Python delivers signals); elsewhere a plain event."""
    stop, names = threading.Event(), []
    if threading.current_thread() is not threading.main_thread():
        yield stop, names
        return

    def request_stop(number: int, _frame: Any) -> None:
        if not names:
            names.append(signal.Signals(number).name)
            print(f"\n{names[0]}: stopping the grid (the runs in flight are terminated and "
                  "left not done; no queued run starts)", file=sys.stderr, flush=True)
        stop.set()

    previous = {number: signal.signal(number, request_stop)
                for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop, names
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def run_grid(profile: str, runs: list[Run], pending: list[Run], *, lock: ResultsFolderLock,
             backend: str, workers: int, ray_address: str | None, command: str
             ) -> GridOutcome:
    """Run ``pending`` (of ``runs``, the selection) on ``backend``, logging the invocation in
    ``<lock.folder>/grid.json``; ``lock`` is the folder's, held by this process.

    Every invocation is logged (:func:`~cce_experiments.formats.update_grid_log`) and
    rewritten after every run, so that the wall time of a grid that is resumed, or stopped
    by hand, stays known; an earlier invocation that was killed before it could close its
    entry is closed first (:func:`~cce_experiments.formats.close_abandoned_invocations`).
    SIGINT or SIGTERM stops the grid (:func:`stop_on_signals`): no queued run starts, the
    runs in flight are terminated with their every process and left not done (the next
    invocation redoes them), and ``grid.json`` records which, and the signal.
    """
    from tqdm import tqdm

    log_path = lock.folder / "grid.json"
    abandoned = [entry.get("id", "?") for entry in
                 formats.close_abandoned_invocations(log_path, profile, lock.invocation)]
    if abandoned:
        print(f"closed {len(abandoned)} earlier invocation(s) that never finished in "
              f"{log_path} (killed before they could close their entry): "
              f"{', '.join(map(str, abandoned))}")
    outcome = GridOutcome(failed=[], interrupted=[], not_started=0, stopped_by=None,
                          wall_seconds=0.0, abandoned=abandoned)
    started = time.time()
    invocation = {"id": lock.invocation,
                  "runs": len(runs), "ran": 0, "to_run": len(pending),
                  "failed": outcome.failed, "interrupted": outcome.interrupted,
                  "stopped_by": None, "wall_seconds": 0.0, "workers": workers,
                  "backend": backend, "cpus": os.cpu_count(), "finished": None,
                  "command": command, "started": time.strftime(TIMESTAMP_FORMAT)}

    def write_log(finished: bool = False) -> None:
        invocation["wall_seconds"] = time.time() - started
        if finished:
            invocation["finished"] = time.strftime(TIMESTAMP_FORMAT)
        update_grid_log(log_path, profile, invocation)

    write_log()
    with tqdm(total=len(pending), unit="run", dynamic_ncols=True) as bar, \
            stop_on_signals() as (stop, signal_names):
        def report(result: dict) -> None:
            if result.get("skipped"):
                outcome.not_started += 1
                return
            if result.get("interrupted"):  # stopped part-way: not done, not ran
                outcome.interrupted.append(result["name"])
                write_log()
                return
            if not result["ok"]:
                outcome.failed.append(result["name"])
                if result.get("error"):
                    bar.write(f"FAILED {result['name']}: {result['error']}")
            invocation["ran"] += 1
            write_log()
            bar.set_postfix_str(f"last {result['name']} {result['seconds']:.0f}s "
                                f"failed {len(outcome.failed)}")
            bar.update()

        if backend == "local":
            run_local(pending, workers, report, stop)
        else:
            run_ray(pending, ray_address, workers, report, stop)
        outcome.stopped_by = invocation["stopped_by"] = signal_names[0] if signal_names else None
    outcome.not_started = len(pending) - invocation["ran"] - len(outcome.interrupted)
    write_log(finished=True)
    outcome.wall_seconds = invocation["wall_seconds"]
    return outcome
