"""`cce_wrappers` imports with gymnasium and numpy only."""

from __future__ import annotations

import subprocess
import sys


def test_cce_wrappers_pulls_in_no_heavy_dependency():
    code = (
        "import sys, cce_wrappers\n"
        "heavy = {'torch', 'pybullet', 'mujoco', 'tyro', 'tensorboard', 'matplotlib', "
        "'gymnasium_robotics', 'cce_envs'}\n"
        "print(sorted(heavy & set(sys.modules)))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == "[]"
