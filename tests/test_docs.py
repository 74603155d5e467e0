"""The documentation holds together: every internal link resolves, every file and every
``cce_*`` name a page gives exists, its examples print what it says, and ``mkdocs build
--strict`` passes offline.

Pages: every Markdown file under ``docs/`` (the generated ones too) and ``README.md``. Links
are resolved as mkdocs and GitHub resolve them: relative to the page, a docs page's targets
inside ``docs/`` (mkdocs serves nothing else), anchors against the headings of the target as
Python-Markdown's ``toc`` names them (mkdocs' own rule).
"""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import os
import re
import subprocess
import sys
from functools import cache
from pathlib import Path

import markdown
import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PAGES = [*sorted(DOCS.rglob("*.md")), ROOT / "README.md"]
# Dated records keep the names they were written with (a pre-registration is not rewritten
# when code is renamed); their links and files are checked all the same.
RECORDS = {DOCS / "preregistration-round3.md"}
# What a path in a page may start with: the repository's own top-level entries.
REPO_ROOTS = ("algos/", "benchmarks/", "cce_deploy/", "cce_experiments/", "cce_sb3/",
              "cce_wrappers/", "docs/", "envs/", "examples/", "results/", "tests/", ".ci/")
REPO_FILES = {"Makefile", "pyproject.toml", "README.md", "mkdocs.yml", ".gitignore"}
# One torch thread and a timeout far above an idle machine's time (seconds, not minutes),
# so that a loaded 2-core CI box passes too.
SUBPROCESS_ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                  "NO_MKDOCS_2_WARNING": "1"}
TIMEOUT_S = 900

FENCE = re.compile(r"^(```|~~~)([\w-]*)[^\n]*\n(.*?)^\1[ \t]*$", re.DOTALL | re.MULTILINE)
LINK = re.compile(r"!?\[[^\]\n]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
INLINE_CODE = re.compile(r"(``)(.+?)``|(`)([^`]+)`", re.DOTALL)
COMMENT = re.compile(r"<!--.*?-->", re.DOTALL)
SNIPPET = re.compile(r'^--8<-- "([^"]+)"\s*$', re.MULTILINE)


def page_id(page: Path) -> str:
    return str(page.relative_to(ROOT))


def prose(text: str) -> str:
    """The page without its fenced code blocks and HTML comments (a link or a name in code is
    not one, and a comment is not shown)."""
    return COMMENT.sub("", FENCE.sub("", text))


def fenced_blocks(text: str) -> list[tuple[str, str, int, int]]:
    """``(language, body, start, end)`` of every fenced code block (offsets in ``text``)."""
    return [(m.group(2), m.group(3), m.start(), m.end()) for m in FENCE.finditer(text)]


def inline_code(text: str) -> list[str]:
    """The contents of the inline code spans of ``text`` (outside fenced blocks)."""
    return [double or single for _, double, _, single in INLINE_CODE.findall(prose(text))]


@cache
def anchors(page: Path) -> frozenset[str]:
    """The ids Python-Markdown's toc gives the page's headings (what mkdocs links to)."""
    html = markdown.markdown(page.read_text(), extensions=["toc", "tables", "admonition"])
    return frozenset(re.findall(r'\bid="([^"]+)"', html))


def internal_links(page: Path) -> list[str]:
    text = INLINE_CODE.sub("", prose(page.read_text()))
    return [target for target in LINK.findall(text)
            if not re.match(r"^[a-z][a-z0-9+.-]*:", target)]  # http:, https:, mailto:


def broken_links(page: Path, docs: Path = DOCS) -> list[str]:
    """The page's internal links that do not resolve, each with the reason."""
    broken = []
    for target in internal_links(page):
        path, _, anchor = target.partition("#")
        destination = (page.parent / path).resolve() if path else page
        if not destination.exists():
            broken.append(f"{target}: no such file")
        elif page.is_relative_to(docs) and not destination.is_relative_to(docs):
            broken.append(f"{target}: outside docs/, which the site cannot serve")
        elif anchor and destination.suffix == ".md" and anchor not in anchors(destination):
            broken.append(f"{target}: {destination.name} has no heading #{anchor}")
    return broken


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_every_internal_link_resolves(page: Path) -> None:
    broken = broken_links(page)
    assert not broken, f"{page_id(page)}: " + "; ".join(broken)


def test_the_link_check_catches_broken_links(tmp_path: Path) -> None:
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "a.md").write_text("# A\n\n## Some heading\n")
    (tmp_path / "outside.md").write_text("# Outside\n")
    page = docs / "b.md"
    page.write_text("[ok](a.md#some-heading) [web](https://example.org) `[code](x.md)`\n"
                    "[gone](c.md) [anchor](a.md#no-heading) [up](../outside.md)\n"
                    "```text\n[in a block](d.md)\n```\n")
    assert [b.split(":")[0] for b in broken_links(page, docs)] == [
        "c.md", "a.md#no-heading", "../outside.md"]


