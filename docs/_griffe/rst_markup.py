"""A griffe extension: the project's docstrings (Google sections, reST inline markup) as Markdown.

The library's docstrings are written for ``help()`` and doctest first: Google-style sections
(``Args:``), reST inline markup (``:class:`~pkg.Name```, double backticks), reST simple
tables and ``Example:`` blocks of doctest lines. mkdocstrings renders Markdown, so before it
parses a docstring this extension rewrites, in the docstring's text only:

- ``Example:`` (and ``Example (a title):``) to griffe's ``Examples:`` section, so that the
  doctest lines become code blocks (a title stays as the section's first line);
- ``:class:`~a.b.C``` and the other Sphinx roles to a code span that links to the object
  when the API pages render it (an optional cross-reference: no warning when they do not);
- reST simple tables (columns under runs of ``=``) to Markdown tables;
- reST definition lists (a term, then its definition indented under it) to a bold term and
  its definition, dedented (indented, Markdown would make it a code block);
- a paragraph's closing ``::`` to ``:`` (the indented block after it is code either way);
- a page named as ``docs/<page>.md`` (the docstrings' way of linking to these pages) to a
  link to it, relative to the API pages in ``docs/api/``;
- ``k_min, k_max: text`` in an ``Args:`` section to one entry per parameter (the first
  with the text, the others pointing to it), as griffe reads one name per entry.

Loaded by ``mkdocs.yml`` (``extensions:`` of the python handler); ``mkdocs build`` is its test.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:class|func|meth|attr|data|mod|exc|obj):`(~?)([^`]+)`")
_EXAMPLE = re.compile(r"^(\s*)Example(?:\s*\((.*)\))?:{1,2}\s*$")
_TABLE_RULE = re.compile(r"^\s*=+( +=+)+\s*$")
_SECTION = re.compile(r"^(\s*)(\w[\w ]*):\s*$")
_PAGE = re.compile(r"(?<![`\w/.-])docs/([\w/-]+\.md)(?![`\w])")
_SHARED_PARAMETERS = re.compile(r"^(\s+)(\w+(?:, \w+)+): (.*)$")


def _role(match: re.Match[str]) -> str:
    short, target = match.group(1) == "~", match.group(2).strip()
    text = target.rsplit(".", 1)[-1] if short else target
    if "." not in target:  # a name relative to its class or module: no target to link to
        return f"`{text}`"
    return (f'<autoref identifier="{html.escape(target)}" optional><code>{html.escape(text)}'
            "</code></autoref>")


def _columns(rule: str) -> list[tuple[int, int]]:
    return [(m.start(), m.end()) for m in re.finditer(r"=+", rule)]


def _cells(line: str, columns: list[tuple[int, int]]) -> list[str]:
    cells = []
    for i, (start, _end) in enumerate(columns):
        stop = columns[i + 1][0] if i + 1 < len(columns) else len(line)
        cells.append(line[start:stop].strip())
    return cells


def _table(lines: list[str], columns: list[tuple[int, int]], indent: str) -> list[str]:
    """A reST simple table (between its rules) as Markdown; a row whose first cell is empty
    continues the row above it."""
    rows: list[list[str]] = []
    header: list[str] | None = None
    for line in lines:
        if _TABLE_RULE.match(line):
            if header is None and rows:
                header, rows = [" ".join(c) for c in zip(*rows, strict=True)], []
            continue
        if not line.strip():
            continue
        cells = _cells(line, columns)
        if rows and not cells[0]:
            rows[-1] = [f"{a} {b}".strip() for a, b in zip(rows[-1], cells, strict=True)]
        else:
            rows.append(cells)
    if header is None:
        header, rows = rows[0], rows[1:]
    out = [indent + "| " + " | ".join(header) + " |",
           indent + "|" + "---|" * len(header)]
    out += [indent + "| " + " | ".join(c.replace("|", "\\|") for c in row) + " |"
            for row in rows]
    return out


def _definition_lists(lines: list[str]) -> list[str]:
    """A term line at the margin with its definition indented right under it (and no Google
    section header, admonition or example title) becomes a bold term and a dedented body."""
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        term = (line.strip() and not line[0].isspace() and i + 1 < len(lines)
                and lines[i + 1].startswith("    ") and lines[i + 1].strip()
                and (i == 0 or not lines[i - 1].strip())
                and not _SECTION.match(line) and not _EXAMPLE.match(line))
        if not term:
            out.append(line)
            i += 1
            continue
        out += [f"**{line.strip()}**", ""]
        i += 1
        while i < len(lines) and (not lines[i].strip() or lines[i].startswith("    ")):
            out.append(lines[i][4:])
            i += 1
    return out


def to_markdown(text: str) -> str:
    r"""The docstring ``text`` with the reST markup above rewritten as Markdown.

    Example:
        >>> print(to_markdown("A :meth:`step` and a :class:`~a.b.Env`::"))
        A `step` and a <autoref identifier="a.b.Env" optional><code>Env</code></autoref>:
        >>> print(to_markdown("See docs/concepts.md, not ``docs/x.md``."))
        See [docs/concepts.md](../concepts.md), not ``docs/x.md``.
        >>> print(to_markdown("``done``\n    marks a finished run"))
        **``done``**
        <BLANKLINE>
        marks a finished run
    """
    lines = _definition_lists(text.splitlines())
    out: list[str] = []
    i, in_args = 0, False
    while i < len(lines):
        line = lines[i]
        if _TABLE_RULE.match(line):
            columns, indent = _columns(line), line[: len(line) - len(line.lstrip())]
            rules, j = 1, i + 1
            while j < len(lines) and rules < 3:
                rules += bool(_TABLE_RULE.match(lines[j]))
                j += 1
            if rules == 3:
                if out and out[-1].strip():
                    out.append("")
                out += _table(lines[i:j], columns, indent)
                i = j
                continue
        section = _SECTION.match(line)
        if section:
            in_args = section.group(2) in ("Args", "Arguments", "Parameters")
        shared = _SHARED_PARAMETERS.match(line) if in_args else None
        example = _EXAMPLE.match(line)
        if shared:
            first, *others = shared.group(2).split(", ")
            out.append(f"{shared.group(1)}{first}: {shared.group(3)}")
            i += 1
            while i < len(lines) and lines[i].startswith(shared.group(1) + " "):
                out.append(lines[i])
                i += 1
            out += [f"{shared.group(1)}{name}: see `{first}`." for name in others]
            continue
        if example:
            out.append(f"{example.group(1)}Examples:")
            if example.group(2):
                out.append(f"{example.group(1)}    {example.group(2)}:")
        else:
            out.append(line[:-1] if line.endswith("::") and not line.strip() == "::" else line)
        i += 1
    return _PAGE.sub(r"[docs/\1](../\1)", _ROLE.sub(_role, "\n".join(out)))


class ReSTMarkup(griffe.Extension):
    """Rewrites every docstring griffe loads (see the module docstring)."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = to_markdown(obj.docstring.value)
