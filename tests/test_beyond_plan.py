"""The round beyond the paper's tasks, as planned: its cells, the commands of each run kind,
what a finished run must hold, and the dry-run's projection (docs/preregistration-beyond-the-
paper.md is the registration these check)."""

from __future__ import annotations

import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from cce_experiments import formats, grid, paper, plan
from cce_wrappers import schedule_for_horizon
from tests.scripts import script
from tests.test_algos import ROOT, subprocess_env
from tests.test_beyond_page import write_run

reproduce = script("examples/reproduce.py")
PROFILE = plan.BEYOND_PROFILE


def runs() -> list[plan.Run]:
    return plan.build_runs(PROFILE, Path("/tmp/unused"))


def flag(command: list[str], name: str) -> str:
    return command[command.index(name) + 1]


def test_the_round_has_the_registered_cells():
    cells = Counter((run.algo, run.env_id, run.method) for run in runs())
    seeds = {(algo, env): set() for algo, env, _ in cells}
    for run in runs():
        seeds[run.algo, run.env_id].add(run.seed)
    ten, five = set(range(10)), set(range(5))
    assert seeds == {
        ("sb3-ppo", "cce/DoorKey5x5Flat-v0"): ten, ("ppo-8-envs", "cce/DoorKey5x5Flat-v0"): ten,
        ("sb3-ppo", "MountainCarContinuous-v0"): ten, ("ppo", "MountainCarContinuous-v0"): ten,
        ("sb3-sac", "MountainCarContinuous-v0"): five, ("sac", "MountainCarContinuous-v0"): five,
        ("ppo", "gymnasium_robotics:PointMaze_UMaze-v3"): ten,
        ("sac", "gymnasium_robotics:PointMaze_UMaze-v3"): five,
        ("ppo-cleanrl-settings", "shimmy:dm_control/cartpole-swingup_sparse-v0"): five,
        ("actor-critic", "cce/GridWorld5x5-v0"): ten,
        ("reinforce-defaults", "cce/HuskyEvenArrival-v0"): ten,
        ("reinforce-defaults", "cce/HuskyUnevenArrival-v0"): ten,
        ("ppo", "cce/HuskyUnevenArrival-v0"): ten,
    }
    methods = {}
    for algo, env, method in cells:
        methods.setdefault((algo, env), set()).add(method)
    assert methods["sb3-ppo", "cce/DoorKey5x5Flat-v0"] == {"cce", "fixed-128", "random",
                                                           "fixed-128-maxent"}
    assert methods["sac", "MountainCarContinuous-v0"] == {"cce", "fixed-1", "random",
                                                          "fixed-1-maxent"}
    assert methods["ppo-cleanrl-settings", "shimmy:dm_control/cartpole-swingup_sparse-v0"] == {
        "cce", "fixed-2048"}
    assert methods["actor-critic", "cce/GridWorld5x5-v0"] == {"cce", "fixed-4", "fixed-20",
                                                              "random"}
    assert methods["reinforce-defaults", "cce/HuskyEvenArrival-v0"] == {"fixed-180"}
    assert methods["reinforce-defaults", "cce/HuskyUnevenArrival-v0"] == {"fixed-180", "random"}
    assert methods["ppo", "cce/HuskyUnevenArrival-v0"] == {"random"}
    assert len(runs()) == 350 and len({run.name for run in runs()}) == 350


def test_every_env_of_the_round_is_found_by_its_id_alone_in_a_fresh_interpreter():
    """As a run's script finds it: nothing imported but what the id's ``module:`` prefix (or
    its ``cce/`` namespace) names. DeepMind Control's ids exist only once Shimmy is imported."""
    ids = sorted({run.env_id for run in runs()})
    code = ("import sys, gymnasium as gym\nfrom cce_experiments.formats import env_name\n"
            "for env_id in sys.argv[1:]:\n    gym.spec(env_name(env_id))")
    result = subprocess.run([sys.executable, "-c", code, *ids], capture_output=True, text=True,
                            env=subprocess_env(), timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-2000:]


def test_cce_takes_k0_and_alpha_by_the_rule_except_the_papers_gridworld():
    for run in runs():
        if run.method != "cce":
            continue
        train = run.commands[0]
        env = next(e for e in plan.BEYOND_ENVS.values() if e.env_id == run.env_id)
        expected = ((paper.GRIDWORLD_K0, paper.GRIDWORLD_ALPHA) if env.short == "GridWorld5x5"
                    else schedule_for_horizon(env.horizon))
        assert (int(flag(train, "--k0")), int(flag(train, "--alpha"))) == expected, run.name


