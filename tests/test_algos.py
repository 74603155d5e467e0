"""The training scripts in ``algos/``: boundaries honoured, outputs written, learning, errors.

Most runs call each script's ``main(Args(...))`` in-process (no interpreter start-up); a few
real subprocess calls cover the command line (``python -m algos.<name>`` and ``python
algos/<name>.py``): ``--help``, exit status 0, and bad values. The env is the sparse-reward
goal-reaching line of ``tests/sparse_goal_env.py``.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import itertools
import json
import math
import os
import subprocess
import sys
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from cce_experiments import training
from cce_experiments.formats import (
    EPISODE_KEYS,
    POLICY_FORMAT,
    SUMMARY_FORMAT,
    episode_success,
    load_policy,
    load_summary,
)

ROOT = Path(__file__).resolve().parents[1]
ALGOS = ("reinforce", "ppo", "sac")
ENV_ID = "tests.sparse_goal_env:SparseGoal-v0"
# Tiny networks and budgets: every run below performs several updates in about a second.
TINY: dict[str, Any] = {
    "env_id": ENV_ID, "max_episode_steps": 25, "total_episodes": 4, "hidden_sizes": (16, 16),
    "k0": 5, "alpha": 50.0, "fixed_length": 10, "progress": False,
}
TINY_EXTRA: dict[str, dict[str, Any]] = {"reinforce": {}, "ppo": {}, "sac": {"batch_size": 16}}
MODES: dict[str, dict[str, Any]] = {
    "cce": {"trajectory": "cce"},
    "fixed": {"trajectory": "fixed"},
    "fixed+ent": {"trajectory": "fixed", "ent_coef": 0.01},
}


@cache
def algo(name: str) -> ModuleType:
    """The training script ``algos.<name>``."""
    return importlib.import_module(f"algos.{name}")


def initial_policy_entropy(name: str) -> Any:
    """The script's H_0 of its initial policy, ``(args, N) -> float``."""
    return algo("sac").initial_policy_entropy if name == "sac" \
        else training.clipped_initial_entropy


def run(name: str, tmp_path: Path, run_name: str = "run", **overrides: Any) -> dict[str, Any]:
    module = algo(name)
    kwargs = {**TINY, **TINY_EXTRA[name], "output_dir": str(tmp_path), "run_name": run_name,
              **overrides}
    return module.main(module.Args(**kwargs))


def expected_boundaries(summary: dict[str, Any]) -> int:
    """Boundary flags implied by the episodes: ceil(length / K) per episode."""
    episodes = summary["per_episode"]
    return sum(math.ceil(length / k) for length, k in
               zip(episodes["length"], episodes["trajectory_length"], strict=True))


def subprocess_env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


# -- smoke: every algorithm x {cce, fixed, fixed + max entropy} ------------------------------
@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("name", ALGOS)
def test_tiny_budget_updates_at_every_boundary(name: str, mode: str, tmp_path: Path) -> None:
    summary = run(name, tmp_path, **MODES[mode])
    run_dir = tmp_path / "run"
    assert list(run_dir.glob("events.out.tfevents.*")), "no TensorBoard events written"
    assert load_summary(run_dir) == json.loads(json.dumps(summary))
    assert summary["updates"] >= 2
    # One update per boundary flag: the wrapper's count and the count the episodes imply.
    assert summary["updates"] == summary["trajectories"] == expected_boundaries(summary)
    assert summary["samples_used"] == sum(summary["per_episode"]["length"])
    if mode != "cce":
        assert set(summary["per_episode"]["trajectory_length"]) == {TINY["fixed_length"]}


