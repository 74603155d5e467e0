"""The paper's experiment grid: algorithms x terrains x trajectory methods x seeds.

    python examples/reproduce.py --profile quick            # REINFORCE, both terrains, 5 seeds
    python examples/reproduce.py --profile full             # arrival reward: REINFORCE/PPO
                                                            # 10 seeds, SAC 5; paper-reward control
    python examples/reproduce.py --profile quick --backend ray [--ray-address auto]
    python examples/report.py                               # full: docs/results.md, figures
    python examples/report.py --profile quick               # docs/quick/results.md

Every run trains with one of the single-file scripts in ``algos/`` at the paper's budget
(150 episodes x 400 steps on the Husky) and is then evaluated on held-out terrain by
``examples/evaluate.py`` (100 test episodes, the paper's count). The Ego-graph planner is
evaluated on the same test episodes without training. PointMaze Medium/Large runs train
REINFORCE with the paper's PointMaze settings (learning curves only, as in the paper).

Runs go to ``results/<profile>/runs/<run name>/`` (the training script's summary, scalars,
args and policy; ``eval.json``; ``log.txt`` with everything the run printed). A finished run
(its ``done`` file exists) is skipped when the grid is started again, and one stopped
part-way is started again from an empty folder; a crashed run is reported at the end
(``error.txt`` holds its log tail) and does not stop the others.

Backends: ``local`` (default) runs one process per core with concurrent.futures; ``ray``
sends each run to a Ray cluster as a one-CPU task (``ray.init()`` starts a local cluster
unless ``--ray-address`` names one; every node needs this repository and its ``.venv`` at
the same path, e.g. on a shared file system).
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"

# The paper's baselines and CCE (Table II of its appendix). Max-entropy coefficient: the
# paper gives none; 0.01 is the usual choice for a Gaussian policy's entropy bonus.
MAX_ENTROPY_COEF = 0.01


def trajectory_methods(short: int, long: int) -> dict[str, list[str]]:
    """The paper's four trajectory schemes: fixed short, fixed long, fixed long + max
    entropy, and CCE (its k0 and alpha are added per env)."""
    def fixed(length: int) -> list[str]:
        return ["--trajectory", "fixed", "--fixed-length", str(length)]

    return {f"fixed-{short}": fixed(short), f"fixed-{long}": fixed(long),
            f"fixed-{long}-maxent": [*fixed(long), "--ent-coef", str(MAX_ENTROPY_COEF)],
            "cce": ["--trajectory", "cce"]}


HUSKY_METHODS = trajectory_methods(200, 300)
# Each terrain under the arrival reward (the grid's main cells: the paper's reward pays more
# for parking half-way than for arriving, DESIGN/issue 9) and the paper's reward (a control).
HUSKY_K0 = {"cce/HuskyEven-v0": "180", "cce/HuskyUneven-v0": "200",
            "cce/HuskyEvenArrival-v0": "180", "cce/HuskyUnevenArrival-v0": "200"}
ARRIVAL_ENVS = ("cce/HuskyEvenArrival-v0", "cce/HuskyUnevenArrival-v0")
PAPER_REWARD_ENVS = ("cce/HuskyEven-v0", "cce/HuskyUneven-v0")
HUSKY_ALPHA = "3200"
HUSKY_LEARNING_RATE = {"reinforce": "1e-4", "ppo": "5e-4", "sac": "3e-4"}
# The paper's Husky settings (Table II and SIII): the scripts' defaults are chosen to work on
# a user's own env, so the grid passes the paper's explicitly. The network is 64-128-512-128-64
# ReLU; CCE measures the entropy from 0 (eq. 5 exactly). REINFORCE's estimator is
# reward-to-go, not eq. 2 (DESIGN: offer both, choose by measurement): the arrival reward pays
# at the goal only, which eq. 2 cannot credit, and at lr 1e-4 eq. 2 moved K_c by < 10 steps in
# 150 episodes where reward-to-go moved it by 40-100 (README, "Learning evidence").
PAPER_NETWORK = ["--hidden-sizes", "64", "128", "512", "128", "64", "--activation", "relu"]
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
POINTMAZE_METHODS = trajectory_methods(100, 280)
POINTMAZE_K0 = "100"
POINTMAZE_ALPHA = {"cce/PointMazeMedium-v0": "50000", "cce/PointMazeLarge-v0": "100000"}
# The paper does not state PointMaze's episode count; these fit the quick profile's time.
POINTMAZE_EPISODES = {"cce/PointMazeMedium-v0": 100, "cce/PointMazeLarge-v0": 30}
# Training samples per second per run, one thread, measured on this 2-core machine, for
# --dry-run's projection. Husky, at the paper's settings on HuskyEven: REINFORCE and PPO, the
# scripts' own SPS while two other runs shared the cores; SAC, per CPU second
# (benchmarks/sac_speed.py --husky). PointMaze: the median SPS of the grid's 40 PointMaze
# runs, two at a time (their summary.json).
SAMPLES_PER_SECOND = {("reinforce", "husky"): 550.0, ("ppo", "husky"): 450.0,
                      ("sac", "husky"): 39.4, ("reinforce", "pointmaze"): 1450.0}
# How grid.json writes an invocation's start and end (report.py reads them back).
TIMESTAMP_FORMAT = "%Y-%m-%d %H:%M:%S"
# PointMaze: lr 0.01 and a 256-256 Gaussian policy (paper appendix). The reward is 1 at the
# goal only, so REINFORCE needs the reward-to-go estimator: eq. 2 credits an action with its
# own immediate reward, which is 0 for every action but the last.
POINTMAZE_FLAGS = ["--learning-rate", "0.01", "--hidden-sizes", "256", "256",
                   "--estimator", "reward-to-go"]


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
class Profile:
    algos: tuple[str, ...]
    husky_envs: tuple[str, ...]
    seeds: int
    test_episodes: int
    algo_seeds: dict[str, int] | None = None  # per-algorithm seed counts (default: seeds)
    control_envs: tuple[str, ...] = ()  # the paper's reward: REINFORCE only, control_seeds
    control_seeds: int = 5
    husky_episodes: int = 150
    pointmaze_envs: tuple[str, ...] = ()
    pointmaze_seeds: int = 5
    pointmaze_episodes: dict[str, int] | None = None
    ego_graph: bool = True
    methods: tuple[str, ...] = tuple(HUSKY_METHODS)  # Husky trajectory methods to run
    learning_rate: str | None = None  # overrides the paper's per-algorithm learning rate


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
                    pointmaze_episodes=POINTMAZE_EPISODES),
}


def short_env(env_id: str) -> str:
    return env_id.split("/")[-1].removesuffix("-v0")


def evaluation_seed(seed: int) -> int:
    """Test episodes depend on the run's seed only: every method meets the same ones."""
    return 10_000 + seed


