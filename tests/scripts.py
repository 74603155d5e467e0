"""The command-line scripts of ``examples/`` and ``benchmarks/``, loaded by path for tests that
call their ``main`` in-process (they are scripts, not an importable package)."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

from cce_experiments.speed import load_script

ROOT = Path(__file__).resolve().parent.parent


def script(relative: str) -> ModuleType:
    """``script("examples/report.py")``: that file as the module ``script_examples_report``."""
    name = "script_" + relative.removesuffix(".py").replace("/", "_")
    return load_script(ROOT / relative, name)
