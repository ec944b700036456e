"""MkDocs hooks: the site's pages are made from the repository's own files, so that nothing is
written twice and the site cannot drift from them.

- README.md: its introduction is the home page and each ``## `` section a page of its own, in the
  README's order (a section added to the README is a page on the next build);
- generated/<model>/equations.md: one page per model, as ``make derive`` wrote it;
- docs/notebooks/*.py (jupytext percent format): one page each, its Markdown cells as text and
  its code cells as code (the tests execute the notebooks; the site shows them unexecuted);
- the API reference: one mkdocstrings entry per name of ``pendulum.__all__`` (read from
  pendulum/__init__.py, not imported), and the module ``pendulum.paper.figures``;
- CHANGELOG.md.

Links in the README to files the site has are rewritten to their pages (``docs/x.png`` to
``x.png``, ``generated/M/equations.md`` to ``equations/M.md``); any other relative link is
left as it is, so that ``mkdocs build --strict`` fails on it rather than the site linking to
nothing.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
_HEADING = re.compile(r"^## (.+?)\s*$")
_FENCE = re.compile(r"^(```|~~~)")
_LINK = re.compile(r"(\]\()([^)\s]+)(\))")


@dataclass(frozen=True)
class Page:
    path: str  # inside the site's docs folder
    title: str
    text: str


def _slug(title: str) -> str:
    """A page's file name from its heading: the words before any colon, lower case, dashed."""
    words = re.findall(r"[a-z0-9]+", title.split(":")[0].lower())
    return "-".join(words) or "section"


def readme_sections(text: str) -> tuple[str, list[tuple[str, str]]]:
    """The README's introduction and its ``## `` sections as (heading, body); a ``## `` inside a
    fenced code block is code, not a heading."""
    intro: list[str] = []
    sections: list[tuple[str, list[str]]] = []
    fenced = False
    for line in text.splitlines():
        if _FENCE.match(line):
            fenced = not fenced
        heading = None if fenced else _HEADING.match(line)
        if heading:
            sections.append((heading.group(1), []))
        elif sections:
            sections[-1][1].append(line)
        else:
            intro.append(line)
    return "\n".join(intro).strip() + "\n", [
        (title, "\n".join(body).strip() + "\n") for title, body in sections
    ]


def _models() -> list[str]:
    return sorted(p.parent.name for p in (ROOT / "generated").glob("*/equations.md"))


def _relink(text: str) -> str:
    """README links to repository files that the site has, pointed at the site's copies."""
    models = set(_models())

    def target(match: re.Match[str]) -> str:
        link = match.group(2)
        if link.startswith("docs/"):
            link = link.removeprefix("docs/")
        else:
            parts = link.split("/")
            if (
                len(parts) == 3
                and parts[0] == "generated"
                and parts[1] in models
                and parts[2] == "equations.md"
            ):
                link = f"equations/{parts[1]}.md"
            elif link == "CHANGELOG.md":
                link = "changelog.md"
        return f"{match.group(1)}{link}{match.group(3)}"

    return _LINK.sub(target, text)


def _public_names() -> list[tuple[str, str]]:
    """``pendulum.__all__`` with the module each name is imported from, read from the source:
    ``pendulum.simulate`` is both a function and a module, so the reference names the function
    by where it is defined (``pendulum.paper.simulate.simulate``)."""
    tree = ast.parse((ROOT / "pendulum" / "__init__.py").read_text(encoding="utf-8"))
    origin: dict[str, str] = {}
    names: list[str] | None = None
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pendulum."):
            origin.update({alias.asname or alias.name: f"{node.module}.{alias.name}" for alias in node.names})
        elif isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in node.targets):
            names = [str(ast.literal_eval(item)) for item in node.value.elts]  # type: ignore[attr-defined]
    if names is None:
        raise ValueError("pendulum/__init__.py defines no __all__")
    return [(name, origin.get(name, f"pendulum.{name}")) for name in names]


