"""Every bad command-line value of ``algos/`` is refused before any work, in one line.

A value that passes validation but breaks the run later costs the whole budget (NaN passes
every ``<`` test: ``--max-kl nan`` trained to the end, then ``write_summary`` refused the NaN
and the run folder held only a TensorBoard file) or a traceback. Each case below asserts
that ``main`` raises ``cce_experiments.training.ArgsError`` (which the command line prints as
``<script>: error: ...`` with exit status 2) naming the flag, and that nothing was written: no run
folder, no TensorBoard file. Most cases run in-process; a few real subprocess calls prove
the exit status, the one ``error:`` line and the absence of a traceback.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest

from cce_experiments import training
from tests.test_algos import (
    ALGOS,
    TINY,
    TINY_EXTRA,
    algo,
    command,
    initial_policy_entropy,
    subprocess_env,
)

HUSKY = "cce/HuskyEvenArrival-v0"


def output_dir(tmp_path: Path) -> Path:
    """Deep enough that ``--run-name ../../x`` would still land inside ``tmp_path``."""
    return tmp_path / "a" / "b" / "out"


def refused(name: str, tmp_path: Path, **overrides: Any) -> str:
    """Run ``main`` with the tiny settings and ``overrides``; the ArgsError's message.
    Asserts that nothing was written under ``tmp_path`` (no run folder, no TensorBoard)."""
    module = algo(name)
    kwargs = {**TINY, **TINY_EXTRA[name], "output_dir": str(output_dir(tmp_path)),
              "run_name": "run", **overrides}
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(training.ArgsError) as caught:
        module.main(module.Args(**kwargs))
    message = str(caught.value)
    assert "\n" not in message
    assert sorted(tmp_path.rglob("*")) == before, "work happened before the check"
    return message


def float_flags(name: str) -> list[str]:
    """Every float flag of a script's Args (optional ones included)."""
    return [field.name for field in dataclasses.fields(algo(name).Args)
            if "float" in str(field.type)]


def dashed(flag: str) -> str:
    return "--" + flag.replace("_", "-")


# -- NaN and inf: every float flag must be finite --------------------------------------------
@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
@pytest.mark.parametrize(("name", "flag"), [(name, flag) for name in ALGOS
                                            for flag in float_flags(name)])
def test_every_float_flag_must_be_finite(name: str, flag: str, value: float,
                                         tmp_path: Path) -> None:
    message = refused(name, tmp_path, **{flag: value})
    assert re.search(rf"{dashed(flag)} must be finite and .*, got {value}", message), message


def test_the_flags_once_found_training_on_nan_are_among_them() -> None:
    assert {"max_kl", "max_grad_norm", "alpha", "entropy_floor", "ent_coef"} <= set(
        float_flags("reinforce"))
    assert {"max_grad_norm", "alpha", "entropy_floor", "ent_coef"} <= set(float_flags("ppo"))
    assert {"sac_alpha", "alpha", "entropy_floor", "ent_coef"} <= set(float_flags("sac"))


