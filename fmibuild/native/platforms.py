"""The platforms a native FMU is compiled for, their compilers, and the checks of their binaries.

Every native FMU carries ``binaries/<platform>/<Name><ext>`` for each platform of `PLATFORMS` whose
compiler is on this machine: ``linux64`` (x86-64 Linux, the host's C compiler), ``win64`` (x86-64
Windows, MinGW-w64) and ``aarch64-linux`` (64-bit ARM Linux). FMI 2.0.4 (sec. 2.3, "FMU
Distribution") standardizes win32, win64, linux32, linux64, darwin32, darwin64 and lets vendors add
names; for ARM Linux we use the FMI 3.0 platform tuple ``<arch>-<sys>``, ``aarch64-linux``, the name
FMI 3.0 hosts (and FMPy's `supported_platforms`) know. The same sources are compiled with the same flags
(`fmibuild.native.build.compile_flags`) for all three, in parallel; win64 adds ``-static-libgcc``
so that the DLL imports only KERNEL32.dll and the C runtime (msvcrt.dll), and ``-s`` (MinGW's static
start-up code brings 260 KiB of debug sections otherwise).

A platform whose compiler (or its C library) is missing is skipped with a reason
(`missing_platforms`), which `eyecosim build` prints: never a silent omission. $EYECOSIM_PLATFORMS
(comma-separated names) restricts the set; $CC chooses the linux64 compiler.
"""
from __future__ import annotations

import functools
import os
import platform as _host
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from ..errors import FmuBuildError
from . import binfmt

__all__ = ["Platform", "PLATFORMS", "PLATFORMS_ENV", "binary_member", "binary_problems",
           "compile_for_platforms", "missing_platforms", "platform_compiler", "wanted_platforms"]

PLATFORMS_ENV = "EYECOSIM_PLATFORMS"


@dataclass(frozen=True)
class Platform:
    """One ``binaries/<name>`` folder: its compilers, extra flags, file suffix and binary format."""

    name: str
    compilers: tuple[str, ...]  # tried in order on PATH
    extra_flags: tuple[str, ...]
    extension: str
    binary_format: str  # "elf" or "pe"
    machine: str  # binfmt's machine name
    package: str  # the Debian package holding the compiler
    libm: str  # a file the compiler must find to link (-print-file-name), else the C library is missing
    allowed_libraries: tuple[str, ...]  # what the binary may import (lower case for PE)
    lib_package: str = ""  # the Debian package of that C library, if not the compiler's own


PLATFORMS: tuple[Platform, ...] = (
    Platform("linux64", ("cc", "gcc", "clang"), (), ".so", "elf", "x86_64", "gcc", "libm.so",
             ("libc.so.6", "libm.so.6"), "libc6-dev"),
    Platform("win64", ("x86_64-w64-mingw32-gcc",), ("-static-libgcc", "-s"), ".dll", "pe", "x86_64",
             "gcc-mingw-w64-x86-64", "libmsvcrt.a", ("kernel32.dll", "msvcrt.dll")),
    Platform("aarch64-linux", ("aarch64-linux-gnu-gcc",), (), ".so", "elf", "aarch64",
             "gcc-aarch64-linux-gnu", "libm.so", ("libc.so.6", "libm.so.6"), "libc6-dev-arm64-cross"),
)
_BY_NAME = {p.name: p for p in PLATFORMS}


def binary_member(platform: Platform, model: str) -> str:
    """The archive member of ``model``'s binary for ``platform``."""
    return f"binaries/{platform.name}/{model}{platform.extension}"


def wanted_platforms() -> tuple[Platform, ...]:
    """`PLATFORMS`, or those named in $EYECOSIM_PLATFORMS (an unknown name is an error naming it)."""
    text = os.environ.get(PLATFORMS_ENV, "").strip()
    if not text:
        return PLATFORMS
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in _BY_NAME]
    if unknown:
        raise FmuBuildError(f"environment variable {PLATFORMS_ENV}: unknown platform(s) {', '.join(unknown)}; "
                            f"known: {', '.join(_BY_NAME)}")
    return tuple(p for p in PLATFORMS if p.name in names)


def _host_is_x86_64_linux() -> bool:
    return _host.system() == "Linux" and _host.machine().lower() in ("x86_64", "amd64")


