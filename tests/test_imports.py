"""What each package and each folder of scripts may import (docs/architecture.md): `cce_wrappers`
gymnasium and numpy only, no arrow pointing up the layers, and the scripts on top: `algos/`
imports `cce_wrappers` and `cce_experiments` (`formats` and `training`, nothing else of it),
`benchmarks/` imports `algos` explicitly, `examples/` never imports `algos` (the grid runs the
training scripts as processes). Checked on the source of every module and script."""

from __future__ import annotations

import ast
import os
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
    "cce_experiments": ("cce_experiments", {"cce_experiments", "cce_envs", "cce_wrappers",
                                            "cce_deploy"}, None),
    "cce_sb3": ("cce_sb3", {"cce_sb3", "cce_wrappers"}, None),
    # What a deploying user installs: numpy and torch (onnx, onnxruntime: its export extra).
    "cce_deploy": ("cce_deploy", {"cce_deploy"}, {"numpy", "torch", "onnx", "onnxruntime"}),
}
PROJECT = {"cce_wrappers", "cce_envs", "cce_experiments", "cce_sb3", "cce_deploy", "algos",
           "examples", "benchmarks", "tests", "envs"}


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


# Folder of scripts -> (the project's packages its files may import, third-party allowed at
# all: None for any).
SCRIPTS: dict[str, tuple[set[str], set[str] | None]] = {
    "algos": ({"cce_experiments", "cce_wrappers"}, {"gymnasium", "numpy", "torch"}),
    "benchmarks": ({"algos", "cce_wrappers", "cce_envs", "cce_experiments"}, None),
    "examples": ({"cce_wrappers", "cce_envs", "cce_experiments", "cce_sb3"}, None),
}
# What the training scripts take from cce_experiments: the run format and what they share.
ALGOS_FROM_EXPERIMENTS = {"cce_experiments.formats", "cce_experiments.training"}


def imported_modules(path: Path) -> set[str]:
    """The dotted names ``path`` imports; ``from a import b`` gives ``a.b`` (``b`` may be a
    submodule) as well as ``a``."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names |= {node.module, *(f"{node.module}.{alias.name}" for alias in node.names)}
    return names


def library_modules() -> list[tuple[str, Path]]:
    return [(package, path) for package, (folder, _, _) in LAYERS.items()
            for path in sorted((ROOT / folder).glob("*.py"))]


@pytest.mark.parametrize(("package", "path"), library_modules(),
                         ids=lambda value: getattr(value, "name", value))
def test_no_library_module_imports_upwards(package: str, path: Path) -> None:
    _, allowed, third_party = LAYERS[package]
    assert_imports_within(path, imported_names(path) - {"__future__", "."}, allowed,
                          third_party)


def assert_imports_within(path: Path, names: set[str], allowed: set[str],
                          third_party: set[str] | None) -> None:
    """``names`` (what ``path`` imports) holds of the project's packages only ``allowed`` and,
    unless ``third_party`` is None, of the rest only those and the standard library."""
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


def script_files() -> list[tuple[str, Path]]:
    return [(folder, path) for folder in SCRIPTS for path in sorted((ROOT / folder).glob("*.py"))]


@pytest.mark.parametrize(("folder", "path"), script_files(),
                         ids=lambda value: getattr(value, "name", value))
def test_scripts_import_only_the_layers_below(folder: str, path: Path) -> None:
    allowed, third_party = SCRIPTS[folder]
    names = imported_names(path) - {"__future__"}
    assert "." not in names, f"{path.relative_to(ROOT)} imports relatively"
    assert_imports_within(path, names, allowed, third_party)
    if folder == "algos":
        experiments = {".".join(name.split(".")[:2]) for name in imported_modules(path)
                       if name.startswith("cce_experiments.")}
        assert experiments <= ALGOS_FROM_EXPERIMENTS, \
            f"{path.relative_to(ROOT)} imports {sorted(experiments - ALGOS_FROM_EXPERIMENTS)}"


def test_only_the_training_scripts_import_what_they_share() -> None:
    """``cce_experiments.training`` (torch, tyro, TensorBoard) is the scripts' own: no library
    module, example or benchmark imports it."""
    importers = [path.relative_to(ROOT) for _, path in library_modules() + script_files()
                 if "cce_experiments.training" in imported_modules(path)
                 and path.parent.name != "algos" and path.stem != "training"]
    assert importers == []
    assert all("cce_experiments.training" in imported_modules(path)
               for path in (ROOT / "algos").glob("[!_]*.py"))


def test_the_script_check_sees_a_script_importing_another(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("import algos.ppo\nfrom cce_experiments import grid, formats\n")
    assert imported_names(module) == {"algos", "cce_experiments"}
    assert {"algos.ppo", "cce_experiments.grid", "cce_experiments.formats"} <= \
        imported_modules(module)


def test_the_training_scripts_run_as_modules_and_by_path() -> None:
    """``python -m algos.ppo`` from the repository root, and ``python algos/ppo.py`` (no
    PYTHONPATH: the installed packages and the script's own folder) both start."""
    for command in ([sys.executable, "-m", "algos.ppo", "--help"],
                    [sys.executable, str(ROOT / "algos" / "sac.py"), "--help"]):
        result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT,
                                timeout=300, env={key: value for key, value in os.environ.items()
                                                  if key != "PYTHONPATH"})
        assert result.returncode == 0, result.stderr
        assert "--k0" in result.stdout
