"""The compact ``repr`` of a result or a settings object: its type and its main facts, at most
``REPR_LIMIT`` characters whatever the model's size (the arrays and tables are in ``to_dict``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

REPR_LIMIT = 200


def shape_text(array: ArrayLike) -> str:
    """An array by its shape, "(2, 2)" (its values are in ``to_dict``)."""
    return str(tuple(np.shape(array)))


def compact_repr(kind: str, parts: Sequence[str], limit: int = REPR_LIMIT) -> str:
    """``kind(part, part, ...)``, the parts that do not fit in ``limit`` characters replaced by
    "... (k more)"; the first part is always kept, shortened if it alone is too long."""
    closing = ")"
    text = f"{kind}("
    for i, part in enumerate(parts):
        rest = len(parts) - i
        more = f"... ({rest} more)" if rest else ""
        separator = ", " if i else ""
        # room for this part and, when it is not the last, the "... (k more)" after it
        tail = len(f", ... ({rest - 1} more)") if rest > 1 else 0
        if len(text) + len(separator) + len(part) + tail + len(closing) <= limit:
            text += separator + part
            continue
        if i == 0:
            room = limit - len(text) - len(closing) - len(f", ... ({rest - 1} more)") - 3
            text += part[: max(room, 0)] + "..."
            text += f", ... ({rest - 1} more)" if rest > 1 else ""
        else:
            text += separator + more
        return text + closing
    return text + closing
