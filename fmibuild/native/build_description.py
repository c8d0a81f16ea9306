"""``sources/buildDescription.xml`` of a native FMU: how any tool rebuilds its binary from ``sources/``.

FMI 2.0.4 (sec. 2.3, "FMU Distribution") lets an FMI 2.0 FMU carry the FMI 3.0 build description
(FMI 3.0 sec. 2.4.10; ``fmiBuildDescription fmiVersion="3.0"``, schema fmi3BuildDescription.xsd),
which then takes precedence over ``<SourceFiles>``: the C files, the
include directory, the preprocessor definitions, the compiler options of the shipped binary and the
libraries to link: ``m`` (libm; the fmi2 code calls log2, exp, sqrt, ...). A binary linked without
``-lm`` loads in a Python host (libm is already in the process) but fails in a plain C host
("undefined symbol: log2"). The model description's ``<SourceFiles>`` lists the same C files for
FMI 2.0 tools that read only that (FMPy 0.3.32's build_platform_binary does).
"""
from __future__ import annotations

from xml.etree import ElementTree

__all__ = ["build_description"]

_LIBM = ("the C math library: link with -lm on Linux and macOS (a plain C host cannot resolve log2, "
         "exp, sqrt, ... otherwise); part of the C runtime on Windows")
_PREFIX = ("optional: prefix every fmi2 function name (with the standard's fmi2Functions.h; FMPy's "
           "copy shipped here ignores it)")
_OPTIONS = ("The shipped binaries' flags (gcc, clang). -ffp-contract=off is required for the shipped numbers "
            "(every C file also carries the FP_CONTRACT pragmas); never -ffast-math (it folds the NaN "
            "guards away); -fvisibility=hidden leaves only the fmi2 functions exported.")


def build_description(model_identifier: str, c_files: list[str], flags: list[str]) -> bytes:
    """The build description of ``model_identifier`` compiled from ``c_files`` with ``flags``."""
    root = ElementTree.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    configuration = ElementTree.SubElement(root, "BuildConfiguration", {
        "modelIdentifier": model_identifier,
        "description": f"the shared library {model_identifier} (.so, .dll, .dylib) for any platform; {_OPTIONS}"})
    options = " ".join(f for f in flags if f not in ("-fPIC", "-Werror"))  # a newer compiler may warn more
    file_set = ElementTree.SubElement(configuration, "SourceFileSet",
                                      {"language": "C99", "compiler": "gcc", "compilerOptions": options})
    for name in c_files:
        ElementTree.SubElement(file_set, "SourceFile", {"name": name})
    ElementTree.SubElement(file_set, "PreprocessorDefinition",
                           {"name": "FMI2_FUNCTION_PREFIX", "optional": "true", "description": _PREFIX})
    ElementTree.SubElement(file_set, "IncludeDirectory", {"name": "."})
    ElementTree.SubElement(configuration, "Library", {"name": "m", "description": _LIBM})
    ElementTree.indent(root, space="\t")
    return ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