def test_our_scripts_span_episodes_beyond_the_husky_and_keep_algorithm_1_on_it():
    for run in runs():
        train = run.commands[0]
        if run.group == "husky":
            assert "--no-boundary-at-episode-end" not in train
            assert flag(train, "--total-episodes") == "150"
        elif "sb3_train.py" in train[1]:
            assert flag(train, "--eval-seed") == str(10_000 + run.seed)
            assert len(run.commands) == 1  # it evaluates itself
        else:
            assert train[-1] == "--no-boundary-at-episode-end"
        if run.method == "random":
            assert {"--random-law", "geometric"} <= set(train)


def test_each_run_kind_has_its_budget_evaluation_and_flags():
    by_name = {run.name: run for run in runs()}
    doorkey = by_name["ppo-8-envs__DoorKey5x5__fixed-128-maxent__s3"]
    train, evaluate = doorkey.commands
    assert train[1:3] == ["-m", "algos.ppo"] and flag(train, "--num-envs") == "8"
    assert flag(train, "--total-timesteps") == "100000" and "--save-model" in train
    assert (flag(train, "--fixed-length"), flag(train, "--ent-coef")) == ("128", "0.01")
    assert evaluate[1].endswith("examples/evaluate.py")
    assert (flag(evaluate, "--episodes"), flag(evaluate, "--seed")) == ("50", "10003")
    maze = by_name["sac__PointMazeUMaze__random__s4"].commands[0]
    assert flag(maze, "--total-timesteps") == "30000" and "--flatten-obs" in maze
    assert flag(maze, "--env-kwargs") == '{"continuing_task": false}'
    cartpole = by_name["ppo-cleanrl-settings__CartpoleSwingupSparse__fixed-2048__s0"]
    train = cartpole.commands[0]
    assert flag(train, "--total-timesteps") == "500000"  # the pre-registered cut
    assert flag(train, "--max-episode-steps") == "1000" and "--anneal-lr" in train
    car_sac = by_name["sb3-sac__MountainCarContinuous__fixed-32__s0"].commands[0]
    assert flag(car_sac, "--total-timesteps") == "50000"
    assert flag(car_sac, "--method") == "fixed" and flag(car_sac, "--fixed-length") == "32"
    grid_run = by_name["actor-critic__GridWorld5x5__fixed-20__s9"]
    assert len(grid_run.commands) == 1 and flag(grid_run.commands[0], "--total-episodes") == \
        "350"
    husky = by_name["ppo__HuskyUnevenArrival__random__s0"].commands[0]
    assert flag(husky, "--learning-rate") == "5e-4"  # the grid's PPO, the paper's settings


def test_a_finished_run_must_hold_what_its_kind_writes():
    by_name = {run.name: run for run in runs()}
    assert plan.expected_outputs(by_name["actor-critic__GridWorld5x5__cce__s0"]) == [
        "run.json", "summary.json"]
    for name in ("sb3-ppo__DoorKey5x5__cce__s0", "reinforce-defaults__HuskyEvenArrival__"
                 "fixed-180__s0", "ppo__PointMazeUMaze__cce__s0"):
        assert plan.expected_outputs(by_name[name]) == ["run.json", "summary.json", "eval.json"]
    assert plan.training_script(by_name["sb3-sac__MountainCarContinuous__cce__s1"]) == "sb3-sac"
    assert plan.training_script(by_name["actor-critic__GridWorld5x5__cce__s1"]) == \
        "actor_critic"
    assert plan.trajectory_settings("beyond", "cce/DoorKey5x5Flat-v0", "cce") == {
        "trajectory": "cce", "k0": 25, "alpha": 500}
    assert plan.trajectory_settings("beyond", "MountainCarContinuous-v0", "fixed-8-maxent") == {
        "trajectory": "fixed", "fixed_length": 8}
    assert plan.trajectory_settings("husky", "cce/HuskyUnevenArrival-v0", "random") == {
        "trajectory": "random"}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["actor-critic__GridWorld5x5__random__s0",
                                  "sb3-ppo__MountainCarContinuous__fixed-8__s0"])
