"""Read an FMU archive as data and list what makes it unsafe or unusable: one checker for `run` and `validate`.

`inspect_fmu` never writes a file and never uses a member name or the modelName as a path. Its
findings, one line each (the caller adds the file name), cover everything the orchestrator refuses:

* the archive: not a zip or damaged; a member whose name would escape an extraction folder
  (``..``, absolute, drive letter, backslash), a symbolic link, a name that occurs twice (e.g. two
  ``modelDescription.xml``: a reader and an extractor could see different files); more than
  `MAX_MEMBERS` members, or members expanding to more than the size limit (`max_fmu_bytes`);
* ``modelDescription.xml``: missing, over the size limit, with a DOCTYPE (DTDs and entities are
  refused before expansion, so an entity bomb costs nothing), more than `MAX_XML_ELEMENTS` elements
  (counted before any tree is built), not well-formed, FMI version not 2.0,
  model exchange only, no modelIdentifier or one that is not a C identifier (it becomes the binary's
  file name: ``/tmp/x`` would load ``/tmp/x.so``), a variable without type or with a bad value
  reference or start value;
* the binary: none for this platform; not a shared library, or one that does not export the fmi2
  functions the model description needs (`fmibuild.binary_exports`, read as data); a GUID compiled into it that differs from the model
  description's (readable when the binary holds GUID-shaped strings, as C FMUs that check the token
  in fmi2Instantiate do; a pythonfmu binary holds none, so nothing is found).

A finding is *fatal* when the archive or its model description cannot be read at all; then nothing
else could be checked and `validate` prints the one line.
"""
from __future__ import annotations

import os
import re
import stat
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import PurePosixPath
from xml.etree import ElementTree as ET
from xml.parsers import expat

from .binary_exports import export_finding
from .errors import FmuBuildError

__all__ = [
    "DEFAULT_MAX_FMU_BYTES",
    "MAX_BYTES_ENV",
    "MAX_MEMBERS",
    "MAX_XML_ELEMENTS",
    "MODEL_DESCRIPTION",
    "FmuVariable",
    "ArchiveReport",
    "UnsafeArchive",
    "inspect_fmu",
    "max_fmu_bytes",
    "set_max_fmu_bytes",
    "parse_byte_size",
    "safe_xml",
    "read_member",
    "member_path",
    "unsafe_member_reason",
    "binary_platform",
]

MODEL_DESCRIPTION = "modelDescription.xml"
DEFAULT_MAX_FMU_BYTES = 256 * 1024 * 1024  # our FMUs expand to < 1 MB; a zip bomb is refused long before
MAX_BYTES_ENV = "EYECOSIM_FMU_MAX_BYTES"
MAX_MEMBERS = 10_000
#: Elements a model description may have: ~100 bytes each once parsed, so at most ~0.2 GB (a 293 KB
#: archive can expand to 60 M elements, 5.6 GB parsed); a model of 10⁵ variables needs ~4·10⁵.
MAX_XML_ELEMENTS = 2_000_000
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
_UUID = re.compile(rb"[0-9A-Fa-f]{8}-[0-9A-Fa-f]{4}-[0-9A-Fa-f]{4}-[0-9A-Fa-f]{4}-[0-9A-Fa-f]{12}")
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\Z")
_SIZE = re.compile(r"^\s*(\d+)\s*([KMG]i?B?|B)?\s*$", re.IGNORECASE)


class UnsafeArchive(ValueError):
    """An archive member or XML document that must not be read further; the message says why."""


@dataclass(frozen=True)
class FmuVariable:
    """One scalar variable of a model description, with what a master needs to exchange it."""

    name: str
    value_reference: int
    causality: str
    variability: str
    type: str  # Real, Integer, Boolean, String, Enumeration
    unit: str
    start: float | int | bool | str | None
    description: str = ""
    # An output whose value depends directly on inputs (ModelStructure/Outputs ``dependencies``: absent
    # means "may depend on every input", FMI 2.0 sec. 2.2.8); False for every non-output.
    feedthrough: bool = False
    # The declared range (Real/Integer ``min``/``max`` attributes; None when not declared).
    minimum: float | int | None = None
    maximum: float | int | None = None


@dataclass(frozen=True)
class ArchiveReport:
    """What `inspect_fmu` found: the problems (empty = usable) and what it could read."""

    findings: tuple[str, ...]
    fatal: bool = False  # the archive or its model description could not be read at all
    root: ET.Element | None = None
    names: frozenset[str] = frozenset()
    variables: tuple[FmuVariable, ...] = ()
    model_identifier: str = ""
    expanded_bytes: int = 0


