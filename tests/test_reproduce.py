"""The experiment grid runner: end to end on the 2-run micro profile, resumable, crash
tolerant, on the local and the Ray backend."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cce_experiments import grid as experiment_grid
from cce_experiments import paper, plan
from cce_experiments.formats import update_grid_log
from cce_experiments.plan import cli_number
from tests.scripts import script

ROOT = Path(__file__).resolve().parent.parent
reproduce = script("examples/reproduce.py")


def grid(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "examples/reproduce.py", *arguments],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)


@pytest.mark.slow
def test_micro_grid_runs_end_to_end_and_resumes(tmp_path):
    first = grid("--profile", "micro", "--results-dir", str(tmp_path))
    assert first.returncode == 0, first.stdout + first.stderr
    runs = sorted((tmp_path / "micro" / "runs").iterdir())
    assert [r.name for r in runs] == ["reinforce__HuskyEven__cce__s0",
                                      "reinforce__HuskyEven__fixed-300__s0"]
    for run in runs:
        for name in ("done", "summary.json", "policy.pt", "args.json", "eval.json", "run.json",
                     "log.txt"):
            assert (run / name).exists(), f"{run.name} lacks {name}"
        assert json.loads((run / "eval.json").read_text())["metrics"]["episodes"] == 2
        assert json.loads((run / "summary.json").read_text())["episodes"] == 2
    second = grid("--profile", "micro", "--results-dir", str(tmp_path))
    assert second.returncode == 0
    assert "2 already done, 0 to run" in second.stdout
    log = json.loads((tmp_path / "micro" / "grid.json").read_text())
    assert [i["ran"] for i in log["invocations"]] == [2, 0]
    assert all(i["finished"] is not None and i["wall_seconds"] > 0 for i in log["invocations"])


@pytest.mark.slow
def test_ray_backend_runs_the_grid_on_a_local_two_worker_cluster(tmp_path):
    pytest.importorskip("ray")
    result = grid("--profile", "micro", "--backend", "ray", "--workers", "2",
                  "--results-dir", str(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 ran, 0 failed" in result.stdout
    assert all((run / "done").exists() for run in (tmp_path / "micro" / "runs").iterdir())


def test_a_crashed_run_is_reported_and_does_not_stop_the_others(tmp_path):
    ok = plan.Run("ok", "husky", "x", "cce/HuskyEven-v0", "cce", 0, tmp_path / "ok",
                       [[sys.executable, "-c", "print('fine')"]])
    crash = plan.Run("crash", "husky", "x", "cce/HuskyEven-v0", "cce", 0,
                          tmp_path / "crash",
                          [[sys.executable, "-c", "raise SystemExit('boom')"],
                           [sys.executable, "-c", "open('never', 'w')"]])
    results = []
    experiment_grid.run_local([crash, ok], workers=2, report=results.append)
    assert sorted((r["name"], r["ok"]) for r in results) == [("crash", False), ("ok", True)]
    assert "boom" in (tmp_path / "crash" / "error.txt").read_text()
    assert not (tmp_path / "crash" / "done").exists()
    assert (tmp_path / "ok" / "done").exists()
    assert not (ROOT / "never").exists()  # the crashed run's later commands did not run


def test_a_run_stopped_part_way_starts_again_from_an_empty_folder(tmp_path):
    folder = tmp_path / "stopped"
    folder.mkdir()
    (folder / "events.out.tfevents.stale").write_text("the stopped attempt's scalars")
    run = plan.Run("stopped", "husky", "x", "cce/HuskyEven-v0", "cce", 0, folder,
                        [[sys.executable, "-c", "print('again')"]])
    assert experiment_grid.execute(run)["ok"]
    assert sorted(p.name for p in folder.iterdir()) == ["done", "log.txt", "run.json"]


def test_profiles_hold_the_papers_grid():
    quick = plan.build_runs("quick", Path("/tmp/unused"))
    husky = [r for r in quick if r.group == "husky" and r.algo == "reinforce"]
    assert len(husky) == 2 * 4 * 5  # terrains x methods x seeds
    assert {r.method for r in husky} == {"fixed-200", "fixed-300", "fixed-300-maxent", "cce"}
    cce_uneven = next(r for r in husky if r.method == "cce" and "Uneven" in r.env_id)
    train = cce_uneven.commands[0]
    assert train[train.index("--k0") + 1] == "200"
    assert train[train.index("--total-episodes") + 1] == "150"
    assert len([r for r in quick if r.group == "pointmaze"]) == 2 * 4 * 5
    assert len([r for r in quick if r.algo == "ego-graph"]) == 2 * 5
    diagnostic = plan.build_runs("diagnostic", Path("/tmp/unused"))
    assert {r.method for r in diagnostic} == {"fixed-300", "cce"}
    assert all(r.commands[0][r.commands[0].index("--learning-rate") + 1] == "1e-3"
               for r in diagnostic)
    full = plan.build_runs("full", Path("/tmp/unused"))
    assert {r.algo for r in full if r.group == "husky"} == {"reinforce", "ppo", "sac",
                                                            "ego-graph", "reinforce-defaults"}


def test_bad_arguments_exit_with_a_message():
    result = grid("--profile", "micro", "--workers", "0")
    assert result.returncode == 2
    assert "--workers must be >= 1, got 0" in result.stderr
    assert grid("--profile", "nope").returncode == 2


def flag_value(command: list[str], flag: str) -> str:
    return command[command.index(flag) + 1]


def test_grid_passes_the_papers_settings_explicitly():
    """The scripts' defaults are generic; the grid must not rely on them for the paper's."""
    runs = plan.build_runs("full")
    for run in runs:
        if run.algo == "ego-graph":
            continue
        train = run.commands[0]
        if run.algo == "reinforce-defaults":  # the script's own settings: none is passed
            assert not {"--activation", "--hidden-sizes", "--learning-rate",
                        "--entropy-floor"} & set(train)
            episodes = (paper.EPISODES if run.group == "husky"
                        else plan.POINTMAZE_EPISODES[run.env_id])
            assert flag_value(train, "--total-episodes") == str(episodes)
            if run.group == "husky" and plan.cce_alpha(run.method) is not None:
                assert flag_value(train, "--alpha") == str(plan.cce_alpha(run.method))
        elif run.group == "husky":
            assert flag_value(train, "--activation") == "relu"
            widths = train[train.index("--hidden-sizes") + 1:][:5]
            assert widths == ["64", "128", "512", "128", "64"]
            assert flag_value(train, "--learning-rate") == cli_number(paper.LEARNING_RATE[run.algo])
            if run.algo == "reinforce":
                assert flag_value(train, "--estimator") == "reward-to-go"
            if run.method == "cce" and run.algo != "sac":
                assert flag_value(train, "--entropy-floor") == "0"
        else:  # a goal-only reward: eq. 2 would give every action but the last zero weight
            assert flag_value(train, "--estimator") == "reward-to-go"


def test_dry_run_projects_the_cost_per_algorithm(tmp_path, capsys):
    assert reproduce.main(["--profile", "full", "--dry-run", "--workers", "4",
                           "--results-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    # 300 of the paper's grid, 270 pre-registered beside it (230 on the Husky, 40 on PointMaze)
    assert "profile full: 570 runs to do" in out
    sac = next(line for line in out.splitlines() if line.strip().startswith("sac"))
    # 40 SAC runs (2 terrains x 4 methods x 5 seeds) x 150 episodes x 400 steps at the
    # measured rate.
    hours = 40 * 150 * 400 / experiment_grid.SAMPLES_PER_SECOND["sac", "husky"] / 3600
    assert "2,400,000 samples" in sac and f"~{hours:7.1f} core-hours" in sac
    assert "on 4 workers" in out
    assert not (tmp_path / "full").exists()  # a dry run writes nothing


def test_full_profile_is_the_replication_grid():
    """Arrival reward for every algorithm (10 seeds, SAC 5), REINFORCE under the paper's
    reward as the control (5 seeds), each with the paper's four trajectory methods."""
    runs = [run for run in plan.build_runs("full") if run.group == "husky"
            and run.algo != "ego-graph" and run.method in plan.HUSKY_METHODS
            and not (run.algo == "ppo" and run.seed >= 10) and run.algo != "reinforce-defaults"]
    cells: dict[tuple[str, str], set[int]] = {}
    for run in runs:
        cells.setdefault((run.algo, run.env_id), set()).add(run.seed)
        assert run.method in plan.HUSKY_METHODS
    assert cells == {
        **{(algo, env): set(range(10)) for algo in ("reinforce", "ppo")
           for env in plan.ARRIVAL_ENVS},
        **{("sac", env): set(range(5)) for env in plan.ARRIVAL_ENVS},
        **{("reinforce", env): set(range(5)) for env in plan.PAPER_REWARD_ENVS},
    }
    assert len(runs) == 4 * (2 * 10 * 2 + 5 * 2 + 5 * 2)


