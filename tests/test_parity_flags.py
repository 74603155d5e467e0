"""The CleanRL flags every script takes: ``--total-timesteps``, ``--device``/``--cuda``,
``--track`` (Weights & Biases) and ``--capture-video``.

- ``--total-timesteps B`` is a step budget instead of ``--total-episodes E`` (one of the two;
  both are refused). Rollouts run while the next one fits in B (CleanRL's ``B // (N K)``
  rollouts at a fixed K); under Algorithm 1, where a trajectory ends with its episode,
  episodes run while ``samples + T <= B``. The summary's budget stays defined: T per
  finished episode plus the samples of the episodes still running at the end.
- ``--device cuda`` (``--cuda``) is refused when torch sees no GPU.
- ``--track`` needs wandb (refused without it, naming ``pip install wandb``) and logs
  offline unless ``WANDB_MODE`` is set.
- ``--capture-video`` needs moviepy and an env that renders ``rgb_array`` frames.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import torch

from tests.test_algos import ALGOS, run
from tests.test_cli_errors import refused
from tests.test_vector_scripts import recorded_rollouts


@pytest.mark.parametrize("name", ALGOS)
def test_a_step_budget_under_algorithm_1_runs_whole_episodes_that_fit(name: str,
                                                                      tmp_path: Path) -> None:
    summary = run(name, tmp_path, total_episodes=None, total_timesteps=130)
    episodes = summary["per_episode"]
    samples = summary["samples_used"]
    # Every episode ran to its end; the next one (up to T = 25 steps) would not have fitted.
    assert samples == sum(episodes["length"]) <= 130 < samples + 25
    assert summary["budget"] == 25 * summary["episodes"]
    assert summary["budget_saved"] == pytest.approx(1 - samples / summary["budget"])


def test_a_step_budget_of_spanning_rollouts_is_cleanrls_arithmetic(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sizes = recorded_rollouts("ppo", monkeypatch)
    summary = run("ppo", tmp_path, total_episodes=None, total_timesteps=100, trajectory="fixed",
                  fixed_length=8, boundary_at_episode_end=False)
    assert sizes == [(8, 1)] * (100 // 8) and summary["samples_used"] == 96
    unfinished = 96 - sum(summary["per_episode"]["length"])
    assert summary["budget"] == 25 * summary["episodes"] + unfinished


BUDGET_ERRORS = {
    "both budgets": ({"total_episodes": 10, "total_timesteps": 1000},
                     "--total-episodes (10) and --total-timesteps (1000) are two budgets: give "
                     "one"),
    "less than T under Algorithm 1": ({"total_episodes": None, "total_timesteps": 20},
                                      "--total-timesteps must be >= T = 25 with one env under "
                                      "Algorithm 1"),
    "less than one rollout": ({"total_episodes": None, "total_timesteps": 20, "num_envs": 4,
                               "trajectory": "fixed", "fixed_length": 6},
                              "--total-timesteps must hold one rollout, --num-envs * K = 4 * 6, "
                              "got 20"),
    "zero": ({"total_episodes": None, "total_timesteps": 0},
             "--total-timesteps must be >= 1, got 0"),
}


@pytest.mark.parametrize("case", list(BUDGET_ERRORS))
def test_budgets_that_cannot_run_are_refused(case: str, tmp_path: Path) -> None:
    overrides, message = BUDGET_ERRORS[case]
    assert message in refused("ppo", tmp_path, **overrides)


@pytest.mark.skipif(torch.cuda.is_available(), reason="torch sees a GPU here")
@pytest.mark.parametrize("name", ALGOS)
@pytest.mark.parametrize("flag", [{"device": "cuda"}, {"cuda": True}])
def test_cuda_without_a_gpu_is_refused(name: str, flag: dict, tmp_path: Path) -> None:
    message = refused(name, tmp_path, **flag)
    shown = "--cuda" if "cuda" in flag else "--device cuda"
    assert f"{shown}: torch sees no CUDA device" in message and "--device cpu" in message


@pytest.mark.skipif(not torch.cuda.is_available(), reason="torch sees no GPU here")
@pytest.mark.parametrize("name", ALGOS)
def test_the_scripts_train_on_a_gpu(name: str, tmp_path: Path) -> None:
    summary = run(name, tmp_path, device="cuda", total_episodes=3, save_model=True)
    assert summary["args"]["device"] == "cuda" and summary["updates"] >= 3


def pretend_missing(monkeypatch: pytest.MonkeyPatch, *modules: str) -> None:
    """``importlib.util.find_spec`` answers None for ``modules`` (as where not installed)."""
    original = importlib.util.find_spec

    def find_spec(name: str, *args: Any) -> Any:
        return None if name in modules else original(name, *args)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)


@pytest.mark.parametrize("name", ALGOS)
def test_track_without_wandb_is_refused(name: str, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    pretend_missing(monkeypatch, "wandb")
    assert "--track logs to Weights & Biases, which is not installed: pip install wandb" in \
        refused(name, tmp_path, track=True)


class FakeWandb(types.ModuleType):
    """Records what a run asks of wandb (the real one is an optional dependency)."""

    def __init__(self) -> None:
        super().__init__("wandb")
        self.calls: list[tuple[str, dict[str, Any]]] = []
        self.__spec__ = importlib.util.spec_from_loader("wandb", loader=None)

    def init(self, **kwargs: Any) -> None:
        import os

        self.calls.append(("init", {**kwargs, "WANDB_MODE": os.environ.get("WANDB_MODE")}))

    def finish(self) -> None:
        self.calls.append(("finish", {}))


@pytest.mark.parametrize("mode", [None, "online"])
def test_track_logs_to_wandb_offline_unless_the_user_says(mode: str | None, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    fake = FakeWandb()
    monkeypatch.setitem(sys.modules, "wandb", fake)
    if mode is None:
        monkeypatch.delenv("WANDB_MODE", raising=False)
    else:
        monkeypatch.setenv("WANDB_MODE", mode)
    run("ppo", tmp_path, track=True, wandb_project_name="proj", wandb_entity="team",
        total_episodes=2)
    (init, config), finish = fake.calls
    assert init == "init" and finish == ("finish", {})
    assert config["WANDB_MODE"] == (mode or "offline")
    assert (config["project"], config["entity"], config["name"]) == ("proj", "team", "run")
    assert config["sync_tensorboard"] is True and config["dir"] == str(tmp_path / "run")
    assert config["config"]["total_episodes"] == 2  # the run's args


@pytest.mark.parametrize("name", ALGOS)
def test_capture_video_needs_moviepy(name: str, tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    pretend_missing(monkeypatch, "moviepy")
    assert "--capture-video writes videos with moviepy, which is not installed: pip install " \
           "moviepy" in refused(name, tmp_path, capture_video=True)


def test_capture_video_needs_an_env_that_renders(tmp_path: Path) -> None:
    message = refused("ppo", tmp_path, capture_video=True)
    assert "--capture-video needs an env that renders rgb_array frames; --env-id " \
           "'tests.sparse_goal_env:SparseGoal-v0' renders []" in message


@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None, reason="moviepy is not installed")
def test_capture_video_records_env_0(tmp_path: Path) -> None:
    """The Husky renders headless (PyBullet's TinyRenderer); 30-step episodes keep it short."""
    run("ppo", tmp_path, env_id="cce/HuskyEvenArrival-v0", max_episode_steps=30, k0=3,
        alpha=60.0, capture_video=True, total_episodes=4, num_envs=2)
    videos = sorted(path.name for path in (tmp_path / "run" / "videos").iterdir())
    # RecordVideo's default schedule records episodes 0, 1, 8, 27, ... of sub-env 0.
    assert [name for name in videos if name.endswith(".mp4")] == ["rl-video-episode-0.mp4",
                                                                 "rl-video-episode-1.mp4"]


def test_an_earlier_runs_videos_belong_to_it(tmp_path: Path) -> None:
    """--overwrite removes them with the run's other files; without it they are named."""
    from cce_experiments import training

    (tmp_path / "run" / "videos").mkdir(parents=True)
    (tmp_path / "run" / "videos" / "rl-video-episode-0.mp4").write_bytes(b"")
    (tmp_path / "run" / "log.txt").write_text("the grid's")
    assert [path.name for path in training.earlier_run_files(tmp_path / "run")] == [
        "rl-video-episode-0.mp4"]
    assert "holds 1 file in videos/" in training.reuse_error("run", tmp_path / "run")
