"""What the speed benchmarks (``benchmarks/``) share: timed child processes, a training script
loaded as a module, and an env's own step rate.

Example:
    >>> env = thread_env("/tmp")
    >>> env["OMP_NUM_THREADS"], env["MKL_NUM_THREADS"], env["PYTHONPATH"]
    ('1', '1', '/tmp')
"""

from __future__ import annotations

import importlib.util
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType

import gymnasium as gym

__all__ = ["env_steps_per_second", "load_script", "thread_env", "timed"]


def thread_env(pythonpath: str) -> dict[str, str]:
    """The environment of a one-thread child process (torch's and MKL's thread pools)."""
    return {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "PYTHONPATH": pythonpath}


def timed(command: list[str], env: dict[str, str], cwd: str,
          timeout: float) -> tuple[float, float]:
    """Wall-clock and CPU seconds (user + sys) of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    result = subprocess.run(command, env=env, cwd=cwd, capture_output=True, text=True,
                            timeout=timeout)
    elapsed = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0:
        raise SystemExit(f"{command[1]} failed ({result.returncode}):\n{result.stderr[-3000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return elapsed, cpu


def load_script(path: Path, name: str) -> ModuleType:
    """Import a single-file script (e.g. ``algos/sac.py``) as the module ``name``, to call its
    ``Args`` and ``main`` in-process."""
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def env_steps_per_second(env_id: str, steps: int) -> float:
    """Steps per CPU second of ``gym.make(env_id)`` under seeded random actions, resets
    included (the ``cce/`` ids need ``import cce_envs`` first)."""
    env = gym.make(env_id)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    env.reset(seed=0)
    start = time.process_time()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    elapsed = time.process_time() - start
    env.close()
    return steps / elapsed