def build_runs(profile_name: str, results: Path = RESULTS) -> list[Run]:
    profile = PROFILES[profile_name]
    runs_root = results / profile_name / "runs"
    python = sys.executable
    runs = []
    cells = [(algo, env_id, (profile.algo_seeds or {}).get(algo, profile.seeds))
             for algo in profile.algos for env_id in profile.husky_envs]
    cells += [("reinforce", env_id, profile.control_seeds) for env_id in profile.control_envs]
    for algo, env_id, seeds in cells:
        learning_rate = profile.learning_rate or HUSKY_LEARNING_RATE[algo]
        for method in profile.methods:
            flags = HUSKY_METHODS[method]
            for seed in range(seeds):
                name = f"{algo}__{short_env(env_id)}__{method}__s{seed}"
                folder = runs_root / name
                train = [python, str(ROOT / "algos" / f"{algo}.py"), "--env-id", env_id,
                         "--seed", str(seed), "--total-episodes", str(profile.husky_episodes),
                         "--learning-rate", learning_rate, "--save-model",
                         "--output-dir", str(runs_root), "--run-name", name,
                         "--no-progress", *HUSKY_PAPER_FLAGS[algo], *flags]
                if method == "cce":
                    train += ["--k0", HUSKY_K0[env_id], "--alpha", HUSKY_ALPHA]
                evaluate = [python, str(ROOT / "examples" / "evaluate.py"),
                            "--run-dir", str(folder), "--episodes",
                            str(profile.test_episodes), "--seed", str(evaluation_seed(seed))]
                runs.append(Run(name, "husky", algo, env_id, method, seed, folder,
                                [train, evaluate]))
    if profile.ego_graph:
        for env_id in profile.husky_envs:
            for seed in range(profile.seeds):
                name = f"ego-graph__{short_env(env_id)}__ego-graph__s{seed}"
                evaluate = [python, str(ROOT / "examples" / "evaluate.py"),
                            "--planner", "ego-graph", "--env-id", env_id,
                            "--output-dir", str(runs_root / name),
                            "--episodes", str(profile.test_episodes),
                            "--seed", str(evaluation_seed(seed))]
                runs.append(Run(name, "husky", "ego-graph", env_id, "ego-graph", seed,
                                runs_root / name, [evaluate]))
    for env_id in profile.pointmaze_envs:
        episodes = (profile.pointmaze_episodes or {})[env_id]
        for method, flags in POINTMAZE_METHODS.items():
            for seed in range(profile.pointmaze_seeds):
                name = f"reinforce__{short_env(env_id)}__{method}__s{seed}"
                train = [python, str(ROOT / "algos" / "reinforce.py"), "--env-id", env_id,
                         "--seed", str(seed), "--total-episodes", str(episodes),
                         "--output-dir", str(runs_root), "--run-name", name, "--no-progress",
                         *POINTMAZE_FLAGS, *flags]
                if method == "cce":
                    train += ["--k0", POINTMAZE_K0, "--alpha", POINTMAZE_ALPHA[env_id]]
                runs.append(Run(name, "pointmaze", "reinforce", env_id, method, seed,
                                runs_root / name, [train]))
    return runs


