"""What each package may import (docs/ARCHITECTURE.md): `cce_wrappers` gymnasium and numpy
only, and no arrow pointing up the layers, checked on the source of every library module."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# Library package -> (its folder, the project's packages it may import, third-party allowed
# at all: None for any). The scripts (algos/, examples/, benchmarks/) sit on top of them all.
LAYERS: dict[str, tuple[str, set[str], set[str] | None]] = {
    "cce_wrappers": ("cce_wrappers", {"cce_wrappers"}, {"gymnasium", "numpy"}),
    "cce_envs": ("envs", {"cce_envs", "cce_wrappers"}, None),
    "cce_experiments": ("cce_experiments", {"cce_experiments", "cce_envs", "cce_wrappers"}, None),
    "cce_sb3": ("cce_sb3", {"cce_sb3", "cce_wrappers"}, None),
}
PROJECT = {"cce_wrappers", "cce_envs", "cce_experiments", "cce_sb3", "algos", "examples",
           "benchmarks", "tests", "envs"}


def imported_names(path: Path) -> set[str]:
    """The top-level names of every module ``path`` imports, function-level imports too."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
        elif isinstance(node, ast.ImportFrom):  # relative: the module's own package
            names.add(".")
    return names


def library_modules() -> list[tuple[str, Path]]:
    return [(package, path) for package, (folder, _, _) in LAYERS.items()
            for path in sorted((ROOT / folder).glob("*.py"))]


@pytest.mark.parametrize(("package", "path"), library_modules(),
                         ids=lambda value: getattr(value, "name", value))
def test_no_library_module_imports_upwards(package: str, path: Path) -> None:
    _, allowed, third_party = LAYERS[package]
    names = imported_names(path) - {"__future__", "."}
    project = names & PROJECT
    assert project <= allowed, f"{path.relative_to(ROOT)} imports {sorted(project - allowed)}"
    if third_party is not None:
        outside = {name for name in names - project - third_party
                   if name not in sys.stdlib_module_names}
        assert not outside, f"{path.relative_to(ROOT)} imports {sorted(outside)}"


def test_the_layer_check_sees_function_level_imports(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("def f():\n    import torch\n    from cce_experiments import grid\n")
    assert imported_names(module) == {"torch", "cce_experiments"}


def run_python(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, cwd=ROOT).stdout.strip()


def test_cce_wrappers_pulls_in_no_heavy_dependency():
    code = (
        "import sys, cce_wrappers\n"
        "assert 'torch' not in sys.modules\n"
        "heavy = {'torch', 'pybullet', 'mujoco', 'tyro', 'tensorboard', 'matplotlib', "
        "'gymnasium_robotics', 'cce_envs', 'cce_experiments', 'scipy'}\n"
        "print(sorted(heavy & set(sys.modules)))\n"
    )
    assert run_python(code) == "[]"


def test_the_report_needs_no_torch_and_only_figures_choose_a_backend():
    """Reading runs, statistics and the grid's plan import neither torch nor matplotlib; the
    page draws figures, so it selects Agg, and still needs no torch."""
    code = (
        "import sys\n"
        "import cce_experiments.formats, cce_experiments.plan, cce_experiments.records\n"
        "import cce_experiments.stats, cce_experiments.suite, cce_experiments.tables\n"
        "import cce_experiments.verdicts, cce_experiments.paper\n"
        "print(sorted({'torch', 'matplotlib'} & set(sys.modules)))\n"
        "import cce_experiments.page, matplotlib\n"
        "print('torch' in sys.modules, matplotlib.get_backend().lower())\n"
    )
    assert run_python(code).splitlines() == ["[]", "False agg"]
