"""`build_native_fmu`: model C sources + the pythonfmu flavour's model description -> a native FMU.

The archive::

    modelDescription.xml          the pythonfmu flavour's, with the GUID of its variable table
                                  (fmibuild.native.guid, compiled in and checked at fmi2Instantiate), no needsExecutionTool,
                                  and <SourceFiles> listing the C files under sources/
    sources/                      eyecosim_fmi.c/.h (the generic glue), ec_variables.h (generated
                                  value-reference tables), the model's C files, the FMI 2.0 headers
                                  shipped with FMPy (fmpy/c-code)
    binaries/linux64/<Name>.so    compiled here: C99, -O2 -fPIC -Wall -Wextra -Werror
                                  -ffp-contract=off -fvisibility=hidden, libc and libm only
    documentation/index.html

The compiled library is checked (FMPy's validate_fmu, libc/libm only, only fmi2 symbols exported)
before the archive atomically replaces ``<out_dir>/<Name>.fmu``; on any error nothing is written.
"""
from __future__ import annotations

import html
import os
import re
import shutil
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping
from xml.etree import ElementTree

from ..errors import FmuBuildError
from .guid import description_guid
from .variables import read_variables, variables_header

__all__ = ["NativeSource", "build_native_fmu", "c_compiler", "compile_flags", "glue_files",
           "fmi_headers", "NATIVE_DIR", "GLUE_C_FILES", "ALLOWED_LIBRARIES", "native_problems", "GENERATION_TOOL"]

NATIVE_DIR = Path(__file__).resolve().parent / "c"
GENERATION_TOOL = "eyecosim fmibuild (native C)"
#: The only shared libraries a native binary may need.
ALLOWED_LIBRARIES = ("libc.so.6", "libm.so.6")
_FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\.[ch]$")


@dataclass(frozen=True)
class NativeSource:
    """One native FMU's model code: ``files`` maps a file name in ``sources/`` to its bytes.

    It must contain ``ec_model.h`` (defines ``struct EcModel`` and includes ``eyecosim_fmi.h``)
    and the .c files implementing the four hooks of ``eyecosim_fmi.h``.
    """

    model_name: str
    files: Mapping[str, bytes]
    documentation_html: str = ""
    title: str = ""
    extra: Mapping[str, str] = field(default_factory=dict)
    #: The model also implements FMI 2.0 Model Exchange (its own C file with the ME functions, on the
    #: glue's instance): the model description gets <ModelExchange> beside <CoSimulation>.
    model_exchange: bool = False


def c_compiler() -> str | None:
    """The system C compiler ($CC, else cc, gcc, clang on PATH), or None."""
    candidates = [os.environ.get("CC", "")] + ["cc", "gcc", "clang"]
    for name in candidates:
        if name:
            found = shutil.which(name)
            if found:
                return found
    return None


def compile_flags() -> list[str]:
    """The flags of the shipped binary (see the module docstring)."""
    return ["-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off",
            "-fvisibility=hidden"]


def fmi_headers() -> dict[str, bytes]:
    """The FMI 2.0 headers shipped with FMPy."""
    import fmpy

    folder = Path(fmpy.__file__).resolve().parent / "c-code"
    try:
        return {name: (folder / name).read_bytes() for name in _FMI_HEADERS}
    except OSError as exc:
        raise FmuBuildError(f"FMI 2.0 headers not found in {folder} (FMPy's c-code): {exc}") from exc


#: The generic glue's C files (compiled into every native FMU, before the model's).
GLUE_C_FILES = ("eyecosim_fmi.c", "eyecosim_fmi_status.c", "eyecosim_fmi_state.c")


def glue_files() -> dict[str, bytes]:
    """The generic glue: its C files, eyecosim_fmi.h (the model interface) and eyecosim_fmi_internal.h."""
    return {name: (NATIVE_DIR / name).read_bytes()
            for name in (*GLUE_C_FILES, "eyecosim_fmi.h", "eyecosim_fmi_internal.h")}


