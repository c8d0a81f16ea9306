"""`check_fmu`: the archive checker the orchestrator refuses on, FMPy's `validate_fmu`, and our own rules.

First `fmibuild.archive.inspect_fmu` (everything `eyecosim run` refuses: unsafe members, size limit,
DTDs/entities, FMI version, co-simulation, binary, GUID). When the archive or its model description
cannot be read at all that one finding is the whole answer; otherwise FMPy's validation and our rules
follow. Our rules, on the raw modelDescription.xml (FMPy fills in defaults, so it cannot tell an
explicit attribute from a missing one): explicit causality and variability on every variable and
explicit initial on every non-input; a description on every variable; a unit on every Real and a
UnitDefinitions entry for it; a dependencies attribute on every output Unknown; the Linux binary
declares libpython as needed and the slave module name is unique (pythonfmu flavour) or it needs
libc and libm only (native C flavour, `fmibuild.native`); documentation/index.html present; every
platform's binary exports the fmi2 functions the model description needs (`binary_rules`, read as
data). `check_fmu_warnings`: what is said without failing the FMU (a pythonfmu binary cannot check
the GUID).

Member names and the modelName are data, never paths: the binary is copied to a fixed name inside
a private temporary folder to be read by patchelf.
"""
from __future__ import annotations

import re
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from .archive import MODEL_DESCRIPTION, UnsafeArchive, inspect_fmu, max_fmu_bytes, read_member, safe_xml
from .errors import FmuBuildError
from .libpython import needed_libraries

__all__ = ["check_fmu", "check_fmu_warnings", "binary_rules", "our_rules"]

_UNIQUE_MODULE = re.compile(r"^eyecosim_(?P<model>[A-Za-z_][A-Za-z0-9_]*)_[0-9a-f]{12}_slave$")


def _variable_rules(root: ElementTree.Element) -> list[str]:
    problems: list[str] = []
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
            index = unknown.get("index", "")
            named = variables[int(index) - 1].get("name") if index.isdigit() and 0 < int(index) <= len(variables) \
                else f"index {index}"
            problems.append(f"output '{named}': no dependencies")
    return problems


def _needed(binary: bytes) -> list[str]:
    """The libraries an ELF binary lists as needed (read by patchelf from a fixed file name)."""
    with tempfile.TemporaryDirectory(prefix="eyecosim-validate-") as tmp:
        path = Path(tmp) / "binary.so"  # never a name from the archive
        path.write_bytes(binary)
        return needed_libraries(path)


def _binary_rule(binary_name: str, binary: bytes, native: bool) -> list[str]:
    """pythonfmu flavour: the binary declares libpython; native flavour: it needs libc and libm only."""
    needed = _needed(binary)
    if native:
        from .native.build import ALLOWED_LIBRARIES

        return [f"{binary_name} needs {lib}; expected only {', '.join(ALLOWED_LIBRARIES)}"
                for lib in needed if lib not in ALLOWED_LIBRARIES]
    if not any(lib.startswith("libpython") for lib in needed):
        return [f"{binary_name} does not declare libpython as needed"]
    return []


def our_rules(fmu: Path | str, *, max_bytes: int | None = None) -> list[str]:
    """Problems with our own rules (empty list = all hold); members are read up to the size limit."""
    fmu = Path(fmu)
    limit = max_fmu_bytes() if max_bytes is None else max_bytes
    try:
        archive = zipfile.ZipFile(fmu)
    except (OSError, zipfile.BadZipFile) as exc:
        return [f"{fmu}: not a readable FMU archive ({exc})"]
    with archive:
        names = set(archive.namelist())
        if MODEL_DESCRIPTION not in names:
            return [f"{fmu}: no {MODEL_DESCRIPTION}"]
        try:
            root = safe_xml(read_member(archive, archive.getinfo(MODEL_DESCRIPTION), limit))
        except UnsafeArchive as exc:
            return [f"{MODEL_DESCRIPTION} {exc}"]
        model = root.get("modelName", "")
        from .native.build import GENERATION_TOOL as NATIVE_TOOL

        native = root.get("generationTool") == NATIVE_TOOL  # C, no Python: no slave module, no libpython
        problems = _variable_rules(root)
        if "documentation/index.html" not in names:
            problems.append("no documentation/index.html")
        module = ""
        try:
            if "resources/slavemodule.txt" in names:
                module = read_member(archive, archive.getinfo("resources/slavemodule.txt"), limit) \
                    .decode("utf-8", "replace").strip()
            match = _UNIQUE_MODULE.match(module)
            if not native and (match is None or match.group("model") != model):
                problems.append(f"slave module {module!r} is not eyecosim_{model}_<sha12>_slave")
            binary = f"binaries/linux64/{model}.so"  # a key looked up among the members, never a path
            if binary not in names:
                problems.append(f"no {binary}")
            else:
                problems += _binary_rule(binary, read_member(archive, archive.getinfo(binary), limit), native)
        except UnsafeArchive as exc:
            problems.append(str(exc))
        except FmuBuildError as exc:  # patchelf cannot read the binary
            problems.append(f"binaries/linux64/{model}.so cannot be read as ELF ({exc})")
    return problems


