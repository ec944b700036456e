"""The package's import graph has no cycle, counting the imports inside functions too: an import
moved into a function to dodge a cycle is still found (grimp, which import-linter's contracts use,
reads every import statement of a module). The layers themselves are `make lint`'s contracts
(.importlinter)."""

from __future__ import annotations

import grimp
import pytest


@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    return grimp.build_graph("pendulum", cache_dir=None)


def cycles(graph: grimp.ImportGraph) -> list[tuple[str, str]]:
    """Every direct import a -> b from which a chain leads back to a."""
    return sorted(
        (a, b)
        for a in graph.modules
        for b in graph.find_modules_directly_imported_by(a)
        if b != a and graph.chain_exists(importer=b, imported=a)
    )


def test_no_module_imports_one_that_imports_it_back(graph):
    assert cycles(graph) == []


def test_the_check_finds_a_cycle_made_through_a_function_level_import():
    graph = grimp.build_graph("pendulum", cache_dir=None)
    # what pendulum.core.distributed did before its workers registered a folder without the API
    graph.add_import(importer="pendulum.core.distributed", imported="pendulum.core.user_model")
    assert ("pendulum.core.distributed", "pendulum.core.user_model") in cycles(graph)
