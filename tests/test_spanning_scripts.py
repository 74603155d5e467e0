"""``--no-boundary-at-episode-end`` in all three scripts: one env's trajectories span episodes.

The paper's Algorithm 1 (the default) flags every episode end as a boundary too; in the
spanning mode a boundary comes every K steps counted across episode ends and resets, as
CleanRL's and SB3's ``n_steps`` rollouts. With it, our PPO at CleanRL's settings updates at
exactly the steps CleanRL's ``ppo_continuous_action.py`` updates at: every ``num_steps =
2048`` steps, ``num_iterations = total_timesteps // 2048`` times.
"""

from __future__ import annotations

import ast
import itertools
from pathlib import Path
from typing import Any

import pytest
import tyro
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from cce_experiments import training
from tests.test_algos import ALGOS, ROOT, algo, expected_boundaries, run
from tests.test_vector_scripts import boundary_lengths, recorded_rollouts


@pytest.mark.parametrize("name", ALGOS)
def test_a_boundary_every_k_steps_across_episode_ends(name: str, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    sizes = recorded_rollouts(name, monkeypatch) if name != "sac" else None
    spanning = run(name, tmp_path, run_name="spanning", trajectory="fixed", fixed_length=7,
                   total_episodes=6, boundary_at_episode_end=False)
    episodes = spanning["per_episode"]
    ends = episodes["samples_used"]
    assert any(end % 7 for end in ends), "no episode ended inside a trajectory"
    # The run stops at the 6th episode's end; the steps since the last boundary are taken
    # but not learned from (CleanRL never takes them; its runs end at a rollout's end).
    assert spanning["updates"] == spanning["trajectories"] == ends[-1] // 7
    assert spanning["samples_used"] == sum(episodes["length"]) == ends[-1]
    if sizes is not None:
        assert sizes == [(7, 1)] * spanning["updates"]
    paper = run(name, tmp_path, run_name="algorithm-1", trajectory="fixed", fixed_length=7,
                total_episodes=6)
    assert paper["updates"] == expected_boundaries(paper) > spanning["updates"]


def test_spanning_cce_chooses_k_at_every_trajectory(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """SAC reports its entropy at every boundary when trajectories span episodes (K is
    chosen at each trajectory's first step), not only at episode ends."""
    lengths = boundary_lengths(monkeypatch)
    steps: list[training.Step] = []
    original = training.Runner.step

    def recording(self: training.Runner, action: Any) -> training.Step:
        step = original(self, action)
        steps.append(step)
        return step

    monkeypatch.setattr(training.Runner, "step", recording)
    run("sac", tmp_path, boundary_at_episode_end=False, total_episodes=6, learning_rate=0.01,
        alpha=200.0)
    boundaries = [step for step in steps if step.boundary]
    assert [step.trajectory_length for step in boundaries] == lengths
    # Seeds 0-4 on an AVX2 EPYC: K_c changed at 1 to 7 boundaries inside an episode.
    changes = [after.trajectory_length != before.trajectory_length
               for before, after in itertools.pairwise(boundaries)
               if not before.ended[0]]
    assert any(changes), lengths


def cleanrl_settings() -> list[str]:
    """The flags of algos/ppo.py's docstring, "CleanRL's ppo_continuous_action settings"."""
    docstring = ast.get_docstring(ast.parse((ROOT / "algos" / "ppo.py").read_text()))
    assert docstring is not None
    block = docstring.split("CleanRL's ppo_continuous_action settings")[1].split("::")[1]
    return " ".join(line for line in block.split("\n\n")[1].splitlines()
                    if line.strip().startswith("--")).split()


def test_cleanrls_settings_span_episodes_with_its_rollout() -> None:
    settings = cleanrl_settings()
    assert "--no-boundary-at-episode-end" in settings
    args = tyro.cli(algo("ppo").Args, args=settings)
    assert not args.boundary_at_episode_end and args.trajectory == "fixed"
    assert args.fixed_length == 2048 and args.anneal_lr


@pytest.mark.parametrize("total_timesteps", [6144, 5000])
def test_our_ppo_at_cleanrls_settings_updates_at_cleanrls_steps(total_timesteps: int,
                                                                tmp_path: Path) -> None:
    """CleanRL: ``for iteration in range(1, total_timesteps // 2048 + 1)``, each iteration
    2048 steps then one update (at global_step 2048 * iteration). Pendulum's episodes (200
    steps) end inside the rollouts, which CleanRL's span."""
    module = algo("ppo")
    args = tyro.cli(module.Args, args=[
        *cleanrl_settings(), "--env-id", "Pendulum-v1", "--total-timesteps",
        str(total_timesteps), "--output-dir", str(tmp_path), "--run-name", "run",
        "--no-progress"])
    summary = module.main(args)
    events = EventAccumulator(str(tmp_path / "run"))
    events.Reload()
    update_steps = [event.step for event in events.Scalars("cce/updates")]
    iterations = total_timesteps // 2048
    assert update_steps == [2048 * iteration for iteration in range(1, iterations + 1)]
    assert summary["updates"] == iterations and summary["samples_used"] == 2048 * iterations
    assert summary["episodes"] == 2048 * iterations // 200


@pytest.mark.parametrize("name", ALGOS)
def test_k0_beyond_t_is_a_rollout_when_trajectories_span(name: str, tmp_path: Path) -> None:
    """Under Algorithm 1, k0 >= T is refused (CCE could not vary K); spanning, a K above T
    is a rollout over several episodes."""
    with pytest.raises(training.ArgsError, match="must be below T = 25"):
        run(name, tmp_path, run_name="refused", k0=40, alpha=100.0)
    summary = run(name, tmp_path, k0=40, alpha=100.0, total_episodes=5,
                  boundary_at_episode_end=False)
    assert summary["updates"] >= 1 and min(summary["per_episode"]["trajectory_length"]) >= 40
