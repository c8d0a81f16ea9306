"""The GUID of a model description's variable table, as the native binaries hold it.

`description_guid` reads ``ModelVariables`` (names, value references, types, causalities,
variabilities) and hashes them with `fmibuild.runtime.identity.variable_table_guid`, the function
the build uses for ``EC_GUID``. A checker that instantiates a native FMU with this GUID (instead of
the ``guid`` attribute) learns at fmi2Instantiate whether the description matches the binary.
"""
from __future__ import annotations

from xml.etree import ElementTree

from ..errors import FmuBuildError
from ..runtime.identity import variable_table_guid

__all__ = ["description_guid", "variable_rows"]

_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


def variable_rows(xml_bytes: bytes, where: str = "modelDescription.xml") -> list[tuple[str, int, str, str, str]]:
    """(name, valueReference, type, causality, variability) of every ScalarVariable."""
    try:
        root = ElementTree.fromstring(xml_bytes)
    except ElementTree.ParseError as exc:
        raise FmuBuildError(f"{where}: not well-formed XML: {exc}") from exc
    variables = root.find("ModelVariables")
    if variables is None:
        raise FmuBuildError(f"{where}: no ModelVariables element")
    rows = []
    for node in variables:
        name = node.get("name", "")
        typed = next((child.tag for child in node if child.tag in _TYPES), None)
        try:
            vr = int(node.get("valueReference", ""))
        except ValueError:
            raise FmuBuildError(f"{where}: variable '{name}' has valueReference "
                                f"{node.get('valueReference')!r}; expected an integer") from None
        if typed is None:
            raise FmuBuildError(f"{where}: variable '{name}' has no type element")
        rows.append((name, vr, typed, node.get("causality", "local"), node.get("variability", "continuous")))
    return rows


def description_guid(xml_bytes: bytes, where: str = "modelDescription.xml") -> str:
    """The variable-table GUID of a model description (its modelName and ModelVariables)."""
    root = ElementTree.fromstring(xml_bytes)
    return variable_table_guid(root.get("modelName", ""), variable_rows(xml_bytes, where))