def test_the_full_profile_holds_the_pre_registered_cells():
    """docs/preregistration-round3.md: 230 Husky runs and 40 PointMaze runs, each cell's
    methods and seeds."""
    cells: dict[tuple[str, str, str], set[int]] = {}
    for run in plan.build_runs("full"):
        cells.setdefault((run.algo, plan.short_env(run.env_id), run.method),
                         set()).add(run.seed)
    even, uneven = "HuskyEvenArrival", "HuskyUnevenArrival"
    paper_four = ("fixed-200", "fixed-300", "fixed-300-maxent", "cce")
    alphas = ("cce-alpha400", "cce-alpha800", "cce-alpha1600")
    expected = {("reinforce-defaults", env, method): set(range(10)) for env in (even, uneven)
                for method in (*paper_four, "fixed-400")}
    expected |= {("reinforce-defaults", even, method): set(range(10)) for method in alphas}
    expected |= {("ppo", even, "fixed-400"): set(range(10)),
                 ("ppo", uneven, "fixed-400"): set(range(20))}
    expected |= {("ppo", uneven, method): set(range(10)) for method in alphas}
    expected |= {("ppo", uneven, method): set(range(20)) for method in paper_four}
    # PPO uneven seeds 0-9 of the paper's four methods are the paper's grid's
    husky = sum(len(seeds) for seeds in expected.values()) - 4 * 10
    assert husky == 230
    expected |= {("reinforce-defaults", maze, method): set(range(5))
                 for maze in ("PointMazeMedium", "PointMazeLarge")
                 for method in ("fixed-100", "fixed-280", "fixed-280-maxent", "cce")}
    assert {key: cells[key] for key in expected} == expected
    new = {key for key in cells if key[0] == "reinforce-defaults" or key[2] in
           ("fixed-400", *alphas)}
    assert new <= set(expected)
    fixed_t = next(run for run in plan.build_runs("full")
                   if run.name == "ppo__HuskyUnevenArrival__fixed-400__s0")
    assert flag_value(fixed_t.commands[0], "--fixed-length") == str(paper.HUSKY_T) == "400"


