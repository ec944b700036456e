"""The public API's docstrings: numpydoc sections, no issue numbers, no bare checkout-only paths.

numpydoc itself is not a dependency of the package or of its [dev]/[docs] extras (mkdocstrings reads
the sections with its own parser), so the sections are read here by a small parser of the numpydoc
layout: a title line underlined with dashes, entries ``name : type`` (or ``a, b : type``) at the
left margin, descriptions indented under them.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import pendulum
from pendulum.paper import figures

PACKAGE = Path(pendulum.__file__).parent

SECTION = re.compile(r"^(?P<title>[A-Z][A-Za-z ]+)\n-{3,}$", re.MULTILINE)
ENTRY = re.compile(r"^(?P<names>\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?::.*)?$")
ISSUE = re.compile(r"\bissue \d+", re.IGNORECASE)
# derive/, `make derive`, generated/ and tests/ exist in the source checkout only (not in a wheel)
CHECKOUT_PATH = re.compile(r"(?<![\w./])(?:derive/|generated/|tests/)|\bmake derive\b")
SAYS_CHECKOUT = re.compile(r"source\s+checkout|in\s+the\s+repository", re.IGNORECASE)


def sections(doc: str) -> dict[str, str]:
    """The numpydoc sections of a (dedented) docstring: title -> body."""
    marks = list(SECTION.finditer(doc))
    return {
        m["title"].strip(): doc[m.end() : marks[i + 1].start() if i + 1 < len(marks) else len(doc)]
        for i, m in enumerate(marks)
    }


def documented_names(body: str) -> set[str]:
    """The names a Parameters (or Attributes) section documents: its unindented entry lines."""
    names: set[str] = set()
    for line in body.splitlines():
        if line and not line[0].isspace():
            match = ENTRY.match(line.strip())
            if match:
                names.update(name.strip() for name in match["names"].split(","))
    return names


def signature_names(obj: Any) -> list[str]:
    """The parameters a caller gives, as numpydoc spells them (``*args``, ``**settings``)."""
    if inspect.isclass(obj) and not any(
        inspect.isfunction(vars(k).get("__init__")) or dataclasses.is_dataclass(k) for k in obj.__mro__
    ):
        return []  # the constructor of a builtin base (an exception's message), nothing of its own
    try:
        signature = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    names = []
    for p in signature.parameters.values():
        if p.name in ("self", "cls") or p.name.startswith("_"):
            continue
        star = {p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "")
        names.append(star + p.name)
    return names


def public_methods(cls: type) -> Iterator[tuple[str, Any]]:
    """The public methods and properties ``cls`` itself defines."""
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(member, (staticmethod, classmethod)):
            yield name, member.__func__
        elif isinstance(member, property) or inspect.isfunction(member):
            yield name, member


def public_api() -> list[tuple[str, Any]]:
    """(dotted name, object) for every name the brief of the docs covers."""
    items = [(f"pendulum.{n}", getattr(pendulum, n)) for n in pendulum.__all__ if not n.startswith("__")]
    for cls in (pendulum.Mechanism, pendulum.Scenario, pendulum.Trajectory, pendulum.BatchResult):
        items += [(f"pendulum.{cls.__name__}.{n}", m) for n, m in public_methods(cls)]
    # the figures module's own functions and the animation ones it re-exports
    items += [(f"pendulum.figures.{n}", getattr(figures, n)) for n in figures.__all__]
    return [(name, obj) for name, obj in items if callable(obj) or isinstance(obj, property)]


API = public_api()


@pytest.mark.parametrize(("name", "obj"), API, ids=[name for name, _ in API])
def test_public_name_has_a_numpydoc_docstring(name, obj):
    doc = inspect.getdoc(obj)
    assert doc and doc.strip(), f"{name} has no docstring"
    if isinstance(obj, property):
        return
    wanted = signature_names(obj)
    if not wanted:
        return
    found = sections(doc)
    # a class documents its constructor's arguments as Parameters; a result dataclass nobody
    # constructs by hand may list its fields as Attributes instead (numpydoc allows both)
    titles = ("Parameters", "Attributes") if inspect.isclass(obj) else ("Parameters",)
    body = "".join(found.get(t, "") for t in titles)
    assert body, f"{name} has no {' or '.join(titles)} section (numpydoc: a title underlined with ---)"
    missing = [p for p in wanted if p not in documented_names(body)]
    assert not missing, f"{name}: the {titles[0]} section does not list {missing}"


def module_docstrings() -> Iterator[tuple[str, int, str]]:
    """(file relative to the package, line, docstring) of every module, class and function."""
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                doc = ast.get_docstring(node)
                if doc:
                    yield path.relative_to(PACKAGE).as_posix(), getattr(node, "lineno", 1), doc


def test_the_parser_reads_numpydoc_sections():
    doc = (
        "Summary.\n\nParameters\n----------\nx, y : float\n    Two.\n**settings\n    More.\n\n"
        "Returns\n-------\nint\n"
    )
    assert set(sections(doc)) == {"Parameters", "Returns"}
    assert documented_names(sections(doc)["Parameters"]) == {"x", "y", "**settings"}


def test_no_docstring_points_at_an_issue_number():
    found = [f"{file}:{line}" for file, line, doc in module_docstrings() if ISSUE.search(doc)]
    assert not found, f"docstrings name issue numbers (a user has no tracker): {found}"


def test_checkout_only_paths_are_said_to_be_in_the_source_checkout():
    found = [
        f"{file}:{line}: {CHECKOUT_PATH.search(doc)[0]!r}"  # type: ignore[index]
        for file, line, doc in module_docstrings()
        if CHECKOUT_PATH.search(doc) and not SAYS_CHECKOUT.search(doc)
    ]
    assert not found, f"a wheel has no derive/, generated/, tests/: say so (source checkout): {found}"