def platform_compiler(platform: Platform) -> str | None:
    """The compiler for ``platform`` found on this machine (None if there is none)."""
    return _compiler_and_reason(platform)[0]


def missing_platforms() -> list[tuple[str, str]]:
    """(platform, why) for every wanted platform that cannot be built here."""
    return [(p.name, why) for p in wanted_platforms() for compiler, why in [_compiler_and_reason(p)]
            if compiler is None]


def _compiler_and_reason(platform: Platform) -> tuple[str | None, str]:
    candidates = list(platform.compilers)
    if platform.name == "linux64":
        if not _host_is_x86_64_linux():
            return None, (f"this machine is {_host.system()} {_host.machine()}, not x86-64 Linux; "
                          "linux64 binaries are built on x86-64 Linux only")
        candidates.insert(0, os.environ.get("CC", ""))
    for name in candidates:
        found = shutil.which(name) if name else None
        if found:
            if not _links_libm(found, platform.libm):
                package = platform.lib_package or platform.package
                return None, (f"{found} cannot find its C library ({platform.libm}); "
                              f"the Debian package {package} installs it")
            return found, ""
    return None, (f"no {' or '.join(platform.compilers)} on PATH; the Debian package {platform.package} "
                  f"installs it (scripts/setup.sh)")


@functools.lru_cache(maxsize=None)
def _links_libm(compiler: str, libm: str) -> bool:
    """Whether ``compiler`` finds ``libm`` (``-print-file-name`` answers the bare name if not)."""
    try:
        found = subprocess.run([compiler, f"-print-file-name={libm}"], capture_output=True, text=True,
                               timeout=60).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return False
    return found != libm and Path(found).is_file()


def compile_for_platforms(flags: list[str], sources_dir: Path, c_files: list[str], out_dir: Path,
                          name: str, compilers: dict[str, str | None] | None = None) -> dict[Platform, Path]:
    """Compile ``c_files`` once per available wanted platform, all compilers at once (``compilers``
    overrides the one found for a platform); returns the binaries. Raises FmuBuildError naming the
    FMU, the platform and the compiler's messages if any compiler fails."""
    jobs = []
    for platform in wanted_platforms():
        compiler = (compilers or {}).get(platform.name) or platform_compiler(platform)
        if compiler is None:
            continue
        output = out_dir / platform.name / f"{name}{platform.extension}"
        output.parent.mkdir(parents=True, exist_ok=True)
        command = [compiler, *flags, *platform.extra_flags, "-shared", "-I", str(sources_dir), "-o",
                   str(output), *[str(sources_dir / f) for f in c_files], "-lm"]
        jobs.append((platform, output, command,
                     subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
    failures = []
    for platform, _, command, process in jobs:
        out, err = process.communicate()
        if process.returncode != 0:
            lines = (err or out).strip().splitlines()[:20]
            failures.append(f"FMU '{name}': the C compiler failed for {platform.name} "
                            f"({' '.join(command[:2])} ...):\n  " + "\n  ".join(lines))
    if failures:
        raise FmuBuildError("\n".join(failures))
    return {platform: output for platform, output, _, _ in jobs}


def binary_problems(platform: Platform, member: str, data: bytes) -> list[str]:
    """What is wrong with the binary ``data`` of ``member`` for ``platform`` (empty: nothing): its
    format and machine, the libraries it imports, the functions it exports (fmi2* only)."""
    try:
        info = binfmt.read_elf(data) if platform.binary_format == "elf" else binfmt.read_pe(data)
    except binfmt.BinaryFormatError as exc:
        return [f"{member} is not a {platform.binary_format.upper()} library: {exc}"]
    problems = []
    if info.machine != platform.machine:
        problems.append(f"{member} is for {info.machine}; expected {platform.machine}")
    problems += [f"{member} needs {lib}; expected only {', '.join(platform.allowed_libraries)}"
                 for lib in info.imports if lib.lower() not in platform.allowed_libraries]
    problems += [f"{member} exports {sym}; expected only fmi2* functions"
                 for sym in info.exports if not sym.startswith("fmi2")]
    if not any(sym == "fmi2DoStep" for sym in info.exports):
        problems.append(f"{member} does not export fmi2DoStep")
    return problems
