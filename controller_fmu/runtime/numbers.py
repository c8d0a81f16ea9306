"""How a message words a number: ``format(x, ".17g")`` (17 significant digits read back exactly).

The native flavour's C writes the same text with printf's "%.17g" (``ec_format_number``, "nan" for
every NaN), so the two flavours' messages stay identical without emulating Python's repr in C.
"""
from __future__ import annotations

__all__ = ["number"]


def number(value: object) -> str:
    """``format(value, ".17g")`` for an int or float (not bool), else repr (a wrong type is named as is)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return format(float(value), ".17g")
    return repr(value)
