"""The paper's experiment grid: algorithms x terrains x trajectory methods x seeds.

Every run trains with one of the single-file scripts in ``algos/`` at the paper's budget
(150 episodes x 400 steps on the Husky) and is then evaluated on held-out terrain by
``examples/evaluate.py`` (100 test episodes, the paper's count). The Ego-graph planner is
evaluated on the same test episodes without training. PointMaze Medium/Large runs train
REINFORCE with the paper's PointMaze settings and, in the third round, with the setting chosen
on UMaze (``--profile pointmaze-selection``; learning curves only, as in the paper).

Runs go to ``results/<profile>/runs/<run name>/`` (the training script's summary, scalars,
args and policy; ``eval.json``; ``log.txt`` with everything the run printed; the files:
:mod:`cce_experiments.formats`). A finished run (its ``done`` file exists) is skipped when the
grid is started again, and one stopped part-way is started again from an empty folder; a
crashed run is reported at the end (``error.txt`` holds its log tail) and does not stop the
others.

Execution (:func:`execute` one run, :func:`run_local`, :func:`run_ray`, and
:func:`run_grid`, which logs every invocation in ``grid.json``): ``local`` runs one process
per worker, ``ray`` sends each run to a Ray cluster as a one-CPU task.

Example:
    >>> runs = build_runs("micro")
    >>> [run.name for run in runs]
    ['reinforce__HuskyEven__fixed-300__s0', 'reinforce__HuskyEven__cce__s0']
    >>> train = runs[1].commands[0]
    >>> train[train.index("--k0"):]
    ['--k0', '180', '--alpha', '3200']
"""

from __future__ import annotations

import contextlib
import itertools
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

from cce_experiments import ROOT, formats, paper
from cce_experiments.formats import TIMESTAMP_FORMAT, update_grid_log

RESULTS = ROOT / "results"

# The paper's baselines and CCE (Table II of its appendix). Max-entropy coefficient: the
# paper gives none; 0.01 is the usual choice for a Gaussian policy's entropy bonus.
MAX_ENTROPY_COEF = 0.01


def flag(value: float) -> str:
    """A number as the grid writes it on a command line: ``180``, ``3200``, ``1e-4``, ``0.01``.

    >>> [flag(v) for v in (180, 3200, 1e-4, 5e-4, 0.01, 50_000)]
    ['180', '3200', '1e-4', '5e-4', '0.01', '50000']
    """
    if isinstance(value, int):
        return str(value)
    if 0 < abs(value) < 1e-3:  # 1e-4, as the paper writes it, not 0.0001
        mantissa, exponent = f"{value:.0e}".split("e")
        text = f"{mantissa}e{int(exponent)}"
        if float(text) == value:
            return text
    return f"{value:g}"


def trajectory_methods(short: int, long: int) -> dict[str, list[str]]:
    """The paper's four trajectory schemes: fixed short, fixed long, fixed long + max
    entropy, and CCE (its k0 and alpha are added per env)."""
    def fixed(length: int) -> list[str]:
        return ["--trajectory", "fixed", "--fixed-length", str(length)]

    return {f"fixed-{short}": fixed(short), f"fixed-{long}": fixed(long),
            f"fixed-{long}-maxent": [*fixed(long), "--ent-coef", str(MAX_ENTROPY_COEF)],
            "cce": ["--trajectory", "cce"]}


def husky_env_k0(env_id: str) -> int:
    """CCE's k0 for a Husky id: the paper's per terrain, whichever the reward."""
    return paper.HUSKY_K0[short_env(env_id).removesuffix("Arrival")]


