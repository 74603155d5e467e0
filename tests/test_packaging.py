"""The wrapper installs alone: the wheel's core requirements are gymnasium and numpy, and
``cce_wrappers`` imports and runs in a virtual environment holding only those (and what
they need), the wheel installed into it. Everything else is an extra."""

from __future__ import annotations

import importlib.metadata
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parent.parent
CORE = {"gymnasium", "numpy"}
EXTRAS = {"envs", "algos", "experiments", "ray", "sb3", "beyond", "docs", "export", "dev",
          "all"}


def requirements(metadata: str) -> list[Requirement]:
    return [Requirement(line.split(":", 1)[1].strip()) for line in metadata.splitlines()
            if line.startswith("Requires-Dist:")]


def core(requirement: Requirement) -> bool:
    """A requirement that holds without any extra on this interpreter."""
    return requirement.marker is None or requirement.marker.evaluate({"extra": ""})


def closure(names: set[str]) -> set[str]:
    """``names`` and every distribution they require (no extras), as installed here."""
    todo, seen = list(names), set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        for requirement in importlib.metadata.requires(name) or []:
            parsed = Requirement(requirement)
            if core(parsed):
                todo.append(parsed.name.lower().replace("_", "-"))
    return seen


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    # Built from a copy, so that setuptools' build/ and egg-info stay out of the checkout.
    source = tmp_path_factory.mktemp("source")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    for package in ("cce_wrappers", "envs", "cce_experiments", "cce_sb3", "cce_deploy", "algos"):
        shutil.copytree(ROOT / package, source / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "--quiet", "--wheel-dir", str(out), str(source)], check=True, cwd=source,
                   timeout=300)
    (built,) = out.glob("cce_rl-*.whl")
    return built


@pytest.mark.slow
def test_the_wheel_requires_gymnasium_and_numpy_only_and_declares_the_extras(wheel):
    with zipfile.ZipFile(wheel) as archive:
        metadata = next(archive.read(name).decode() for name in archive.namelist()
                        if name.endswith(".dist-info/METADATA"))
    declared = requirements(metadata)
    assert {r.name for r in declared if core(r)} == CORE
    extras = {line.split(":", 1)[1].strip() for line in metadata.splitlines()
              if line.startswith("Provides-Extra:")}
    assert extras == EXTRAS
    assert any(r.name == "torch" and not core(r) for r in declared)


@pytest.mark.slow
def test_cce_wrappers_works_in_a_venv_with_only_the_core_requirements(wheel, tmp_path):
    environment = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(environment)
    python = environment / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; "
                                "print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # The core requirements and their own, linked in from this interpreter's install: no
    # network, and nothing else of this venv (torch, pybullet, ...) is visible there.
    for name in closure(CORE):
        distribution = importlib.metadata.distribution(name)
        for top in {Path(str(file)).parts[0] for file in distribution.files or []}:
            source = Path(distribution.locate_file(top))
            if source.exists() and not (site / top).exists() and top != "..":
                (site / top).symlink_to(source)
    with zipfile.ZipFile(wheel) as archive:  # a pure-Python wheel installs by unpacking
        archive.extractall(site)
    check = ("import sys, gymnasium as gym, cce_wrappers\n"
             "from cce_wrappers import ConfidenceControlledExploration\n"
             "env = ConfidenceControlledExploration(gym.make('Pendulum-v1'), k0=5, alpha=50)\n"
             "env.reset(seed=0)\n"
             "flags = [env.step(env.action_space.sample())[4]['trajectory_boundary']\n"
             "         for _ in range(10)]\n"
             "assert flags.count(True) == 2, flags\n"
             "heavy = {'torch', 'pybullet', 'mujoco', 'matplotlib', 'cce_envs'}\n"
             "heavy &= set(sys.modules)\n"
             "assert not heavy, heavy\n"
             "print(cce_wrappers.__file__)\n")
    result = subprocess.run([str(python), "-I", "-c", check], capture_output=True, text=True,
                            cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().startswith(str(site))
    missing = subprocess.run([str(python), "-I", "-c", "import torch"], capture_output=True,
                             text=True, cwd=tmp_path)
    assert missing.returncode != 0  # the environment really holds the core only
