"""Progress in logs: when stdout is not a terminal (nohup, CI, ``make run``, ``> log.txt``)
the scripts print a line every ``--log-interval-seconds`` (0: at every episode end) and one
at the end; on a terminal they print none (the tqdm bar on stderr stays)."""

from __future__ import annotations

import os
import pty
import re
import subprocess
from pathlib import Path

import pytest

from tests.test_algos import ALGOS, ENV_ID, ROOT, command, run, subprocess_env

LINE = re.compile(r"progress: episode (\d+)(/\d+)? \| samples (\d+)(/\d+)? \((\d+)%\) \| "
                  r"return (-?[\d.]+|-) \| success ([\d.]+ \(last \d+\)|-) \| K_c (\d+) \| "
                  r"(\d+) samples/s \| ETA (\d+h\d\dm|\d+m\d\ds|-)")
FLAGS = ["--env-id", ENV_ID, "--k0", "5", "--alpha", "50", "--hidden-sizes", "16", "16",
         "--threads", "1"]


def progress_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("progress:")]


def test_a_log_file_gets_progress_lines(tmp_path: Path) -> None:
    """As the issue has it: ``python algos/ppo.py --total-timesteps 20000 ... > log.txt``
    (small here: 1000 steps, a line every second)."""
    log = tmp_path / "log.txt"
    with log.open("w") as stdout:
        result = subprocess.run(
            [*command("ppo", "path"), *FLAGS, "--total-timesteps", "1000",
             "--log-interval-seconds", "1", "--output-dir", str(tmp_path), "--run-name", "run"],
            stdout=stdout, stderr=subprocess.PIPE, text=True, env=subprocess_env(), timeout=600,
            cwd=ROOT)
    assert result.returncode == 0, result.stderr
    text = log.read_text()
    lines = progress_lines(text)
    assert lines and all(LINE.fullmatch(line) for line in lines), lines
    # The last one comes at the end, just before the summary line; samples of the budget.
    last = LINE.fullmatch(lines[-1])
    assert last is not None and last.group(4) == "/1000"
    assert text.strip().splitlines()[-2] == lines[-1]
    assert text.strip().splitlines()[-1].startswith("summary: algo=ppo ")


@pytest.mark.parametrize("name", ALGOS)
def test_an_interval_of_0_gives_a_line_per_episode(name: str, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture) -> None:
    summary = run(name, tmp_path, total_episodes=5, progress=True, log_interval_seconds=0.0)
    lines = progress_lines(capsys.readouterr().out)
    assert len(lines) == summary["episodes"] + 1  # every episode end, and the end
    episodes = [int(LINE.fullmatch(line).group(1)) for line in lines]  # type: ignore[union-attr]
    assert episodes == [1, 2, 3, 4, 5, 5]
    assert all("/5 | samples" in line for line in lines)


def test_no_progress_prints_no_lines(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run("ppo", tmp_path, total_episodes=3, progress=False, log_interval_seconds=0.0)
    assert progress_lines(capsys.readouterr().out) == []


def test_a_terminal_gets_no_lines(tmp_path: Path) -> None:
    """stdout a terminal (a pseudo-terminal here): no progress lines, the summary line only."""
    leader, follower = pty.openpty()
    try:
        result = subprocess.run(
            [*command("reinforce", "module"), *FLAGS, "--total-episodes", "3",
             "--log-interval-seconds", "0", "--output-dir", str(tmp_path)],
            stdout=follower, stderr=subprocess.PIPE, text=True, env=subprocess_env(),
            timeout=600, cwd=ROOT)
        os.close(follower)
        output = b""
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # the terminal's other end is closed: all read
                break
            if not chunk:
                break
            output += chunk
    finally:
        os.close(leader)
    assert result.returncode == 0, result.stderr
    text = output.decode()
    assert "summary: algo=reinforce" in text and progress_lines(text) == []