def _api_page() -> str:
    lines = [
        "# API reference",
        "",
        "Every public name of `pendulum` (its `__all__`), from the docstrings. The figures and "
        "animations are in [`pendulum.paper.figures`](figures.md).",
        "",
    ]
    for name, path in _public_names():
        if name.startswith("__"):
            continue  # __version__: a string
        lines += [
            f"## `pendulum.{name}`",
            "",
            f"::: {path}",
            "    options:",
            "      show_root_heading: false",
            "",
        ]
    return "\n".join(lines)


def _figures_page() -> str:
    return "\n".join(
        [
            "# `pendulum.paper.figures`",
            "",
            "::: pendulum.paper.figures",
            "    options:",
            "      show_root_heading: false",
            "      members_order: source",
            "",
        ]
    )


def notebook_markdown(source: str, name: str) -> str:
    """A jupytext percent-format script as Markdown: ``# %% [markdown]`` cells uncommented, code
    cells fenced; the header (``# ---`` ... ``# ---``) left out."""
    lines = source.splitlines()
    if lines and lines[0].strip() == "# ---":
        end = next(i for i in range(1, len(lines)) if lines[i].strip() == "# ---")
        lines = lines[end + 1 :]
    cells: list[tuple[str, list[str]]] = []
    for line in lines:
        if line.startswith("# %%"):
            cells.append(("markdown" if "[markdown]" in line else "code", []))
        elif cells:
            cells[-1][1].append(line)
    out = [
        f"*From `docs/notebooks/{name}.py`, a [jupytext](https://jupytext.readthedocs.io) notebook "
        "that the tests run.*",
        "",
    ]
    for kind, body in cells:
        text = "\n".join(body).strip("\n")
        if not text.strip():
            continue
        if kind == "markdown":
            out += [re.sub(r"^# ?", "", line) for line in text.splitlines()] + [""]
        else:
            out += ["```python", text, "```", ""]
    return "\n".join(out)


def pages() -> list[Page]:
    intro, sections = readme_sections((ROOT / "README.md").read_text(encoding="utf-8"))
    made = [Page("index.md", "Home", _relink(intro))]
    seen = {"index"}
    for title, body in sections:
        slug = _slug(title)
        if slug in seen:
            raise ValueError(f"two README sections make the page {slug}.md: rename one of them")
        seen.add(slug)
        made.append(Page(f"{slug}.md", title, f"# {title}\n\n{_relink(body)}"))
    for script in sorted((ROOT / "docs" / "notebooks").glob("*.py")):
        text = notebook_markdown(script.read_text(encoding="utf-8"), script.stem)
        title = next((line[2:] for line in text.splitlines() if line.startswith("# ")), script.stem)
        made.append(Page(f"notebooks/{script.stem}.md", f"Notebook: {title}", text))
    made.append(Page("api.md", "API reference", _api_page()))
    made.append(Page("figures.md", "pendulum.paper.figures", _figures_page()))
    for model in _models():
        text = (ROOT / "generated" / model / "equations.md").read_text(encoding="utf-8")
        made.append(Page(f"equations/{model}.md", model, text))
    made.append(Page("changelog.md", "Changelog", (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")))
    return made


_PAGES: list[Page] = []


def on_config(config: Any) -> Any:
    _PAGES[:] = pages()
    guide = [
        {p.title: p.path}
        for p in _PAGES
        if "/" not in p.path and p.path not in ("index.md", "api.md", "figures.md", "changelog.md")
    ]
    config["nav"] = [
        {"Home": "index.md"},
        {"Guide": guide},
        {
            "Notebooks": [
                {p.title.removeprefix("Notebook: "): p.path}
                for p in _PAGES
                if p.path.startswith("notebooks/")
            ]
        },
        {"API reference": [{"pendulum": "api.md"}, {"pendulum.paper.figures": "figures.md"}]},
        {"Derived equations": [{p.title: p.path} for p in _PAGES if p.path.startswith("equations/")]},
        {"Changelog": "changelog.md"},
    ]
    return config


def on_files(files: Any, config: Any) -> Any:
    from mkdocs.structure.files import File  # here: the tests read the pages without mkdocs

    for page in _PAGES:
        files.append(File.generated(config, page.path, content=page.text))
    return files
