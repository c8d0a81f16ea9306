"""The tables of Reference.fmu as text: the String parameters ``times`` and ``values`` (shipped in the FMU).

A table is decimal numbers separated by ASCII white space (space, tab, CR, LF). A number is
``[+-]? (digits [. digits?] | . digits) ([eE] [+-]? digits)?`` in ASCII, read as Python's ``float()``
reads it (correctly rounded; an overflow is ±inf, refused later as not finite). Refused although
``float()`` takes them: inf/nan spellings, underscores, non-ASCII digits, white space other than the
four, and a comma as decimal separator (``0,5`` is not a number, whatever the host's locale).
The native flavour reads the same grammar with `ec_read_number` (``native/c/ec_number.c``), never the
C library's locale-dependent ``strtod``. `table_text` writes a table (``repr``: the shortest text
that reads back as the same double).
"""
from __future__ import annotations

import re

__all__ = ["TableTextError", "NUMBER", "read_table", "table_text"]

NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_TOKEN = re.compile(r"[^ \t\r\n]+")
_SHOWN = 40  # a bad entry is quoted when it is at most this many printable ASCII characters


class TableTextError(ValueError):
    """A table parameter holds something that is not a number; names the parameter and the entry."""


def read_table(name: str, text: str) -> list[float]:
    """The numbers of the table parameter ``name``."""
    numbers = []
    for index, match in enumerate(_TOKEN.finditer(text)):
        token = match.group(0)
        if NUMBER.fullmatch(token) is None:
            quoted = len(token) <= _SHOWN and all("!" <= ch <= "~" for ch in token)
            shown = f" '{token}'" if quoted else ""
            raise TableTextError(f"parameter '{name}': entry {index}{shown} is not a number; expected decimal "
                                 f"numbers with a '.' separated by spaces")
        numbers.append(float(token))
    return numbers


def table_text(values) -> str:
    """The text of a table parameter: the numbers' repr separated by spaces."""
    listed = values.tolist() if hasattr(values, "tolist") else values
    return " ".join(repr(float(v)) for v in listed)
