"""The "Beyond the paper" page, from synthetic run folders written through the run formats:
its outcomes, the registered comparisons and their Holm family, the plain-words lines, the
figures, and the page before any run."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from cce_experiments import beyond, formats, plan
from tests.scripts import script

GRID_RUNS = plan.RESULTS / "full" / "runs"  # the committed grid (read only)


def planned(tmp_path: Path) -> dict[str, plan.Run]:
    return {run.name: run for run in plan.build_runs(plan.BEYOND_PROFILE, tmp_path)}


def write_run(run: plan.Run, returns: list[float], lengths: list[int],
              successes: list[bool | None] | None = None, metrics: dict | None = None,
              budget: int | None = None) -> None:
    """A finished run folder as the grid leaves it: summary.json, eval.json (if ``metrics``),
    run.json and done."""
    settings = plan.trajectory_settings(run.group, run.env_id, run.method)
    trajectory = settings.pop("trajectory")
    horizon = 200 if "GridWorld" in run.env_id else 400 if "Husky" in run.env_id else 1000
    args = {"env_id": run.env_id, "trajectory": trajectory, "seed": run.seed,
            "run_name": run.name, "max_episode_steps": horizon, "k0": 4, "alpha": 20.0,
            "fixed_length": 1} | settings
    samples = np.cumsum(lengths).tolist()
    n = len(returns)
    summary = formats.build_summary(
        algo=plan.training_script(run), args=args,
        per_episode={"return": returns, "length": lengths,
                     "success": successes or [None] * n, "trajectory_length": [4] * n,
                     "policy_entropy": [1.0] * n, "samples_used": samples},
        samples_used=samples[-1], budget=budget or n * horizon, updates=n, trajectories=n,
        wall_time_s=1.0, initial_entropy=1.6, entropy_floor=0.0)
    formats.write_summary(run.folder, summary)
    if metrics is not None:
        label = formats.policy_label(plan.training_script(run), run.name)
        formats.write_evaluation(run.folder, env_id=run.env_id, policy=label,
                                 seed=plan.evaluation_seed(run.seed), terrain_seed=None,
                                 metrics=metrics, wall_time_s=1.0, episodes=[])
    formats.write_run_record(run.folder, dataclasses.asdict(run), 1.0)
    formats.mark_done(run.folder)


def doorkey_runs(tmp_path: Path, cce: float, fixed: float) -> None:
    """SB3 PPO on DoorKey: CCE's runs evaluate at ``cce`` (+ a seed's 0.001), fixed 128's at
    ``fixed``; CCE's training returns reach the published 0.964 at episode 20, fixed's never."""
    runs = planned(tmp_path)
    for seed in range(10):
        for method, score in (("cce", cce), ("fixed-128", fixed)):
            returns = [0.0] * 19 + [0.97] * 11 if method == "cce" else [0.5] * 30
            write_run(runs[f"sb3-ppo__DoorKey5x5__{method}__s{seed}"], returns, [100] * 30,
                      metrics={"episodes": 50, "mean_return": score + 0.001 * seed,
                               "success_rate": None}, budget=100_000)


def test_the_outcomes_are_what_the_registration_defines():
    record = beyond.RunRecord(name="a__GridWorld5x5__cce__s0", group="beyond", algo="a",
                              terrain="GridWorld5x5", reward=None, method="cce", seed=0)
    record.returns = np.ones(60)
    record.samples_used = np.cumsum([100.0] * 10 + [10.0] * 50)
    assert beyond.reward_rate_last(record) == 50 / 500  # 50 goals in the last 500 steps
    assert beyond.episodes_to_goal(beyond.episode_lengths(record)) == (20, False)
    assert beyond.episodes_to_goal(np.full(30, 17.0)) == (30, True)  # censored: never <= 16
    record.budget = 1e6
    record.returns = np.array([0.0] * 5 + [1.0] * 10)
    record.samples_used = np.arange(1.0, 16.0) * 100
    assert beyond.samples_to_score(record, 0.964) == (1500.0, False)  # 10 of 10 at episode 15
    assert beyond.samples_to_score(record, 2.0) == (1e6, True)


def test_the_family_is_the_33_registered_comparisons():
    family = beyond.registered_comparisons()
    assert len(family) == len({r.name() for r in family}) == 33
    assert sum(r.baseline == "random" for r in family) == 9 + 2
    husky = [r for r in family if r.husky]
    assert [(r.env, r.learner, r.cce, r.baseline) for r in husky] == [
        ("HuskyEvenArrival", "reinforce-defaults", "cce", "fixed-180"),
        ("HuskyEvenArrival", "reinforce-defaults", "cce-alpha400", "fixed-180"),
        ("HuskyUnevenArrival", "reinforce-defaults", "cce", "fixed-180"),
        ("HuskyUnevenArrival", "reinforce-defaults", "cce", "random"),
        ("HuskyUnevenArrival", "ppo", "cce", "random")]
    assert all(r.cce_from_grid for r in husky)


def test_before_any_run_the_page_says_so_and_lists_the_planned_cells(tmp_path):
    runs_dir = tmp_path / plan.BEYOND_PROFILE / "runs"
    page, _ = beyond.write_page(runs_dir, tmp_path / "no-grid", tmp_path / "docs" /
                                "beyond.md", tmp_path / "docs" / "figures")
    text = page.read_text()
    assert "**Status:** 0 of 350 runs of the round finished" in text
    assert "No run of the round has finished yet" in text
    assert ("| CartpoleSwingupSparse | our PPO, CleanRL's settings | CCE, fixed 2048 | 5 | "
            "500,000 samples | 10 episodes |") in text
    assert "Where CCE helped" not in text  # no verdict without runs
    assert not list((tmp_path / "docs" / "figures").glob("*.png"))


def test_a_resolved_gain_is_named_with_its_baseline_and_survives_holm(tmp_path):
    doorkey_runs(tmp_path, cce=0.95, fixed=0.20)
    runs_dir = tmp_path / plan.BEYOND_PROFILE / "runs"
    page, records = beyond.write_page(runs_dir, GRID_RUNS, tmp_path / "docs" / "b.md",
                                      tmp_path / "docs" / "figures" / "beyond")
    text = page.read_text()
    assert len(records.runs) == 20 and records.unreadable == []
    assert "**Status:** 20 of 350 runs of the round finished" in text
    assert ("Where CCE helped** (after Holm over the round's 33 comparisons): DoorKey5x5, SB3 "
            "PPO (zoo settings), against fixed 128.") in text
    assert "Where CCE hurt:** nowhere." in text
    assert ("**The secondary outcome** (samples to the published score or to 80 % success, "
            "episodes to the goal; its own Holm family): CCE better in 1 (DoorKey5x5, SB3 PPO "
            "(zoo settings), against fixed 128), worse in none.") in text
    row = next(line for line in text.splitlines()
               if line.startswith("| DoorKey5x5 | SB3 PPO (zoo settings) | CCE vs fixed 128 |"))
    assert "| 0.95 [0.95, 0.96] | 0.20 [0.20, 0.21] | +0.75 [+0.75, +0.75] · 1.00 · **better**" \
        in row
    # Samples to 0.964: CCE's trailing 10 episodes first all return 0.97 at episode 29 (2,900
    # samples), fixed 128's never (censored at the budget, ranked last): P(CCE better) = 1.
    assert "samples to 0.964: -97 [-97, -97]k · 1.00 · **better** c0:10" in row
    # The sanity check sets our fixed K beside the zoo's number.
    assert ("| DoorKey5x5 | SB3 PPO (zoo settings) | fixed 128 | 0.20 [0.20, 0.21] (test "
            "return) | 0.964 at 100,000 samples") in text
    # The Husky controls read the committed grid's CCE cells (seeds 0-9).
    assert "| HuskyEvenArrival | REINFORCE (script defaults) | CCE vs fixed 180 | test SR % | " \
           "100 [100, 100] | n/a | no runs yet |" in text
    assert (tmp_path / "docs" / "figures" / "beyond" / "DoorKey5x5.png").is_file()
    assert "![DoorKey5x5: training return" in text and "(figures/beyond/DoorKey5x5.png)" in text


def test_the_readme_table_has_one_line_per_env_of_the_round(tmp_path):
    doorkey_runs(tmp_path, cce=0.95, fixed=0.20)
    records = beyond.load_records(tmp_path / plan.BEYOND_PROFILE / "runs", GRID_RUNS)
    lines = beyond.readme_lines(records)
    assert lines[0].startswith("Pre-registered") and "20 of 350 runs finished" in lines[0]
    assert "not final yet" in lines[0]
    rows = [line for line in lines if line.startswith("| ") and not line.startswith("| env")]
    assert [row.split(" | ")[0].removeprefix("| ") for row in rows] == [
        "DoorKey5x5", "MountainCarContinuous", "PointMazeUMaze", "CartpoleSwingupSparse",
        "GridWorld5x5", "HuskyEvenArrival", "HuskyUnevenArrival"]
    assert rows[0] == (
        "| DoorKey5x5 | 20 of 80 | 1 of 6 | 1 · 0 · 0 | SB3 PPO (zoo settings), CCE vs fixed "
        "128: +0.75 [+0.75, +0.75] (test return) | SB3 PPO (zoo settings) fixed 128: 0.20 "
        "[0.20, 0.21]; published 0.964 at 100,000 samples |")
    assert rows[1].startswith("| MountainCarContinuous | 0 of 120 | 0 of 12 | 0 · 0 · 0 | "
                              "no runs on both sides yet | no runs yet; published 88.3 ± 2.6")
    assert rows[2].endswith("| none published |")
    assert rows[5].endswith("| - |")  # the Husky controls: nobody published a number


def test_the_command_writes_the_readme_table_between_its_markers(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{beyond.README_START}\nold\n{beyond.README_END}\n\ntail\n")
    runs_dir = tmp_path / plan.BEYOND_PROFILE / "runs"
    runs_dir.mkdir(parents=True)
    report = script("examples/beyond_report.py")
    assert report.main(["--runs-dir", str(runs_dir), "--grid-runs-dir", str(GRID_RUNS),
                        "--output", str(tmp_path / "page.md"), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert "old" not in text and text.endswith("\n\ntail\n")
    assert "([the page](page.md))" in text  # the page written, relative to the README
    assert "0 of 350 runs finished" in text and "the round's table in" in capsys.readouterr().out
    with pytest.raises(SystemExit):  # a README without the markers is refused, not rewritten
        report.main(["--runs-dir", str(runs_dir), "--output", str(tmp_path / "p.md"),
                     "--readme", str(tmp_path / "missing.md")])


def test_no_difference_is_called_none_and_random_k_is_summarised(tmp_path):
    runs = planned(tmp_path)
    rng = np.random.default_rng(0)
    for seed in range(10):
        for method in ("cce", "random"):
            lengths = rng.integers(10, 30, size=60).tolist()
            write_run(runs[f"actor-critic__GridWorld5x5__{method}__s{seed}"], [1.0] * 60,
                      lengths)
    runs_dir = tmp_path / plan.BEYOND_PROFILE / "runs"
    records = beyond.load_records(runs_dir, tmp_path / "no-grid")
    results = {r.registered.baseline: r for r in beyond.compute(records)
               if r.registered.env == "GridWorld5x5"}
    assert results["random"].verdict(adjusted=True) == "none"
    assert results["fixed-4"].comparison is None and results["fixed-4"].holm_p == 1.0
    cce = [beyond.reward_rate_last(r) for r in records.cell(results["random"].registered,
                                                            "cce", False)]
    assert results["random"].cce == cce and all(0.03 < v < 0.1 for v in cce)
    lines = beyond.plain_words(beyond.compute(records), len(records.runs), 350)
    assert any("CCE beat random K in 0 of 1 cells and lost to it in 0; no cell resolved CCE as "
               "better than random K" in line for line in lines)


def test_a_win_over_random_k_alone_is_not_called_evidence_for_the_entropy_signal(tmp_path):
    """CCE beats random K on the gridworld but ties fixed 4 there: the page says the win is
    over random K's short lengths; where CCE also beats fixed 4, it credits the signal."""
    runs = planned(tmp_path)
    rng = np.random.default_rng(1)
    steps = {"cce": 10, "random": 60, "fixed-4": 10}
    for seed in range(10):
        for method, length in steps.items():
            lengths = (length + rng.integers(0, 2, size=60)).tolist()
            write_run(runs[f"actor-critic__GridWorld5x5__{method}__s{seed}"], [1.0] * 60,
                      lengths)
    records = beyond.load_records(tmp_path / plan.BEYOND_PROFILE / "runs", tmp_path / "none")
    line = beyond.plain_words(beyond.compute(records), len(records.runs), 350)[-1]
    assert "CCE beat random K in 1 of 1 cells" in line
    assert ("in 1 of these cells CCE was not resolved above the cell's fixed K, so there the "
            "win is over random K's lengths, not evidence for the entropy signal.") in line
    for seed in range(10):  # fixed 4 now as slow as random K: CCE beats both
        write_run(runs[f"actor-critic__GridWorld5x5__fixed-4__s{seed}"], [1.0] * 60,
                  (60 + rng.integers(0, 2, size=60)).tolist())
    records = beyond.load_records(tmp_path / plan.BEYOND_PROFILE / "runs", tmp_path / "none")
    line = beyond.plain_words(beyond.compute(records), len(records.runs), 350)[-1]
    assert "in 1 CCE also beat the fixed K: there the entropy signal did more" in line