def execute(run: Run) -> dict:
    """Run a grid cell's commands in turn; never raises (the grid goes on). A run that was
    stopped part-way starts again from an empty folder, so no TensorBoard file or log of the
    stopped attempt is mixed into the new one."""
    folder = run.folder
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    started = time.time()
    environment = os.environ | {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                                "PYTHONUNBUFFERED": "1"}
    with open(folder / "log.txt", "w") as log:
        for command in run.commands:
            log.write("$ " + " ".join(command) + "\n")
            log.flush()
            code = subprocess.call(command, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT,
                                   env=environment)
            if code != 0:
                tail = (folder / "log.txt").read_text().splitlines()[-40:]
                (folder / "error.txt").write_text(f"exit code {code}\n" + "\n".join(tail))
                return {"name": run.name, "ok": False, "seconds": time.time() - started}
    (folder / "error.txt").unlink(missing_ok=True)
    (folder / "run.json").write_text(json.dumps(
        {key: str(value) if key == "folder" else value for key, value in asdict(run).items()}
        | {"seconds": time.time() - started}, indent=2))
    (folder / "done").touch()
    return {"name": run.name, "ok": True, "seconds": time.time() - started}


def run_local(pending: list[Run], workers: int, report: Callable[[dict], None]) -> None:
    # Threads only wait on the runs' subprocesses: one process per worker does the work.
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(execute, run) for run in pending]
        for future in as_completed(futures):
            report(future.result())


def run_ray(pending: list[Run], address: str | None, workers: int,
            report: Callable[[dict], None]) -> None:
    import ray  # optional extra: pip install -e ".[ray]"

    if address is None:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    else:
        ray.init(address=address, log_to_driver=False)
    try:
        remote_execute = ray.remote(num_cpus=1)(execute)
        waiting = [remote_execute.remote(run) for run in pending]
        while waiting:
            finished, waiting = ray.wait(waiting, num_returns=1)
            report(ray.get(finished[0]))
    finally:
        ray.shutdown()


def select(runs: Iterable[Run], only: str | None, algos: list[str] | None = None,
           seeds: list[int] | None = None) -> list[Run]:
    return [run for run in runs if (only is None or only in run.name)
            and (algos is None or run.algo in algos) and (seeds is None or run.seed in seeds)]


def pending_runs(runs: Iterable[Run]) -> list[Run]:
    """The runs not yet done, seed-major: a grid stopped part-way leaves every cell with the
    same seeds done (the build order within a seed)."""
    return sorted((run for run in runs if not (run.folder / "done").exists()),
                  key=lambda run: run.seed)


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
        rate = SAMPLES_PER_SECOND.get((algo, group))
        hours = samples / rate / 3600 if rate else 0.0
        total_hours += hours
        name = algo if group == "husky" else f"{algo} ({group})"
        print(f"  {name:21s} {len(runs):4d} runs {samples:>12,d} samples "
              f"~{hours:7.1f} core-hours" + (f" ({rate:g} samples/s)" if rate else ""))
    print(f"  total ~{total_hours:.1f} core-hours: ~{total_hours / workers:.1f} h on {workers} "
          f"workers, ~{total_hours / 16:.1f} h on 16 (e.g. a Ray cluster, --backend ray)")