def binary_platform() -> tuple[str, str]:
    """The FMI 2.0 binary folder name and shared-library suffix of this machine (e.g. linux64, .so)."""
    import fmpy

    return fmpy.platform, fmpy.sharedLibraryExtension


# ---- the size limit -------------------------------------------------------------------------------

def parse_byte_size(text: str, what: str) -> int:
    """``"750000"``, ``"300M"``, ``"1G"``, ``"64KiB"`` as bytes (K, M, G are powers of 1024).

    `ValueError` naming ``what`` (the flag or variable) when the text is not a positive size.
    """
    match = _SIZE.match(str(text))
    if match is None or int(match.group(1)) <= 0:
        raise ValueError(f"{what}: {text!r} is not a positive size in bytes (e.g. 268435456, 300M, 1G)")
    factor = {"": 1, "b": 1, "k": 1024, "m": 1024 ** 2, "g": 1024 ** 3}[(match.group(2) or "")[:1].lower()]
    return int(match.group(1)) * factor


def max_fmu_bytes() -> int:
    """The extraction size limit: ``$EYECOSIM_FMU_MAX_BYTES`` or `DEFAULT_MAX_FMU_BYTES`."""
    configured = os.environ.get(MAX_BYTES_ENV, "").strip()
    return parse_byte_size(configured, f"environment variable {MAX_BYTES_ENV}") if configured \
        else DEFAULT_MAX_FMU_BYTES


def set_max_fmu_bytes(text: str, what: str = "--max-fmu-bytes") -> int:
    """Set the size limit for this process and its children (``$EYECOSIM_FMU_MAX_BYTES``) from a CLI value.

    `ValueError` naming ``what`` when the text is not a positive size; returns the limit in bytes.
    """
    limit = parse_byte_size(text, what)
    os.environ[MAX_BYTES_ENV] = str(limit)
    return limit


# ---- members and XML as data ---------------------------------------------------------------------

def unsafe_member_reason(info: zipfile.ZipInfo) -> str | None:
    """Why extracting this member could write outside the extraction folder, or None."""
    name = info.filename
    if "\\" in name:
        return "contains a backslash"
    if name.startswith("/"):
        return "is an absolute path"
    if len(name) >= 2 and name[1] == ":":
        return "starts with a drive letter"
    if ".." in PurePosixPath(name).parts:
        return "contains '..'"
    if "\x00" in name:
        return "contains a NUL character"
    if stat.S_ISLNK(info.external_attr >> 16):
        return "is a symbolic link"
    return None


def member_path(name: str) -> str:
    """The relative path a member name extracts to (``a//./b/`` -> ``a/b``); only for safe names."""
    return "/".join(part for part in PurePosixPath(name).parts if part not in ("", "."))


def read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, limit: int) -> bytes:
    """The bytes of one member, refusing (`UnsafeArchive`) more than ``limit`` or a damaged member."""
    if info.file_size > limit:
        raise UnsafeArchive(f"member '{info.filename}' expands to {info.file_size} bytes, over the limit "
                            f"of {limit} bytes ({MAX_BYTES_ENV})")
    try:
        with archive.open(info) as handle:
            data = handle.read(limit + 1)
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError, RuntimeError) as exc:
        raise UnsafeArchive(f"member '{info.filename}' cannot be read ({exc})") from None
    if len(data) > limit:
        raise UnsafeArchive(f"member '{info.filename}' expands past the limit of {limit} bytes")
    return data


def safe_xml(data: bytes, max_elements: int = MAX_XML_ELEMENTS) -> ET.Element:
    """Parse an XML document that has no DOCTYPE; `UnsafeArchive` for a DTD/entity, ill-formed XML or
    more than ``max_elements`` elements.

    A model description needs no DTD; refusing it before expat reads any declaration makes
    entity expansion (billion laughs, external entities) impossible. The elements are counted by
    the same first pass, which stops at the budget, before any tree is built.
    """
    probe = expat.ParserCreate()
    count = 0

    def refuse(*_args):
        raise UnsafeArchive("has a DOCTYPE declaration (DTDs and entities are refused)")

    def element(*_args):
        nonlocal count
        count += 1
        if count > max_elements:
            raise UnsafeArchive(f"has more than {max_elements} XML elements (the budget of a model "
                                f"description; refused before it is parsed into memory)")

    probe.StartDoctypeDeclHandler = refuse
    probe.EntityDeclHandler = refuse
    probe.StartElementHandler = element
    try:
        probe.Parse(data, True)
    except expat.ExpatError as exc:
        raise UnsafeArchive(f"is not well-formed XML ({expat.ErrorString(exc.code)}: line {exc.lineno}, "
                            f"column {exc.offset})") from None
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:  # pragma: no cover - expat accepted it above
        raise UnsafeArchive(f"is not well-formed XML ({exc})") from None


