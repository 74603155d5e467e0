"""cce_deploy: a saved policy as one module, traced, exported to ONNX and run by onnxruntime,
gives the actions ``load_policy(run)(obs)`` gives; a Discrete policy is its logits' argmax;
the package needs numpy and torch only."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

import cce_deploy
from cce_deploy import ExportMismatchError, export_onnx, load_policy, save_policy
from cce_experiments import formats

ROOT = Path(__file__).resolve().parent.parent
OBSERVATIONS = 1000
ATOL = 1e-5  # onnxruntime against load_policy, in action units (the bounds are within +-3)

# The env the tiny policies below act in: 4-D observations, 2-D actions in a box whose
# dimensions differ, or Discrete(3) starting at 1.
NORMALIZATION = {"mean": np.array([1.0, -2.0, 0.0, 5.0]), "var": np.array([4.0, 0.25, 1.0, 9.0]),
                 "epsilon": 1e-8, "clip": 3.0}
BOX = {"action_low": [-2.0, 0.5], "action_high": [2.0, 3.0]}
POLICIES: dict[str, dict[str, Any]] = {
    # PPO and REINFORCE: the Gaussian's mean clipped, observations normalised.
    "clip, normalised": {"squash": "clip", "obs_normalization": NORMALIZATION, **BOX},
    # SAC: the tanh-squashed mean, raw observations.
    "tanh": {"squash": "tanh", **BOX},
    # A categorical policy: the most likely action of Discrete(3, start=1).
    "argmax, normalised": {"squash": "argmax", "obs_normalization": NORMALIZATION,
                           "action_low": 1, "action_high": 3},
}


def tiny_policy(folder: Path, squash: str, seed: int = 0, **kwargs: Any) -> Path:
    """A policy of random weights (large enough that the squash saturates somewhere)."""
    folder.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)
    outputs = 3 if squash == "argmax" else 2
    actor = torch.nn.Sequential(torch.nn.Linear(4, 16), torch.nn.Tanh(),
                                torch.nn.Linear(16, 16), torch.nn.Tanh(),
                                torch.nn.Linear(16, outputs))
    with torch.no_grad():
        actor[-1].weight.mul_(4.0)
    save_policy(folder, actor, algo="test", env_id="Tiny-v0", observation_shape=[4],
                activation="tanh", squash=squash, args={"seed": seed}, **kwargs)
    return folder


def observations(count: int = OBSERVATIONS, seed: int = 1) -> np.ndarray:
    """Observations around and well beyond NORMALIZATION's range (some reach its clip)."""
    rng = np.random.default_rng(seed)
    spread = NORMALIZATION["mean"] + 4 * np.sqrt(NORMALIZATION["var"]) * rng.standard_normal(
        (count, 4))
    return spread.astype(np.float32)


def onnx_actions(model: Path, batch: np.ndarray) -> np.ndarray:
    import onnxruntime

    session = onnxruntime.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    return session.run(["action"], {"observation": batch})[0]


def assert_same_actions(actual: np.ndarray, policy: cce_deploy.Policy, batch: np.ndarray
                        ) -> None:
    """``actual`` is what ``policy`` gives on ``batch``: to ATOL in a box; the same action of
    a Discrete space wherever its most likely action leads by more than 1e-4 in logit (where
    two logits tie within float rounding, either is the argmax)."""
    expected = policy(batch)
    assert actual.shape == expected.shape and actual.dtype == expected.dtype
    if not policy.discrete:
        np.testing.assert_allclose(actual, expected, rtol=0, atol=ATOL)
        return
    with torch.no_grad():
        logits = policy.as_module().actor_output(torch.from_numpy(batch)).numpy()
    top_two = np.sort(logits, axis=-1)[:, -2:]
    clear = top_two[:, 1] - top_two[:, 0] > 1e-4
    assert clear.sum() >= 0.9 * len(batch)
    np.testing.assert_array_equal(actual[clear], expected[clear])