def named_paths(page: Path) -> list[str]:
    """The repository paths a page names: in inline code, and the ``.py`` files its shell
    blocks run."""
    text = page.read_text()
    tokens = [token for code in inline_code(text) for token in code.split()]
    for language, body, _, _ in fenced_blocks(text):
        if language in ("bash", "sh", "console"):
            tokens += [t for t in body.split() if t.endswith(".py") and "/" in t]
    paths = []
    for token in tokens:
        token = token.strip(",;:.()'\"").split("::")[0]
        if token in REPO_FILES or (token.startswith(REPO_ROOTS) and "://" not in token):
            paths.append(token)
    return paths


def path_exists(path: str) -> bool:
    """A path, a glob, or a template: ``<name>``, ``{name}`` and ``...`` stand for anything,
    and then what precedes them must exist."""
    template = re.search(r"<[^>]*>|\{[^}]*\}|\.\.\.", path)
    if template:
        return (ROOT / path[: template.start()]).parent.exists()
    if any(c in path for c in "*?["):
        return any(ROOT.glob(path))
    return (ROOT / path).exists()


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_every_file_a_page_names_exists(page: Path) -> None:
    missing = sorted({path for path in named_paths(page) if not path_exists(path)})
    assert not missing, f"{page_id(page)} names files that do not exist: {missing}"