# ---- the model description ------------------------------------------------------------------------

def _parse_start(type_name: str, text: str | None):
    if text is None:
        return None
    if type_name == "Real":
        return float(text)
    if type_name in ("Integer", "Enumeration"):
        return int(text)
    if type_name == "Boolean":
        return text.strip().lower() in ("true", "1")
    return text


def _version_finding(root: ET.Element) -> str | None:
    version = root.get("fmiVersion", "")
    if version.startswith("1."):
        return f"FMI version {version}; expected 2.0 (FMI 1.0 is not supported)"
    if version.startswith("3."):
        return f"FMI version {version}; expected 2.0 (FMI 3.0 is not supported)"
    if version != "2.0":
        return f"FMI version '{version}'; expected 2.0"
    return None


def _variables(root: ET.Element, findings: list[str]) -> tuple[FmuVariable, ...]:
    """The scalar variables; a variable that cannot be read adds a finding and is left out."""
    declared_units: dict[str, str] = {}
    for simple in root.iter("SimpleType"):
        for child in simple:
            if child.get("unit"):
                declared_units[simple.get("name", "")] = child.get("unit", "")
    model_variables = root.find("ModelVariables")
    scalars = list(model_variables) if model_variables is not None else []
    inputs = {i for i, s in enumerate(scalars, start=1) if s.get("causality") == "input"}
    feedthrough_by_index: dict[int, bool] = {}
    outputs = root.find("ModelStructure/Outputs")
    for unknown in (outputs if outputs is not None else ()):
        try:
            index = int(unknown.get("index", ""))
        except ValueError:
            continue
        deps = unknown.get("dependencies")
        feedthrough_by_index[index] = bool(inputs) if deps is None else \
            any(int(d) in inputs for d in deps.split() if d.isdigit())
    variables = []
    for position, scalar in enumerate(scalars, start=1):
        if scalar.tag != "ScalarVariable":
            continue
        name = scalar.get("name", "")
        typed = next((child for child in scalar if child.tag in _TYPES), None)
        if typed is None:
            findings.append(f"variable '{name}' has no type element")
            continue
        try:
            value_reference = int(scalar.get("valueReference", ""))
            start = _parse_start(typed.tag, typed.get("start"))
            bounds = [_parse_start(typed.tag, typed.get(key)) if typed.tag in ("Real", "Integer") else None
                      for key in ("min", "max")]
        except ValueError as exc:
            findings.append(f"variable '{name}': {exc}")
            continue
        causality = scalar.get("causality", "local")
        variables.append(FmuVariable(
            name=name,
            value_reference=value_reference,
            causality=causality,
            variability=scalar.get("variability", "continuous" if typed.tag == "Real" else "discrete"),
            type=typed.tag,
            unit=typed.get("unit") or declared_units.get(typed.get("declaredType", ""), ""),
            start=start,
            description=scalar.get("description", ""),
            feedthrough=causality == "output" and feedthrough_by_index.get(position, bool(inputs)),
            minimum=bounds[0],
            maximum=bounds[1],
        ))
    return tuple(variables)


def _guid_finding(guid: str, binary_name: str, binary: bytes) -> str | None:
    """A GUID compiled into the binary that differs from the model description's, or None."""
    declared = guid.strip().strip("{}").lower().encode()
    if not _UUID.fullmatch(declared):
        return None  # not a UUID: we cannot tell a token in the binary from any other string
    found = {m.group(0).lower() for m in _UUID.finditer(binary)}
    if not found or declared in found:
        return None
    shown = ", ".join(sorted(f.decode() for f in found)[:3])
    return (f"GUID mismatch: modelDescription.xml declares '{guid}' but the binary '{binary_name}' "
            f"holds {shown} (built from another model description?)")


def _variable_table_finding(root) -> str | None:
    """For our native FMUs (their GUID is the hash of the variable table compiled into the binary): a
    model description whose variables no longer give its GUID, e.g. value references swapped after the
    build, which the binary would otherwise serve silently under the wrong names."""
    from .native.build import GENERATION_TOOL
    from .native.guid import element_guid

    if root.get("generationTool") != GENERATION_TOOL:
        return None
    try:
        computed = element_guid(root)
    except FmuBuildError as exc:
        return str(exc)
    declared = root.get("guid", "")
    if computed == declared.strip("{}").lower():
        return None
    return (f"{MODEL_DESCRIPTION}'s variables (names, value references, types, causalities) give the GUID "
            f"'{computed}', not the declared '{declared}': the model description was changed after the "
            "build, so the binary would serve its variables under other names")


