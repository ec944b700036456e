"""The equations document: each result in LaTeX with its equation number and a canonical text.

The canonical text line of an entry starts with its equation number, so a diff of
``equations.md`` names the equation that changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp


@dataclass(frozen=True)
class Entry:
    """``lhs = rhs`` labelled with the paper's equation number (or a section, e.g. "IV")."""

    label: str
    title: str
    lhs_latex: str
    lhs_text: str
    rhs: sp.Basic


@dataclass(frozen=True)
class Section:
    title: str
    intro: str
    entries: tuple[Entry, ...] = field(default=())
    notes: tuple[str, ...] = field(default=())


def _canonical_lines(entry: Entry) -> list[str]:
    """One line per element, each led by the equation number, so any changed line names it."""
    if not isinstance(entry.rhs, sp.MatrixBase):
        return [f"({entry.label}) {entry.lhs_text} = {sp.sstr(entry.rhs)}"]
    rows, cols = entry.rhs.shape
    return [
        f"({entry.label}) {entry.lhs_text}[{i}][{j}] = {sp.sstr(entry.rhs[i, j])}"
        for i in range(rows)
        for j in range(cols)
    ]


def emit_markdown(title: str, header: str, sections: list[Section], latex_names: dict[sp.Symbol, str]) -> str:
    out = [f"<!-- {header} -->", "", f"# {title}: derived equations", ""]
    for section in sections:
        out += [f"## {section.title}", "", section.intro, ""]
        for entry in section.entries:
            rhs = sp.latex(entry.rhs, symbol_names=latex_names)
            out += [f"**({entry.label})** {entry.title}", "", "$$", f"{entry.lhs_latex} = {rhs}", "$$", ""]
            out += ["```text", *_canonical_lines(entry), "```", ""]
        out += [f"- {note}" for note in section.notes]
        if section.notes:
            out.append("")
    return "\n".join(out).rstrip("\n") + "\n"
