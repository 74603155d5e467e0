"""report.py turns run folders into the results page, its table and every figure."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples"))

import report  # noqa: E402

from cce_envs.terrain import TEST_TERRAIN_SEEDS  # noqa: E402
from cce_wrappers.checkpoint import SUMMARY_FORMAT  # noqa: E402

HUSKY_METHODS = ["fixed-200", "fixed-300", "fixed-300-maxent", "cce"]
SUCCESS = {"fixed-200": 0.2, "fixed-300": 0.3, "fixed-300-maxent": 0.25, "cce": 0.9,
           "ego-graph": 0.5}


def write_run(runs: Path, group: str, algo: str, env_id: str, method: str, seed: int,
              episodes: int, rng: np.random.Generator, evaluation: bool) -> None:
    name = f"{algo}__{env_id.split('/')[-1][:-3]}__{method}__s{seed}"
    folder = runs / name
    folder.mkdir(parents=True)
    (folder / "run.json").write_text(json.dumps(
        {"name": name, "group": group, "algo": algo, "env_id": env_id, "method": method,
         "seed": seed}))
    if algo != "ego-graph":
        lengths = (np.linspace(180, 300, episodes) if method == "cce"
                   else np.full(episodes, 300 if "300" in method else 200)).round()
        entropy = np.linspace(2.8, 2.6, episodes) if method == "cce" else [None] * episodes
        (folder / "summary.json").write_text(json.dumps({
            "format": SUMMARY_FORMAT,
            "budget_saved": 0.3 if method == "cce" else 0.05 + 0.01 * seed,
            # CCE's runs save 25 % by arriving and 5 % by crashing; the others only crash.
            "budget_saved_success": 0.25 if method == "cce" else 0.0,
            "budget_saved_failure": 0.05 if method == "cce" else 0.05 + 0.01 * seed,
            "per_episode": {
                "return": (np.cumsum(rng.normal(1.0, 0.5, episodes))).tolist(),
                "length": [400] * episodes, "success": [False] * episodes,
                "trajectory_length": lengths.tolist(),
                "policy_entropy": list(entropy) if method != "cce" else entropy.tolist(),
                "samples_used": np.cumsum([400] * episodes).tolist()}}))
    if evaluation:
        path = np.column_stack([np.linspace(0, 7, 30), np.linspace(0, 7, 30) ** 0.5,
                                np.zeros(30)]).tolist()
        success = SUCCESS[method] + rng.normal(0, 0.02)
        (folder / "eval.json").write_text(json.dumps({
            "metrics": {"success_rate": success,
                        # A run without a successful trial has no path length.
                        "path_length": None if method == "fixed-200" and seed == 0
                        else 12.0 + 10 * (1 - success),
                        "elevation_cost": 0.5 + (1 - success), "flip_rate": 1 - success},
            "episodes": [{"path": path, "start": [0.0, 0.0, 0.0], "goal": [7.0, 7.0],
                          "terrain_seed": TEST_TERRAIN_SEEDS[0] if "Uneven" in env_id
                          else None}]}))
    (folder / "done").touch()


@pytest.fixture(scope="module")
def synthetic_results(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("results")
    runs = root / "synthetic" / "runs"
    rng = np.random.default_rng(0)
    for env_id in ("cce/HuskyEven-v0", "cce/HuskyUneven-v0"):
        for method in HUSKY_METHODS:
            for seed in range(4):
                write_run(runs, "husky", "reinforce", env_id, method, seed, 12, rng, True)
    for seed in range(4):
        write_run(runs, "husky", "ego-graph", "cce/HuskyUneven-v0", "ego-graph", seed, 0, rng,
                  True)
    for method in ("fixed-100", "cce"):
        for seed in range(2):
            write_run(runs, "pointmaze", "reinforce", "cce/PointMazeMedium-v0", method, seed,
                      8, rng, False)
    (root / "synthetic" / "grid.json").write_text(json.dumps({"invocations": [
        {"wall_seconds": 120.0, "workers": 2, "cpus": 2}]}))
    docs = root / "docs"
    assert report.main(["--profile", "synthetic", "--results", str(root), "--output",
                        str(docs)]) == 0
    return docs


def test_page_has_the_table_with_cis_and_the_papers_numbers(synthetic_results):
    page = (synthetic_results / "results.md").read_text()
    assert "| reinforce | HuskyUneven | CCE | 4 |" in page
    assert "| - | HuskyUneven | Ego-graph (planner) | 4 |" in page
    assert "72 / 16.28 / 1.985" in page  # the paper's CCE row, side by side
    cce_row = next(line for line in page.splitlines()
                   if line.startswith("| reinforce | HuskyEven | CCE"))
    assert "[" in cce_row and "]" in cce_row  # IQM [95 % CI]
    assert "Grid wall time: 2.0 min" in page
    fixed_200 = next(line for line in page.splitlines()
                     if line.startswith("| reinforce | HuskyEven | fixed 200"))
    assert "| 4 |" in fixed_200 and "(n=3)" not in fixed_200  # PL from the 3 runs that have it
    assert "| reinforce | HuskyEven | CCE | 4 | 12 |" in page  # the training table
    assert "180 -> 300 |" in page  # CCE's K_c, first and last episode


def test_budget_saved_is_split_into_successes_and_failures(synthetic_results):
    page = (synthetic_results / "results.md").read_text().splitlines()
    # The navigation table, both training tables and the PointMaze table carry the split.
    assert sum("| budget saved % | by successes % | by failures % |" in line
               for line in page) == 4
    rows = [line for line in page if line.startswith("| reinforce | HuskyEven | CCE |")]
    assert len(rows) == 2  # navigation and training table
    for row in rows:
        assert "| 30.0 [30.0, 30.0] | 25.0 [25.0, 25.0] | 5.0 [5.0, 5.0] |" in row
    planner = next(line for line in page if "Ego-graph (planner)" in line)
    assert "| - | - | - |" in planner  # the planner is not trained: no budget


def test_verdicts_follow_the_intervals(synthetic_results):
    page = (synthetic_results / "results.md").read_text()
    assert "**reinforce, HuskyEven: higher success rate** vs the best trajectory-length " \
           "baseline (fixed 300): holds" in page
    assert "**reinforce, HuskyUneven: higher success rate** vs the Ego-graph planner: " \
           "holds" in page
    assert "HuskyEven: higher success rate** vs the Ego-graph" not in page
    assert "**reinforce, HuskyUneven: lower elevation cost**" in page
    assert "**reinforce, HuskyEven: lower elevation cost**" not in page  # flat: no EC claim
    assert "**PointMazeMedium: CCE reaches a higher return (paper: yes)**" in page


def test_elevation_claim_needs_a_policy_that_reaches_goals():
    zero = (0.0, 0.0, 0.0, 5)
    estimates = {("reinforce", "HuskyUneven", "cce"): {
        "success_rate": zero, "path_length": (math.nan,) * 3 + (0,),
        "elevation_cost": (0.1, 0.1, 0.1, 5), "budget_saved": zero},
        ("reinforce", "HuskyUneven", "fixed-300"): {
        "success_rate": zero, "path_length": (math.nan,) * 3 + (0,),
        "elevation_cost": (0.5, 0.4, 0.6, 5), "budget_saved": zero}}
    lines = report.claim_verdicts(estimates)
    assert any("lower elevation cost**: not meaningful" in line for line in lines)
    assert not any("lower elevation cost** vs" in line for line in lines)


def test_verdict_wording_for_ties_overlaps_and_separations():
    assert report.verdict((0.0, 0.0, 0.0, 5), (0.0, 0.0, 0.0, 5), True).startswith(
        "not supported: CCE and the baseline have the same IQM")
    assert report.verdict((0.6, 0.5, 0.7, 5), (0.4, 0.3, 0.55, 5), True).startswith(
        "not resolved: the CIs overlap; the IQM points favour CCE")
    assert report.verdict((10.0, 9.0, 11.0, 5), (14.0, 13.0, 15.0, 5), False).startswith(
        "holds")
    assert report.verdict((0.2, 0.1, 0.3, 5), (0.8, 0.7, 0.9, 5), True).startswith(
        "contradicted")


@pytest.mark.parametrize("figure", ["learning_curves.png", "budget_saved.png",
                                    "trajectory_length.png", "policy_entropy.png",
                                    "paths_HuskyEven.png", "paths_HuskyUneven.png",
                                    "pointmaze_learning_curves.png"])
def test_every_figure_is_drawn_and_linked(synthetic_results, figure):
    path = synthetic_results / "figures" / figure
    assert path.stat().st_size > 10_000
    assert f"(figures/{figure})" in (synthetic_results / "results.md").read_text()


def test_iqm_matches_rliable_on_known_scores():
    point, low, high, n = report.iqm_with_ci([0.0, 1.0, 2.0, 3.0, 100.0, 4.0, 5.0, 6.0])
    assert n == 8
    assert point == pytest.approx(3.5)  # the middle half: 2, 3, 4, 5
    assert low <= point <= high


def test_missing_results_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit):
        report.main(["--profile", "nothing", "--results", str(tmp_path)])
    assert "run examples/reproduce.py --profile nothing first" in capsys.readouterr().err


def test_runs_the_profile_plans_but_that_did_not_finish_are_listed(tmp_path):
    finished = [report.RunRecord(name="reinforce__HuskyEven__cce__s0", group="husky",
                                 algo="reinforce", terrain="HuskyEven", method="cce", seed=0)]
    assert report.unfinished_runs("micro", tmp_path, finished) == [
        "reinforce__HuskyEven__fixed-300__s0"]
    assert report.unfinished_runs("synthetic", tmp_path, finished) == []  # no such profile