def resolves(name: str) -> bool:
    """``a.b.c`` is a module, or an attribute of the longest module prefix that imports."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError as error:
            if error.name and error.name.split(".")[0] in ("cce_wrappers", "cce_envs",
                                                           "cce_experiments", "cce_sb3",
                                                           "cce_deploy"):
                continue
            pytest.skip(f"{name} needs {error.name}, not installed")
        for attribute in parts[i:]:
            if not hasattr(obj, attribute):
                return False
            obj = getattr(obj, attribute)
        return True
    return False


@pytest.mark.parametrize("page", [p for p in PAGES if p not in RECORDS], ids=page_id)
def test_every_library_name_a_page_gives_exists(page: Path) -> None:
    names = {name for code in inline_code(page.read_text())
             for name in re.findall(r"\bcce_(?:wrappers|envs|experiments|sb3|deploy)(?:\.\w+)*",
                                    code)}
    missing = sorted(name for name in names if not resolves(name))
    assert not missing, f"{page_id(page)} names what the library does not have: {missing}"


def test_the_name_checks_catch_what_is_missing() -> None:
    assert path_exists("examples/report.py") and path_exists("results/full/runs/*/eval.json")
    assert path_exists("results/full/runs/<run>/eval.json")  # a template: its prefix exists
    assert not path_exists("results/no_such_grid/runs/<run>/eval.json")
    assert not path_exists("examples/no_such_script.py")
    assert not path_exists("results/full/runs/*/no_such_file.json")
    assert resolves("cce_wrappers.schedule_for_horizon")
    assert not resolves("cce_wrappers.no_such_function")
    assert not resolves("cce_experiments.no_such_module")


@pytest.mark.parametrize("page", [p for p in sorted(DOCS.rglob("*.md")) if SNIPPET.search(
    p.read_text())], ids=page_id)
def test_included_sections_exist_and_hold_no_relative_link(page: Path) -> None:
    """A page that includes a README section (``--8<-- "README.md:intro"``) gets it verbatim,
    so the section must exist and may link only outside the repository."""
    for include in SNIPPET.findall(page.read_text()):
        file, _, section = include.partition(":")
        text = (ROOT / file).read_text()
        start, end = f"<!-- --8<-- [start:{section}] -->", f"<!-- --8<-- [end:{section}] -->"
        assert start in text and end in text, f"{include}: no such section"
        body = text[text.index(start):text.index(end)]
        relative = [t for t in LINK.findall(body) if not re.match(r"^[a-z]+:", t)]
        assert not relative, f"{include} links relative to the README: {relative}"


def python_examples() -> list[tuple[Path, int, str, str | None]]:
    """Every ``python`` block of a page under ``docs/``, with the ``text`` block that directly
    follows it (what it prints), if one does."""
    examples = []
    for page in sorted(DOCS.rglob("*.md")):
        text = page.read_text()
        blocks = fenced_blocks(text)
        for i, (language, body, _, end) in enumerate(blocks):
            if language != "python":
                continue
            following = blocks[i + 1] if i + 1 < len(blocks) else None
            output = (following[1] if following and following[0] == "text"
                      and not text[end:following[2]].strip() else None)
            examples.append((page, i, body, output))
    return examples


@pytest.mark.parametrize(("page", "index", "code", "output"), python_examples(),
                         ids=lambda v: page_id(v) if isinstance(v, Path) else None)
def test_python_examples_run_and_print_what_the_page_says(page: Path, index: int, code: str,
                                                          output: str | None) -> None:
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            cwd=ROOT, env=SUBPROCESS_ENV, timeout=TIMEOUT_S)
    assert result.returncode == 0, f"{page_id(page)} block {index}: {result.stderr[-2000:]}"
    if output is not None:
        assert result.stdout == output, f"{page_id(page)} block {index} printed:\n{result.stdout}"


def test_the_docstring_converter_examples_run() -> None:
    """docs/_griffe/rst_markup.py turns the docstrings' reST markup into Markdown for the API
    pages; its examples are its specification."""
    pytest.importorskip("griffe", reason="the docs extra: pip install -e '.[docs]'")
    spec = importlib.util.spec_from_file_location("rst_markup", DOCS / "_griffe/rst_markup.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = doctest.testmod(module)
    assert result.attempted >= 3 and result.failed == 0, result


def test_mkdocs_builds_strictly_and_offline(tmp_path: Path) -> None:
    """``mkdocs build --strict`` (what ``make test`` runs) with no asset fetched from the web:
    no web fonts, and no script or stylesheet from another host."""
    pytest.importorskip("mkdocs", reason="the docs extra: pip install -e '.[docs]'")
    site = tmp_path / "site"
    result = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                             str(site)], capture_output=True, text=True, cwd=ROOT,
                            env=SUBPROCESS_ENV, timeout=TIMEOUT_S)
    assert result.returncode == 0, result.stderr[-4000:]
    external = re.compile(r"fonts\.(googleapis|gstatic)\.com|<script[^>]+src=\"https?://"
                          r"|<link[^>]+href=\"https?://[^\"]+\.css")
    fetching = [str(p.relative_to(site)) for p in site.rglob("*")
                if p.suffix in (".html", ".css", ".js") and external.search(p.read_text())]
    assert not fetching, f"pages that fetch from the web: {fetching}"
    for page in ("index.html", "api/cce_envs/index.html", "choosing-k0-alpha/index.html"):
        assert (site / page).is_file(), page
    # The API pages are generated from the docstrings, cce_envs from the folder envs/.
    assert "HuskyNavigationEnv" in (site / "api/cce_envs/index.html").read_text()
