"""The generic layers (pendulum/core, pendulum/studies) never name the paper's model.

A generic module takes the model by name from its caller; the paper's pendulum is special only in
the paper layer (pendulum/paper). The check reads each module's syntax tree: a string constant that
is the model's name ("pendulum") or speaks of theta, a name or attribute PAPER_MODEL, PendulumParams
or containing theta, and a default argument equal to "pendulum". Docstrings and comments may
describe the paper (they are prose, not code), and an import of the package ``pendulum.*`` is the
package, not the model.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pendulum

PACKAGE = Path(pendulum.__file__).parent
GENERIC = ("core", "studies")
PAPER_NAMES = re.compile(r"^(PAPER_MODEL|PendulumParams)$|theta")
THETA_WORD = re.compile(r"\b[d]{0,2}theta")

#: Every place a generic module may still name the paper's model, by "<layer>/<file>:<what>", with why.
EXCEPTIONS: dict[str, str] = {
    "core/_cache.py:string 'pendulum'": "the cache folder is named after the package, not the model",
}

#: Files other work of the same change owns, whose mentions go when that work lands; an entry that no
#: longer finds anything fails, so the list only shrinks.
PENDING: dict[str, str] = {
    "core/reference.py": "SampledReference(theta, dtheta, ddtheta): the paper's field names (api15's file)",
}
#: The paper's model's own metadata, imported without naming a model (``pendulum._generated`` is
#: the paper's pendulum's folder first): a generic module asks ``backends.metadata(model)``.
IMPLICIT_MODEL_MODULES = ("pendulum._generated.metadata", "pendulum._generated.casadi_model")


def _docstrings(tree: ast.AST) -> set[int]:
    """The ids of the constant nodes that are docstrings (or other bare string statements)."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            found.add(id(node.value))
    return found


def mentions(path: Path) -> list[str]:
    """Where ``path`` names the paper's model in code, as ``line: what``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    prose = _docstrings(tree)
    found = []
    for node in ast.walk(tree):
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in prose:
            if node.value == "pendulum" or THETA_WORD.search(node.value):
                found.append(f"{line}: string {node.value!r}")
        elif isinstance(node, ast.Name) and PAPER_NAMES.search(node.id):
            found.append(f"{line}: name {node.id}")
        elif isinstance(node, ast.Attribute) and PAPER_NAMES.search(node.attr):
            found.append(f"{line}: attribute {node.attr}")
        elif isinstance(node, ast.arg) and PAPER_NAMES.search(node.arg):
            found.append(f"{line}: argument {node.arg}")
        elif isinstance(node, (ast.ImportFrom, ast.Import)):
            module = node.module if isinstance(node, ast.ImportFrom) else None
            if module in IMPLICIT_MODEL_MODULES:
                found.append(f"{line}: import from {module}")
            for alias in node.names:
                if alias.name in IMPLICIT_MODEL_MODULES:
                    found.append(f"{line}: import {alias.name}")
                if PAPER_NAMES.search(alias.name) or PAPER_NAMES.search(alias.asname or ""):
                    found.append(f"{line}: import {alias.name}")
    return sorted(set(found), key=lambda text: (int(text.split(":")[0]), text))


def _generic_modules() -> list[tuple[str, Path]]:
    return [
        (f"{layer}/{path.name}", path) for layer in GENERIC for path in sorted((PACKAGE / layer).glob("*.py"))
    ]


def test_generic_modules_do_not_name_the_paper_model() -> None:
    offending = []
    for name, path in _generic_modules():
        if name in PENDING:
            continue
        for mention in mentions(path):
            if f"{name}:{mention.split(': ', 1)[1]}" not in EXCEPTIONS:
                offending.append(f"{name}:{mention}")
    assert not offending, "generic modules name the paper's model:\n" + "\n".join(offending)


def test_pending_entries_still_pending() -> None:
    names = dict(_generic_modules())
    cleared = [name for name in PENDING if name not in names or not mentions(names[name])]
    assert not cleared, f"no longer names the paper's model: remove from PENDING: {cleared}"


def test_the_check_finds_each_kind(tmp_path: Path) -> None:
    source = tmp_path / "m.py"
    source.write_text(
        '"""theta in a docstring is prose."""\n'
        "from pendulum.core.backends import PAPER_MODEL\n"
        "from pendulum._generated.metadata import PARAMETERS\n"
        "def f(model: str = 'pendulum', theta=0):\n"
        "    # theta in a comment is prose\n"
        "    return PendulumParams, x.theta_d, 'dtheta'\n",
        encoding="utf-8",
    )
    found = mentions(source)
    assert [m.split(": ", 1)[1] for m in found] == [
        "import PAPER_MODEL",
        "import from pendulum._generated.metadata",
        "argument theta",
        "string 'pendulum'",
        "attribute theta_d",
        "name PendulumParams",
        "string 'dtheta'",
    ]