def _fmpy_problems(fmu: Path | str) -> list[str]:
    from fmpy.validation import validate_fmu

    try:
        return list(validate_fmu(str(fmu)))
    except Exception as exc:  # FMPy's own failure on a hostile archive is one more finding, not a crash
        return [f"FMPy's validate_fmu failed: {type(exc).__name__}: {exc}"]


_BINARY = re.compile(r"^binaries/(?P<platform>[^/]+)/(?P<name>[^/]+)\.(?P<suffix>so|dll|dylib)$")


def _binaries(archive: zipfile.ZipFile, root: ElementTree.Element) -> list[zipfile.ZipInfo]:
    """The members binaries/<platform>/<modelIdentifier>.<so|dll|dylib>: the libraries an importer loads."""
    co_simulation = root.find("CoSimulation")
    identifier = co_simulation.get("modelIdentifier", "") if co_simulation is not None else ""
    return [info for info in archive.infolist()
            if (match := _BINARY.match(info.filename)) and match.group("name") == identifier]


def binary_rules(fmu: Path | str, *, max_bytes: int | None = None) -> tuple[list[str], list[str]]:
    """(problems, warnings) of every platform's binary: the fmi2 functions it must export (this
    platform's is checked by `inspect_fmu` already), and a warning for a pythonfmu binary, which
    cannot check the GUID at fmi2Instantiate."""
    from .archive import _UUID, binary_platform
    from .binary_exports import BinaryFormatError, export_finding, exported_functions

    limit = max_fmu_bytes() if max_bytes is None else max_bytes
    this_platform = binary_platform()[0]
    problems: list[str] = []
    warnings: list[str] = []
    unchecked: list[str] = []  # pythonfmu binaries without a GUID to compare
    with zipfile.ZipFile(fmu) as archive:
        root = safe_xml(read_member(archive, archive.getinfo(MODEL_DESCRIPTION), limit))
        pythonfmu_layout = "resources/slavemodule.txt" in archive.namelist()
        for info in _binaries(archive, root):
            try:
                data = read_member(archive, info, limit)
            except UnsafeArchive as exc:
                problems.append(str(exc))
                continue
            if not info.filename.startswith(f"binaries/{this_platform}/"):
                finding = export_finding(info.filename, data, root)
                problems += [finding] if finding else []
            try:
                pythonfmu = pythonfmu_layout or any("pythonfmu" in name for name in exported_functions(data))
            except BinaryFormatError:
                continue
            if pythonfmu and not _UUID.search(data):
                unchecked.append(info.filename)
    if unchecked:
        many = len(unchecked) > 1
        warnings.append(f"the pythonfmu binar{'ies' if many else 'y'} {', '.join(unchecked)} "
                        f"do{'' if many else 'es'} not check the GUID at fmi2Instantiate: "
                        f"a modelDescription.xml changed after the build (value references swapped, say) "
                        f"would run unnoticed (the native flavour checks it)")
    return problems, warnings


def check_fmu_warnings(fmu: Path | str, *, max_bytes: int | None = None) -> list[str]:
    """What `eyecosim validate` warns about without failing the FMU (see `binary_rules`); empty when the
    archive cannot be read (then `check_fmu` says why)."""
    try:
        return binary_rules(fmu, max_bytes=max_bytes)[1]
    except (OSError, zipfile.BadZipFile, KeyError, UnsafeArchive):
        return []


def check_fmu(fmu: Path | str, *, max_bytes: int | None = None) -> list[str]:
    """Every problem of an FMU: `inspect_fmu`'s findings, then FMPy's `validate_fmu`, then `our_rules`.

    When the archive or its model description cannot be read (not a zip, no model description,
    DTD/entities, ill-formed XML) the list is that one finding. `ValueError` for a bad
    ``$EYECOSIM_FMU_MAX_BYTES``.
    """
    report = inspect_fmu(fmu, max_bytes=max_bytes)
    if report.fatal:
        return list(report.findings)
    try:
        binary_problems = binary_rules(fmu, max_bytes=max_bytes)[0]
    except (OSError, zipfile.BadZipFile, KeyError, UnsafeArchive) as exc:
        binary_problems = [f"the binaries cannot be read ({exc})"]
    return [*report.findings, *_fmpy_problems(fmu), *our_rules(fmu, max_bytes=max_bytes), *binary_problems]
