"""Sines and cosines of sums from those of their terms, by the angle-addition formulas.

A chain of links with relative joint angles has the sine and cosine of many partial sums
q_i + ... + q_j in its equations: up to n (n + 1) distinct calls for n joints, and a call costs as
much as tens of multiplications. With

    sin(b + c) = sin b cos c + cos b sin c,    cos(b + c) = cos b cos c - sin b sin c

each sum costs two products and an addition per function, given the sine and cosine of its
parts, so n joints need 2 n calls in all.

The rewrite is generic and deterministic: the trigonometric arguments of a function are grouped
by shared terms (two arguments sharing a term are in one group), and a group is rewritten only
when it then needs strictly fewer calls than computing each argument directly, so a lone
sin(w t + phi) stays as it is. Each sum is split into the largest sum already needed inside it
(ties broken by SymPy's ordering) and the rest, so the partial sums of a chain reuse each other.

Error: every formula adds the rounding of two products and a sum (each at most half an ulp of a
value of magnitude <= 1) to the errors of its factors, so a sine or cosine reached through k
nested formulas is off by at most about (k + 1) * 2 ulp of 1 plus the error of the library calls,
absolutely. The direct call is no better in absolute terms: its argument q_1 + q_2 is rounded by
up to half an ulp of |q_1 + q_2| before the sine sees it. tests/test_trig_rewrite.py states the
bound it checks.
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

Terms = frozenset[sp.Basic]  # the terms of an argument: q1 + q2 is {q1, q2}
Definitions = list[tuple[sp.Symbol, sp.Expr]]
_FUNCTIONS = {"sin": sp.sin, "cos": sp.cos}


def _key(node: Terms) -> tuple[object, ...]:
    return tuple(sorted(sp.default_sort_key(term) for term in node))


def _order(node: Terms) -> tuple[int, tuple[object, ...]]:
    """Smaller sums first, then SymPy's canonical order: the plan never depends on set order."""
    return len(node), _key(node)


def _groups(needed: dict[Terms, set[str]]) -> list[list[Terms]]:
    """The arguments, grouped so that two arguments sharing a term are in one group."""
    groups: list[tuple[set[sp.Basic], list[Terms]]] = []
    for node in sorted(needed, key=_order):
        touching = [g for g in groups if g[0] & node]
        merged_terms, merged_nodes = set(node), [node]
        for group in touching:
            merged_terms |= group[0]
            merged_nodes += group[1]
            groups.remove(group)
        groups.append((merged_terms, merged_nodes))
    return [sorted(nodes, key=_order) for _, nodes in groups]


def _plan(nodes: list[Terms]) -> dict[Terms, tuple[Terms, Terms]]:
    """Each sum of ``nodes`` (and each part this creates) split into a known part and the rest."""
    known = set(nodes) | {frozenset([term]) for node in nodes for term in node}
    splits: dict[Terms, tuple[Terms, Terms]] = {}

    def split(node: Terms) -> None:
        if len(node) == 1 or node in splits:
            return
        best = max((k for k in known if k < node), key=_order)
        rest = node - best
        known.add(rest)
        splits[node] = (best, rest)
        split(best)
        split(rest)

    for node in nodes:
        split(node)
    return splits


def _name(function: str, node: Terms, taken: set[str], index: int) -> sp.Symbol:
    terms = sorted(node, key=sp.default_sort_key)
    if all(isinstance(t, sp.Symbol) for t in terms):
        name = f"{function}_{'_'.join(map(str, terms))}"
    else:
        name = f"{function}_arg{index}"
    if name in taken:
        raise ValueError(f"the trigonometric rewrite would name {name!r}, which is already a symbol")
    taken.add(name)
    return sp.Symbol(name, real=True)


def sums_of_angles(
    exprs: Sequence[sp.Basic], taken: set[str]
) -> tuple[Definitions, list[sp.Basic], dict[str, int]]:
    """``exprs`` with every sine and cosine of a rewritten group replaced by a symbol, the
    definitions of those symbols (in dependency order: parts before sums), and the call counts
    ``{"before": ..., "after": ...}``. ``taken`` holds the names already in use (not modified)."""
    needed: dict[Terms, set[str]] = {}
    atoms: dict[tuple[str, Terms], sp.Basic] = {}
    for expr in exprs:
        for atom in sp.sympify(expr).atoms(sp.sin, sp.cos):
            node, function = frozenset(sp.Add.make_args(atom.args[0])), type(atom).__name__
            needed.setdefault(node, set()).add(function)
            atoms[function, node] = atom
    before = sum(len(functions) for functions in needed.values())
    names = set(taken)
    definitions: Definitions = []
    replacements: dict[sp.Basic, sp.Symbol] = {}
    after = 0
    for group in _groups(needed):
        if all(len(node) == 1 for node in group):
            after += sum(len(needed[node]) for node in group)
            continue
        splits = _plan(group)
        need: dict[Terms, set[str]] = {node: set(needed[node]) for node in group}
        for node in sorted(splits, key=_order, reverse=True):  # a sum before its parts
            if need.get(node):
                for part in splits[node]:
                    need.setdefault(part, set()).update(_FUNCTIONS)
        leaves = sorted((n for n in need if len(n) == 1), key=_order)
        calls = sum(len(need[n]) for n in leaves)
        if calls >= sum(len(needed[node]) for node in group):
            after += sum(len(needed[node]) for node in group)
            continue
        after += calls
        symbols: dict[tuple[str, Terms], sp.Symbol] = {}
        for node in sorted(need, key=_order):  # parts before the sums made of them
            for function in sorted(need[node]):
                symbol = _name(function, node, names, len(names))
                symbols[function, node] = symbol
                if len(node) == 1:
                    value: sp.Expr = _FUNCTIONS[function](next(iter(node)))
                else:
                    b, c = splits[node]
                    sb, cb, sc, cc = (symbols[f, p] for p in (b, c) for f in ("sin", "cos"))
                    value = sb * cc + cb * sc if function == "sin" else cb * cc - sb * sc
                definitions.append((symbol, value))
                if (function, node) in atoms:
                    replacements[atoms[function, node]] = symbol
    rewritten = [sp.sympify(e).xreplace(replacements) for e in exprs]
    return definitions, rewritten, {"before": before, "after": after}
