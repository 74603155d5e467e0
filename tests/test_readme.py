"""The README's examples run as written, and the example script prints boundary timings."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.DOTALL)


def test_readme_python_examples_run_as_written():
    blocks = python_blocks()
    assert blocks, "the README must hold a python example"
    for block in blocks:
        result = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True,
                                cwd=ROOT, timeout=120)
        assert result.returncode == 0, result.stderr


def test_learner_example_updates_at_boundaries_and_grows_k():
    namespace: dict = {}
    exec(python_blocks()[0], namespace)  # the README's own code
    env = namespace["env"]
    assert env.trajectories_completed > 3
    assert env.trajectory_length > 100  # the entropy fell, so K_c grew past k0


def test_boundary_timings_example_prints_the_boundaries():
    result = subprocess.run([sys.executable, "examples/boundary_timings.py", "--episodes", "2"],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "[100, 200, 300, 400, 500, 600, 700, 800, 900, 999]" in result.stdout
    assert "budget saved" in result.stdout