# ---- the checker -----------------------------------------------------------------------------------

def inspect_fmu(path: str | os.PathLike, *, max_bytes: int | None = None) -> ArchiveReport:
    """Every problem of the FMU archive at ``path`` that makes it unsafe or unusable for the master."""
    limit = max_fmu_bytes() if max_bytes is None else max_bytes
    path_str = os.fspath(path)
    if not os.path.isfile(path_str):
        return ArchiveReport(("no such file",), fatal=True)
    try:
        if not zipfile.is_zipfile(path_str):
            return ArchiveReport(("not a zip archive (an FMU is a zip file)",), fatal=True)
        archive = zipfile.ZipFile(path_str)
    except (OSError, zipfile.BadZipFile) as exc:
        return ArchiveReport((f"damaged or unreadable zip archive ({exc})",), fatal=True)
    with archive:
        return _inspect(archive, limit)


def _inspect(archive: zipfile.ZipFile, limit: int) -> ArchiveReport:
    findings: list[str] = []
    entries = archive.infolist()
    seen: dict[str, int] = {}  # by the path a member extracts to: 'a/./b' and 'a/b' are one file
    for entry in entries:
        key = member_path(entry.filename)
        seen[key] = seen.get(key, 0) + 1
        reason = unsafe_member_reason(entry)
        if reason:
            findings.append(f"archive member '{entry.filename}' {reason}; it would escape the extraction "
                            "folder, so the archive is refused")
    for name, count in seen.items():
        if count > 1:
            findings.append(f"archive member '{name}' occurs {count} times (a reader and an extractor "
                            "could see different files)")
    if len(entries) > MAX_MEMBERS:
        findings.append(f"{len(entries)} archive members, over the limit of {MAX_MEMBERS}")
    expanded = sum(entry.file_size for entry in entries)
    if expanded > limit:
        findings.append(f"members expand to {expanded} bytes, over the limit of {limit} bytes (set "
                        f"{MAX_BYTES_ENV} or --max-fmu-bytes to allow more)")
    names = frozenset(entry.filename for entry in entries)
    if MODEL_DESCRIPTION not in names:
        return ArchiveReport((*findings, f"no {MODEL_DESCRIPTION} at the top of the archive"), fatal=True,
                             names=names, expanded_bytes=expanded)
    try:
        root = safe_xml(read_member(archive, archive.getinfo(MODEL_DESCRIPTION), limit))
    except UnsafeArchive as exc:
        text = str(exc)
        message = text if text.startswith("member ") else f"{MODEL_DESCRIPTION} {text}"
        return ArchiveReport((*findings, message), fatal=True, names=names, expanded_bytes=expanded)
    report: dict = dict(root=root, names=names, expanded_bytes=expanded)
    version = _version_finding(root)
    if version:
        return ArchiveReport((*findings, version), **report)
    variables = _variables(root, findings)
    co_simulation = root.find("CoSimulation")
    if co_simulation is None:
        kind = "model exchange only" if root.find("ModelExchange") is not None else "neither interface"
        findings.append(f"{kind}; expected a CoSimulation interface (the master runs co-simulation FMUs)")
        return ArchiveReport(tuple(findings), variables=variables, **report)
    identifier = co_simulation.get("modelIdentifier", "")
    if not identifier:
        findings.append("CoSimulation element has no modelIdentifier")
        return ArchiveReport(tuple(findings), variables=variables, **report)
    if not _IDENTIFIER.match(identifier):  # it becomes a file name and a C prefix: '/tmp/x' would load /tmp/x.so
        findings.append(f"modelIdentifier {identifier!r} is not a C identifier (it names the binary and its "
                        "functions, so it must not be a path)")
        return ArchiveReport(tuple(findings), variables=variables, **report)
    platform, suffix = binary_platform()
    binary = f"binaries/{platform}/{identifier}{suffix}"
    if binary not in names:
        present = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
        findings.append(f"no binary for this platform: expected '{binary}'; binaries present for: "
                        f"{', '.join(present) or 'none'}")
    elif seen[member_path(binary)] == 1:
        try:
            data = read_member(archive, archive.getinfo(binary), limit)
            problems = [export_finding(binary, data, root), _guid_finding(root.get("guid", ""), binary, data),
                        _variable_table_finding(root)]
        except UnsafeArchive as exc:
            problems = [str(exc)]
        findings.extend(problem for problem in problems if problem)
    return ArchiveReport(tuple(findings), variables=variables, model_identifier=identifier, **report)
