"""`check_fmu`: FMPy's `validate_fmu` plus the rules every eyecosim FMU must follow.

Our rules, on the raw modelDescription.xml (FMPy fills in defaults, so it cannot tell an explicit
attribute from a missing one): explicit causality and variability on every variable and explicit
initial on every non-input; a description on every variable; a unit on every Real and a
UnitDefinitions entry for it; a dependencies attribute on every output Unknown; the Linux binary
declares libpython as needed; documentation/index.html present; the slave module name unique.
"""
from __future__ import annotations

import re
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from .libpython import needed_libraries

__all__ = ["check_fmu", "our_rules"]

_UNIQUE_MODULE = re.compile(r"^eyecosim_(?P<model>[A-Za-z_][A-Za-z0-9_]*)_[0-9a-f]{12}_slave$")


def our_rules(fmu: Path | str) -> list[str]:
    """Problems with our own rules (empty list = all hold)."""
    fmu = Path(fmu)
    problems: list[str] = []
    try:
        archive = zipfile.ZipFile(fmu)
    except (OSError, zipfile.BadZipFile) as exc:
        return [f"{fmu}: not a readable FMU archive ({exc})"]
    with archive:
        names = set(archive.namelist())
        if "modelDescription.xml" not in names:
            return [f"{fmu}: no modelDescription.xml"]
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
        model = root.get("modelName", "")
        units = {u.get("name") for u in root.iter("Unit")}
        model_variables = root.find("ModelVariables")
        variables = list(model_variables) if model_variables is not None else []
        for variable in variables:
            name = variable.get("name")
            causality = variable.get("causality")
            for attribute in ("causality", "variability"):
                if variable.get(attribute) is None:
                    problems.append(f"variable '{name}': no explicit {attribute}")
            if causality != "input" and variable.get("initial") is None:
                problems.append(f"variable '{name}': no explicit initial")
            if not variable.get("description"):
                problems.append(f"variable '{name}': no description")
            real = variable.find("Real")
            if real is not None:
                unit = real.get("unit")
                if unit is None:
                    problems.append(f"Real variable '{name}': no unit")
                elif unit not in units:
                    problems.append(f"Real variable '{name}': unit '{unit}' not in UnitDefinitions")
        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs") if structure is not None else None
        for unknown in (outputs if outputs is not None else []):
            if unknown.get("dependencies") is None:
                index = int(unknown.get("index"))
                problems.append(f"output '{variables[index - 1].get('name')}': no dependencies")
        if "documentation/index.html" not in names:
            problems.append("no documentation/index.html")
        module = ""
        if "resources/slavemodule.txt" in names:
            module = archive.read("resources/slavemodule.txt").decode().strip()
        match = _UNIQUE_MODULE.match(module)
        if match is None or match.group("model") != model:
            problems.append(f"slave module {module!r} is not eyecosim_{model}_<sha12>_slave")
        binary = f"binaries/linux64/{model}.so"
        if binary not in names:
            problems.append(f"no {binary}")
        else:
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / f"{model}.so"
                path.write_bytes(archive.read(binary))
                if not any(lib.startswith("libpython") for lib in needed_libraries(path)):
                    problems.append(f"{binary} does not declare libpython as needed")
    return problems


def check_fmu(fmu: Path | str) -> list[str]:
    """FMPy's `validate_fmu` problems followed by `our_rules` problems."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(fmu))) + our_rules(fmu)