@pytest.mark.parametrize("name", ALGOS)
def test_tensorboard_keys(name: str, tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run(name, tmp_path)
    events = EventAccumulator(str(tmp_path / "run"))
    events.Reload()
    scalars = set(events.Tags()["scalars"])
    expected = {"charts/episodic_return", "charts/episodic_length", "charts/SPS",
                "cce/trajectory_length", "cce/policy_entropy", "cce/samples_used",
                "cce/budget_saved", "cce/updates", "losses/entropy"}
    assert expected <= scalars
    assert any(tag.startswith("losses/") and tag != "losses/entropy" for tag in scalars)
    assert "hyperparameters/text_summary" in events.Tags()["tensors"]


@pytest.mark.parametrize("name", ALGOS)
def test_cce_length_follows_reported_entropy(name: str, tmp_path: Path) -> None:
    """K_c of every episode is eq. 5 of the entropy in force (H_0: the first one)."""
    lr = {"reinforce": 0.05, "ppo": 0.02, "sac": 0.01}[name]
    summary = run(name, tmp_path, total_episodes=6, learning_rate=lr, alpha=200.0, ent_coef=0.1)
    episodes = summary["per_episode"]
    h0, floor = summary["initial_entropy"], summary["entropy_floor"]
    if name == "sac":  # H_0 is measured at the first boundary: in force from episode 1 on
        assert episodes["policy_entropy"][0] is None and episodes["trajectory_length"][0] == 5
        episodes = {key: values[1:] for key, values in episodes.items()}
    else:  # the initial policy's entropy, measured by the wrapper at the first reset
        assert episodes["policy_entropy"][0] == h0
        assert floor == training.cce_entropy_floor(algo(name).Args(), 1)
    entropies = episodes["policy_entropy"]
    # Seeds 0-4, AVX-512 and AVX2 kernels: it changed at every episode (6 of 6; SAC 5 of 5).
    assert len(set(entropies)) > 1, "the entropy should change with these learning rates"
    for h, k in zip(entropies, episodes["trajectory_length"], strict=True):
        ratio = (h - floor) / (h0 - floor)
        assert k == max(1, round(200.0 - ratio * (200.0 - TINY["k0"])))


# -- PPO bootstrapping and SAC's replay capacity ----------------------------------------------
def test_ppo_gae_bootstraps_unless_terminated() -> None:
    gae = algo("ppo").gae
    rewards, values = np.array([0.0, 1.0]), np.array([0.5, 0.5])
    cut = gae(rewards, values, next_value=2.0, gamma=0.9, lam=1.0)
    assert cut[1] == pytest.approx(1.0 + 0.9 * 2.0 - 0.5)
    assert cut[0] == pytest.approx(0.0 + 0.9 * 0.5 - 0.5 + 0.9 * cut[1])
    terminated = gae(rewards, values, next_value=0.0, gamma=0.9, lam=1.0)
    assert terminated[1] == pytest.approx(1.0 - 0.5)


def test_ppo_bootstraps_at_cuts_and_truncations(tmp_path: Path, monkeypatch) -> None:
    module = algo("ppo")
    next_values: list[float] = []
    original = module.gae

    def recording_gae(rewards, values, next_value, gamma, lam):  # type: ignore[no-untyped-def]
        next_values.append(next_value)
        return original(rewards, values, next_value, gamma, lam)

    monkeypatch.setattr(module, "gae", recording_gae)
    summary = run("ppo", tmp_path, trajectory="fixed", fixed_length=7, total_episodes=12)
    # SparseGoal terminates on success only: exactly those trajectories end unbootstrapped.
    successes = sum(bool(s) for s in summary["per_episode"]["success"])
    assert len(next_values) == summary["updates"]
    assert sum(v == 0.0 for v in next_values) == successes
    assert len(next_values) > successes  # cuts at K = 7 and truncations at T = 25 bootstrap


def test_sac_replay_capacity_follows_trajectory_length(tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run("sac", tmp_path, trajectory="fixed", fixed_length=6, buffer_trajectories=2,
        total_episodes=3)
    events = EventAccumulator(str(tmp_path / "run"))
    events.Reload()
    sizes = [int(event.value) for event in events.Scalars("cce/replay_size")]
    assert max(sizes) == 12 and sizes[0] == 6  # two trajectories of K = 6 at most


# -- checkpoints and the summary format ------------------------------------------------------
@pytest.mark.parametrize("name", ALGOS)
def test_saved_policy_loads_without_the_script(name: str, tmp_path: Path) -> None:
    extra = {"normalize_obs": True} if name == "ppo" else {}
    run(name, tmp_path, save_model=True, **extra)
    run_dir = tmp_path / "run"
    args = json.loads((run_dir / "args.json").read_text())
    assert args["env_id"] == ENV_ID and args["run_name"] == "run"
    policy = load_policy(run_dir)
    assert policy.meta["format"] == POLICY_FORMAT and policy.algo == name
    assert policy.args == args
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=0)
    action = policy(obs)
    assert action.shape == env.action_space.shape and action.dtype == np.float32
    assert env.action_space.contains(action)
    batch = np.stack([obs, -obs, 10 * obs])
    actions = policy(batch)
    assert actions.shape == (3, 1) and np.array_equal(actions[0], action)
    assert np.all(np.abs(actions) <= 1.0)
    assert np.array_equal(policy(batch), actions)  # deterministic
    with pytest.raises(ValueError, match="shape"):
        policy(np.zeros(3))


def test_summary_format(tmp_path: Path) -> None:
    summary = run("reinforce", tmp_path, total_episodes=5, max_episode_steps=None)
    assert summary["args"]["max_episode_steps"] == 25  # T defaults to the registered limit
    assert summary["format"] == SUMMARY_FORMAT
    assert set(summary["per_episode"]) == set(EPISODE_KEYS)
    assert all(len(values) == 5 for values in summary["per_episode"].values())
    assert summary["budget"] == 5 * 25
    # Every episode of a summary ran to its end, so the saving is over finished episodes only:
    # no unfinished episode's remaining steps count as saved.
    assert summary["samples_used"] == sum(summary["per_episode"]["length"])
    assert summary["budget_saved"] == pytest.approx(1 - summary["samples_used"] / 125)
    samples = summary["per_episode"]["samples_used"]
    assert samples == list(np.cumsum(summary["per_episode"]["length"]))
    successes = summary["per_episode"]["success"][-summary["last_n"]:]
    assert summary["success_rate_last"] == pytest.approx(np.mean(successes))
    assert summary["args"]["seed"] == summary["seed"] == 1


def test_episode_success_reads_is_success_then_success() -> None:
    assert episode_success({"is_success": np.bool_(True)}) is True
    assert episode_success({"is_success": False, "success": True}) is False
    assert episode_success({"success": 1.0}) is True  # gymnasium-robotics' Maze envs
    assert episode_success({"navigation": {"success": True}}) is None
    assert episode_success({"episode": {}}) is None


# -- determinism -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ALGOS)
def test_same_seed_same_returns(name: str, tmp_path: Path) -> None:
    settings = {"total_episodes": 12, "learning_rate": 0.01}
    first = run(name, tmp_path, run_name="a", **settings)["per_episode"]
    second = run(name, tmp_path, run_name="b", **settings)["per_episode"]
    other = run(name, tmp_path, run_name="c", seed=2, **settings)["per_episode"]
    # At least one success on each of seeds 0-4 (AVX-512 and AVX2 kernels); the first one
    # comes from the initial policy, before any update, so no float path decides it.
    assert any(first["success"]), "no episode reached the goal: the check would be weak"
    assert first["return"] == second["return"] and first["length"] == second["length"]
    assert first["policy_entropy"] == second["policy_entropy"]
    assert (first["length"], first["policy_entropy"]) != (other["length"],
                                                         other["policy_entropy"])


# -- errors ----------------------------------------------------------------------------------
BAD_VALUES = {
    "unknown env": ({"env_id": "NoSuchEnv-v0"}, r"unknown --env-id 'NoSuchEnv-v0'"),
    "k0 > alpha": ({"k0": 60, "alpha": 50.0}, r"--k0 \(60\) must be <= --alpha \(50.0\)"),
    "negative lr": ({"learning_rate": -1e-3}, r"--learning-rate must be > 0, got -0.001"),
}


@pytest.mark.parametrize("case", list(BAD_VALUES))
@pytest.mark.parametrize("name", ALGOS)
def test_bad_values_raise_before_training(name: str, case: str, tmp_path: Path) -> None:
    overrides, message = BAD_VALUES[case]
    with pytest.raises(training.ArgsError, match=message):
        run(name, tmp_path, **overrides)
    assert not (tmp_path / "run").exists()


def command(name: str, form: str) -> list[str]:
    """The command line of a training script: ``python -m algos.<name>`` (``module``) or
    ``python algos/<name>.py`` (``path``, as CleanRL's scripts run)."""
    return [sys.executable, *(["-m", f"algos.{name}"] if form == "module"
                              else [str(ROOT / "algos" / f"{name}.py")])]


@pytest.mark.parametrize(
    ("name", "form", "flags", "message"),
    [
        ("reinforce", "module", ["--env-id", "NoSuchEnv-v0"], "unknown --env-id 'NoSuchEnv-v0'"),
        ("ppo", "path", ["--k0", "400", "--alpha", "300"],
         "--k0 (400) must be <= --alpha (300.0)"),
        ("sac", "module", ["--learning-rate", "-0.1"], "--learning-rate must be > 0, got -0.1"),
    ],
)
def test_cli_bad_values_exit_non_zero(name: str, form: str, flags: list[str], message: str,
                                      tmp_path: Path) -> None:
    result = subprocess.run(
        [*command(name, form), *flags, "--output-dir", str(tmp_path)], capture_output=True,
        text=True, env=subprocess_env(), timeout=120, cwd=tmp_path,
    )
    assert result.returncode == 2
    assert f"{name}.py: error: {message}" in result.stderr
    assert "Traceback" not in result.stderr
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("form", ["module", "path"])
@pytest.mark.parametrize("name", ALGOS)
def test_cli_runs_and_prints_summary(name: str, form: str, tmp_path: Path) -> None:
    flags = ["--env-id", ENV_ID, "--max-episode-steps", "25", "--total-episodes", "3",
             "--k0", "5", "--alpha", "50", "--hidden-sizes", "16", "16", "--output-dir",
             str(tmp_path), "--run-name", "cli", "--save-model"]
    result = subprocess.run([*command(name, form), *flags], capture_output=True, text=True,
                            env=subprocess_env(), timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    last_line = result.stdout.strip().splitlines()[-1]
    assert last_line.startswith(f"summary: algo={name} ") and "budget_saved=" in last_line
    assert {"summary.json", "policy.pt", "args.json"} <= {p.name for p in
                                                          (tmp_path / "cli").iterdir()}


def field_docstrings(path: Path, class_name: str) -> dict[str, str]:
    """The docstring under each field of the class ``class_name`` in ``path`` (``ast``)."""
    tree = ast.parse(path.read_text())
    (args_class,) = [node for node in tree.body
                     if isinstance(node, ast.ClassDef) and node.name == class_name]
    return {field.target.id: str(doc.value.value)
            for field, doc in itertools.pairwise(args_class.body)
            if isinstance(field, ast.AnnAssign) and isinstance(field.target, ast.Name)
            and isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant)}


@pytest.mark.parametrize("name", ALGOS)
def test_help_documents_every_flag(name: str) -> None:
    """Every flag is in ``--help`` with its docstring: the script's own (``Args``) and the
    ones every script has (``cce_experiments.training.RunArgs``); one or two lines each."""
    result = subprocess.run([*command(name, "module"), "--help"], capture_output=True,
                            text=True, timeout=120, env={**subprocess_env(), "COLUMNS": "200"})
    assert result.returncode == 0, result.stderr
    text = " ".join(result.stdout.replace("│", " ").split())
    shared = ROOT / "cce_experiments" / "training.py"
    raw = field_docstrings(shared, "RunArgs") | field_docstrings(
        ROOT / "algos" / f"{name}.py", "Args")
    docs = {flag: " ".join(doc.split()) for flag, doc in raw.items()}
    for field in dataclasses.fields(algo(name).Args):
        assert f"--{field.name.replace('_', '-')}" in text
        assert field.name in docs, f"Args.{field.name} has no docstring"
        assert " ".join(docs[field.name].split()[:4]) in text, field.name
    assert all(doc.count("\n") <= 1 for doc in raw.values()), \
        [flag for flag, doc in raw.items() if doc.count("\n") > 1]
    for flag in ("--env-id", "--seed", "--trajectory", "--k0", "--alpha", "--fixed-length",
                 "--ent-coef", "--total-episodes", "--max-episode-steps", "--learning-rate",
                 "--hidden-sizes", "--save-model", "--torch-deterministic"):
        assert flag in text


# -- learning on the sparse-reward goal env ---------------------------------------------------
# The scripts' defaults: only the budget and CCE's k0 and alpha are given (as a user would on
# an env of their own). The defaults were chosen on cce/PointGoal-v0, not on this env.
LEARNING: dict[str, dict[str, Any]] = {
    "reinforce": {"total_episodes": 300},
    "ppo": {"total_episodes": 300},
    "sac": {"total_episodes": 200},
}
# Seeded training takes another floating-point path on another CPU (MKL, oneDNN and ATen pick
# kernels by instruction set), so no one seed's outcome is asserted: each threshold below holds
# with a wide margin on every seed tried (see the test's docstring); the test runs two of them.
LEARNING_SEEDS = (1, 2)


@pytest.mark.slow
@pytest.mark.parametrize("seed", LEARNING_SEEDS)
@pytest.mark.parametrize("name", ALGOS)
def test_learns_sparse_goal_reaching_with_defaults(name: str, seed: int, tmp_path: Path) -> None:
    """Each script's defaults learn the 1-D sparse goal, and its saved deterministic policy
    drives to the goal from either side. Depends on floating point (a training outcome).

    Tried: seeds 0-4 for each algorithm, natively on an AVX-512 Xeon and with an AVX2 CPU's
    kernels (``MKL_ENABLE_INSTRUCTIONS=AVX2 ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2``),
    1 thread, deterministic algorithms on. Lowest figures of those 30 runs:
    ``success_rate_last`` 1.0 (REINFORCE), 0.84 (PPO, seed 1, AVX-512), 0.88 (SAC, seed 2,
    AVX2): asserted >= 0.6 (the initial policy succeeds in ~15 %). The deterministic policy
    ended within twice the goal radius in 100 of 100 evaluation episodes in all 30 runs (an
    untrained one: 0 of 100): asserted >= 90. Runs seeds 1 (the scripts' default) and 2.

    Not asserted: that the deterministic policy *enters* the goal region. Where its mean
    crosses 0 is a float accident: PPO seed 1 on AVX-512 learns to stop at 0.13 from one goal,
    just outside the radius of 0.1 (its stochastic policy jitters in), so it succeeds in 48 of
    100 episodes there and in 100 of 100 with AVX2 kernels."""
    module = algo(name)
    summary = module.main(module.Args(
        env_id=ENV_ID, max_episode_steps=25, k0=5, alpha=100.0, progress=False,
        output_dir=str(tmp_path), run_name="run", summary_window=50, save_model=True,
        seed=seed, threads=1, torch_deterministic=True, **LEARNING[name]))
    assert summary["success_rate_last"] >= 0.6, summary["success_rate_last"]
    # The saved deterministic policy, on fresh seeded episodes: it heads for the goal from
    # either side (0.6 away) and ends in the goal region or within twice its radius of it.
    policy = load_policy(tmp_path / "run")
    env = gym.make(ENV_ID)
    radius = env.unwrapped.radius
    near = successes = 0
    for episode in range(100):
        obs, _ = env.reset(seed=1000 + episode)
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy(obs))
        successes += bool(info["is_success"])
        near += bool(abs(float(obs[0])) < 2 * radius)
    assert near >= 90, f"{near} of 100 episodes ended near the goal ({successes} reached it)"