#: The capabilities a <ModelExchange> element shares with the <CoSimulation> one (FMI 2.0 sec. 3.3).
_SHARED_CAPABILITIES = ("modelIdentifier", "canBeInstantiatedOnlyOncePerProcess", "canNotUseMemoryManagementFunctions",
                        "canGetAndSetFMUstate", "canSerializeFMUstate")


def _native_description(xml_bytes: bytes, guid: str, c_files: list[str], model_exchange: bool = False) -> bytes:
    root = ElementTree.fromstring(xml_bytes)
    root.set("guid", guid)
    root.set("generationTool", GENERATION_TOOL)
    cosim = root.find("CoSimulation")
    cosim.attrib.pop("needsExecutionTool", None)
    for old in cosim.findall("SourceFiles"):
        cosim.remove(old)
    elements = [cosim]
    if model_exchange:  # FMI 2.0 order: ModelExchange before CoSimulation; exact directional derivatives
        attributes = {k: cosim.get(k) for k in _SHARED_CAPABILITIES if cosim.get(k) is not None}
        me = ElementTree.Element("ModelExchange", {**attributes, "providesDirectionalDerivative": "true"})
        root.insert(list(root).index(cosim), me)
        elements.insert(0, me)
    for element in elements:
        sources = ElementTree.SubElement(element, "SourceFiles")
        for name in c_files:
            ElementTree.SubElement(sources, "File", {"name": name})
    ElementTree.indent(root, space="\t")
    return ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def documentation(source: NativeSource) -> str:
    """documentation/index.html of the native flavour (same body as the pythonfmu flavour)."""
    title = html.escape(source.title or source.model_name)
    return (
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">"
        f"<title>{title}</title></head><body>\n<h1>{title}</h1>\n"
        f"{source.documentation_html}\n"
        "<h2>Requirements</h2>\n"
        "<p>Native flavour: C99 compiled for linux64, needing libc and libm only (no Python). The C "
        "sources are in <code>sources/</code> (listed in the model description's "
        "<code>SourceFiles</code>) for other platforms; compile them with "
        "<code>-ffp-contract=off</code> (no fused multiply-add) to reproduce the pythonfmu "
        "flavour's numbers to the last bits. Same model description, variables and numbers as the "
        "pythonfmu reference flavour (<code>fmus/python/</code>).</p>\n</body></html>\n")


