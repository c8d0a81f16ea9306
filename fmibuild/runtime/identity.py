"""The GUID of an FMU's variable table (standard library only; shipped inside every FMU).

One function computes it for the build (`fmibuild.native.guid`, from a model description), for the
native binary (compiled in as ``EC_GUID`` and checked at fmi2Instantiate) and for the pythonfmu
slave at run time (from its declared variables, to name its FMU states). A model description whose
variables differ from the ones compiled into the binary — e.g. y1 and y2 with their value references
swapped — gets another GUID, so a host that passes the GUID computed from the description it read
(``eyecosim validate``) is refused at instantiation.
"""
from __future__ import annotations

import hashlib
import uuid
from typing import Iterable, Tuple

__all__ = ["variable_table_guid", "TABLE_GUID_VERSION"]

#: Bumped when the hashed text changes (a new kind of entry), so old GUIDs never collide.
TABLE_GUID_VERSION = 1

Row = Tuple[str, int, str, str, str]


def variable_table_guid(model_name: str, rows: Iterable[Row]) -> str:
    """A UUID (version 5 layout) from the model name and the rows (name, value reference, type,
    causality, variability), in value-reference order whatever order they come in."""
    digest = hashlib.sha256(f"eyecosim variable table v{TABLE_GUID_VERSION}\n{model_name}\n".encode())
    for name, value_reference, kind, causality, variability in sorted(rows, key=lambda row: row[1]):
        digest.update(f"{int(value_reference)}\t{name}\t{kind}\t{causality}\t{variability}\n".encode())
    return str(uuid.UUID(bytes=digest.digest()[:16], version=5))