HUSKY_METHODS = trajectory_methods(*paper.HUSKY_FIXED_LENGTHS)
# Each terrain under the arrival reward (the grid's main cells: the paper's reward pays more
# for parking half-way than for arriving, DESIGN/issue 9) and the paper's reward (a control).
ARRIVAL_ENVS = ("cce/HuskyEvenArrival-v0", "cce/HuskyUnevenArrival-v0")
PAPER_REWARD_ENVS = ("cce/HuskyEven-v0", "cce/HuskyUneven-v0")
# The paper's Husky settings (:mod:`cce_experiments.paper`): the scripts' defaults are chosen
# to work on a user's own env, so the grid passes the paper's explicitly. CCE measures the
# entropy from 0 (eq. 5 exactly). REINFORCE's estimator is reward-to-go, not eq. 2 (DESIGN:
# offer both, choose by measurement): the arrival reward pays at the goal only, which eq. 2
# cannot credit, and at lr 1e-4 eq. 2 moved K_c by < 10 steps in 150 episodes where
# reward-to-go moved it by 40-100 (README, "Learning evidence").
PAPER_NETWORK = ["--hidden-sizes", *map(str, paper.NETWORK), "--activation", paper.ACTIVATION]
HUSKY_PAPER_FLAGS = {
    # The grid's REINFORCE cells began before the script's trust region and unscaled
    # advantages (now its defaults); they keep the update they began with, so that all seeds of
    # a cell run one algorithm.
    "reinforce": [*PAPER_NETWORK, "--estimator", "reward-to-go", "--entropy-floor", "0",
                  "--norm-adv", "running", "--max-kl", "0"],
    "ppo": [*PAPER_NETWORK, "--entropy-floor", "0"],
    "sac": [*PAPER_NETWORK, "--batch-size", "256", "--q-lr", "3e-4", "--buffer-trajectories",
            "10", "--noise-color", "0", "--entropy-backup"],  # standard SAC (algos/sac.py)
}
#: The learners of the grid: a name, the script it runs, and its flags (learning rate
#: included). The paper's three run at the paper's settings; ``reinforce-defaults`` is
#: algos/reinforce.py with its own defaults (chosen on the learning suite, never on the
#: grid's cells: reward-to-go, trust region, advantages in reward units, a critic fitted on
#: a buffer, 64-64 tanh, lr 1e-3), the paper's k0, alpha, T and budget passed as for the rest.
LEARNERS: dict[str, tuple[str, list[str]]] = {
    algo: (algo, ["--learning-rate", flag(paper.LEARNING_RATE[algo]), *flags])
    for algo, flags in HUSKY_PAPER_FLAGS.items()
} | {"reinforce-defaults": ("reinforce", [])}
# The replication's third round (issue 20) adds CCE's degenerate limit, K = T (one update per
# episode, which CCE becomes once K_c reaches T), and CCE at smaller alphas.
ROUND3_ALPHAS = (400, 800, 1600)
ROUND3_METHODS = {f"fixed-{paper.HUSKY_T}": ["--trajectory", "fixed", "--fixed-length",
                                             str(paper.HUSKY_T)]}
ROUND3_METHODS |= {f"cce-alpha{alpha}": ["--trajectory", "cce"] for alpha in ROUND3_ALPHAS}


def cce_alpha(method: str) -> int | None:
    """The alpha of a CCE method (``cce``: the paper's; ``cce-alpha400``: 400), else None.

    >>> cce_alpha("cce"), cce_alpha("cce-alpha800"), cce_alpha("fixed-400")
    (3200, 800, None)
    """
    if method == "cce":
        return paper.ALPHA
    if method.startswith("cce-alpha"):
        return int(method.removeprefix("cce-alpha"))
    return None


POINTMAZE_METHODS = trajectory_methods(*paper.POINTMAZE_FIXED_LENGTHS)
# The paper does not state PointMaze's episode count; these fit the quick profile's time.
POINTMAZE_EPISODES = {"cce/PointMazeMedium-v0": 100, "cce/PointMazeLarge-v0": 30}

# Training samples per second per run, one thread, measured on this 2-core machine, for
# --dry-run's projection. Husky, at the paper's settings on HuskyEven: REINFORCE and PPO, the
# scripts' own SPS while two other runs shared the cores; SAC, per CPU second
# (benchmarks/sac_speed.py --husky). PointMaze: the median SPS of the grid's 40 PointMaze
# runs, two at a time (their summary.json).
SAMPLES_PER_SECOND = {("reinforce", "husky"): 550.0, ("ppo", "husky"): 450.0,
                      ("sac", "husky"): 39.4, ("reinforce", "pointmaze"): 1450.0}
# PointMaze: lr 0.01 and a 256-256 Gaussian policy (paper appendix). The reward is 1 at the
# goal only, so REINFORCE needs the reward-to-go estimator: eq. 2 credits an action with its
# own immediate reward, which is 0 for every action but the last.
POINTMAZE_FLAGS = ["--learning-rate", flag(paper.POINTMAZE_LEARNING_RATE),
                   "--hidden-sizes", *map(str, paper.POINTMAZE_NETWORK),
                   "--estimator", "reward-to-go"]