def test_a_planned_run_runs_in_the_grid_and_its_files_agree_with_the_plan(tmp_path, name):
    """The planned command, its budget cut (a smoke run, not the round's), in a folder of
    its own: the grid marks it done and reads its files back without a problem."""
    run = next(run for run in plan.build_runs(PROFILE, tmp_path) if run.name == name)
    train = list(run.commands[0])
    budget = "--total-episodes" if "--total-episodes" in train else "--total-timesteps"
    train[train.index(budget) + 1] = "5" if budget == "--total-episodes" else "300"
    if "--eval-episodes" in train:
        train[train.index("--eval-episodes") + 1] = "2"
    smoke = plan.Run(run.name, run.group, run.algo, run.env_id, run.method, run.seed,
                     run.folder, [train])
    result = grid.execute(smoke)
    assert result["ok"], (run.folder / "log.txt").read_text()[-3000:]
    assert plan.finished_run_problems(smoke) == []


def test_the_dry_run_projects_core_hours_per_env_within_the_registered_limit(tmp_path, capsys):
    assert reproduce.main(["--profile", PROFILE, "--dry-run", "--workers", "2",
                           "--results-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert f"profile {PROFILE}: 350 runs to do" in out
    env_hours = dict(re.findall(r"^  (\S+) in all +\d+ +~([\d.]+) core-hours$", out, re.M))
    assert set(env_hours) == {*(env.short for env in plan.BEYOND_ENVS.values()),
                              "HuskyEvenArrival", "HuskyUnevenArrival"}
    total = float(re.search(r"total ~([\d.]+) core-hours", out).group(1))
    assert total == pytest.approx(sum(map(float, env_hours.values())), abs=0.1)
    assert total <= 20.0  # the pre-registration's limit, after its cuts
    # DoorKey: 80 runs x 1e5 samples at the measured rate, plus 50 test episodes of T = 250.
    doorkey = next(line for line in out.splitlines() if "DoorKey5x5" in line and "sb3-ppo" in
                   line)
    rate = grid.BEYOND_SAMPLES_PER_SECOND["sb3-ppo", "DoorKey5x5"]
    assert "4,000,000" in doorkey and f"{40 * 100_000 / rate / 3600:8.2f}h" in doorkey
    assert not (tmp_path / PROFILE).exists()


def test_the_dry_run_projects_a_cell_from_its_finished_runs(tmp_path, capsys):
    """Two finished runs of PPO's random-K cell on MountainCar took 100 s for 20,000 samples
    (200 samples/s, against the benchmark's 1076 for PPO there): the cell's 8 pending runs are
    projected at that rate, its other methods at the benchmark's."""
    by_name = {run.name: run for run in plan.build_runs(PROFILE, tmp_path)}
    for seed in (0, 1):
        run = by_name[f"ppo__MountainCarContinuous__random__s{seed}"]
        write_run(run, [0.0] * 20, [1000] * 20, metrics={"episodes": 20, "mean_return": 0.0,
                                                          "success_rate": None})
        summary = formats.load_summary(run.folder / "summary.json")
        summary["wall_time_s"] = 100.0
        formats.write_summary(run.folder, summary)
    finished = [by_name[f"ppo__MountainCarContinuous__random__s{seed}"] for seed in (0, 1)]
    assert grid.finished_rates(finished) == {
        ("ppo", "MountainCarContinuous", "random"): (200.0, 2)}
    assert reproduce.main(["--profile", PROFILE, "--dry-run", "--only", "MountainCarContinuous",
                           "--algos", "ppo", "--results-dir", str(tmp_path)]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines()
               if line.startswith("  MountainCarContinuous   ppo "))
    # 8 runs x 20,000 samples at 200/s, 30 at the benchmark's rate: 2.22 h + 0.15 h.
    rate = grid.BEYOND_SAMPLES_PER_SECOND["ppo", "MountainCarContinuous"]
    training = 8 * 20_000 / 200 / 3600 + 30 * 20_000 / rate / 3600
    assert f"{training:8.2f}h" in row and row.endswith("(measured: random)")
    assert f"{38 * 20_000 / (training * 3600):.0f}" in row.split()


def test_run_samples_reads_a_timestep_budget_and_an_episode_budget():
    by_name = {run.name: run for run in runs()}
    assert grid.run_samples(by_name["ppo__MountainCarContinuous__cce__s0"]) == 20_000
    assert grid.run_samples(by_name["actor-critic__GridWorld5x5__cce__s0"]) == 350 * 200
    assert grid.run_samples(by_name["reinforce-defaults__HuskyEvenArrival__fixed-180__s0"]) == \
        150 * 400