# -- named cases: each was once accepted, or a traceback ---------------------------------------
CASES: dict[str, tuple[dict[str, Any], str]] = {
    "alpha nan": ({"alpha": float("nan")}, r"--alpha must be finite and >= --k0, got nan"),
    "alpha inf": ({"alpha": float("inf")}, r"--alpha must be finite and >= --k0, got inf"),
    "ent-coef nan": ({"ent_coef": float("nan")}, r"--ent-coef must be finite and >= 0, got nan"),
    "entropy-floor nan": ({"entropy_floor": float("nan")},
                          r"--entropy-floor must be finite and < H_0.*, got nan"),
    "entropy-floor above H_0": ({"entropy_floor": 5.0},
                                r"--entropy-floor must be < H_0 = \d\.\d{4}, the initial "
                                r"policy's entropy \(1 action dimensions at --init-log-std "
                                r"[-\d.]+; .*\), got 5.0"),
    "seed -1": ({"seed": -1}, r"--seed must be in \[0, 2\*\*64 - 1\], got -1"),
    "seed 2**64": ({"seed": 2**64},
                   r"--seed must be in \[0, 2\*\*64 - 1\], got 18446744073709551616"),
    "env-kwargs wrong value": ({"env_id": HUSKY, "env_kwargs": '{"reward": 3}'},
                               r"""--env-kwargs '\{"reward": 3\}' must be keyword arguments """
                               rf"that --env-id '{HUSKY}' accepts: gym.make raised "
                               r"ValueError: reward must be one of \('paper', 'arrival'\), "
                               r"got 3"),
    "env-kwargs unknown key": ({"env_kwargs": '{"foo": 1}'},
                               r"""--env-kwargs '\{"foo": 1\}' must be keyword arguments that """
                               r"--env-id '.*' accepts: gym.make raised TypeError: .*"
                               r"unexpected keyword argument 'foo'"),
    "env-kwargs wrong type": ({"env_kwargs": '{"distance": "far"}'},
                              r"--env-kwargs .* must be keyword arguments that --env-id .* "
                              r"accepts: gym.make raised"),
    "env-kwargs max_episode_steps": ({"env_kwargs": '{"max_episode_steps": 10}'},
                                     r"--env-kwargs must not set max_episode_steps, got "
                                     r"""'\{"max_episode_steps": 10\}': pass """
                                     r"--max-episode-steps"),
    "env-kwargs horizon disagrees": ({"env_id": HUSKY, "env_kwargs": '{"horizon": 400}'},
                                     r"--env-kwargs .* gym.make raised ValueError: "
                                     r"horizon=400 disagrees with the time limit "
                                     r"max_episode_steps=25"),
    "run-name up": ({"run_name": "../../x"},
                    r"--run-name must be a plain directory name inside --output-dir .*, "
                    r"got '../../x'"),
    "run-name nested": ({"run_name": "a/b"}, r"--run-name must be a plain .*, got 'a/b'"),
    "run-name ..": ({"run_name": ".."}, r"--run-name must be a plain .*, got '\.\.'"),
    "run-name .": ({"run_name": "."}, r"--run-name must be a plain .*, got '\.'"),
    "run-name absolute": ({"run_name": "/tmp/x"}, r"--run-name must be a plain .*, got '/tmp/x'"),
    "exp-name with a separator": ({"run_name": None, "exp_name": "../../x"},
                                  r"--exp-name must not contain a path separator, "
                                  r"got '../../x'"),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("name", ALGOS)
def test_bad_values_are_refused_before_any_work(name: str, case: str, tmp_path: Path) -> None:
    overrides, pattern = CASES[case]
    message = refused(name, tmp_path, **overrides)
    assert re.search(pattern, message), message


@pytest.mark.parametrize("name", ["reinforce", "ppo"])
def test_max_grad_norm_and_max_kl_nan(name: str, tmp_path: Path) -> None:
    flags = ["max_grad_norm"] + (["max_kl"] if name == "reinforce" else ["target_kl"])
    for flag in flags:
        assert f"{dashed(flag)} must be finite" in refused(name, tmp_path,
                                                             **{flag: float("nan")})


def test_sac_alpha_nan(tmp_path: Path) -> None:
    assert "--sac-alpha must be finite and >= 0, got nan" in refused(
        "sac", tmp_path, sac_alpha=float("nan"))


@pytest.mark.parametrize("name", ALGOS)
def test_output_dir_that_is_a_file(name: str, tmp_path: Path) -> None:
    file = tmp_path / "a_file"
    file.write_text("not a directory")
    for output in (file, file / "below"):
        message = refused(name, tmp_path, output_dir=str(output))
        assert f"--output-dir must be a directory or a path where one can be created, got " \
               f"{str(output)!r} ({str(file)!r} is not a directory)" in message
    assert file.read_text() == "not a directory"


@pytest.mark.parametrize("name", ALGOS)
def test_run_name_that_is_a_file_or_a_link_out(name: str, tmp_path: Path) -> None:
    output, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    output.mkdir()
    elsewhere.mkdir()
    (output / "link").symlink_to(elsewhere, target_is_directory=True)
    (output / "file").write_text("")
    module = algo(name)
    for run_name, expected in (("link", "must stay inside --output-dir"),
                               ("file", "must name a directory")):
        kwargs = {**TINY, **TINY_EXTRA[name], "output_dir": str(output), "run_name": run_name}
        with pytest.raises(training.ArgsError, match=f"--run-name {expected}"):
            module.main(module.Args(**kwargs))
    assert not any(elsewhere.iterdir())
    assert sorted(p.name for p in output.iterdir()) == ["file", "link"]


@pytest.mark.parametrize("name", ALGOS)
def test_an_entropy_floor_just_below_h0_trains(name: str, tmp_path: Path) -> None:
    """The H_0 check is not stricter than the wrapper: a floor 0.02 nats under the initial
    entropy the check computes trains, and the H_0 the run measured is above it."""
    module = algo(name)
    args = module.Args(**{**TINY, **TINY_EXTRA[name], "output_dir": str(tmp_path),
                          "run_name": "run"})
    h_0 = initial_policy_entropy(name)(args, 1)
    summary = module.main(dataclasses.replace(args, entropy_floor=h_0 - 0.02))
    assert summary["entropy_floor"] == pytest.approx(h_0 - 0.02)
    assert summary["initial_entropy"] > h_0 - 0.02
    assert summary["initial_entropy"] == pytest.approx(h_0, abs=0.02)
    refused(name, tmp_path / "above", entropy_floor=h_0 + 1e-3)


@pytest.mark.parametrize("name", ALGOS)
def test_a_floor_above_h0_is_allowed_without_cce(name: str, tmp_path: Path) -> None:
    """--entropy-floor only enters eq. 5: a fixed-length run does not divide by it."""
    module = algo(name)
    module.check_args(module.Args(**{**TINY, **TINY_EXTRA[name], "trajectory": "fixed",
                                     "entropy_floor": 5.0, "output_dir": str(tmp_path)}))


# -- the command line: exit status 2, one error line, no traceback, nothing written ----------
@pytest.mark.parametrize(
    ("name", "flags", "message"),
    [
        ("reinforce", ["--max-kl", "nan"], "--max-kl must be finite and >= 0, got nan"),
        ("sac", ["--sac-alpha", "nan"], "--sac-alpha must be finite and >= 0, got nan"),
        ("ppo", ["--env-kwargs", '{"foo": 1}'], """--env-kwargs '{"foo": 1}' must be keyword"""),
        ("reinforce", ["--run-name", "../../x"],
         "--run-name must be a plain directory name inside --output-dir"),
        ("sac", ["--seed", "-1"], "--seed must be in [0, 2**64 - 1], got -1"),
    ],
)
def test_cli_prints_one_error_line(name: str, flags: list[str], message: str,
                                   tmp_path: Path) -> None:
    output = output_dir(tmp_path)
    result = subprocess.run(
        [*command(name, "module"), "--env-id", TINY["env_id"],
         "--max-episode-steps", "25", "--output-dir", str(output), *flags],
        capture_output=True, text=True, env=subprocess_env(), timeout=120, cwd=tmp_path,
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    error_lines = [line for line in result.stderr.splitlines() if ": error: " in line]
    assert len(error_lines) == 1 and error_lines[0].startswith(f"{name}.py: error: {message}"), \
        result.stderr
    assert not any(tmp_path.iterdir())  # no run folder, no TensorBoard file, anywhere


# -- k0 and alpha: by default the project's rule from T; CCE that cannot vary K is refused ----
@pytest.mark.parametrize("name", ALGOS)
def test_k0_and_alpha_default_to_the_rule_from_the_envs_own_t(name: str, tmp_path: Path) -> None:
    """T = 25 (the env's registered limit): k0 = T // 10 = 2 and alpha = 2 T = 50, recorded in
    the summary's args; the first episode's K is k0."""
    module = algo(name)
    summary = module.main(module.Args(**{**TINY, **TINY_EXTRA[name], "k0": None, "alpha": None,
                                         "max_episode_steps": None, "total_episodes": 2,
                                         "output_dir": str(tmp_path), "run_name": "run"}))
    assert (summary["args"]["k0"], summary["args"]["alpha"]) == (2, 50.0)
    assert summary["per_episode"]["trajectory_length"][0] == 2
    assert training.cce_schedule(module.Args(env_id=TINY["env_id"], max_episode_steps=400)) \
        == (40, 800.0)
    assert training.cce_schedule(module.Args(env_id=TINY["env_id"], k0=7)) == (7, 50.0)


CONSTANT_K = {
    "k0 = T": ({"k0": 25}, r"--k0 \(25\) must be below T = 25, the episode's step limit: every "
                           r"trajectory would be a whole episode, so CCE would make one update "
                           r"per episode \(a fixed K = T\); pass a smaller --k0, or "
                           r"--allow-constant-k to run it anyway"),
    "k0 > T, alpha by default": ({"k0": 40, "alpha": None},
                                 r"--k0 \(40\) must be below T = 25"),
    "alpha = k0": ({"k0": 5, "alpha": 5.0},
                   r"--alpha \(5.0\) must round to more than --k0 \(5\): K_c would be 5 "
                   r"whatever the entropy \(a fixed K, which --trajectory fixed "
                   r"--fixed-length 5 runs\); pass a larger --alpha, or --allow-constant-k"),
    "alpha rounds to k0": ({"k0": 5, "alpha": 5.4}, r"--alpha \(5.4\) must round to more "),
    "alpha by default below k0": ({"k0": 20, "alpha": None, "max_episode_steps": 8},
                                  r"--k0 \(20\) must be <= --alpha \(16.0, the default 2 T\)"),
    "k0 by default above alpha": ({"k0": None, "alpha": 1.5},
                                  r"--k0 \(2, the default T // 10\) must be <= --alpha \(1.5\)"),
}


@pytest.mark.parametrize("case", list(CONSTANT_K))
@pytest.mark.parametrize("name", ALGOS)
def test_cce_that_cannot_vary_k_is_refused(name: str, case: str, tmp_path: Path) -> None:
    overrides, pattern = CONSTANT_K[case]
    if name == "sac" and case == "k0 by default above alpha":
        pattern = r"--alpha is CCE's sensitivity"  # below 1 nothing else is said
        overrides = {**overrides, "alpha": 0.5}
    message = refused(name, tmp_path, **overrides)
    assert re.search(pattern, message), message


@pytest.mark.parametrize("name", ALGOS)
def test_constant_k_runs_when_asked_for_and_fixed_k_needs_no_flag(name: str,
                                                                  tmp_path: Path) -> None:
    """--allow-constant-k: k0 = T is one update per episode, as the refusal said; a fixed
    K of T (--trajectory fixed) is a baseline, never refused."""
    module = algo(name)
    summary = module.main(module.Args(**{**TINY, **TINY_EXTRA[name], "k0": 25,
                                         "allow_constant_k": True, "total_episodes": 3,
                                         "output_dir": str(tmp_path), "run_name": "run"}))
    assert min(summary["per_episode"]["trajectory_length"]) >= 25
    assert summary["updates"] == summary["episodes"] == 3
    module.check_args(module.Args(**{**TINY, **TINY_EXTRA[name], "k0": 25, "alpha": 25.0,
                                     "trajectory": "fixed", "fixed_length": 25,
                                     "output_dir": str(tmp_path)}))
    module.check_args(module.Args(**{**TINY, **TINY_EXTRA[name], "k0": 5, "alpha": 5.6,
                                     "output_dir": str(tmp_path)}))  # K in {5, 6}


def test_the_cli_refuses_k0_at_t_in_one_line(tmp_path: Path) -> None:
    result = subprocess.run(
        [*command("reinforce", "module"), "--env-id", TINY["env_id"], "--k0", "25",
         "--output-dir", str(tmp_path)],
        capture_output=True, text=True, env=subprocess_env(), timeout=120, cwd=tmp_path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    (line,) = [line for line in result.stderr.splitlines() if line.strip()]
    assert line.startswith("reinforce.py: error: --k0 (25) must be below T = 25") \
        and line.endswith("--allow-constant-k to run it anyway")
    assert not any(tmp_path.iterdir())


# -- one run per folder: --run-name reuse needs --overwrite ----------------------------------
@pytest.mark.parametrize("name", ALGOS)
def test_a_run_name_in_use_is_refused_and_overwrite_replaces_the_run(name: str,
                                                                     tmp_path: Path) -> None:
    """The second run of one --run-name used to overwrite policy.pt and summary.json and add a
    second TensorBoard file to the folder. Now it is refused before any work, and with
    --overwrite the earlier run's files are removed first: the folder holds one run."""
    module = algo(name)
    args = module.Args(**{**TINY, **TINY_EXTRA[name], "total_episodes": 2, "save_model": True,
                          "output_dir": str(tmp_path), "run_name": "same"})
    module.main(args)
    run_dir = tmp_path / "same"
    (run_dir / "eval.json").write_text("{}")  # the evaluation of the earlier policy
    (run_dir / "log.txt").write_text("kept")  # not a run's file (the grid's log)
    before = {path.name: path.stat().st_mtime_ns for path in run_dir.iterdir()}
    with pytest.raises(training.ArgsError) as caught:
        module.main(args)
    assert re.fullmatch(r"--run-name 'same' names an earlier run \('.*same' holds args.json, "
                        r"eval.json, policy.pt, summary.json, 1 TensorBoard event file\): pass "
                        r"--overwrite to replace it \(its files are removed first\), or choose "
                        r"another --run-name", str(caught.value)), str(caught.value)
    assert {path.name: path.stat().st_mtime_ns for path in run_dir.iterdir()} == before
    module.main(dataclasses.replace(args, overwrite=True, seed=2))
    assert len(list(run_dir.glob("events.out.tfevents.*"))) == 1
    assert not (run_dir / "eval.json").exists() and (run_dir / "log.txt").read_text() == "kept"
    assert json.loads((run_dir / "summary.json").read_text())["seed"] == 2


@pytest.mark.parametrize("name", ALGOS)
def test_a_grid_folder_holding_only_its_log_is_not_an_earlier_run(name: str,
                                                                  tmp_path: Path) -> None:
    """The grid creates the run folder and its log.txt before the training script starts."""
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "log.txt").write_text("$ python -m algos...\n")
    module = algo(name)
    module.check_args(module.Args(**{**TINY, **TINY_EXTRA[name], "output_dir": str(tmp_path),
                                     "run_name": "run"}))


def test_a_read_only_run_folder_is_refused(tmp_path: Path) -> None:
    run_dir = output_dir(tmp_path) / "run"
    run_dir.mkdir(parents=True)
    run_dir.chmod(0o500)
    try:
        if os.access(run_dir, os.W_OK):  # root ignores the mode bits
            pytest.skip("this user can write to a read-only folder")
        assert "--run-name must name a writable folder, got 'run'" in refused("ppo", tmp_path)
    finally:
        run_dir.chmod(0o700)


# -- the env's spaces and outputs --------------------------------------------------------------
FAULTY = "tests.faulty_env:FaultyEnv-v0"
BAD_SPACES = {
    "action bounds whose width overflows": (
        {"action_bound": 1.7e308},
        rf"--env-id '{FAULTY}' must have action bounds whose width is finite in float32 \(the "
        r"scripts send low \+ \(y \+ 1\) \* \(high - low\) / 2 for y in \[-1, 1\]\): the "
        r"action bounds must lie within float32's range .* got low=\[-1.7e\+308\] "
        r"high=\[1.7e\+308\]"),
    "bounds beyond float32": ({"action_bound": 1e39}, r"must have action bounds whose width"),
    "a 2-D action space": ({"action_shape": [2, 2]},
                           rf"--env-id '{FAULTY}' must have a bounded Box action space of "
                           r"shape \(N,\)( or Discrete)?, got Box\(-1.0, 1.0, \(2, 2\), "
                           r"float64\)"),
    "a 2-D observation space": ({"observation_shape": [2, 2]},
                                rf"--env-id '{FAULTY}' must have a Box observation space of "
                                r"shape \(N,\) \(pass --flatten-obs, gymnasium's "
                                r"FlattenObservation\), got Box\(-10.0, 10.0, \(2, 2\)"),
}


@pytest.mark.parametrize("case", list(BAD_SPACES))
@pytest.mark.parametrize("name", ALGOS)
def test_spaces_the_scripts_cannot_act_in_are_refused(name: str, case: str,
                                                      tmp_path: Path) -> None:
    """Each gave NaN actions or a traceback (a numpy broadcast, a torch matmul) before."""
    kwargs, pattern = BAD_SPACES[case]
    message = refused(name, tmp_path, env_id=FAULTY, env_kwargs=json.dumps(kwargs))
    assert re.search(pattern, message), message


FAULTS = {
    "a NaN reward": ({"fault": "reward", "fault_episode": 2, "fault_step": 4},
                     "the env returned a non-finite reward, nan, at step 4 of episode 2"),
    "an inf observation": ({"fault": "observation", "fault_value": "inf"},
                           "the env returned a non-finite observation, inf at index 0 of 1, "
                           "at step 3 of episode 1"),
    "a -inf reset observation": ({"fault": "reset", "fault_value": "-inf", "fault_episode": 3},
                                 "the env returned a non-finite observation, -inf at index 0 "
                                 "of 1, at the reset of episode 3"),
}


@pytest.mark.parametrize("case", list(FAULTS))
@pytest.mark.parametrize("name", ALGOS)
def test_a_non_finite_env_output_stops_the_run_at_once(name: str, case: str,
                                                       tmp_path: Path) -> None:
    """Before, the NaN reached the networks and the run ended in a traceback from wherever
    it surfaced first (the entropy probe, a NaN action, the summary writer)."""
    kwargs, expected = FAULTS[case]
    module = algo(name)
    args = module.Args(**{**TINY, **TINY_EXTRA[name], "env_id": FAULTY,
                          "env_kwargs": json.dumps(kwargs), "output_dir": str(tmp_path),
                          "run_name": "run", "save_model": True})
    with pytest.raises(training.EnvOutputError) as caught:
        module.main(args)
    assert str(caught.value) == (f"{expected}: the learner would train on it (its parameters "
                                 "would become NaN)")
    assert not (tmp_path / "run" / "summary.json").exists()


def test_the_cli_reports_a_non_finite_reward_in_one_line(tmp_path: Path) -> None:
    result = subprocess.run(
        [*command("sac", "module"), "--env-id", FAULTY, "--env-kwargs", '{"fault": "reward"}',
         "--output-dir", str(tmp_path), "--no-progress"],
        capture_output=True, text=True, env=subprocess_env(), timeout=300, cwd=tmp_path)
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert result.stderr.strip().splitlines()[-1] == (
        "sac.py: error: the env returned a non-finite reward, nan, at step 3 of episode 1: the "
        "learner would train on it (its parameters would become NaN)")
