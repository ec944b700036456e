"""The docs site's pages (docs/hooks/pages.py), checked without mkdocs: every README section is
a page, every link of a page resolves inside the site, the API reference names every public
name by where it is defined. `make docs` builds the site itself, in strict mode."""

from __future__ import annotations

import importlib
import importlib.util
import re
import sys
from pathlib import Path, PurePosixPath

import pytest

import pendulum

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def hooks():
    spec = importlib.util.spec_from_file_location("docs_pages", ROOT / "docs" / "hooks" / "pages.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


def test_sections_split_at_headings_outside_code(hooks):
    intro, sections = hooks.readme_sections(
        "# t\nintro\n## A: more\na\n```sh\n## not a heading\n```\n## B\nb\n"
    )
    assert intro == "# t\nintro\n"
    assert sections == [("A: more", "a\n```sh\n## not a heading\n```\n"), ("B", "b\n")]
    assert hooks._slug("Planar arms: more models from the same pipeline") == "planar-arms"


def test_every_readme_section_is_a_page(hooks):
    readme = (ROOT / "README.md").read_text()
    headings = [line[3:].strip() for line in readme.splitlines() if line.startswith("## ")]
    titles = [page.title for page in hooks.pages()]
    assert titles[0] == "Home" and all(h in titles for h in headings)


def test_every_link_of_every_page_resolves(hooks):
    pages = hooks.pages()
    paths = {page.path for page in pages}
    for page in pages:
        for link in re.findall(r"\]\(([^)\s]+)\)", page.text):
            if re.match(r"[a-z]+://", link) or link.startswith("#"):
                continue
            target = str(PurePosixPath(page.path).parent / link.split("#")[0])
            assert target in paths or (ROOT / "docs" / target).is_file(), f"{page.path}: {link}"


def test_the_api_page_names_each_public_object_where_it_is_defined(hooks):
    names = dict(hooks._public_names())
    assert set(names) == set(pendulum.__all__)
    for name, path in names.items():
        module, _, attribute = path.rpartition(".")
        assert getattr(importlib.import_module(module), attribute) is getattr(pendulum, name), name
    # pendulum.simulate is also a module: the reference must document the function
    assert names["simulate"] == "pendulum.paper.simulate.simulate"
    assert "::: pendulum.paper.simulate.simulate\n" in hooks._api_page()
