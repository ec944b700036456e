"""The engine's modules (pendulum/core/_engine.py and the concerns it was split into): every name
the runtime imports from ``pendulum.core._engine`` is still there, and the modules import one
another one way, at module level only (no cycle, no import inside a function to dodge one)."""

from __future__ import annotations

import ast
from pathlib import Path

import pendulum.core
from pendulum.core import _engine

CORE = Path(pendulum.core.__file__).resolve().parent
ENGINE_MODULES = (
    "_engine",
    "_layout",
    "_limits",
    "_run_spec",
    "_stability",
    "_threads",
    "_time_grid",
    "_torque_sources",
    "_user_loop",
)


def _core_imports(module: str) -> tuple[set[str], list[int]]:
    """The pendulum.core modules ``module`` imports, and the lines of imports not at module level."""
    tree = ast.parse((CORE / f"{module}.py").read_text())
    top = {id(node) for node in tree.body}
    imported, nested = set(), []
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        if id(node) not in top:
            nested.append(node.lineno)
        names = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
        if isinstance(node, ast.ImportFrom) and node.module == "pendulum.core":
            names = [f"pendulum.core.{a.name}" for a in node.names]
        imported |= {n.removeprefix("pendulum.core.") for n in names if n.startswith("pendulum.core.")}
    return imported, nested


def test_every_name_used_from_the_engine_is_exported_by_it() -> None:
    """What the runtime and the tests reach as ``_engine.X`` or import from pendulum.core._engine
    (the split moved the code, not the names)."""
    root = CORE.parent.parent
    used: set[str] = set()
    for path in [*(root / "pendulum").rglob("*.py"), *(root / "tests").glob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id == "_engine"
                and not node.attr.startswith("__")
            ):
                used.add(node.attr)
            elif isinstance(node, ast.ImportFrom) and node.module == "pendulum.core._engine":
                used |= {alias.name for alias in node.names}
    assert used, "no use of the engine found: the search is broken"
    assert used <= set(_engine.__all__), sorted(used - set(_engine.__all__))
    assert all(hasattr(_engine, name) for name in _engine.__all__)


def test_the_engine_modules_import_one_way_and_at_module_level() -> None:
    graph = {}
    for module in ENGINE_MODULES:
        imported, nested = _core_imports(module)
        assert not nested, f"{module}.py imports inside a function at lines {nested}"
        graph[module] = imported & set(ENGINE_MODULES)
    assert all("_engine" not in deps for deps in graph.values()), graph  # _engine is the top
    done: set[str] = set()

    def visit(module: str, path: tuple[str, ...]) -> None:
        assert module not in path, f"import cycle: {' -> '.join((*path, module))}"
        if module in done:
            return
        for dep in graph[module]:
            visit(dep, (*path, module))
        done.add(module)

    for module in ENGINE_MODULES:
        visit(module, ())
