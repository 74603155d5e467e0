"""report.py turns committed run folders into the results pages, results.json and figures.

The fixture writes a small, partial `full` grid (real summary.json / eval.json shapes) with
a clear CCE win (REINFORCE, even), a clear loss (REINFORCE, uneven), an overlap (PPO, even),
PPO on uneven terrain with fixed 400 and CCE at alpha 400 (CCE loses to every fixed length,
alpha 400 beats them all), no SAC run at all, two seeds of the paper-reward control and one
failed run.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import markdown
import numpy as np
import pytest

from cce_envs.terrain import TEST_TERRAIN_SEEDS
from cce_experiments import figures, stats, summary, tables, verdicts
from cce_experiments import page as results_page
from cce_experiments.formats import SUMMARY_FORMAT
from cce_experiments.plan import build_runs
from cce_experiments.records import RunRecord
from tests.scripts import script

ROOT = Path(__file__).resolve().parent.parent
report = script("examples/report.py")

HUSKY_METHODS = ["fixed-200", "fixed-300", "fixed-300-maxent", "cce"]
POINTMAZE_METHODS = ["fixed-100", "fixed-280", "fixed-280-maxent", "cce"]
EPISODES = 20
# A run folder whose name is markup and a link: the page must show it as text.
HOSTILE_NAME = "<img src=x onerror=alert(1)>[x](javascript:alert(1))"


def write_run(runs: Path, algo: str, env_id: str, method: str, seed: int,
              success: float | None, train_success: float) -> str:
    """One finished run folder as reproduce.py leaves it; ``success``: test SR (None: no
    eval.json), ``train_success``: share of training episodes that reach the goal."""
    name = f"{algo}__{env_id.split('/')[-1][:-3]}__{method}__s{seed}"
    folder = runs / name
    folder.mkdir(parents=True)
    group = "pointmaze" if "PointMaze" in env_id else "husky"
    (folder / "run.json").write_text(json.dumps(
        {"name": name, "group": group, "algo": algo, "env_id": env_id, "method": method,
         "seed": seed, "folder": str(folder), "commands": [], "seconds": 1.0}))
    if algo != "ego-graph":
        cce = method.startswith("cce")
        lengths = (np.linspace(180, 300, EPISODES) if cce
                   else np.full(EPISODES, 300 if "300" in method else 200)).round()
        entropy = np.linspace(2.8, 2.6, EPISODES) if cce else np.full(EPISODES, 2.8)
        successes = (np.arange(EPISODES) % 10) < round(10 * train_success)
        episode_length = np.where(successes, 100, 400)
        saved_success = float(np.sum(400 - episode_length) / (400 * EPISODES))
        (folder / "summary.json").write_text(json.dumps({
            "format": SUMMARY_FORMAT, "algo": algo, "env_id": env_id, "seed": seed,
            "updates": EPISODES + (5 if cce else 0),
            "budget": 400 * EPISODES, "budget_saved": saved_success + 0.01,
            "budget_saved_success": saved_success,
            "budget_saved_failure": 0.01,
            "per_episode": {
                "return": (100 * successes + seed).astype(float).tolist(),
                "length": episode_length.tolist(), "success": successes.tolist(),
                "trajectory_length": lengths.tolist(),
                # Before the first report the entropy is null.
                "policy_entropy": [None, *entropy[1:].tolist()],
                "samples_used": np.cumsum(episode_length).tolist()}}))
    if success is not None:
        path = np.column_stack([np.linspace(0, 7, 30), np.linspace(0, 7, 30) ** 0.5,
                                np.zeros(30)]).tolist()
        (folder / "eval.json").write_text(json.dumps({
            "env_id": env_id, "metrics": {
                "episodes": 100, "success_rate": success,
                # A run without a successful trial has no path length.
                "path_length": None if success == 0 else 12.0 + 10 * (1 - success),
                "elevation_cost": 0.5 + (1 - success), "flip_rate": 1 - success},
            "episodes": [{"path": path, "start": [0.0, 0.0, 0.0], "goal": [7.0, 7.0],
                          "terrain_seed": TEST_TERRAIN_SEEDS[0] if "Uneven" in env_id
                          else None}]}))
    (folder / "done").touch()
    return name


def write_grid(results: Path) -> int:
    """The partial full grid of the module docstring; returns the number of finished runs."""
    runs = results / "full" / "runs"
    names = []
    for seed in range(4):
        for method in HUSKY_METHODS:
            cce = method == "cce"
            # Clear win: CCE 0.90 vs 0.20-0.30 at test, more training successes.
            names.append(write_run(runs, "reinforce", "cce/HuskyEvenArrival-v0", method, seed,
                                   (0.9 if cce else 0.2 + 0.05 * HUSKY_METHODS.index(method))
                                   + 0.01 * seed, 0.8 if cce else 0.2))
            # Clear loss: CCE 0.10 vs 0.60.
            names.append(write_run(runs, "reinforce", "cce/HuskyUnevenArrival-v0", method,
                                   seed, (0.1 if cce else 0.6) + 0.01 * seed, 0.1))
        names.append(write_run(runs, "ego-graph", "cce/HuskyUnevenArrival-v0", "ego-graph",
                               seed, 0.5 + 0.01 * seed, 0.0))
    for seed, spread in enumerate((0.3, 0.5, 0.7)):
        for method in HUSKY_METHODS:  # overlap: the same spread, CCE 0.05 higher
            names.append(write_run(runs, "ppo", "cce/HuskyEvenArrival-v0", method, seed,
                                   spread + (0.05 if method == "cce" else 0.0), 0.3))
        for method in POINTMAZE_METHODS:
            names.append(write_run(runs, "reinforce", "cce/PointMazeMedium-v0", method, seed,
                                   None, 0.9 if method == "cce" else 0.1))
        # Uneven: CCE 0.2 and alpha 400 0.7 against 0.6 for every fixed length, in every seed
        # (so every CI of a difference is one point); CCE never reaches 80 % in training.
        for method, sr, train in (("fixed-200", 0.6, 0.8), ("fixed-300", 0.6, 0.8),
                                  ("fixed-300-maxent", 0.6, 0.8), ("fixed-400", 0.6, 0.8),
                                  ("cce", 0.2, 0.3), ("cce-alpha400", 0.7, 0.8)):
            names.append(write_run(runs, "ppo", "cce/HuskyUnevenArrival-v0", method, seed, sr,
                                   train))
    for seed in range(2):  # the paper-reward control: too few seeds for a verdict
        names.append(write_run(runs, "reinforce", "cce/HuskyEven-v0", "cce", seed, 0.0, 0.0))
    for name in ("sac__HuskyEvenArrival__cce__s0", HOSTILE_NAME):
        failed = runs / name
        failed.mkdir()
        (failed / "error.txt").write_text("exit code 1\n")
    (runs / "ppo__HuskyEvenArrival__cce__s3").mkdir()  # running: no marker yet
    (results / "full" / "grid.json").write_text(json.dumps({"invocations": [
        {"wall_seconds": 1800.0, "workers": 2, "cpus": 2}]}))
    return len(names)


@pytest.fixture(scope="module")
def grid(tmp_path_factory) -> tuple[Path, Path, int]:
    root = tmp_path_factory.mktemp("grid")
    results, docs = root / "results", root / "docs"
    finished = write_grid(results)
    (docs / "figures").mkdir(parents=True)
    (docs / "figures" / "learning_curves.png").write_bytes(b"stale")  # an old figure name
    assert report.main(["--results", str(results), "--output", str(docs)]) == 0
    return results, docs, finished


def page_of(grid) -> str:
    return (grid[1] / "results.md").read_text()


def details_of(grid) -> str:
    return (grid[1] / "results-details.md").read_text()


def verdict_line(page: str, claim: str, who: str) -> str:
    """The verdict line of ``who`` (e.g. "reinforce, arrival reward") under ``claim``."""
    lines = page.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"- **{claim}:"))
    for line in lines[start + 1:]:
        if not line.startswith("  - "):
            break
        if line.startswith(f"  - {who}:"):
            return line
    raise AssertionError(f"no line for {who} under {claim}")


# -- docs/results.md: the answer on one screen -----------------------------------------------
def test_the_first_40_lines_hold_the_table_the_figure_and_five_conclusions(grid):
    lines = page_of(grid).splitlines()
    first = lines[:results_page.SUMMARY_LINES]
    assert max(len(line) for line in first) <= 300
    assert first[0] == "# Results: does CCE reproduce?"
    assert first[1].startswith("**The paper's claim** (Patel et al., arXiv 2306.06192): CCE "
                               "\"improves sample efficiency")
    assert sum(line.startswith("- **") for line in first[2:8]) == 3  # the method in 3 lines
    table = [line for line in first if line.startswith("| ")]
    assert table[0] == ("| (a) learner | terrain | alpha | status | CCE test SR % | vs fixed "
                        "200 | vs fixed 300 | vs fixed 300 + max entropy | vs fixed 400 (K = T) |")
    assert len(table) == 1 + 5  # REINFORCE even, uneven; PPO even, uneven at alpha 400, 3200
    assert any(line.startswith("![(b)") and "(figures/summary_intervals.png)" in line
               for line in first)
    conclusions = [line for line in first if re.match(r"[1-5]\. \*\*", line)]
    assert len(conclusions) == 5
    page = page_of(grid)
    assert "(results.md)" not in page and "(results-details.md)" in page  # no self-link
    assert "(deviations.md)" in page
    assert "reinforce-defaults" not in page and "helped" not in page


def test_summary_rows_are_labelled_and_give_sr_p_and_samples_per_baseline(grid):
    rows = {tuple(cell.strip() for cell in line.split("|")[1:5]): line
            for line in page_of(grid).splitlines() if line.startswith("| ")}
    win = rows[("REINFORCE (paper lr 1e-4)", "even", "3200", "pre-registered")]
    # +70 points, P = 1, resolved raw (bold) and after Holm (†); CCE reached 80 % at 1,600
    # samples, fixed 200 never (8,000, censored): c0:4.
    assert "| **+70 [+68, +72]**† · 1.00 · **-6.4k**† c0:4 |" in win
    assert win.endswith("| - |")  # no fixed-400 cell for this learner
    overlap = rows[("PPO", "even", "3200", "pre-registered")]
    assert "| +5 [-22, +32] · 0.67 · never |" in overlap  # not resolved: no bold, no †
    sweep = rows[("PPO¹", "uneven", "400", "exploratory")]
    assert "**+10 [+10, +10]** · 1.00" in sweep and "†" not in sweep  # no Holm family
    loss = rows[("PPO", "uneven", "3200", "pre-registered")]
    assert loss.count("**-40 [-40, -40]**† · 0.00") == 4


def test_holm_runs_over_the_stated_family_of_pre_registered_comparisons(grid):
    results, docs, _ = grid
    report = results_page.build_report("full", results)
    sizes = summary.family_sizes(report.summary)
    # REINFORCE even, uneven x 3 baselines; PPO even x 3; PPO uneven x 4 (fixed 400 too).
    assert sizes == {"success_rate": 13, "samples_to_80": 13}
    family = [c for c in report.summary if c.metric == "success_rate" and c.preregistered]
    expected = stats.holm([c.comparison.p_value for c in family])
    assert [c.holm_p for c in family] == expected
    assert all(c.holm_p is None for c in report.summary if not c.preregistered)
    assert "(families: 13 SR, 13 samples)" in page_of(grid)
    data = json.loads((docs / "results.json").read_text())
    assert data["summary"]["families"]["success_rate"]["size"] == 13
    entry = next(e for e in data["summary"]["comparisons"]
                 if (e["learner"], e["terrain"], e["baseline"], e["metric"])
                 == ("ppo", "HuskyUneven", "fixed-400", "success_rate") and e["alpha"] == 3200)
    assert entry["verdict"] == entry["verdict_after_holm"] == "CCE worse"
    assert entry["difference"] == [-40.0, -40.0, -40.0]


def test_conclusions_follow_the_data(grid):
    conclusions = [line for line in page_of(grid).splitlines() if re.match(r"[1-5]\. ", line)]
    # The fixture's REINFORCE wins on even terrain and loses on uneven terrain.
    assert conclusions[0].startswith("1. **Table I reproduces in part.** The paper's REINFORCE "
                                     "gains +19 (even) and +41 (uneven) points over fixed 300")
    assert "here REINFORCE (paper lr 1e-4) gets +65 [+63, +67] and -50 [-52, -48]" in (
        conclusions[0])
    assert "better in 3 of 12 and worse in 6" in conclusions[1]
    assert conclusions[2] == ("3. **Against fixed 400 (K = T)** no pre-registered comparison "
                              "shows CCE better.")
    assert "Ego-graph planner** (52 %) beats every CCE learner that learns" in conclusions[3]
    assert "CCE beats a fixed K of 200-300 after Holm in 6 comparisons" in conclusions[4]


def test_fixed_400_gains_are_put_beside_what_every_fixed_k_gains():
    """A CCE gain against K = T alone is never a win: the line gives what the paper's fixed
    baselines gain against K = T in the same cell."""
    def cell(method: str) -> tuple:
        return ("reinforce-defaults", "HuskyUneven", method, "arrival")

    values = {cell("cce"): {"success_rate": [60.0, 62.0, 64.0, 66.0]},
              cell("fixed-400"): {"success_rate": [30.0, 31.0, 32.0, 33.0]}}
    values |= {cell(m): {"success_rate": [61.0 + i, 63.0, 65.0, 67.0]}
               for i, m in enumerate(("fixed-200", "fixed-300", "fixed-300-maxent"))}
    comparisons = summary.summary_comparisons(values, {})
    line = summary.fixed_t_line(comparisons, values)
    assert line.startswith("**CCE's resolved SR gains are against fixed 400 (K = T) only**: "
                           "REINFORCE (script defaults) uneven +32")
    assert "The paper's fixed K gain as much over fixed 400 there (+32)" in line
    assert "the gain is not CCE's own" in line


def test_the_rows_name_the_confounds_of_replay_cpu_blocks_and_update_counts(tmp_path):
    """SAC's replay grows with K_c; PPO uneven's seeds 10-19 ran on another CPU; at alpha 400
    K_c hardly moves: each is a footnote on the rows it concerns."""
    runs = tmp_path / "full" / "runs"
    for seed in range(3):
        for method in HUSKY_METHODS:
            name = write_run(runs, "sac", "cce/HuskyEvenArrival-v0", method, seed, 0.5, 0.5)
            summary_path = runs / name / "summary.json"
            data = json.loads(summary_path.read_text())
            data["args"] = {"buffer_trajectories": 10}
            summary_path.write_text(json.dumps(data))
    for seed in (0, 1, 2, 10, 11, 12):
        for method in ("fixed-200", "fixed-300", "fixed-300-maxent", "cce", "cce-alpha400"):
            if method != "cce-alpha400" or seed < 10:
                write_run(runs, "ppo", "cce/HuskyUnevenArrival-v0", method, seed,
                          (0.8 if seed < 10 else 0.4) if method == "fixed-300" else 0.6, 0.5)
    report = results_page.build_report("full", tmp_path)
    notes = report.notes.texts
    assert notes[0] == ("¹ SAC's replay holds 10 x K_c transitions: CCE's buffer reaches 3,000 "
                        "(K_c up to 300) against 2,000 for fixed 200, 3,000 for fixed 300, "
                        "3,000 for fixed 300 + max entropy, so SAC's CCE rows also compare "
                        "buffer sizes.")
    assert notes[1].startswith("² PPO, uneven: seeds 10-19 were a later block, run on another "
                               "CPU model")
    assert notes[1].endswith("largest gap: fixed 300 80 (s0-9) vs 40 (s10-19).")
    assert notes[2] == ("³ PPO, uneven, alpha 400: K_c stays in [180, 300], and a run makes 25 "
                        "updates (IQM) against 20 / 20 / 20 for fixed 200 / fixed 300 / fixed "
                        "300 + max entropy.")
    assert report.notes.markers[("sac", "HuskyEven", "cce")] == ["¹"]
    assert report.notes.markers[("ppo", "HuskyUneven", "cce-alpha400")] == ["²", "³"]


# -- docs/results-details.md: the appendix -------------------------------------------------------
def test_details_sections_commands_and_links(grid):
    page = details_of(grid)
    assert page.startswith("# Results in detail: the `full` profile")
    for heading in ("## How to read these pages", "## Every comparison of the summary",
                    "## Grid progress", "## Verdict per claim of the paper",
                    "## Navigation on held-out terrain (paper Table I)", "## Training",
                    "## CCE's schedule", "## PointMaze", "## Runs done per cell",
                    "## Sample efficiency", "## CCE's alpha (exploratory)",
                    "## Pre-registered cells", "## Every comparison of the claims"):
        assert heading in page
    assert "python examples/reproduce.py --profile full   # finished runs are skipped" in page
    assert "python examples/reproduce.py --profile full --backend ray" in page
    assert "Grid wall time so far: 0.50 h" in page
    assert "| arrival | HuskyEven | REINFORCE (paper lr 1e-4) | CCE | 4 | 92 [" in page  # Table I
    assert "[preregistration-round3.md](preregistration-round3.md)" in page
    assert "84 / 11.62 / -" in page  # the paper's numbers side by side
    assert "50,000 times" in page and "(28 on test SR" not in page  # the fixture's families
    assert "one per metric (13 on test SR, 13 on samples to 80 %)" in page
    assert "[the results](results.md)" in page


def test_the_deviations_are_a_static_page_that_links_the_arrival_reward_story():
    text = (ROOT / "docs" / "deviations.md").read_text()
    assert text.startswith("# Deviations from the paper")
    assert "[the Husky's page](environments.md)" in text
    assert "778" not in text  # the scripted returns are told once, on environments.md
    for deviation in ("reward-to-go", "clipped", "No update on no signal", "Standard SAC",
                      "signed heading error", "Holm", "ranked last"):
        assert deviation in text
    assert "DESIGN" not in text and "shared" not in text


def test_missing_runs_are_listed_per_cell_against_the_plan(grid):
    results, _, finished = grid
    page = details_of(grid)
    planned = len(build_runs("full", results))
    assert f"- Runs done: {finished} of {planned} planned (REINFORCE (paper lr 1e-4) " in page
    paper_lr = "REINFORCE (paper lr 1e-4)"
    for row in (f"| {paper_lr} | HuskyEven | arrival | CCE | 4 / 10 | s4-9 |",
                "| PPO | HuskyEven | arrival | CCE | 3 / 10 | s3-9 |",
                "| PPO | HuskyUneven | arrival | CCE | 3 / 20 | s3-19 |",
                "| SAC | HuskyUneven | arrival | fixed 200 | 0 / 5 | s0-4 |",
                "| Ego-graph (planner) | HuskyUneven | arrival | Ego-graph (planner) | 4 / 10 | "
                "s4-9 |",
                "| Ego-graph (planner) | HuskyEven | arrival | Ego-graph (planner) | 0 / 10 | "
                "s0-9 |",
                "| REINFORCE (script defaults) | HuskyEven | arrival | CCE alpha 800 | 0 / 10 | "
                "s0-9 |",
                f"| {paper_lr} | HuskyEven | paper | CCE | 2 / 5 | s2-4 |",
                "| REINFORCE (paper lr 0.01) | PointMazeMedium | - | CCE | 3 / 5 | s3-4 |",
                "| REINFORCE (paper lr 0.01) | PointMazeLarge | - | fixed 280 | 0 / 5 | s0-4 |"):
        assert row in page
    assert "Failed (see their `error.txt`" in page
    assert "sac\\_\\_HuskyEvenArrival\\_\\_cce\\_\\_s0" in page  # escaped, reads as the name
    assert "ppo__HuskyEvenArrival__cce__s3" not in page  # still running: neither done nor failed


def test_a_run_folder_named_as_markup_renders_as_text(grid):
    """A folder named ``<img ...>[x](javascript:...)`` is shown as its name, never as an
    image or a link (the page is rendered with Python-Markdown, as the docs site is)."""
    failed = next(line for line in details_of(grid).splitlines() if line.startswith("- Failed"))
    html = markdown.markdown(failed)
    assert "<img" not in html and "<a " not in html and "javascript:" not in html.replace(
        "javascript:alert(1)", "")  # the text stays, as text only
    assert "&lt;img src=x onerror=alert(1)&gt;[x](javascript:alert(1))" in html
    assert results_page.inert("a\nb") == "a\\\\x0ab"  # a newline cannot end the line


def test_grid_progress_says_complete_only_when_every_planned_run_is_done(grid):
    results, _, _ = grid
    partial = results_page.build_report("full", results)
    invocations = [{"wall_seconds": 1800.0}]  # no start logged: counted as is
    lines = results_page.grid_progress(partial, invocations)
    assert "- Grid wall time so far: 0.50 h over 1 invocation(s)." in lines
    assert any(line.startswith("- To continue") for line in lines)
    # The same runs against a plan of exactly the seeds done, with no failure: complete.
    done = {}
    for record in partial.records:
        done.setdefault(record.key, []).append(record.seed)
    complete = dataclasses.replace(partial, plan=done, failed=[])
    lines = results_page.grid_progress(complete, invocations)
    assert "- Grid wall time: 0.50 h over 1 invocation(s)." in lines
    assert any(line.startswith("- The grid is complete.") for line in lines)
    assert not any(line.startswith("- To continue") for line in lines)
    # A failed run keeps the grid open: rerunning retries it.
    lines = results_page.grid_progress(dataclasses.replace(complete, failed=["x"]), invocations)
    assert any(line.startswith("- To continue") for line in lines)


def test_results_json_keys_and_shape(grid):
    data = json.loads((grid[1] / "results.json").read_text(),
                      parse_constant=lambda c: pytest.fail(f"{c} is not JSON"))
    assert set(data) == {"cells", "summary"}
    cells = data["cells"]
    assert set(cells) >= {"reinforce / HuskyEven / cce / arrival",
                          "reinforce / HuskyUneven / fixed-300-maxent / arrival",
                          "ego-graph / HuskyUneven / ego-graph / arrival",
                          "ppo / HuskyEven / fixed-200 / arrival",
                          "reinforce / HuskyEven / cce / paper",
                          "reinforce / PointMazeMedium / cce"}
    assert not any(key.startswith("sac") for key in cells)
    for cell in cells.values():
        for estimate in cell.values():
            assert len(estimate) == 4 and isinstance(estimate[3], int)
            if estimate[0] is not None:
                assert estimate[1] <= estimate[0] <= estimate[2]
    cce = cells["reinforce / HuskyEven / cce / arrival"]
    assert cce["success_rate"][0] == pytest.approx(91.5) and cce["success_rate"][3] == 4
    assert cce["k_first"][:2] == [180.0, 180.0] and cce["k_last"][0] == 300.0
    assert cce["budget_saved_success"][0] == pytest.approx(60.0)  # in %
    assert "success_rate" not in cells["reinforce / PointMazeMedium / cce"]  # no test trials
    assert "final_return" not in cells["ego-graph / HuskyUneven / ego-graph / arrival"]
    assert data["summary"]["resamples"] == stats.BOOTSTRAP_RESAMPLES


PAPER_LR = "REINFORCE (paper lr 1e-4), arrival reward"


def test_verdicts_for_a_win_a_loss_an_overlap_and_no_data(grid):
    page = details_of(grid)
    win = verdict_line(page, "T1-even", PAPER_LR)
    assert win.startswith(f"  - {PAPER_LR}: **supported** (non-overlap rule: supported); CCE 92 "
                          "[90, 93]; CCE - baseline: fixed 200 +70 [+68, +72], fixed 300 +65")
    assert "**contradicted** (non-overlap rule: contradicted)" in verdict_line(
        page, "T1-uneven", PAPER_LR)
    assert "**contradicted**" in verdict_line(page, "T2", PAPER_LR)
    # The same spread in both methods, CCE 5 points higher: the difference's CI includes 0.
    overlap = verdict_line(page, "T1-even", "PPO, arrival reward")
    assert ("**not resolved** (non-overlap rule: not resolved); CCE 55 [35, 75]; CCE - "
            "baseline: fixed 200 +5 [-22, +32]") in overlap
    # PPO has fixed-400 cells planned: it is a baseline, still to be run on even terrain ...
    assert "fixed 400 (K = T): no data yet (0/10 seeds)" in overlap
    # ... and run on uneven terrain, where CCE loses to every fixed length by 40 points.
    assert verdict_line(page, "T1-uneven", "PPO, arrival reward").endswith(
        "fixed 300 + max entropy -40 [-40, -40], fixed 400 (K = T) -40 [-40, -40]")
    # SAC has no fixed-400 cell planned: it does not wait for one.
    sac = verdict_line(page, "T1-even", "SAC, arrival reward")
    assert sac.startswith("  - SAC, arrival reward: **no data yet** (seeds done/planned: CCE "
                          "0/5") and "fixed 400" not in sac
    assert "**no data yet**" in verdict_line(page, "T1-even",
                                             "REINFORCE (script defaults), arrival reward")
    control = verdict_line(page, "T1-even", "REINFORCE (paper lr 1e-4), paper's reward")
    assert "**no data yet**" in control and "CCE 2/5" in control
    for claim in ("T3-even", "F1-even", "F2-even", "F3-even", "K2-even"):
        assert "**supported**" in verdict_line(page, claim, PAPER_LR)
    rise = verdict_line(page, "K1-even", PAPER_LR)
    assert "**supported**" in rise and "(K_c 180 [180, 180] -> 300 [300, 300])" in rise
    # PointMaze's REINFORCE ran at the paper's PointMaze learning rate.
    assert "**supported**" in verdict_line(page, "P1", "REINFORCE (paper lr 0.01)")
    assert "**no data yet**" in verdict_line(page, "P2", "REINFORCE (paper lr 0.01)")
    # Sample efficiency: CCE's runs never reach 80 % (8000, the budget, censored), the fixed
    # ones at 1600: by P(CCE faster) with censored runs ranked last.
    assert verdict_line(page, "S-uneven", "PPO, arrival reward").startswith(
        "  - PPO, arrival reward: **contradicted**; by P(CCE faster), censored runs ranked last "
        "(non-overlap rule: contradicted); CCE 8000 [8000, 8000]; CCE - baseline: fixed 200 "
        "+6400 [+6400, +6400], P(CCE faster) 0.00 [0.00, 0.00] (3 vs 0 censored; by the "
        "difference: contradicted)")


def test_every_comparison_has_its_row_with_both_rules(grid):
    page = details_of(grid)
    assert ("| PPO, arrival reward | fixed 400 (K = T) | 20 [20, 20] | 60 [60, 60] | "
            "-40 [-40, -40] | 0.00 [0.00, 0.00] | contradicted | contradicted |") in page
    # P(CCE better) against fixed 200: of the 9 pairs of {35, 55, 75} and {30, 50, 70}, 6
    # favour CCE.
    assert ("| PPO, arrival reward | fixed 200 | 55 [35, 75] | 50 [30, 70] | +5 [-22, +32] | "
            "0.67 [") in page
    # A path length, lower is better: CCE's longer paths give P(CCE better) = 0.
    assert ("| PPO, arrival reward | fixed 300 | 20.00 [20.00, 20.00] | 16.00 [16.00, 16.00] | "
            "+4.00 [+4.00, +4.00] | 0.00 [0.00, 0.00] | contradicted | contradicted |") in page


def test_sample_efficiency_and_alpha_tables(grid):
    page = details_of(grid)
    # First success at episode 1 (100 samples); 80 % over 10 episodes at episode 10:
    # 8 successes of 100 samples and 2 failures of 400. CCE (3 of 10) never: the budget 8000.
    assert ("| HuskyUneven | arrival | PPO | fixed 200 | 3 | 100 [100, 100] | 0 | "
            "1600 [1600, 1600] | 0 |") in page
    assert ("| HuskyUneven | arrival | PPO | CCE | 3 | 100 [100, 100] | 0 | "
            "8000 [8000, 8000] | 3 |") in page
    assert ("| PPO | HuskyUneven | 400 | 3 / 10 | 70 [70, 70] | 180 [180, 180] -> 300 [300, "
            "300] | 1600 [1600, 1600] | +10 [+10, +10] | 1.00 [1.00, 1.00] |") in page
    assert "| PPO | HuskyUneven | 800 | 0 / 10 | no data yet | | | | |" in page
    assert ("| PPO | HuskyUneven | 3200 | 3 / 20 | 20 [20, 20] | 180 [180, 180] -> 300 [300, "
            "300] | 8000 [8000, 8000] | -40 [-40, -40] | 0.00 [0.00, 0.00] |") in page
    assert ("| REINFORCE (script defaults) | HuskyEven | 400 | 0 / 10 | no data yet | | | | |"
            in page)
    # The pre-registered cells, seeds done of planned.
    assert "| PPO | HuskyUnevenArrival | fixed 400 (K = T) | s0-19 | 3 / 20 | s3-19 |" in page
    assert "| PPO | HuskyUnevenArrival | CCE | s10-19 | 0 / 10 | s10-19 |" in page


def test_the_pages_regenerate_byte_identically(grid, tmp_path):
    results, docs, _ = grid
    assert report.main(["--results", str(results), "--output", str(tmp_path)]) == 0
    for name in ("results.md", "results-details.md", "results.json"):
        assert (tmp_path / name).read_bytes() == (docs / name).read_bytes()


def test_elevation_claim_needs_a_policy_that_reaches_goals():
    methods = ["cce", "fixed-200", "fixed-300", "fixed-300-maxent"]
    records = [RunRecord(name=f"{m}{s}", group="husky", algo="reinforce",
                         terrain="HuskyUneven", reward="arrival", method=m, seed=s)
               for m in methods for s in range(3)]
    values = {("reinforce", "HuskyUneven", m, "arrival"): {
        "success_rate": [0.0] * 3, "elevation_cost": [0.1] * 3 if m == "cce" else [0.5] * 3}
        for m in methods}

    def estimates():
        return {key: stats.iqms_with_ci(row) for key, row in values.items()}

    claim = next(c for c in verdicts.CLAIMS if c.ident == "T4")
    [(word, line)] = verdicts.claim_lines(claim, estimates(), records, None, values)
    assert word == "not resolved" and "reached no goal" in line
    values[("reinforce", "HuskyUneven", "cce", "arrival")]["success_rate"] = [50.0] * 3
    [(word, line)] = verdicts.claim_lines(claim, estimates(), records, None, values)
    # Every fixed baseline is beaten, but Ego-graph has neither runs nor a plan: the claim
    # waits on that comparator's data (and fixed 400, with neither, is no baseline).
    assert word == "no data yet" and "Ego-graph (planner): no data yet (0/? seeds)" in line
    assert "fixed 200 -0.400 [-0.400, -0.400]" in line and "fixed 400" not in line


def test_verdict_wording():
    assert verdicts.verdict((0.0, 0.0, 0.0, 5), (0.0, 0.0, 0.0, 5), True).startswith(
        "not resolved: the CIs overlap and the IQMs are equal")
    assert verdicts.verdict((0.6, 0.5, 0.7, 5), (0.4, 0.3, 0.55, 5), True).startswith(
        "not resolved: the CIs overlap; the IQMs favour CCE")
    assert verdicts.verdict((10.0, 9.0, 11.0, 5), (14.0, 13.0, 15.0, 5), False).startswith(
        "supported")
    assert verdicts.verdict((10.0, 9.0, 11.0, 5), (14.0, 13.0, 15.0, 5), True).startswith(
        "contradicted")
    assert verdicts.comparable_verdict((0.5, 0.4, 0.6, 5), (0.45, 0.3, 0.5, 5), 0.3).startswith(
        "supported")
    # Two wide CIs overlap without showing that the methods are alike.
    assert verdicts.comparable_verdict((0.1, 0.0, 0.7, 5), (0.6, 0.1, 0.9, 5), 0.2).startswith(
        "not resolved: the 95 % CIs overlap but allow a difference of 0.9 > 0.2")
    assert verdicts.comparable_verdict((0.9, 0.8, 1.0, 5), (0.2, 0.1, 0.3, 5), 0.2).startswith(
        "contradicted: CCE is better")
    assert verdicts.sign_verdict((40.0, 10.0, 80.0, 5)).startswith("supported")
    assert verdicts.sign_verdict((-4.0, -8.0, -1.0, 5)).startswith("contradicted")
    assert verdicts.sign_verdict((1.0, -1.0, 3.0, 5)).startswith("not resolved")
    assert verdicts.rank_verdict((0.9, 0.6, 1.0, 5)).startswith("supported")
    assert verdicts.rank_verdict((0.1, 0.0, 0.4, 5)).startswith("contradicted")
    assert verdicts.rank_verdict((0.7, 0.5, 0.9, 5)).startswith("not resolved")


@pytest.mark.parametrize("figure", sorted(figures.FIGURES.values()))
def test_every_figure_is_drawn_linked_and_small(grid, figure):
    path = grid[1] / "figures" / figure
    assert 10_000 < path.stat().st_size < 400_000
    assert f"(figures/{figure})" in page_of(grid) + details_of(grid)


def test_stale_figures_are_removed(grid):
    assert not (grid[1] / "figures" / "learning_curves.png").exists()


def test_another_profile_still_reports(tmp_path):
    runs = tmp_path / "quick" / "runs"
    write_run(runs, "reinforce", "cce/HuskyEven-v0", "cce", 0, 0.5, 0.5)
    assert report.main(["--profile", "quick", "--results", str(tmp_path), "--output",
                        str(tmp_path / "docs")]) == 0
    data = json.loads((tmp_path / "docs" / "results.json").read_text())
    assert list(data["cells"]) == ["reinforce / HuskyEven / cce / paper"]
    assert data["summary"]["comparisons"] == []
    page = (tmp_path / "docs" / "results-details.md").read_text()
    assert "| REINFORCE (paper lr 1e-4) | HuskyEven | paper | CCE | 1 / 5 | s1-4 |" in page
    assert "*(No CCE cell and baseline with enough evaluated seeds yet.)*" in (
        tmp_path / "docs" / "results.md").read_text()


def test_statistics():
    point, low, high, n = stats.iqm_with_ci([0.0, 1.0, 2.0, 3.0, 100.0, 4.0, 5.0, 6.0])
    assert (n, point) == (8, pytest.approx(3.5))  # the middle half: 2, 3, 4, 5
    assert low <= point <= high < 100
    assert stats.iqm_with_ci([math.nan, None, 2.0]) == (2.0, 2.0, 2.0, 1)
    assert stats.iqm_with_ci([]) == stats.NO_ESTIMATE
    np.testing.assert_allclose(stats.smoothed(np.array([0.0, 2.0, 4.0, math.nan]), 2),
                               [0.0, 1.0, 3.0, 4.0])
    assert tables.seed_ranges([0, 1, 2, 5, 7, 8]) == "s0-2, s5, s7-8"


def test_curves_run_to_the_most_samples_holding_each_seeds_final_value():
    def run(seed: int, samples: list[float]) -> RunRecord:
        record = RunRecord(name=str(seed), group="husky", algo="ppo",
                           terrain="HuskyEven", reward="arrival", method="cce", seed=seed)
        record.returns = np.asarray([float(seed)] * (len(samples) - 1) + [10.0 * seed])
        record.samples_used = np.asarray(samples)
        return record

    # Seed 1 learned (its last episode returned 10) and so used fewer samples than seed 0.
    grid, matrix, every_run_until = figures.curve_on_samples(
        [run(0, [100, 200, 300]), run(1, [50, 150])], "returns", points=5)
    assert (grid[0], grid[-1], every_run_until) == (100, 300, 150)
    np.testing.assert_allclose(grid, [100, 150, 200, 250, 300])
    np.testing.assert_allclose(matrix[0], [0.0] * 5)
    # Seed 1's trailing mean at its end is (1 + 10) / 2 = 5.5, held beyond it.
    np.testing.assert_allclose(matrix[1], [3.25, 5.5, 5.5, 5.5, 5.5])


def test_onset_table_says_when_k_c_reaches_t_against_the_first_success():
    def run(seed: int, lengths: list[float], successes: list[float]) -> RunRecord:
        record = RunRecord(name=str(seed), group="husky", algo="sac",
                           terrain="HuskyEven", reward="arrival", method="cce",
                           seed=seed, max_episode_steps=400)
        record.trajectory_lengths = np.asarray(lengths)
        record.successes = np.asarray(successes)
        return record

    runs = [run(0, [180, 400, 500, 700], [0, 0, 1, 1]),  # K_c = T at episode 2, success 3
            run(1, [180, 390, 410, 800], [0, 0, 0, 0]),  # K_c > T at 3, never succeeds
            run(2, [180, 200, 250, 300], [0, 1, 1, 1])]  # succeeds at 2, K_c < T throughout
    fixed = RunRecord(name="f", group="husky", algo="sac", terrain="HuskyEven",
                      reward="arrival", method="fixed-200", seed=0, max_episode_steps=400)
    fixed.trajectory_lengths = np.full(4, 200.0)
    table = tables.onset_table([*runs, fixed])
    assert len(table) == 3  # header, rule, the one CCE cell (the fixed-K run is not CCE's)
    assert table[2] == ("| HuskyEven | arrival | SAC | 3200 | 3 | 2.5 [2, 3] (2) | "
                        "2.5 [2, 3] (2) | 2 of 3 |")
    assert tables.onset_table([fixed]) == ["*(No finished CCE run yet.)*"]


def test_missing_results_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit):
        report.main(["--profile", "nothing", "--results", str(tmp_path)])
    assert "run examples/reproduce.py --profile nothing first" in capsys.readouterr().err


# -- the README's results table ------------------------------------------------------------------
def test_readme_table_is_generated_from_results_json_between_its_markers(grid, tmp_path):
    results, docs, _ = grid
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{summary.README_START}\nold\n{summary.README_END}\noutro\n")
    assert report.main(["--results", str(results), "--output", str(docs),
                        "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith(f"intro\n{summary.README_START}\n| learner | terrain | CCE test SR")
    assert text.endswith(f"\n{summary.README_END}\noutro\n")
    table = text.split(summary.README_START)[1].split(summary.README_END)[0].strip().splitlines()
    assert 3 <= len(table) <= 15
    assert all(line.startswith("|") for line in table)
    # Per learner and terrain: CCE against the best of the paper's baselines, after Holm.
    assert ("| REINFORCE (paper lr 1e-4) | even | 92 [90, 93] | fixed 300 + max entropy 32 "
            "[30, 33] | +60 [+58, +62] | CCE better |") in table
    assert "| PPO | uneven | 20 [20, 20] | fixed 200 60 [60, 60] | -40 [-40, -40] | CCE worse |" \
        in table
    assert "| Ego-graph (planner): no learning | uneven | planner: 52 [50, 53] | | | |" in table
    # It reads results.json only: the same file gives the same table.
    again = tmp_path / "again.md"
    again.write_text(f"{summary.README_START}\n{summary.README_END}\n")
    results_page.replace_readme_table(again, docs / "results.json")
    assert again.read_text().splitlines()[1:-1] == table
    with pytest.raises(SystemExit):  # no such README: refused before any work
        report.main(["--results", str(results), "--readme", str(tmp_path / "missing.md")])
    # Without the markers: a clear error, the file untouched.
    readme.write_text("no markers\n")
    with pytest.raises(SystemExit, match="needs the lines"):
        results_page.replace_readme_table(readme, docs / "results.json")
    assert readme.read_text() == "no markers\n"


def test_grid_wall_time_counts_side_by_side_invocations_once():
    invocations = [
        {"started": "2026-12-14 10:00:00", "wall_seconds": 3600.0},
        {"started": "2026-12-14 10:30:00", "wall_seconds": 3600.0},  # overlaps the first
        {"started": "2026-12-14 12:00:00", "wall_seconds": 600.0},
        {"wall_seconds": 60.0},  # no start time logged
    ]
    assert results_page.grid_wall_seconds(invocations) == 5400.0 + 600.0 + 60.0


def test_the_page_says_whether_a_maze_learner_learns_medium_at_fixed_100():
    """The pre-registered bar: mean over seeds of the success over the last 50 episodes."""
    def run(algo: str, seed: int, last_50: int, method: str = "fixed-100") -> RunRecord:
        successes = np.r_[np.zeros(50), np.ones(last_50), np.zeros(50 - last_50)]
        return RunRecord(name=f"{algo}-{seed}", group="pointmaze", algo=algo,
                         terrain="PointMazeMedium", reward=None, method=method, seed=seed,
                         successes=successes)

    records = [run("reinforce-defaults", 0, 50), run("reinforce-defaults", 1, 0),  # mean 0.5
               run("reinforce", 0, 24), run("reinforce", 1, 25),  # mean 0.49
               run("reinforce", 2, 50, method="cce")]  # another method: not the bar's cell
    grid_learner, defaults = tables.maze_learning_lines(records)
    assert "per seed 0.48, 0.50 (mean 0.49): **does not learn Medium**" in grid_learner
    assert defaults.startswith("- REINFORCE (script defaults):")
    assert "per seed 1.00, 0.00 (mean 0.50): **learns Medium**" in defaults


def test_the_committed_pages_are_the_generators_output():
    """docs/results.md, its appendix and results.json are what report.py writes from the
    committed runs (a rebuild leaves git clean): spot-checked against the committed runs."""
    page = (ROOT / "docs" / "results.md").read_text().splitlines()
    assert max(len(line) for line in page[:results_page.SUMMARY_LINES]) <= 300
    data = json.loads((ROOT / "docs" / "results.json").read_text())
    assert data["summary"]["resamples"] >= 50_000
    best = next(e for e in data["summary"]["comparisons"]
                if (e["learner"], e["terrain"], e["baseline"], e["metric"], e["alpha"])
                == ("reinforce-defaults", "HuskyUneven", "fixed-300", "success_rate", 3200))
    text = stats.format_difference((*best["difference"], 10), 0)
    assert f"gets +0 [+0, +0] and {text}" in "\n".join(page)
