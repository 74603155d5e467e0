"""The CleanRL recipe, examples/cleanrl_ppo_cce.py: CleanRL's PPO whose rollouts CCE sizes.

Specification: the script runs from the command line on gymnasium 1.x and writes CleanRL's
TensorBoard scalars plus ``cce/trajectory_length`` and ``cce/policy_entropy``; each rollout is
exactly the ``K`` the vector wrapper chose (CCE: from the entropy reported before it; fixed:
``--num-steps``, so the updates fall where CleanRL's do); every vector step is a sample
(SAME_STEP autoreset); a one-transition rollout trains (fixed-size minibatches, no per-minibatch
std of one sample); and bad flags fail with one ``error:`` line before any work.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from cce_wrappers import EntropyToLength, schedule_for_horizon
from tests.scripts import ROOT, script

RECIPE = ROOT / "examples" / "cleanrl_ppo_cce.py"
PENDULUM_T = 200  # Pendulum-v1's step limit, the recipe's default env
# CleanRL's TensorBoard scalars (charts/episodic_* once an episode has ended), and the recipe's.
CLEANRL_TAGS = {
    "charts/learning_rate", "charts/SPS", "charts/episodic_return", "charts/episodic_length",
    "losses/value_loss", "losses/policy_loss", "losses/entropy", "losses/old_approx_kl",
    "losses/approx_kl", "losses/clipfrac", "losses/explained_variance",
}
CCE_TAGS = {"cce/trajectory_length", "cce/policy_entropy"}
# Idle, a run of 2,000 steps takes about 15 s; a loaded 2-core CI box, ten times that at most.
TIMEOUT_S = 600


@pytest.fixture(scope="module")
def recipe():
    return script("examples/cleanrl_ppo_cce.py")


def run_recipe(tmp_path: Path, *flags: str) -> dict:
    """Run the script as a user would (one thread, in ``tmp_path``); return its summary."""
    summary_path = tmp_path / "summary.json"
    result = subprocess.run(
        [sys.executable, str(RECIPE), "--summary-json", str(summary_path), *flags],
        capture_output=True, text=True, cwd=tmp_path, timeout=TIMEOUT_S,
        env={**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"},
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "episodic_return=" in result.stdout  # CleanRL's per-episode line
    return json.loads(summary_path.read_text())


def scalar_tags(run_dir: Path) -> set[str]:
    assert list(run_dir.glob("events.out.tfevents.*")), f"no TensorBoard event file in {run_dir}"
    events = EventAccumulator(str(run_dir))
    events.Reload()
    return set(events.Tags()["scalars"])


def quiet_main(recipe, **kwargs) -> dict:
    with contextlib.redirect_stdout(io.StringIO()):
        return recipe.main(recipe.Args(**kwargs))


def check_rollouts(summary: dict) -> None:
    """Each update trained on one whole rollout, exactly the K the wrapper had flagged, and
    every vector step of every sub-env was a sample."""
    lengths = summary["rollout_lengths"]
    assert summary["iterations"] == len(lengths) == len(summary["update_steps"]) >= 2
    assert lengths == summary["trajectory_lengths"]
    steps = [summary["num_envs"] * sum(lengths[: i + 1]) for i in range(len(lengths))]
    assert summary["update_steps"] == steps
    assert summary["global_step"] == summary["samples_used"] == steps[-1]
    # Pendulum's episodes are all truncated at T: one return per T steps of each sub-env.
    assert len(summary["episodic_returns"]) == summary["num_envs"] * (
        summary["global_step"] // summary["num_envs"] // PENDULUM_T)


def test_cce_rollouts_follow_the_reported_entropy(tmp_path: Path) -> None:
    """With CCE, rollout i is schedule(H_i) long, H_0 reported before training and H_i after
    update i, and K_c moves. ``--ent-coef -1`` makes the loss push the log-std down by about
    the learning rate per Adam step whatever the seed, so the entropy falls and K_c must rise
    (with CleanRL's ent_coef=0 the entropy may as well rise above H_0, where K_c stays k0)."""
    summary = run_recipe(tmp_path, "--total-timesteps", "2000", "--ent-coef", "-1.0")
    check_rollouts(summary)
    k0, alpha = schedule_for_horizon(PENDULUM_T)
    assert (summary["k0"], summary["alpha"]) == (k0, alpha)
    entropies = summary["policy_entropies"]
    schedule = EntropyToLength(k0, alpha, initial_entropy=entropies[0])
    lengths = summary["rollout_lengths"]
    assert lengths == [schedule.length(h) for h in entropies[: len(lengths)]]
    assert lengths[0] == k0 and lengths[-1] >= 1.5 * k0, lengths
    assert scalar_tags(tmp_path / summary["run_dir"]) >= CLEANRL_TAGS | CCE_TAGS


def test_fixed_rollouts_update_on_cleanrls_schedule(tmp_path: Path) -> None:
    """``--trajectory fixed --num-steps 64`` updates every 64 vector steps, at exactly CleanRL's
    global steps: total_timesteps // batch_size iterations, the remainder unused."""
    summary = run_recipe(tmp_path, "--trajectory", "fixed", "--num-steps", "64",
                         "--num-envs", "2", "--total-timesteps", "1000")
    check_rollouts(summary)
    batch_size = 2 * 64
    assert summary["rollout_lengths"] == [64] * (1000 // batch_size)
    assert summary["update_steps"] == [batch_size * i for i in range(1, 1000 // batch_size + 1)]
    assert scalar_tags(tmp_path / summary["run_dir"]) >= CLEANRL_TAGS | CCE_TAGS


def test_one_transition_rollouts_train(recipe, tmp_path: Path,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """K_c = 1 gives a batch of one transition: one minibatch of one, trained without the
    per-minibatch advantage std (NaN for one sample, which would turn the policy into NaN and
    the next entropy report into an error). CleanRL's batch_size // num_minibatches would
    give minibatches of size 0 here."""
    monkeypatch.chdir(tmp_path)
    summary = quiet_main(recipe, k0=1, alpha=3, total_timesteps=40)
    assert summary["rollout_lengths"][0] == 1
    assert all(length in (1, 2, 3) for length in summary["rollout_lengths"])
    assert summary["global_step"] == sum(summary["rollout_lengths"])


@pytest.mark.parametrize(("flags", "message"), [
    ({"num_steps": 128}, "--num-steps is the rollout length of --trajectory fixed"),
    ({"trajectory": "fixed", "k0": 10}, "--k0 and --alpha set CCE's schedule"),
    ({"minibatch_size": 0}, "--minibatch-size must be >= 1, got 0"),
    ({"trajectory": "fixed", "num_steps": 0}, "--num-steps must be >= 1, got 0"),
    ({"total_timesteps": 10}, r"--total-timesteps 10 is less than one rollout, num_envs \* K"),
    ({"k0": 50, "alpha": 10}, "--k0/--alpha on Pendulum-v1: alpha must be >= k0"),
])
def test_bad_flags_fail_before_any_work(recipe, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        flags: dict, message: str) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(recipe.ArgsError, match=message):
        recipe.main(recipe.Args(**flags))
    assert not (tmp_path / "runs").exists()


def test_track_without_wandb_names_the_install(recipe) -> None:
    try:
        import wandb  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("wandb is installed")
    with pytest.raises(recipe.ArgsError, match="pip install wandb"):
        recipe.check_args(recipe.Args(track=True))


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is visible")
def test_cuda_without_a_device_is_refused(recipe) -> None:
    with pytest.raises(recipe.ArgsError, match="--cuda: torch sees no CUDA device"):
        recipe.check_args(recipe.Args(cuda=True))


def test_cli_error_is_one_line_with_status_2(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, str(RECIPE), "--trajectory", "fixed", "--k0", "10"],
        capture_output=True, text=True, cwd=tmp_path, timeout=TIMEOUT_S,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith(
        "cleanrl_ppo_cce.py: error: --k0 and --alpha set CCE's schedule")
