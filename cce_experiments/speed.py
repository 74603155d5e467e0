"""What the speed benchmarks (``benchmarks/``) share: timed child processes, the CleanRL
checkout they compare with, and an env's own step rate.

Example:
    >>> env = thread_env("/tmp")
    >>> env["OMP_NUM_THREADS"], env["MKL_NUM_THREADS"], env["PYTHONPATH"]
    ('1', '1', '/tmp')
"""

from __future__ import annotations

import os
import resource
import subprocess
import time
from pathlib import Path

import gymnasium as gym

__all__ = ["CLEANRL_DIR_VARIABLE", "cleanrl_dir", "env_steps_per_second", "thread_env", "timed"]

#: The environment variable that names a CleanRL checkout when ``--cleanrl-dir`` is not given.
CLEANRL_DIR_VARIABLE = "CLEANRL_DIR"


def thread_env(pythonpath: str) -> dict[str, str]:
    """The environment of a one-thread child process (torch's and MKL's thread pools), with
    ``pythonpath`` (one folder, or several joined by ``os.pathsep``) as its PYTHONPATH."""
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


def cleanrl_dir(given: str | None, script: str) -> Path:
    """The CleanRL checkout holding ``script`` (e.g. ``ppo_continuous_action.py``):
    ``--cleanrl-dir`` when ``given``, else the environment variable ``CLEANRL_DIR``; a
    ``SystemExit`` naming both when neither is set or the folder lacks the script.

    Example:
        >>> cleanrl_dir("/nowhere", "ppo_continuous_action.py")
        Traceback (most recent call last):
        ...
        SystemExit: no ppo_continuous_action.py in the CleanRL checkout /nowhere (--cleanrl-dir)
    """
    source = "--cleanrl-dir"
    if given is None:
        given, source = os.environ.get(CLEANRL_DIR_VARIABLE), f"${CLEANRL_DIR_VARIABLE}"
    if not given:
        raise SystemExit(f"no CleanRL checkout: pass --cleanrl-dir or set the environment "
                         f"variable {CLEANRL_DIR_VARIABLE} to the folder holding CleanRL's "
                         f"{script} (the cleanrl/ folder of a clone at commit fe8d8a03)")
    folder = Path(given).resolve()
    if not (folder / script).is_file():
        raise SystemExit(f"no {script} in the CleanRL checkout {given} ({source})")
    return folder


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