def test_algos_and_only_select_cells_and_pending_runs_go_seed_major(tmp_path, capsys):
    assert reproduce.main(["--profile", "full", "--algos", "ppo", "ego-graph", "--only",
                           "Husky", "--list", "--results-dir", str(tmp_path)]) == 0
    names = capsys.readouterr().out.split()
    assert names and all(name.startswith(("ppo__Husky", "ego-graph__Husky")) for name in names)
    # PPO: 80 runs of the paper's grid; pre-registered: fixed 400 (10 + 20), uneven seeds
    # 10-19 of the four methods (40), alphas (30). Ego-graph: 20.
    assert len(names) == 80 + 30 + 40 + 30 + 20
    with pytest.raises(SystemExit):
        reproduce.main(["--profile", "full", "--algos", "dqn"])
    assert reproduce.main(["--profile", "full", "--algos", "sac", "--seeds", "1", "3", "--list",
                           "--results-dir", str(tmp_path)]) == 0
    names = capsys.readouterr().out.split()
    assert len(names) == 2 * 4 * 2 and all(name.endswith(("__s1", "__s3")) for name in names)
    runs = plan.build_runs("full", tmp_path)
    # A finished run: the committed files of the same cell.
    shutil.copytree(ROOT / "results" / "full" / "runs" / runs[0].name, runs[0].folder)
    pending = experiment_grid.pending_runs(runs)
    assert runs[0] not in pending and len(pending) == len(runs) - 1
    seeds = [run.seed for run in pending]
    assert seeds == sorted(seeds)
    assert {run.algo for run in pending if run.seed == 0} == {
        "reinforce", "ppo", "sac", "ego-graph", "reinforce-defaults"}


def test_grids_started_side_by_side_both_stay_in_the_grid_log(tmp_path):
    log_path = tmp_path / "grid.json"
    first = {"id": "a", "ran": 0}
    second = {"id": "b", "ran": 0}
    update_grid_log(log_path, "full", first)
    update_grid_log(log_path, "full", second)
    first["ran"] = 3  # the first grid finishes a run after the second one started
    update_grid_log(log_path, "full", first)
    log = json.loads(log_path.read_text())
    assert log["profile"] == "full"
    assert log["invocations"] == [{"id": "a", "ran": 3}, {"id": "b", "ran": 0}]