# PointMaze's REINFORCE settings (issue 20, item 7): the grid's first (above, on the script's
# trust region, which learned almost nothing on Medium), the same without the trust region,
# and the script's defaults (the learning suite's). One of them is chosen on UMaze only (the
# pointmaze-selection profile, examples/select_pointmaze.py), never on Medium or Large.
POINTMAZE_LEARNERS: dict[str, list[str]] = {
    "reinforce": POINTMAZE_FLAGS,
    "reinforce-no-trust-region": [*POINTMAZE_FLAGS, "--max-kl", "0"],
    "reinforce-defaults": [],
}
POINTMAZE_SELECTION_ENV = "cce/PointMazeUMaze-v0"
POINTMAZE_SELECTION_METHOD = f"fixed-{paper.POINTMAZE_FIXED_LENGTHS[0]}"
POINTMAZE_SELECTION_EPISODES = 100
POINTMAZE_SELECTION_SEEDS = 5


@dataclass(frozen=True)
class Run:
    """One cell of the grid: the commands that produce its folder."""

    name: str
    group: str  # "husky" or "pointmaze" (what report.py draws for it)
    algo: str
    env_id: str
    method: str
    seed: int
    folder: Path
    commands: list[list[str]] = field(hash=False)


@dataclass(frozen=True)
class Cells:
    """A pre-registered block of runs: one learner on one env, these methods x seeds
    (written before any of them ran; none is added after looking at results)."""

    learner: str  # a key of LEARNERS (Husky) or POINTMAZE_LEARNERS (PointMaze)
    env_id: str
    methods: tuple[str, ...]  # keys of HUSKY_METHODS or ROUND3_METHODS, or POINTMAZE_METHODS
    seeds: tuple[int, ...]


# Issue 20's cells, pre-registered (docs/results.md, "Pre-registered: the third round"):
# 1. the REINFORCE that learns (script defaults) x the paper's four methods + fixed 400, both
#    terrains, 10 seeds; 2. fixed 400 for PPO on both terrains; 3. alpha in {400, 800, 1600}
#    for PPO on uneven and the new REINFORCE on even, 10 seeds; 4. PPO on uneven at 20 seeds
#    in every method (seeds 10-19 added to the grid's 0-9).
_PAPER_FOUR = tuple(HUSKY_METHODS)
_FIXED_T = f"fixed-{paper.HUSKY_T}"
_ALPHA_METHODS = tuple(f"cce-alpha{alpha}" for alpha in ROUND3_ALPHAS)
ROUND3_CELLS = (
    Cells("reinforce-defaults", "cce/HuskyEvenArrival-v0", (*_PAPER_FOUR, _FIXED_T),
          tuple(range(10))),
    Cells("reinforce-defaults", "cce/HuskyUnevenArrival-v0", (*_PAPER_FOUR, _FIXED_T),
          tuple(range(10))),
    Cells("ppo", "cce/HuskyEvenArrival-v0", (_FIXED_T,), tuple(range(10))),
    Cells("ppo", "cce/HuskyUnevenArrival-v0", (_FIXED_T,), tuple(range(20))),
    Cells("ppo", "cce/HuskyUnevenArrival-v0", _PAPER_FOUR, tuple(range(10, 20))),
    Cells("ppo", "cce/HuskyUnevenArrival-v0", _ALPHA_METHODS, tuple(range(10))),
    Cells("reinforce-defaults", "cce/HuskyEvenArrival-v0", _ALPHA_METHODS, tuple(range(10))),
)

# Issue 20, item 7: the PointMaze setting chosen on UMaze (docs/pointmaze_selection.md, by the
# pre-registered rule) x Medium and Large x the paper's four methods x 5 seeds.
POINTMAZE_CHOSEN = "reinforce-defaults"
ROUND3_POINTMAZE_CELLS = tuple(
    Cells(POINTMAZE_CHOSEN, env_id, tuple(POINTMAZE_METHODS), tuple(range(paper.POINTMAZE_SEEDS)))
    for env_id in ("cce/PointMazeMedium-v0", "cce/PointMazeLarge-v0"))


