"""The command-line scripts of ``examples/``, loaded by path for tests that call their ``main``
in-process (they are single files, not a package; the training scripts are the package
``algos``, imported as ``algos.ppo``)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent


def script(relative: str) -> ModuleType:
    """``script("examples/report.py")``: that file as the module ``script_examples_report``."""
    name = "script_" + relative.removesuffix(".py").replace("/", "_")
    spec = importlib.util.spec_from_file_location(name, ROOT / relative)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(module)
    return module