def test_holm_counts_every_registered_comparison_even_without_data(tmp_path):
    """One comparison with data and 32 without: its p is multiplied by 33, not by 1."""
    doorkey_runs(tmp_path, cce=0.50, fixed=0.49)
    records = beyond.load_records(tmp_path / plan.BEYOND_PROFILE / "runs", tmp_path / "none")
    (result,) = [r for r in beyond.compute(records) if r.comparison is not None]
    assert result.holm_p == pytest.approx(min(1.0, 33 * result.comparison.p_value))
    assert not math.isnan(result.holm_p)


def test_the_command_writes_the_page(tmp_path, capsys):
    report = script("examples/beyond_report.py")
    runs_dir = tmp_path / plan.BEYOND_PROFILE / "runs"
    runs_dir.mkdir(parents=True)
    assert report.main(["--runs-dir", str(runs_dir), "--grid-runs-dir", str(GRID_RUNS),
                        "--output", str(tmp_path / "page.md")]) == 0
    assert "from 0 of 350 planned runs" in capsys.readouterr().out
    assert (tmp_path / "page.md").read_text().startswith("# Beyond the paper's tasks")
    with pytest.raises(SystemExit):
        report.main(["--runs-dir", str(tmp_path / "runs")])


def test_the_committed_page_is_what_the_committed_runs_give(tmp_path):
    """docs/beyond-the-paper.md regenerates from the committed runs with no diff."""
    # The repository's layout under tmp_path: README.md beside docs/.
    page, records = beyond.write_page(page=tmp_path / "docs" / "beyond-the-paper.md",
                                      figures=tmp_path / "docs" / "figures" / "beyond")
    assert page.read_text() == beyond.PAGE.read_text()
    readme = tmp_path / "README.md"
    readme.write_text((plan.ROOT / "README.md").read_text())
    beyond.write_readme_table(readme, records, page)
    assert readme.read_text() == (plan.ROOT / "README.md").read_text()


def test_a_published_number_at_another_budget_is_marked_not_like_for_like():
    """DMC trains on 500k samples (the registered cut), CleanRL's number is at 1M; the other
    envs train on the budget their published number was reached at."""
    by_cell = {(r.env, r.learner): r for r in beyond.registered_comparisons()}
    dmc = by_cell["CartpoleSwingupSparse", "ppo-cleanrl-settings"]
    assert beyond.unlike_budget(dmc, beyond.published(dmc)) == (
        "; ours at 500,000 samples: not like for like")
    for env, learner in [("MountainCarContinuous", "sb3-ppo"), ("MountainCarContinuous", "sac"),
                         ("DoorKey5x5", "ppo-8-envs")]:
        registered = by_cell[env, learner]
        assert beyond.unlike_budget(registered, beyond.published(registered)) == ""
    assert "not like for like" in beyond.fixed_beside_published(
        [beyond.FixedScore(dmc, "fixed-2048", beyond.primary_outcome(dmc), [])])