@pytest.mark.parametrize("kind", list(POLICIES))
def test_onnxruntime_gives_the_actions_of_load_policy(kind: str, tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime", reason="the export extra: pip install 'cce-rl[export]'")
    run = tiny_policy(tmp_path / "run", **POLICIES[kind])
    model = export_onnx(run, tmp_path / "policy.onnx")
    policy = load_policy(run)
    batch = observations()
    actions = onnx_actions(model, batch)
    assert_same_actions(actions, policy, batch)
    # The actions span the box (or every Discrete action): the squash and the rescaling are
    # in the model, not a constant.
    if policy.discrete:
        assert set(np.unique(actions)) == {1, 2, 3}
    else:
        assert np.all(actions.min(0) <= policy.action_low + 0.2)
        assert np.all(actions.max(0) >= policy.action_high - 0.2)


def expected_actions(payload: dict[str, Any], batch: np.ndarray) -> np.ndarray:
    """The format's equations (cce_deploy.policy's docstring), in numpy float64."""
    x = batch.astype(np.float64)
    if (norm := payload["obs_normalization"]) is not None:
        x = np.clip((x - norm["mean"].numpy()) / np.sqrt(norm["var"].numpy() + norm["epsilon"]),
                    -norm["clip"], norm["clip"])
    for i, (weight, bias) in enumerate(zip(payload["weights"], payload["biases"], strict=True)):
        x = (np.tanh(x) if i else x) @ weight.double().numpy().T + bias.double().numpy()
    if payload["squash"] == "argmax":
        return payload["action_low"][0] + np.argmax(x, axis=-1)
    y = np.tanh(x) if payload["squash"] == "tanh" else np.clip(x, -1, 1)
    low, high = np.array(payload["action_low"]), np.array(payload["action_high"])
    return low + (y + 1) / 2 * (high - low)


@pytest.mark.parametrize("kind", list(POLICIES))
def test_the_module_is_the_whole_policy_of_the_format(kind: str, tmp_path: Path) -> None:
    """Normalisation, the MLP, the squash and the rescaling are all in ``as_module()``."""
    run = tiny_policy(tmp_path, **POLICIES[kind])
    payload = torch.load(run / "policy.pt", weights_only=True)
    batch = observations()
    with torch.no_grad():
        actions = load_policy(run).as_module()(torch.from_numpy(batch)).numpy()
    expected = expected_actions(payload, batch)
    if payload["squash"] == "argmax":
        assert (actions == expected).mean() > 0.99  # float32 against float64 at near-ties
    else:
        np.testing.assert_allclose(actions, expected, rtol=0, atol=ATOL)


@pytest.mark.parametrize("kind", list(POLICIES))
def test_torch_export_and_jit_trace_of_the_module_give_the_policys_actions(
        kind: str, tmp_path: Path) -> None:
    policy = load_policy(tiny_policy(tmp_path, **POLICIES[kind]))
    module = policy.as_module()
    example = torch.from_numpy(observations(8, seed=2))
    exported = torch.export.export(module, (example,),
                                   dynamic_shapes=({0: torch.export.Dim("batch")},)).module()
    with warnings.catch_warnings():  # torch 2.13 deprecates torch.jit
        warnings.simplefilter("ignore", DeprecationWarning)
        traced = torch.jit.trace(module, (example,))
    batch = observations()
    for compiled in (exported, traced):
        with torch.no_grad():
            assert_same_actions(compiled(torch.from_numpy(batch)).numpy(), policy, batch)


def test_the_module_is_a_frozen_copy(tmp_path: Path) -> None:
    policy = load_policy(tiny_policy(tmp_path, **POLICIES["tanh"]))
    module = policy.as_module()
    assert not module.training and not any(p.requires_grad for p in module.parameters())
    before = policy(observations(5))
    with torch.no_grad():
        module.actor[0].weight.zero_()
    np.testing.assert_array_equal(policy(observations(5)), before)


def test_an_argmax_policy_acts_in_its_discrete_space(tmp_path: Path) -> None:
    run = tiny_policy(tmp_path, **POLICIES["argmax, normalised"])
    payload = torch.load(run / "policy.pt", weights_only=True)
    assert (payload["squash"], payload["action_low"], payload["action_high"]) == (
        "argmax", [1], [3])
    policy = load_policy(run)
    assert policy.discrete and policy.action_low.tolist() == [1]
    single = policy(observations(1)[0])
    assert isinstance(single, int) and single in (1, 2, 3)
    batch = policy(observations(7))
    assert batch.shape == (7,) and batch.dtype == np.int64
    # Without bounds, the actions are 0 .. n - 1 (a Discrete(n) space).
    default = tiny_policy(tmp_path / "default", squash="argmax")
    assert torch.load(default / "policy.pt", weights_only=True)["action_high"] == [2]
    assert set(np.unique(load_policy(default)(observations()))) <= {0, 1, 2}


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"squash": "argmax", "action_low": 0, "action_high": 4},
     r"the actor outputs 3 logits but actions 0 to 4 are 5"),
    ({"squash": "argmax", "action_low": 0.5, "action_high": 2.5},
     r"squash 'argmax' takes action_low and action_high as one integer each"),
    ({"squash": "clip"}, r"squash 'clip' needs action_low and action_high"),
    ({"squash": "softmax", **BOX}, r"squash must be one of \('clip', 'tanh', 'argmax'\)"),
])
def test_bounds_that_do_not_fit_the_squash_are_refused(kwargs, message, tmp_path: Path):
    with pytest.raises(ValueError, match=message):
        tiny_policy(tmp_path, **kwargs)
    assert not (tmp_path / "policy.pt").exists()


def test_the_run_formats_reexport_the_policy_of_cce_deploy() -> None:
    assert formats.load_policy is cce_deploy.load_policy
    assert formats.save_policy is cce_deploy.save_policy
    assert formats.Policy is cce_deploy.Policy and formats.POLICY_FORMAT == "cce-rl/policy-v1"


