"""Symbolic derivation and code generation: the only source of truth for `generated/`.

Data flows one way: a model (``derive.models``) goes through the Euler–Lagrange engine
(``derive.euler_lagrange``), then analysis and control design (``derive.analysis``,
``derive.control``), and the emitters (``derive.emit_*``) print the results into ``generated/``.
Nothing here is imported by the runtime package ``pendulum``.
"""

#: The SymPy release derive/ is pinned to (pyproject.toml says the same): another release may
#: order or simplify terms differently, and generated/ must be byte-identical everywhere.
SYMPY_VERSION = "1.14.0"