@pytest.mark.parametrize("name", ALGOS)
def test_the_module_docstring_is_short_and_links_to_its_page(name: str) -> None:
    """The rationale lives on the script's docs page; the docstring says what the script is,
    where it differs from the textbook algorithm, and where the rest is."""
    docstring = algo(name).__doc__
    assert len(docstring.strip().splitlines()) <= 25
    assert f"docs/scripts/{name}.md" in docstring


# -- the wrapper stack ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ALGOS)
def test_every_script_checks_its_wrapper_stack_once_before_training(
        name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """cce_wrappers.check_wrapper_order (TimeLimit inside the boundary wrapper, observation
    changes inside a probed one) on the env the script steps, before any run file."""
    from cce_wrappers import TrajectoryBoundaryWrapper, check_wrapper_order

    module = algo(name)
    checked: list[Any] = []
    monkeypatch.setattr(module, "check_wrapper_order",
                        lambda env: checked.append(env) or check_wrapper_order(env))
    run(name, tmp_path, total_episodes=2)
    assert len(checked) == 1 and isinstance(checked[0], TrajectoryBoundaryWrapper)

    def refuse(env: Any) -> None:
        raise ValueError("wrong order")

    monkeypatch.setattr(module, "check_wrapper_order", refuse)
    with pytest.raises(ValueError, match="wrong order"):
        run(name, tmp_path, run_name="refused")
    assert not (tmp_path / "refused").exists()