def test_a_missing_export_dependency_is_one_line_naming_the_extra(tmp_path, monkeypatch):
    run = tiny_policy(tmp_path / "run", **POLICIES["tanh"])
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # as if it were not installed
    with pytest.raises(ImportError) as error:
        export_onnx(run, tmp_path / "policy.onnx")
    assert str(error.value) == ('export_onnx needs onnxruntime, which is not installed: '
                                'pip install "cce-rl[export]"')
    assert not (tmp_path / "policy.onnx").exists()


def test_an_export_whose_actions_differ_is_not_written(tmp_path, monkeypatch):
    """The check compares onnxruntime with load_policy: a model that computed something else
    (here: the policy is made to disagree with it) is refused, and no file is left."""
    pytest.importorskip("onnxruntime", reason="the export extra: pip install 'cce-rl[export]'")
    run = tiny_policy(tmp_path / "run", **POLICIES["clip, normalised"])
    original = cce_deploy.Policy.__call__
    monkeypatch.setattr(cce_deploy.Policy, "__call__",
                        lambda self, obs: original(self, obs) + np.float32(1e-3))
    with pytest.raises(ExportMismatchError, match=r"was not written: the actions differ by up "
                                                  r"to 0\.0008 of the action half-width .* on 1000 "
                                                  r"observations"):
        export_onnx(run, tmp_path / "policy.onnx")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_cce_deploy_loads_runs_and_exports_with_numpy_and_torch_only(tmp_path: Path) -> None:
    """What a robot installs: no gymnasium, none of the project's other packages."""
    pytest.importorskip("onnxruntime", reason="the export extra: pip install 'cce-rl[export]'")
    run = tiny_policy(tmp_path / "run", **POLICIES["clip, normalised"])
    code = ("import sys, numpy as np\n"
            "from cce_deploy import export_onnx, load_policy\n"
            f"policy = load_policy({str(run)!r})\n"
            "print(policy(np.zeros(4)).shape)\n"
            f"export_onnx({str(run)!r}, {str(tmp_path / 'p.onnx')!r})\n"
            "print(sorted(name for name in sys.modules if name.split('.')[0] in {'gymnasium',"
            " 'cce_wrappers', 'cce_envs', 'cce_experiments', 'cce_sb3', 'algos'}))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            cwd=tmp_path, timeout=600, env={**_one_thread(), "PYTHONPATH": ""})
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == ["(2,)", "[]"]


@pytest.mark.parametrize(("script", "env_id", "squash"), [
    ("ppo", "MountainCarContinuous-v0", "clip"), ("sac", "Pendulum-v1", "tanh")])
def test_the_onnx_export_of_a_real_run_acts_as_its_policy(tmp_path, script, env_id, squash):
    """A short run of the script (PPO normalises its observations; SAC does not), its
    policy.pt exported, and onnxruntime on 1000 observations that the env itself gave."""
    pytest.importorskip("onnxruntime", reason="the export extra: pip install 'cce-rl[export]'")
    import gymnasium as gym

    import algos.ppo
    import algos.sac

    module = {"ppo": algos.ppo, "sac": algos.sac}[script]
    extra = {"batch_size": 16} if script == "sac" else {}
    module.main(module.Args(env_id=env_id, max_episode_steps=50, total_episodes=2,
                            hidden_sizes=(16, 16), output_dir=str(tmp_path), run_name="run",
                            save_model=True, progress=False, **extra))
    run = tmp_path / "run"
    policy = load_policy(run)
    assert policy.squash == squash
    assert (torch.load(run / "policy.pt", weights_only=True)["obs_normalization"] is not None
            ) == (script == "ppo")
    env = gym.make(env_id)
    env.action_space.seed(0)
    seen, (observation, _) = [], env.reset(seed=0)
    while len(seen) < OBSERVATIONS:
        seen.append(observation)
        observation, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            observation, _ = env.reset()
    batch = np.asarray(seen, dtype=np.float32)
    assert_same_actions(onnx_actions(export_onnx(run, tmp_path / "p.onnx"), batch), policy, batch)


def _one_thread() -> dict[str, str]:
    import os

    return {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def test_the_export_command(tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime", reason="the export extra: pip install 'cce-rl[export]'")
    run = tiny_policy(tmp_path / "run", **POLICIES["argmax, normalised"])
    command = [sys.executable, "-m", "cce_deploy.export"]
    result = subprocess.run([*command, str(run), str(tmp_path)], capture_output=True,
                            text=True, cwd=ROOT, timeout=600, env=_one_thread())
    assert result.returncode == 0, result.stderr
    assert result.stdout == (f"wrote {tmp_path / 'policy.onnx'}: the test policy of Tiny-v0 "
                             "(argmax), whose actions onnxruntime reproduced on 1000 "
                             "observations\n")
    assert "Warning" not in result.stderr  # torch's exporter deprecation is not the user's
    refused = subprocess.run([*command, str(tmp_path / "nothing"), str(tmp_path / "x.onnx")],
                             capture_output=True, text=True, cwd=ROOT, timeout=600,
                             env=_one_thread())
    assert refused.returncode == 2
    assert refused.stderr.splitlines()[-1] == (f"python -m cce_deploy.export: error: no policy "
                                               f"checkpoint at {tmp_path / 'nothing'}")
