"""REINFORCE's PointMaze settings are chosen on UMaze by a fixed, pre-registered rule."""

from __future__ import annotations

import shutil

import pytest

from cce_experiments.plan import (
    POINTMAZE_CHOSEN,
    POINTMAZE_LEARNERS,
    POINTMAZE_METHODS,
    RESULTS,
    build_runs,
)
from tests.scripts import script

select = script("examples/select_pointmaze.py")
SEEDS = range(5)


def test_selection_runs_every_candidate_at_fixed_100_on_umaze_only(tmp_path):
    runs = build_runs("pointmaze-selection", tmp_path)
    assert {(r.algo, r.env_id, r.method, r.seed) for r in runs} == {
        (name, "cce/PointMazeUMaze-v0", "fixed-100", seed)
        for name in POINTMAZE_LEARNERS for seed in SEEDS}
    for run in runs:
        train = run.commands[0]
        assert train[train.index("--total-episodes") + 1] == "100"
        assert train[train.index("--fixed-length") + 1] == "100"
        assert ("--max-kl" in train) == (run.algo == "reinforce-no-trust-region")


def scores(means: dict[str, float]) -> dict[str, dict[int, tuple[float, int | None]]]:
    return {name: {seed: (rate, None) for seed in SEEDS} for name, rate in means.items()}


def test_the_highest_mean_wins_and_a_tie_goes_to_the_candidate_listed_first():
    assert select.choose(scores({"reinforce": 0.2, "reinforce-no-trust-region": 0.9,
                                 "reinforce-defaults": 0.5})) == "reinforce-no-trust-region"
    assert select.choose(scores({"reinforce": 0.5, "reinforce-no-trust-region": 0.5,
                                 "reinforce-defaults": 0.5})) == "reinforce"


def test_nothing_is_chosen_while_a_seed_is_missing_and_the_page_says_what_to_run():
    partial = scores({name: 1.0 for name in POINTMAZE_LEARNERS})
    del partial["reinforce-defaults"][3]
    assert select.choose(partial) is None
    text = select.page(partial)
    assert "not run" in text and "--profile pointmaze-selection" in text
    assert "Chosen" not in text
    partial["reinforce-defaults"][3] = (0.0, None)
    assert "**Chosen: `reinforce`.**" in select.page(partial)


def test_the_full_grid_runs_the_setting_the_committed_selection_chose_on_medium_and_large():
    assert select.choose(select.candidate_scores(RESULTS)) == POINTMAZE_CHOSEN
    chosen = [r for r in build_runs("full") if r.algo == POINTMAZE_CHOSEN
              and r.group == "pointmaze"]
    assert {(r.env_id, r.method, r.seed) for r in chosen} == {
        (env_id, method, seed) for env_id in ("cce/PointMazeMedium-v0", "cce/PointMazeLarge-v0")
        for method in POINTMAZE_METHODS for seed in SEEDS}
    for run in chosen:  # the chosen flags, then the method's: nothing else changes
        train = run.commands[0]
        assert train[train.index("--no-progress") + 1:][:2] == POINTMAZE_METHODS[run.method][:2]


def test_a_results_folder_without_the_selection_runs_is_refused_and_nothing_written(
        tmp_path, capsys):
    output = tmp_path / "page.md"
    with pytest.raises(SystemExit) as exit_:
        select.main(["--results", str(tmp_path), "--output", str(output)])
    assert exit_.value.code == 2
    assert "no runs at" in capsys.readouterr().err and not output.exists()


def test_a_selection_run_whose_files_are_another_runs_is_left_out_with_a_warning(
        tmp_path, capsys):
    committed = RESULTS / "pointmaze-selection" / "runs"
    runs = tmp_path / "pointmaze-selection" / "runs"
    shutil.copytree(committed, runs)
    copied_over = "reinforce-defaults__PointMazeUMaze__fixed-100__s3"
    shutil.copy(committed / "reinforce__PointMazeUMaze__fixed-100__s3" / "summary.json",
                runs / copied_over / "summary.json")
    scores = select.candidate_scores(tmp_path)
    assert 3 not in scores["reinforce-defaults"] and len(scores["reinforce"]) == 5
    assert select.choose(scores) is None  # a candidate lacks a seed: nothing is chosen
    err = capsys.readouterr().err
    assert f"warning: left out {runs / copied_over}: summary.json: run_name is " in err