@dataclass(frozen=True)
class Profile:
    algos: tuple[str, ...]
    husky_envs: tuple[str, ...]
    seeds: int
    test_episodes: int
    algo_seeds: dict[str, int] | None = None  # per-algorithm seed counts (default: seeds)
    control_envs: tuple[str, ...] = ()  # the paper's reward: REINFORCE only, control_seeds
    control_seeds: int = 5
    husky_episodes: int = paper.EPISODES
    pointmaze_envs: tuple[str, ...] = ()
    pointmaze_seeds: int = paper.POINTMAZE_SEEDS
    pointmaze_episodes: dict[str, int] | None = None
    pointmaze_cells: tuple[Cells, ...] = ()  # further blocks (learners: POINTMAZE_LEARNERS)
    ego_graph: bool = True
    methods: tuple[str, ...] = tuple(HUSKY_METHODS)  # Husky trajectory methods to run
    learning_rate: str | None = None  # overrides the paper's per-algorithm learning rate
    cells: tuple[Cells, ...] = ()  # further pre-registered blocks of Husky runs

PROFILES: dict[str, Profile] = {
    # Two runs end to end in seconds: the grid runner's own test.
    "micro": Profile(algos=("reinforce",), husky_envs=("cce/HuskyEven-v0",), seeds=1,
                     test_episodes=2, husky_episodes=2, ego_graph=False,
                     methods=("fixed-300", "cce")),
    # Does the schedule matter once the entropy moves? At the paper's lr 1e-4 it hardly
    # does (K_c stays near k0); lr 1e-3 lets it.
    "diagnostic": Profile(algos=("reinforce",), husky_envs=("cce/HuskyEven-v0",), seeds=5,
                          test_episodes=100, ego_graph=False, methods=("fixed-300", "cce"),
                          learning_rate="1e-3"),
    "quick": Profile(algos=("reinforce",),
                     husky_envs=("cce/HuskyEven-v0", "cce/HuskyUneven-v0"), seeds=5,
                     test_episodes=100,
                     pointmaze_envs=("cce/PointMazeMedium-v0", "cce/PointMazeLarge-v0"),
                     pointmaze_episodes=POINTMAZE_EPISODES),
    # The replication: every algorithm under the arrival reward (10 seeds; SAC, ~40x the cost
    # of a REINFORCE run, 5), and REINFORCE under the paper's reward as the control.
    "full": Profile(algos=("reinforce", "ppo", "sac"), husky_envs=ARRIVAL_ENVS, seeds=10,
                    algo_seeds={"sac": 5}, control_envs=PAPER_REWARD_ENVS, control_seeds=5,
                    test_episodes=100,
                    pointmaze_envs=("cce/PointMazeMedium-v0", "cce/PointMazeLarge-v0"),
                    pointmaze_episodes=POINTMAZE_EPISODES, cells=ROUND3_CELLS,
                    pointmaze_cells=ROUND3_POINTMAZE_CELLS),
    # Issue 20, item 7: REINFORCE's PointMaze settings, each at fixed 100 on UMaze only.
    "pointmaze-selection": Profile(
        algos=(), husky_envs=(), seeds=POINTMAZE_SELECTION_SEEDS, test_episodes=0,
        pointmaze_episodes={POINTMAZE_SELECTION_ENV: POINTMAZE_SELECTION_EPISODES},
        ego_graph=False, pointmaze_cells=tuple(
            Cells(learner, POINTMAZE_SELECTION_ENV, (POINTMAZE_SELECTION_METHOD,),
                  tuple(range(POINTMAZE_SELECTION_SEEDS))) for learner in POINTMAZE_LEARNERS)),
}


def short_env(env_id: str) -> str:
    return env_id.split("/")[-1].removesuffix("-v0")


def evaluation_seed(seed: int) -> int:
    """Test episodes depend on the run's seed only: every method meets the same ones."""
    return 10_000 + seed


