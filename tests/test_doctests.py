"""The examples in the library's docstrings run, as Gymnasium's do (``pytest --doctest-modules``
over the packages), here through each module's installed name (``cce_envs``, not ``envs``)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

PACKAGES = ("cce_wrappers", "cce_envs", "cce_experiments", "cce_sb3", "cce_deploy")


def module_names() -> list[str]:
    names = []
    for package in PACKAGES:
        names.append(package)
        try:
            path = importlib.import_module(package).__path__
        except ImportError:  # cce_sb3 without its extra: the package's test skips, below
            continue
        names += [f"{package}.{info.name}" for info in pkgutil.iter_modules(path)]
    return names


@pytest.mark.parametrize("name", module_names())
def test_docstring_examples_run(name: str) -> None:
    try:
        module = importlib.import_module(name)
    except ImportError as error:  # an optional dependency (an extra) that is not installed
        pytest.skip(f"{name} needs {error.name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"


def test_the_library_has_examples() -> None:
    """42 ``>>>`` lines in entropy, probes, schedule, vector and ego_graph alone, before this
    test ran them: none may silently disappear."""
    finder = doctest.DocTestFinder()
    examples = {name: sum(len(test.examples) for test in finder.find(importlib.import_module(name)))
                for name in ("cce_wrappers.entropy", "cce_wrappers.probes",
                             "cce_wrappers.schedule", "cce_wrappers.vector",
                             "cce_envs.ego_graph")}
    assert all(examples.values()), examples
