"""Build Reference.fmu (`slave.py`, `tables.py` and the shared `orchestrator.cosim.reference_formulas`) with
`fmibuild`, cached by its content hash; the native flavour from ``native/`` (the same in C, ``native/c/``).

`fmibuild` gives it what every eyecosim FMU has: a unique runtime package name (two FMUs in one
process never share code), a complete model description, libpython declared in the binary (so a
C host such as the ``ecos`` program can load it) and documentation/index.html.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["reference_fmu_source", "build_reference_fmu", "build_native_reference_fmu", "reference_native_source",
           "default_reference_fmu", "REFERENCE_FMU_NAME"]

REFERENCE_FMU_NAME = "Reference.fmu"
_HERE = Path(__file__).resolve().parent
_FORMULAS = _HERE.parent / "cosim" / "reference_formulas.py"


_DOCUMENTATION = (
    "<p>One reference signal of an eyecosim scenario: output r = signal(t_k) [rad] at every "
    "communication point t_k = t0 + k h. The Integer parameter <code>kind</code> selects the signal "
    "(1 constant, 2 step, 3 multistep, 4 sine, 5 ramp, 6 cone, 7 csv), the Real parameters its numbers, "
    "<code>channel</code> and <code>deviation</code> the cone's output, the String parameters "
    "<code>times</code> and <code>values</code> the table of a multistep or csv kind: decimal numbers "
    "with a '.' (whatever the host's locale) separated by spaces. A switch time s is reached at "
    "t &gt;= s - 1e-9 max(1, |s|). Parameters that are not finite, tables of different lengths or "
    "unreadable numbers fail fmi2ExitInitializationMode with a message naming the parameter.</p>")


def reference_fmu_source():
    """The `fmibuild.build.FmuSource` of Reference.fmu (pythonfmu flavour)."""
    from fmibuild.build import FmuSource

    return FmuSource(
        model_name="Reference",
        slave_script=_HERE / "slave.py",
        slave_class="EyecosimReference",
        model_package=_HERE,
        model_files=("tables.py",),
        slave_modules=(_FORMULAS,),
        documentation_html=_DOCUMENTATION,
        title="Reference signal",
    )


def reference_native_source():
    """The `fmibuild.native.NativeSource` of the native Reference.fmu (`native.reference_native_source`)."""
    from .native import reference_native_source as native_source

    return native_source(_DOCUMENTATION, "Reference signal")


def build_native_reference_fmu(python_fmu: str | os.PathLike, dest_dir: str | os.PathLike) -> Path:
    """Build the native ``<dest_dir>/Reference.fmu`` (model description from ``python_fmu``)."""
    from fmibuild.native import build_native_fmu

    return build_native_fmu(python_fmu, reference_native_source(), dest_dir)


def build_reference_fmu(dest_dir: str | os.PathLike | None = None) -> Path:
    """The path of a Reference.fmu built from the current sources (built once per content hash).

    Without ``dest_dir`` it is kept in the user's private cache (``~/.cache/eyecosim/reference-fmu``,
    never the shared temp folder, whose copy another user could have put there) under its unique
    package name.
    """
    from fmibuild.build import build_fmu, unique_package_name
    from orchestrator.cosim.fmu_files import private_folder, user_cache_dir

    source = reference_fmu_source()
    if dest_dir is None:
        dest_dir = private_folder(user_cache_dir("reference-fmu"), "Reference.fmu cache folder") \
            / unique_package_name(source)
        cached = Path(dest_dir) / REFERENCE_FMU_NAME
        if cached.is_file():
            return cached
    return build_fmu(source, dest_dir)


def default_reference_fmu() -> Path:
    """``Reference.fmu`` of the FMU folder (`fmibuild.paths.fmu_dir`; the native flavour, built by
    ``eyecosim build``) if it is there, else the cached pythonfmu build of `build_reference_fmu`."""
    from fmibuild.paths import fmu_dir

    built = fmu_dir() / REFERENCE_FMU_NAME
    return built if built.is_file() else build_reference_fmu()