def build_runs(profile_name: str, results: Path = RESULTS) -> list[Run]:
    profile = PROFILES[profile_name]
    runs_root = results / profile_name / "runs"
    python = PYTHON  # the command lines are resolved where they run (resolve)
    runs = []
    cells = [(algo, env_id, (profile.algo_seeds or {}).get(algo, profile.seeds))
             for algo in profile.algos for env_id in profile.husky_envs]
    cells += [("reinforce", env_id, profile.control_seeds) for env_id in profile.control_envs]
    blocks = [Cells(algo, env_id, profile.methods, tuple(range(seeds)))
              for algo, env_id, seeds in cells] + list(profile.cells)
    for block in blocks:
        script, learner_flags = LEARNERS[block.learner]
        if profile.learning_rate is not None:  # e.g. the diagnostic profile's lr 1e-3
            learner_flags = ["--learning-rate", profile.learning_rate,
                             *learner_flags[2 if learner_flags[:1] == ["--learning-rate"]
                                            else 0:]]
        for method in block.methods:
            flags = (HUSKY_METHODS | ROUND3_METHODS)[method]
            alpha = cce_alpha(method)
            for seed in block.seeds:
                name = f"{block.learner}__{short_env(block.env_id)}__{method}__s{seed}"
                train = [python, f"{ROOT_DIR}/algos/{script}.py", "--env-id", block.env_id,
                         "--seed", str(seed), "--total-episodes", str(profile.husky_episodes),
                         *learner_flags[:2], "--save-model", "--output-dir", RUNS_DIR,
                         "--run-name", name, "--no-progress", *learner_flags[2:], *flags]
                if alpha is not None:
                    train += ["--k0", flag(husky_env_k0(block.env_id)), "--alpha",
                              flag(alpha)]
                evaluate = [python, f"{ROOT_DIR}/examples/evaluate.py",
                            "--run-dir", FOLDER, "--episodes",
                            str(profile.test_episodes), "--seed", str(evaluation_seed(seed))]
                runs.append(Run(name, "husky", block.learner, block.env_id, method, seed,
                                runs_root / name, [train, evaluate]))
    if profile.ego_graph:
        for env_id in profile.husky_envs:
            for seed in range(profile.seeds):
                name = f"ego-graph__{short_env(env_id)}__ego-graph__s{seed}"
                evaluate = [python, f"{ROOT_DIR}/examples/evaluate.py",
                            "--planner", "ego-graph", "--env-id", env_id,
                            "--output-dir", FOLDER,
                            "--episodes", str(profile.test_episodes),
                            "--seed", str(evaluation_seed(seed))]
                runs.append(Run(name, "husky", "ego-graph", env_id, "ego-graph", seed,
                                runs_root / name, [evaluate]))
    maze_blocks = [Cells("reinforce", env_id, tuple(POINTMAZE_METHODS),
                         tuple(range(profile.pointmaze_seeds)))
                   for env_id in profile.pointmaze_envs] + list(profile.pointmaze_cells)
    for block in maze_blocks:
        episodes = (profile.pointmaze_episodes or {})[block.env_id]
        for method, seed in itertools.product(block.methods, block.seeds):
            name = f"{block.learner}__{short_env(block.env_id)}__{method}__s{seed}"
            train = [python, f"{ROOT_DIR}/algos/reinforce.py", "--env-id", block.env_id,
                     "--seed", str(seed), "--total-episodes", str(episodes),
                     "--output-dir", RUNS_DIR, "--run-name", name, "--no-progress",
                     *POINTMAZE_LEARNERS[block.learner], *POINTMAZE_METHODS[method]]
            if method == "cce":
                train += ["--k0", flag(paper.POINTMAZE_K0), "--alpha",
                          flag(paper.POINTMAZE_ALPHA[block.env_id])]
            runs.append(Run(name, "pointmaze", block.learner, block.env_id, method, seed,
                            runs_root / name, [train]))
    return runs


# -- executing runs ---------------------------------------------------------------------------
#: Tokens in :attr:`Run.commands`, resolved where the run executes (:func:`resolve`): the
#: Python that runs the scripts, the repository's root (the driver's checkout, or a Ray
#: worker's copy of it), the run's folder and the folder of all runs (its parent).
PYTHON, ROOT_DIR, FOLDER, RUNS_DIR = "{python}", "{root}", "{folder}", "{runs}"
# How long a run's process group has after SIGTERM before it is killed.
TERMINATE_GRACE_SECONDS = 10.0
# Files a Ray worker sends back larger than this are left out (named in the run's log).
MAX_RETURNED_FILE_BYTES = 64 * 2**20
# What Ray's working_dir leaves out when it ships the code to the workers.
RAY_EXCLUDES = ["/.git/", "/.venv/", "/.venv-cleanrl/", "/results/", "/runs/", "/docs/",
                "/.hypothesis/", "__pycache__/", "*.pt", "events.out.tfevents.*"]