def update_grid_log(log_path: Path, profile: str, invocation: dict) -> None:
    """Write ``invocation`` into ``grid.json``, keeping every other invocation's entry.

    The file is re-read under an exclusive lock on every write, so grids started side by side
    on one machine (say ``--only PointMaze`` next to ``--algos sac``) log both."""
    with open(log_path, "a+") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        handle.seek(0)
        text = handle.read()
        invocations = json.loads(text)["invocations"] if text.strip() else []
        for index, entry in enumerate(invocations):
            if entry.get("id") == invocation["id"]:
                invocations[index] = invocation
                break
        else:
            invocations.append(invocation)
        handle.seek(0)
        handle.truncate()
        handle.write(json.dumps({"profile": profile, "invocations": invocations}, indent=2))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 2)[2])
    parser.add_argument("--profile", choices=sorted(PROFILES), default="quick")
    parser.add_argument("--backend", choices=["local", "ray"], default="local")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="parallel runs (default: one per core)")
    parser.add_argument("--ray-address", default=None,
                        help="an existing Ray cluster ('auto'); default: start a local one")
    parser.add_argument("--only", default=None,
                        help="run only the cells whose name contains this text")
    parser.add_argument("--algos", nargs="+", default=None,
                        choices=["reinforce", "ppo", "sac", "ego-graph"],
                        help="run only these algorithms' cells (default: all the profile's)")
    parser.add_argument("--seeds", nargs="+", type=int, default=None,
                        help="run only these seeds (default: all the profile's)")
    parser.add_argument("--list", action="store_true", help="print the runs and exit")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the runs still to do and their projected cost per "
                             "algorithm (core-hours, and hours on --workers workers), and exit")
    parser.add_argument("--results-dir", type=Path, default=RESULTS,
                        help="where results/<profile>/ goes (default: the repo's results/)")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")

    runs = select(build_runs(args.profile, args.results_dir), args.only, args.algos, args.seeds)
    if args.list:
        for run in runs:
            print(run.name)
        return 0
    pending = pending_runs(runs)
    if args.dry_run:
        print_projection(args.profile, pending, args.workers)
        return 0
    print(f"profile {args.profile}: {len(runs)} runs, {len(runs) - len(pending)} already "
          f"done, {len(pending)} to run on {args.workers} workers ({args.backend})")
    failures: list[str] = []
    started = time.time()
    # Every invocation is logged, and rewritten after every run, so that the wall time of
    # a grid that is resumed, or stopped by hand, stays known.
    log_path = args.results_dir / args.profile / "grid.json"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    invocation = {"id": f"{socket.gethostname()}:{os.getpid()}:{time.time():.3f}",
                  "runs": len(runs), "ran": 0, "to_run": len(pending), "failed": failures,
                  "wall_seconds": 0.0, "workers": args.workers, "backend": args.backend,
                  "cpus": os.cpu_count(), "finished": None,
                  "command": " ".join(["python", "examples/reproduce.py",
                                       *(sys.argv[1:] if argv is None else argv)]),
                  "started": time.strftime(TIMESTAMP_FORMAT)}

    def write_log(finished: bool = False) -> None:
        invocation["wall_seconds"] = time.time() - started
        if finished:
            invocation["finished"] = time.strftime(TIMESTAMP_FORMAT)
        update_grid_log(log_path, args.profile, invocation)

    write_log()
    with tqdm(total=len(pending), unit="run", dynamic_ncols=True) as bar:
        def report(result: dict) -> None:
            if not result["ok"]:
                failures.append(result["name"])
            invocation["ran"] += 1
            write_log()
            bar.set_postfix_str(f"last {result['name']} {result['seconds']:.0f}s "
                                f"failed {len(failures)}")
            bar.update()

        if args.backend == "local":
            run_local(pending, args.workers, report)
        else:
            run_ray(pending, args.ray_address, args.workers, report)
    write_log(finished=True)
    wall = invocation["wall_seconds"]
    print(f"done in {wall / 60:.1f} min: {len(pending) - len(failures)} ran, "
          f"{len(failures)} failed")
    for name in failures:
        print(f"  FAILED {name}: see {args.results_dir / args.profile / 'runs' / name}"
              "/error.txt")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
