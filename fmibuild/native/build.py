"""`build_native_fmu`: model C sources + the pythonfmu flavour's model description -> a native FMU.

The archive::

    modelDescription.xml          the pythonfmu flavour's, with the GUID of its variable table
                                  (fmibuild.native.guid, compiled in and checked at fmi2Instantiate), no needsExecutionTool,
                                  and <SourceFiles> listing the C files under sources/
    sources/                      eyecosim_fmi.c/.h (the generic glue), ec_variables.h (generated
                                  value-reference tables), the model's C files, the FMI 2.0 headers
                                  shipped with FMPy (fmpy/c-code), buildDescription.xml (FMI 3.0 build
                                  description, as FMI 2.0.4 allows: files, flags, libm)
    binaries/linux64/<Name>.so          x86-64 Linux  } compiled here from the same sources with the
    binaries/win64/<Name>.dll           x86-64 Windows} same flags (`compile_flags`; win64 adds
    binaries/aarch64-linux/<Name>.so    ARM64 Linux   } -static-libgcc), each where its compiler is
                                                        installed (`platforms`), in parallel
    documentation/index.html

The flags: C99, -O2 -fPIC -Wall -Wextra -Werror -ffp-contract=off -fvisibility=hidden; libc and libm
only (the C runtime and KERNEL32 on Windows). This module owns them (`C_FLAGS`, `compile_flags`; the
master's step kernel uses `C_FLAGS` too). Every shipped .c file carries the FP_CONTRACT pragmas
(`FP_CONTRACT_PRAGMAS`, added at packaging to a file without them), so that a rebuild with other
flags (-mfma, GNU modes, clang) still does not fuse multiply-adds: the numbers stay the pythonfmu
flavour's. Never -ffast-math: it assumes no NaN and folds the NaN guards away.

Every binary is checked (FMPy's validate_fmu, its format and machine, libc/libm or KERNEL32/msvcrt
only, only fmi2 symbols exported) before the archive atomically replaces ``<out_dir>/<Name>.fmu``;
on any error nothing is written.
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
from . import platforms as _platforms
from .build_description import build_description
from .guid import description_guid
from .variables import read_variables, variables_header

__all__ = ["NativeSource", "build_native_fmu", "c_compiler", "compile_flags", "glue_files", "C_FLAGS",
           "FP_CONTRACT_PRAGMAS", "fmi_headers", "NATIVE_DIR", "GLUE_C_FILES", "ALLOWED_LIBRARIES",
           "native_problems", "GENERATION_TOOL", "with_fp_contract_pragmas"]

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


#: The C flags of everything we compile: C99, warnings as errors, no fused multiply-add.
C_FLAGS: tuple[str, ...] = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off")

#: What every shipped .c file carries: no contraction of a*b+c into an FMA, whatever the flags
#: (gcc ignores the STDC pragma and warns about it, hence the per-compiler forms); #line 1 keeps
#: the compiler's line numbers those of the file.
FP_CONTRACT_PRAGMAS = (
    "/* No fused multiply-add whatever the flags: the numbers are the pythonfmu flavour's (eyecosim fmibuild) */\n"
    "#if defined(__clang__)\n#pragma STDC FP_CONTRACT OFF\n"
    "#elif defined(__GNUC__)\n#pragma GCC optimize(\"fp-contract=off\")\n"
    "#elif defined(_MSC_VER)\n#pragma fp_contract(off)\n#endif\n#line 1\n")


def compile_flags() -> list[str]:
    """The flags of the shipped binaries, every platform (see the module docstring)."""
    return [*C_FLAGS[:2], "-fPIC", *C_FLAGS[2:], "-fvisibility=hidden"]


def with_fp_contract_pragmas(source: bytes) -> bytes:
    """``source`` (a .c file) with `FP_CONTRACT_PRAGMAS` in front unless it carries both pragmas."""
    if b"#pragma STDC FP_CONTRACT OFF" in source and b'#pragma GCC optimize("fp-contract=off")' in source:
        return source
    return FP_CONTRACT_PRAGMAS.encode() + source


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
    if cosim is None:
        raise ValueError("model description without CoSimulation")
    cosim.attrib.pop("needsExecutionTool", None)
    for old in cosim.findall("SourceFiles"):
        cosim.remove(old)
    elements = [cosim]
    if model_exchange:  # FMI 2.0 order: ModelExchange before CoSimulation; exact directional derivatives
        attributes = {k: str(cosim.get(k)) for k in _SHARED_CAPABILITIES if cosim.get(k) is not None}
        me = ElementTree.Element("ModelExchange", {**attributes, "providesDirectionalDerivative": "true"})
        root.insert(list(root).index(cosim), me)
        elements.insert(0, me)
    for element in elements:
        sources = ElementTree.SubElement(element, "SourceFiles")
        for name in c_files:
            ElementTree.SubElement(sources, "File", {"name": name})
    ElementTree.indent(root, space="\t")
    return ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def documentation(source: NativeSource, platforms: list[str] | None = None) -> str:
    """documentation/index.html of the native flavour (same body as the pythonfmu flavour)."""
    title = html.escape(source.title or source.model_name)
    built = ", ".join(platforms or ["linux64"])
    return (
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">"
        f"<title>{title}</title></head><body>\n<h1>{title}</h1>\n"
        f"{source.documentation_html}\n"
        "<h2>Requirements</h2>\n"
        f"<p>Native flavour: C99 compiled for {html.escape(built)}, needing libc and libm only (the C "
        "runtime and KERNEL32 on Windows; no Python). The C sources are in <code>sources/</code> "
        "(<code>sources/buildDescription.xml</code> and the model description's <code>SourceFiles</code>) "
        "for other platforms; compile them with <code>-ffp-contract=off</code> (no fused multiply-add; "
        "every C file also carries the pragmas) and link libm (<code>-lm</code>) to reproduce the pythonfmu "
        "flavour's numbers to the last bits; never with <code>-ffast-math</code>, which folds the NaN "
        "checks away. Same model description, variables and numbers as the "
        "pythonfmu reference flavour (<code>fmus/python/</code>).</p>\n</body></html>\n")


def exported_symbols(shared_object: Path) -> list[str]:
    """The defined dynamic (exported) function symbols of an ELF library (nm -D)."""
    nm = shutil.which("nm")
    if nm is None:
        return []
    result = subprocess.run([nm, "-D", "--defined-only", str(shared_object)], capture_output=True, text=True)
    return [line.split()[-1] for line in result.stdout.splitlines()
            if len(line.split()) >= 3 and line.split()[1] in "TtWw"]


def native_problems(fmu: Path | str, expected_description: bytes | None = None) -> list[str]:
    """FMPy's validate_fmu findings plus the native rules (empty list = all hold): a linux64 binary,
    every binary of a known platform and checked (`platforms.binary_problems`), the listed sources
    present, the model description's variables the pythonfmu flavour's."""
    from fmpy.validation import validate_fmu

    fmu = Path(fmu)
    problems = list(validate_fmu(str(fmu)))
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
        model = root.get("modelName", "")
        if "documentation/index.html" not in names:
            problems.append("no documentation/index.html")
        listed = [f.get("name") for f in root.iter("File")]
        problems += [f"SourceFiles lists {n!r} but sources/{n} is missing" for n in listed
                     if f"sources/{n}" not in names]
        known = {_platforms.binary_member(p, model): p for p in _platforms.PLATFORMS}
        problems += [f"{n} is not a binary of a known platform ({', '.join(sorted(known))})"
                     for n in sorted(names) if n.startswith("binaries/") and not n.endswith("/")
                     and n not in known]
        if "binaries/linux64/" + model + ".so" not in names:
            return problems + [f"no binaries/linux64/{model}.so"]
        for member, platform in known.items():
            if member in names:
                problems += _platforms.binary_problems(platform, member, archive.read(member))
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
    if "linux64" not in [p.name for p in _platforms.wanted_platforms()]:
        raise FmuBuildError(f"FMU '{name}': {_platforms.PLATFORMS_ENV} must include linux64 (the binary "
                            "every native FMU carries)")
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
    model_files = {f: with_fp_contract_pragmas(d) if f.endswith(".c") else d for f, d in source.files.items()}
    glue = {f: with_fp_contract_pragmas(d) if f.endswith(".c") else d for f, d in glue_files().items()}
    guid = description_guid(python_xml, f"FMU '{name}' modelDescription.xml")   # = EC_GUID, checked at instantiation
    files = {**fmi_headers(), **glue, **model_files,
             "ec_variables.h": variables_header(variables, name, guid).encode()}
    c_files = list(GLUE_C_FILES) + sorted(f for f in model_files if f.endswith(".c"))
    flags = compile_flags()
    files["buildDescription.xml"] = build_description(name, c_files, flags)
    description = _native_description(python_xml, guid, c_files, source.model_exchange)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix=f"fmibuild_native_{name}_") as tmp:
        sources_dir = Path(tmp) / "sources"
        sources_dir.mkdir()
        for file_name, data in files.items():
            (sources_dir / file_name).write_bytes(data)
        binaries = _platforms.compile_for_platforms(flags, sources_dir, c_files, Path(tmp) / "binaries", name,
                                                    {"linux64": compiler})
        members = [("modelDescription.xml", description)]
        members += [(f"sources/{f}", files[f]) for f in sorted(files)]
        members += [(_platforms.binary_member(p, name), path.read_bytes()) for p, path in binaries.items()]
        members += [("documentation/index.html", documentation(source, [p.name for p in binaries]).encode())]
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