def resolve(command: list[str], *, python: str, root: Path, folder: Path) -> list[str]:
    """``command`` with the tokens of :data:`PYTHON`, :data:`ROOT_DIR`, :data:`FOLDER` and
    :data:`RUNS_DIR` replaced.

    >>> resolve(["{python}", "{root}/algos/ppo.py", "--output-dir", "{runs}", "--run-dir",
    ...          "{folder}"], python="py", root=Path("/repo"), folder=Path("/out/runs/a"))
    ['py', '/repo/algos/ppo.py', '--output-dir', '/out/runs', '--run-dir', '/out/runs/a']
    """
    values = {PYTHON: python, ROOT_DIR: str(root), FOLDER: str(folder),
              RUNS_DIR: str(folder.parent)}
    resolved = []
    for argument in command:
        for token, value in values.items():
            argument = argument.replace(token, value)
        resolved.append(argument)
    return resolved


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


def _call(command: list[str], log: IO[str], cwd: Path, stop: threading.Event | None
          ) -> int | None:
    """Run ``command`` to its end (its exit code) or until ``stop`` is set (``None``).

    The process leads a process group of its own, so that a Ctrl-C at the terminal reaches
    the grid alone, and stopping the grid reaches the run's every process. Any exception
    while waiting (KeyboardInterrupt, Ray's cancellation of the task) stops the run too.
    """
    environment = os.environ | {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                                "PYTHONUNBUFFERED": "1"}
    process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, cwd=cwd,
                               env=environment, start_new_session=True)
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


def _result(run: Run, started: float, *, ok: bool, **extra: Any) -> dict[str, Any]:
    return {"name": run.name, "ok": ok, "seconds": time.time() - started,
            "interrupted": False, "skipped": False} | extra


def _run_commands(run: Run, folder: Path, *, python: str, root: Path,
                  stop: threading.Event | None) -> dict[str, Any]:
    """Run ``run``'s commands in turn in an empty ``folder`` (``log.txt`` takes their output,
    ``error.txt`` why one failed). The result's ``commands`` are the command lines as run."""
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    started = time.time()
    executed: list[list[str]] = []
    with open(folder / "log.txt", "w") as log:
        for command in run.commands:
            command = resolve(command, python=python, root=root, folder=folder)
            executed.append(command)
            log.write("$ " + " ".join(command) + "\n")
            log.flush()
            code = _call(command, log, root, stop)
            if code is None:
                log.write("stopped: the grid was interrupted; the run is not done\n")
                return _result(run, started, ok=False, interrupted=True, commands=executed)
            if code != 0:
                log.flush()
                tail = (folder / "log.txt").read_text().splitlines()[-40:]
                formats.write_error(folder, f"exit code {code}\n" + "\n".join(tail))
                return _result(run, started, ok=False, commands=executed)
    formats.clear_error(folder)
    return _result(run, started, ok=True, commands=executed)


def _finish(run: Run, result: dict[str, Any], **where: Any) -> None:
    """``run.json`` and then, last, ``done`` for a run whose commands all succeeded."""
    formats.write_run_record(run.folder, asdict(run) | {"commands": result["commands"]}
                             | where, result["seconds"])
    formats.mark_done(run.folder)


def execute(run: Run, stop: threading.Event | None = None) -> dict[str, Any]:
    """Run a grid cell's commands in turn in its folder; never raises (the grid goes on).

    A run that was stopped part-way starts again from an empty folder, so no TensorBoard file
    or log of the stopped attempt is mixed into the new one; ``done`` is written last. Once
    ``stop`` is set a run that has not started is skipped (its folder untouched) and one in
    flight is terminated and left not done. Returns ``{"name", "ok", "seconds",
    "interrupted", "skipped", "commands"}``.
    """
    if stop is not None and stop.is_set():
        return _result(run, time.time(), ok=False, skipped=True)
    result = _run_commands(run, run.folder, python=sys.executable, root=ROOT, stop=stop)
    if result["ok"]:
        _finish(run, result)
    return result


def run_local(pending: list[Run], workers: int, report: Callable[[dict], None],
              stop: threading.Event | None = None) -> None:
    # Threads only wait on the runs' subprocesses: one process per worker does the work.
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(execute, run, stop) for run in pending]
        for future in as_completed(futures):
            report(future.result())


