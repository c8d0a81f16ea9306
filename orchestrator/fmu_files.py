"""Open and check an FMU archive before anything runs it, and extract it once into a SHA-256 keyed cache.

An archive is refused (``FmuFileError`` naming the file and the problem) when it is not a zip, has no
``modelDescription.xml``, is FMI 1.0 or 3.0 (we run FMI 2.0), is model exchange only, has no binary for
this platform, or holds an entry whose path would escape the extraction folder (``../``, absolute
paths, drive letters, symlinks). Such an entry is never extracted: every entry is checked before the
first byte is written.

The SHA-256 of the archive is both the cache key and the fingerprint written to the run manifest.
Extraction goes to a temporary folder next to the cache entry and is renamed into place, so two
processes extracting the same FMU at once never see a half-written folder.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import stat
import tempfile
import threading
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

__all__ = [
    "FmuFileError",
    "FmuVariable",
    "FmuInfo",
    "sha256_of",
    "check_fmu",
    "describe",
    "extract_fmu",
    "cache_root",
    "binary_platform",
]

_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
_CACHE_ENV = "EYECOSIM_FMU_CACHE"


class FmuFileError(ValueError):
    """An FMU archive that cannot be used; the message names the file and what is wrong with it."""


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


@dataclass(frozen=True)
class FmuInfo:
    """A checked FMI 2.0 co-simulation archive: identity, fingerprint and variables."""

    path: str
    sha256: str
    model_name: str
    guid: str
    model_identifier: str
    variables: tuple[FmuVariable, ...]

    def variable(self, name: str) -> FmuVariable:
        """The variable called ``name``; `FmuFileError` listing the known names if there is none."""
        for var in self.variables:
            if var.name == name:
                return var
        known = ", ".join(v.name for v in self.variables)
        raise FmuFileError(f"FMU '{self.path}': no variable '{name}'; it has: {known}")

    def by_causality(self, causality: str) -> tuple[FmuVariable, ...]:
        """The variables with the given causality (``input``, ``output``, ``parameter``, ...)."""
        return tuple(v for v in self.variables if v.causality == causality)


def binary_platform() -> tuple[str, str]:
    """The FMI 2.0 binary folder name and shared-library suffix of this machine (e.g. linux64, .so)."""
    import fmpy

    return fmpy.platform, fmpy.sharedLibraryExtension


# ---- fingerprints -------------------------------------------------------------------------------

_sha_memo: dict[tuple[str, int, int], str] = {}
_memo_lock = threading.Lock()


def sha256_of(path: str | os.PathLike) -> str:
    """The SHA-256 of a file (hex); memoised per process on (path, size, mtime)."""
    real = os.path.realpath(os.fspath(path))
    try:
        st = os.stat(real)
    except OSError as exc:
        raise FmuFileError(f"FMU '{os.fspath(path)}': cannot read the file ({exc.strerror})") from None
    key = (real, st.st_size, st.st_mtime_ns)
    with _memo_lock:
        if key in _sha_memo:
            return _sha_memo[key]
    digest = hashlib.sha256()
    with open(real, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    value = digest.hexdigest()
    with _memo_lock:
        _sha_memo[key] = value
    return value


# ---- checks ---------------------------------------------------------------------------------------

def _unsafe_entry_reason(info: zipfile.ZipInfo) -> str | None:
    """Why extracting this archive entry could write outside the extraction folder, or None."""
    name = info.filename
    if "\\" in name:
        return "contains a backslash"
    if name.startswith("/"):
        return "is an absolute path"
    if len(name) >= 2 and name[1] == ":":
        return "starts with a drive letter"
    if ".." in PurePosixPath(name).parts:
        return "contains '..'"
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        return "is a symbolic link"
    return None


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


def _parse_model_description(path: str, xml_bytes: bytes) -> tuple[ET.Element, tuple[FmuVariable, ...]]:
    try:
        root = ET.fromstring(xml_bytes)
    except ET.ParseError as exc:
        raise FmuFileError(f"FMU '{path}': modelDescription.xml is not well-formed XML ({exc})") from None
    version = root.get("fmiVersion", "")
    if version.startswith("1."):
        raise FmuFileError(f"FMU '{path}': FMI version {version}; expected 2.0 (FMI 1.0 is not supported)")
    if version.startswith("3."):
        raise FmuFileError(f"FMU '{path}': FMI version {version}; expected 2.0 (FMI 3.0 is not supported)")
    if version != "2.0":
        raise FmuFileError(f"FMU '{path}': FMI version '{version}'; expected 2.0")

    declared_units: dict[str, str] = {}
    for simple in root.iter("SimpleType"):
        for child in simple:
            if child.get("unit"):
                declared_units[simple.get("name", "")] = child.get("unit", "")

    # ModelStructure/Outputs: index (1-based) -> does the output depend directly on an input?
    inputs_by_index: set[int] = set()
    model_variables = root.find("ModelVariables")
    for i, scalar in enumerate(model_variables if model_variables is not None else (), start=1):
        if scalar.get("causality") == "input":
            inputs_by_index.add(i)
    feedthrough_by_index: dict[int, bool] = {}
    outputs = root.find("ModelStructure/Outputs")
    for unknown in (outputs if outputs is not None else ()):
        try:
            index = int(unknown.get("index", ""))
        except ValueError:
            continue
        deps = unknown.get("dependencies")
        if deps is None:
            feedthrough_by_index[index] = bool(inputs_by_index)
        else:
            feedthrough_by_index[index] = any(int(d) in inputs_by_index for d in deps.split() if d.isdigit())

    variables = []
    for position, scalar in enumerate(model_variables if model_variables is not None else (), start=1):
        if scalar.tag != "ScalarVariable":
            continue
        typed = next((child for child in scalar if child.tag in _TYPES), None)
        if typed is None:
            raise FmuFileError(f"FMU '{path}': variable '{scalar.get('name')}' has no type element")
        name = scalar.get("name", "")
        try:
            value_reference = int(scalar.get("valueReference", ""))
            start = _parse_start(typed.tag, typed.get("start"))
        except ValueError as exc:
            raise FmuFileError(f"FMU '{path}': variable '{name}': {exc}") from None
        unit = typed.get("unit") or declared_units.get(typed.get("declaredType", ""), "")
        causality = scalar.get("causality", "local")
        default_variability = "continuous" if typed.tag == "Real" else "discrete"
        variables.append(
            FmuVariable(
                name=name,
                value_reference=value_reference,
                causality=causality,
                variability=scalar.get("variability", default_variability),
                type=typed.tag,
                unit=unit,
                start=start,
                description=scalar.get("description", ""),
                feedthrough=causality == "output" and feedthrough_by_index.get(position, bool(inputs_by_index)),
            )
        )
    return root, tuple(variables)


_info_memo: dict[tuple[str, int, int, int], FmuInfo] = {}


def check_fmu(path: str | os.PathLike) -> FmuInfo:
    """Check an FMU archive without extracting it; return its identity and variables.

    Raises `FmuFileError` naming the file and the first problem found. A file already checked in
    this process (same path, size and modification time) is not read again.
    """
    path_str = os.fspath(path)
    if not os.path.isfile(path_str):
        raise FmuFileError(f"FMU '{path_str}': no such file")
    st = os.stat(path_str)
    key = (path_str, st.st_ino, st.st_size, st.st_mtime_ns)
    with _memo_lock:
        known = _info_memo.get(key)
    if known is not None:
        return known
    info = _check_fmu(path_str)
    with _memo_lock:
        _info_memo[key] = info
    return info


def _check_fmu(path_str: str) -> FmuInfo:
    """The checks of `check_fmu`, in order: zip, safe entries, modelDescription.xml, FMI 2.0, CoSimulation, binary."""
    if not zipfile.is_zipfile(path_str):
        raise FmuFileError(f"FMU '{path_str}': not a zip archive (an FMU is a zip file)")
    try:
        with zipfile.ZipFile(path_str) as archive:
            entries = archive.infolist()
            for entry in entries:
                reason = _unsafe_entry_reason(entry)
                if reason:
                    raise FmuFileError(
                        f"FMU '{path_str}': archive entry '{entry.filename}' {reason}; it would escape "
                        "the extraction folder, so the archive is refused"
                    )
            names = {entry.filename for entry in entries}
            if "modelDescription.xml" not in names:
                raise FmuFileError(f"FMU '{path_str}': no modelDescription.xml at the top of the archive")
            xml_bytes = archive.read("modelDescription.xml")
    except zipfile.BadZipFile as exc:
        raise FmuFileError(f"FMU '{path_str}': damaged zip archive ({exc})") from None

    root, variables = _parse_model_description(path_str, xml_bytes)
    co_simulation = root.find("CoSimulation")
    if co_simulation is None:
        kind = "model exchange only" if root.find("ModelExchange") is not None else "neither interface"
        raise FmuFileError(
            f"FMU '{path_str}': {kind}; expected a CoSimulation interface (the master runs co-simulation FMUs)"
        )
    identifier = co_simulation.get("modelIdentifier", "")
    if not identifier:
        raise FmuFileError(f"FMU '{path_str}': CoSimulation element has no modelIdentifier")
    platform, suffix = binary_platform()
    binary = f"binaries/{platform}/{identifier}{suffix}"
    if binary not in names:
        present = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
        raise FmuFileError(
            f"FMU '{path_str}': no binary for this platform: expected '{binary}'; "
            f"binaries present for: {', '.join(present) or 'none'}"
        )
    return FmuInfo(
        path=path_str,
        sha256=sha256_of(path_str),
        model_name=root.get("modelName", ""),
        guid=root.get("guid", ""),
        model_identifier=identifier,
        variables=variables,
    )


def describe(path: str | os.PathLike) -> tuple[FmuVariable, ...]:
    """The variables of a checked FMU: name, value reference, causality, variability, type, unit, start."""
    return check_fmu(path).variables


# ---- extraction cache -----------------------------------------------------------------------------

_extracted: dict[str, str] = {}


def cache_root() -> Path:
    """Where extracted FMUs live: ``$EYECOSIM_FMU_CACHE`` or a per-user folder in the temp directory."""
    configured = os.environ.get(_CACHE_ENV)
    if configured:
        return Path(configured)
    return Path(tempfile.gettempdir()) / f"eyecosim-fmu-cache-{os.getuid() if hasattr(os, 'getuid') else 0}"


def extract_fmu(path: str | os.PathLike) -> tuple[FmuInfo, str]:
    """Check an FMU and return it with the folder it is extracted to (once per process and archive)."""
    info = check_fmu(path)
    with _memo_lock:
        if info.sha256 in _extracted and os.path.isdir(_extracted[info.sha256]):
            return info, _extracted[info.sha256]
    root = cache_root()
    root.mkdir(parents=True, exist_ok=True)
    target = root / info.sha256
    if not (target / "modelDescription.xml").is_file():
        staging = Path(tempfile.mkdtemp(prefix=f".{info.sha256[:12]}-", dir=root))
        try:
            with zipfile.ZipFile(info.path) as archive:
                for entry in archive.infolist():  # every entry was checked by check_fmu
                    archive.extract(entry, staging)
            try:
                os.rename(staging, target)
            except OSError:  # another process got there first; its copy is identical
                if not (target / "modelDescription.xml").is_file():
                    raise
        finally:
            if staging.exists():
                shutil.rmtree(staging, ignore_errors=True)
    with _memo_lock:
        _extracted[info.sha256] = str(target)
    return info, str(target)
