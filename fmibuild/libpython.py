"""Make a pythonfmu binary declare libpython as a needed library (patchelf).

pythonfmu's Linux binary leaves the Python C-API symbols undefined and does not list libpython, so
it only loads into a process that already has Python (FMPy). Declaring the running interpreter's
``libpython3.X.so.1.0`` as DT_NEEDED lets a plain C host (ecos, a C++ master) load it; the FMU is
then tied to that Python minor version.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

from .errors import FmuBuildError

__all__ = ["libpython_soname", "patchelf_executable", "add_needed_libpython", "needed_libraries"]


def libpython_soname() -> str:
    """The soname of the running interpreter's shared libpython, e.g. ``libpython3.11.so.1.0``."""
    for key in ("INSTSONAME", "LDLIBRARY"):
        name = sysconfig.get_config_var(key) or ""
        if ".so" in name:
            return name
    return f"libpython{sys.version_info.major}.{sys.version_info.minor}.so.1.0"


def patchelf_executable() -> str:
    """Path of the `patchelf` program (pip package `patchelf`, next to this interpreter)."""
    search = os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])
    found = shutil.which("patchelf", path=search)
    if found is None:
        raise FmuBuildError(
            f"patchelf not found next to {sys.executable} nor on PATH; install the 'patchelf' "
            f"pip package")
    return found


def _run_patchelf(args: list[str], what: str) -> str:
    result = subprocess.run([patchelf_executable(), *args], capture_output=True, text=True)
    if result.returncode != 0:
        raise FmuBuildError(f"{what}: patchelf {' '.join(args)} failed: {result.stderr.strip()}")
    return result.stdout


def needed_libraries(shared_object: Path) -> list[str]:
    """The DT_NEEDED entries of an ELF shared object."""
    out = _run_patchelf(["--print-needed", str(shared_object)], f"binary '{shared_object}'")
    return [line.strip() for line in out.splitlines() if line.strip()]


def add_needed_libpython(shared_object: Path, fmu_name: str) -> str:
    """Add the running interpreter's libpython to `shared_object`'s DT_NEEDED; returns the soname."""
    soname = libpython_soname()
    if soname not in needed_libraries(shared_object):
        _run_patchelf(["--add-needed", soname, str(shared_object)], f"FMU '{fmu_name}'")
    return soname