def execute_remote(run: Run) -> dict[str, Any]:
    """A run as a Ray task: its commands in a scratch folder of the worker's own, with the
    code from Ray's ``working_dir`` (the task's working directory); returns the run's files
    (``files``: relative name -> bytes) for the driver to write, with where it ran."""
    import ray

    root = Path.cwd()
    with tempfile.TemporaryDirectory(prefix="cce-grid-") as scratch:
        folder = Path(scratch) / run.name
        result = _run_commands(run, folder, python=sys.executable, root=root, stop=None)
        files, left_out = {}, []
        for path in sorted(p for p in folder.rglob("*") if p.is_file()):
            name = path.relative_to(folder).as_posix()
            if path.stat().st_size > MAX_RETURNED_FILE_BYTES:
                left_out.append(f"{name} ({path.stat().st_size} bytes)")
            else:
                files[name] = path.read_bytes()
        if left_out:
            files["log.txt"] = files.get("log.txt", b"") + (
                f"left on the worker (over {MAX_RETURNED_FILE_BYTES} bytes): "
                f"{', '.join(left_out)}\n").encode()
    return result | {"files": files, "worker": {
        "node_id": ray.get_runtime_context().get_node_id(), "host": socket.gethostname(),
        "folder": str(folder)}}


def store_returned(run: Run, result: dict[str, Any]) -> None:
    """Write the files a Ray worker returned into ``run.folder`` on the driver (each
    atomically), then, for a run that succeeded, ``run.json`` and ``done`` last."""
    if run.folder.exists():
        shutil.rmtree(run.folder)
    run.folder.mkdir(parents=True)
    for name, data in result["files"].items():
        target = (run.folder / name).resolve()
        if not target.is_relative_to(run.folder.resolve()):
            raise ValueError(f"a worker returned a file outside the run's folder: {name!r}")
        target.parent.mkdir(parents=True, exist_ok=True)
        formats.atomic_write(target, data)
    if result["ok"]:
        _finish(run, result, worker=result["worker"])


def run_ray(pending: list[Run], address: str | None, workers: int,
            report: Callable[[dict], None], stop: threading.Event | None = None) -> None:
    """Each run as a one-CPU Ray task (:func:`execute_remote`); the driver writes what comes
    back under ``results/``. The code reaches the workers in Ray's ``working_dir`` (this
    checkout, less :data:`RAY_EXCLUDES`); every node needs the project's dependencies
    installed (``pip install -e ".[all]"``), as for any Ray cluster."""
    import ray  # optional extra: pip install -e ".[ray]"

    runtime_env = {"working_dir": str(ROOT), "excludes": RAY_EXCLUDES}
    if address is None:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                 runtime_env=runtime_env)
    else:
        ray.init(address=address, log_to_driver=False, runtime_env=runtime_env)
    try:
        remote_execute = ray.remote(num_cpus=1, max_retries=0)(execute_remote)
        waiting = {remote_execute.remote(run): run for run in pending}
        while waiting:
            if stop is not None and stop.is_set():
                # A cancelled task gets a KeyboardInterrupt, on which _call stops the run's
                # processes; queued tasks never start.
                for reference, run in waiting.items():
                    ray.cancel(reference)
                    report(_result(run, time.time(), ok=False, interrupted=True))
                return
            finished, _ = ray.wait(list(waiting), num_returns=1, timeout=0.5)
            for reference in finished:
                run = waiting.pop(reference)
                try:
                    result = ray.get(reference)
                except ray.exceptions.RayError as error:
                    report(_result(run, time.time(), ok=False, error=str(error)))
                    continue
                store_returned(run, result)
                report({key: value for key, value in result.items() if key != "files"})
    finally:
        ray.shutdown()


def select(runs: Iterable[Run], only: str | None, algos: list[str] | None = None,
           seeds: list[int] | None = None) -> list[Run]:
    return [run for run in runs if (only is None or only in run.name)
            and (algos is None or run.algo in algos) and (seeds is None or run.seed in seeds)]


def expected_outputs(run: Run) -> list[str]:
    """The files a finished ``run`` holds that the report reads: ``run.json``, and
    ``summary.json`` if it trains, ``eval.json`` if it evaluates."""
    scripts = {Path(command[1]).name for command in run.commands if len(command) > 1}
    return (["run.json"] + (["summary.json"] if scripts & {"reinforce.py", "ppo.py", "sac.py"}
                            else []) + (["eval.json"] if "evaluate.py" in scripts else []))