def _run_compiler(compiler: str, sources_dir: Path, c_files: list[str], output: Path, name: str,
                  extra_flags: list[str] | None = None) -> None:
    command = [compiler, *compile_flags(), *(extra_flags or []), "-shared", "-I", str(sources_dir),
               "-o", str(output), *[str(sources_dir / f) for f in c_files], "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        lines = (result.stderr or result.stdout).strip().splitlines()[:20]
        raise FmuBuildError(f"FMU '{name}': the C compiler failed ({' '.join(command[:2])} ...):\n  "
                            + "\n  ".join(lines))


def exported_symbols(shared_object: Path) -> list[str]:
    """The defined dynamic (exported) function symbols of an ELF library (nm -D)."""
    nm = shutil.which("nm")
    if nm is None:
        return []
    result = subprocess.run([nm, "-D", "--defined-only", str(shared_object)], capture_output=True, text=True)
    return [line.split()[-1] for line in result.stdout.splitlines()
            if len(line.split()) >= 3 and line.split()[1] in "TtWw"]


def native_problems(fmu: Path | str, expected_description: bytes | None = None) -> list[str]:
    """FMPy's validate_fmu findings plus the native rules (empty list = all hold)."""
    from fmpy.validation import validate_fmu

    from .. import libpython

    fmu = Path(fmu)
    problems = list(validate_fmu(str(fmu)))
    with zipfile.ZipFile(fmu) as archive, tempfile.TemporaryDirectory() as tmp:
        names = set(archive.namelist())
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
        model = root.get("modelName", "")
        binary = f"binaries/linux64/{model}.so"
        if "documentation/index.html" not in names:
            problems.append("no documentation/index.html")
        listed = [f.get("name") for f in root.iter("File")]
        problems += [f"SourceFiles lists {n!r} but sources/{n} is missing" for n in listed
                     if f"sources/{n}" not in names]
        if binary not in names:
            return problems + [f"no {binary}"]
        path = Path(tmp) / f"{model}.so"
        path.write_bytes(archive.read(binary))
        needed = libpython.needed_libraries(path)
        problems += [f"{binary} needs {lib}; expected only {', '.join(ALLOWED_LIBRARIES)}"
                     for lib in needed if lib not in ALLOWED_LIBRARIES]
        problems += [f"{binary} exports {sym}; expected only fmi2* functions"
                     for sym in exported_symbols(path) if not sym.startswith("fmi2")]
        if expected_description is not None:
            expected = ElementTree.fromstring(expected_description)
            for tag in ("ModelVariables", "ModelStructure", "UnitDefinitions", "DefaultExperiment"):
                if _canonical(root.find(tag)) != _canonical(expected.find(tag)):
                    problems.append(f"{tag} differs from the pythonfmu flavour's")
    return problems


def _canonical(node) -> str:
    if node is None:
        return ""
    return "".join(f"<{n.tag} {sorted(n.attrib.items())}>" for n in node.iter())


def build_native_fmu(python_fmu: Path | str, source: NativeSource, out_dir: Path | str,
                     compiler: str | None = None) -> Path:
    """Build ``<out_dir>/<model_name>.fmu`` from the model C files and the pythonfmu flavour's model
    description (read from ``python_fmu``); returns its path. Raises FmuBuildError naming the FMU."""
    name = source.model_name
    compiler = compiler or c_compiler()
    if compiler is None:
        raise FmuBuildError(f"FMU '{name}': no C compiler found (cc, gcc, clang or $CC)")
    for file_name in source.files:
        if not _NAME.match(file_name) or file_name in _FMI_HEADERS or file_name.startswith(("eyecosim_fmi",
                                                                                         "ec_variables.")):
            raise FmuBuildError(f"FMU '{name}': model source file name {file_name!r} must be a plain "
                                f"C file name other than the glue's and the FMI headers'")
    if "ec_model.h" not in source.files:
        raise FmuBuildError(f"FMU '{name}': the model sources have no ec_model.h")
    with zipfile.ZipFile(python_fmu) as zin:
        python_xml = zin.read("modelDescription.xml")
    python_root = ElementTree.fromstring(python_xml)
    if python_root.get("modelName") != name:
        raise FmuBuildError(f"FMU '{name}': {python_fmu} has modelName {python_root.get('modelName')!r}")
    variables = read_variables(python_xml, name)
    model_files = dict(source.files)
    guid = description_guid(python_xml, f"FMU '{name}' modelDescription.xml")   # = EC_GUID, checked at instantiation
    files = {**fmi_headers(), **glue_files(), **model_files,
             "ec_variables.h": variables_header(variables, name, guid).encode()}
    c_files = list(GLUE_C_FILES) + sorted(f for f in model_files if f.endswith(".c"))
    description = _native_description(python_xml, guid, c_files, source.model_exchange)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix=f"fmibuild_native_{name}_") as tmp:
        sources_dir = Path(tmp) / "sources"
        sources_dir.mkdir()
        for file_name, data in files.items():
            (sources_dir / file_name).write_bytes(data)
        binary = Path(tmp) / f"{name}.so"
        _run_compiler(compiler, sources_dir, c_files, binary, name)
        members = [("modelDescription.xml", description)]
        members += [(f"sources/{f}", files[f]) for f in sorted(files)]
        members += [(f"binaries/linux64/{name}.so", binary.read_bytes()),
                    ("documentation/index.html", documentation(source).encode())]
        from ..atomic import atomic_path

        with atomic_path(final, suffix=".fmu.tmp") as target_tmp:  # the umask; moved onto final if valid
            with zipfile.ZipFile(target_tmp, "w", zipfile.ZIP_DEFLATED) as zout:
                for member, data in members:
                    zout.writestr(member, data)
            problems = native_problems(target_tmp, python_xml)
            if problems:
                raise FmuBuildError(f"FMU '{name}' (native): the built archive has problems:\n  "
                                    + "\n  ".join(problems))
    return final