def damage(run: Run) -> list[str]:
    """What is wrong with the files of a ``done`` run (``[]``: every expected output is
    there and parses with its reader in :mod:`cce_experiments.formats`)."""
    readers = {"run.json": formats.load_run_record, "summary.json": formats.load_summary,
               "eval.json": formats.load_evaluation}
    problems = []
    for name in expected_outputs(run):
        try:
            readers[name](run.folder)
        except FileNotFoundError:
            problems.append(f"{name} is missing")
        except formats.UnreadableFileError as error:
            problems.append(f"{name}: {error.reason}")
    return problems


def pending_runs(runs: Iterable[Run],
                 on_damaged: Callable[[Run, list[str]], None] | None = None) -> list[Run]:
    """The runs not yet done, and the done ones whose files do not read back (:func:`damage`;
    ``on_damaged`` hears of each), seed-major: a grid stopped part-way leaves every cell with
    the same seeds done (the build order within a seed)."""
    pending = []
    for run in runs:
        if not formats.is_done(run.folder):
            pending.append(run)
        elif problems := damage(run):
            if on_damaged is not None:
                on_damaged(run, problems)
            pending.append(run)
    return sorted(pending, key=lambda run: run.seed)


def run_samples(run: Run) -> int:
    """The training samples a run can take at most: its ``--total-episodes`` x T."""
    if run.algo == "ego-graph":
        return 0
    train = run.commands[0]
    episodes = int(train[train.index("--total-episodes") + 1])
    return episodes * int(gym_spec_steps(run.env_id))


def gym_spec_steps(env_id: str) -> int:
    import gymnasium as gym

    import cce_envs  # noqa: F401 - registers the ids

    return gym.spec(env_id).max_episode_steps


def print_projection(profile: str, pending: list[Run], workers: int) -> None:
    """Projected training cost of the pending runs, per algorithm, from measured rates."""
    print(f"profile {profile}: {len(pending)} runs to do (an upper bound: runs that reach "
          "goals use fewer samples; evaluation adds ~20 s a run)")
    total_hours = 0.0
    for algo, group in sorted({(run.algo, run.group) for run in pending}):
        runs = [run for run in pending if (run.algo, run.group) == (algo, group)]
        samples = sum(run_samples(run) for run in runs)
        script = Path(runs[0].commands[0][1]).stem  # algos/<script>.py
        rate = SAMPLES_PER_SECOND.get((script, group))
        hours = samples / rate / 3600 if rate else 0.0
        total_hours += hours
        name = algo if group == "husky" else f"{algo} ({group})"
        print(f"  {name:21s} {len(runs):4d} runs {samples:>12,d} samples "
              f"~{hours:7.1f} core-hours" + (f" ({rate:g} samples/s)" if rate else ""))
    print(f"  total ~{total_hours:.1f} core-hours: ~{total_hours / workers:.1f} h on {workers} "
          f"workers, ~{total_hours / 16:.1f} h on 16 (e.g. a Ray cluster, --backend ray)")


@dataclass
class GridOutcome:
    """What one invocation of :func:`run_grid` did."""

    failed: list[str]  # runs whose commands failed (error.txt)
    interrupted: list[str]  # runs stopped part-way, left not done
    not_started: int  # queued runs a stop left out
    stopped_by: str | None  # "SIGINT" or "SIGTERM", or None
    wall_seconds: float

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


def run_grid(profile: str, runs: list[Run], pending: list[Run], *, log_path: Path,
             backend: str, workers: int, ray_address: str | None, command: str
             ) -> GridOutcome:
    """Run ``pending`` (of ``runs``, the selection) on ``backend``, logging the invocation.

    Every invocation is logged in ``grid.json`` (:func:`~cce_experiments.formats.update_grid_log`)
    and rewritten after every run, so that the wall time of a grid that is resumed, or stopped
    by hand, stays known. SIGINT or SIGTERM stops the grid (:func:`stop_on_signals`): no queued
    run starts, the runs in flight are terminated with their every process and left not done
    (the next invocation redoes them), and ``grid.json`` records which, and the signal.
    """
    from tqdm import tqdm

    outcome = GridOutcome(failed=[], interrupted=[], not_started=0, stopped_by=None,
                          wall_seconds=0.0)
    started = time.time()
    log_path.parent.mkdir(parents=True, exist_ok=True)
    invocation = {"id": f"{socket.gethostname()}:{os.getpid()}:{time.time():.3f}",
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
