"""The step kernel's shared library in the user's cache, built once and checked before every load.

Nothing read back from a cache is trusted unchecked: ``step_kernel-<key>.so`` (``key``: the SHA-256 of
the source, compiler and flags) has its own SHA-256 recorded beside it (``.so.sha256``, written when it
was built). Before a load, the file must be a regular file (not a symbolic link) of ours that no one
else can write, and its SHA-256 must be the recorded one; a truncated, foreign or changed file (or one
without a record) is removed and built again, and `ensure_built` says so (once per process, the caller
logs it). The build goes to a temporary sibling that is fsynced and renamed into place (its record
first), so a crash leaves the old file, no file, or the new one, and no temporary ``.so`` stays behind.

The compiler runs in its own process group with a time limit (`COMPILE_TIMEOUT_ENV`, default
`DEFAULT_COMPILE_TIMEOUT_S`); a compiler that hangs is killed with everything it started, and a
failing or hanging one is named in the `KernelBuildError`.
"""
from __future__ import annotations

import hashlib
import os
import signal
import stat
import subprocess
from pathlib import Path

from fmibuild.native.build import C_FLAGS

__all__ = ["SOURCE", "FLAGS", "COMPILE_TIMEOUT_ENV", "DEFAULT_COMPILE_TIMEOUT_S", "KernelBuildError",
           "compile_timeout", "library_path", "record_path", "file_problem", "ensure_built"]

SOURCE = Path(__file__).with_name("step_kernel.c")
FLAGS = (*C_FLAGS, "-fPIC", "-shared")  # fmibuild.native.build owns the C flags
COMPILE_TIMEOUT_ENV = "EYECOSIM_KERNEL_COMPILE_TIMEOUT"
DEFAULT_COMPILE_TIMEOUT_S = 60.0
_HASH_BYTES = 64  # hex digits of a SHA-256


class KernelBuildError(OSError):
    """The kernel could not be built (no compiler, a failing or hanging one); the message names it."""


def compile_timeout() -> float:
    """The compiler's time limit [s]: ``$EYECOSIM_KERNEL_COMPILE_TIMEOUT`` when a positive number."""
    text = os.environ.get(COMPILE_TIMEOUT_ENV, "").strip()
    try:
        value = float(text) if text else DEFAULT_COMPILE_TIMEOUT_S
    except ValueError:
        raise KernelBuildError(f"{COMPILE_TIMEOUT_ENV}={text!r}: expected a number of seconds") from None
    if not value > 0 or value == float("inf"):
        raise KernelBuildError(f"{COMPILE_TIMEOUT_ENV}={text!r}: expected a positive, finite number of seconds")
    return value


def library_path(folder: Path, source: bytes, compiler: str) -> Path:
    """Where the library built from ``source`` by ``compiler`` with `FLAGS` lives in ``folder``."""
    key = hashlib.sha256(source + "\0".join((compiler, *FLAGS)).encode()).hexdigest()[:24]
    return folder / f"step_kernel-{key}.so"


def record_path(library: Path) -> Path:
    """The file that holds the library's SHA-256."""
    return library.with_name(library.name + ".sha256")


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_problem(library: Path) -> str | None:
    """Why the cached ``library`` may not be loaded (None: it may); it must exist."""
    info = os.lstat(library)
    if stat.S_ISLNK(info.st_mode):
        return "is a symbolic link"
    if not stat.S_ISREG(info.st_mode):
        return "is not a regular file"
    if hasattr(os, "getuid") and info.st_uid != os.getuid():
        return f"is owned by another user (uid {info.st_uid})"
    if info.st_mode & 0o022:
        return f"is writable by group or others (mode {stat.S_IMODE(info.st_mode):o})"
    record = record_path(library)
    try:
        if os.path.islink(record):
            return f"has its SHA-256 record '{record.name}' as a symbolic link"
        recorded = record.read_text(encoding="ascii", errors="replace").strip()
    except FileNotFoundError:
        return f"has no SHA-256 record '{record.name}' (not built here)"
    if len(recorded) != _HASH_BYTES or any(c not in "0123456789abcdef" for c in recorded):
        return f"has an unreadable SHA-256 record '{record.name}'"
    actual = _sha256(library)
    if actual != recorded:
        return f"does not match its SHA-256 record ({info.st_size} bytes; SHA-256 {actual[:16]}..., recorded {recorded[:16]}...)"
    return None


def _run_compiler(command: list[str], compiler: str, timeout: float) -> None:
    """Run ``command`` in a process group of its own; `KernelBuildError` naming the compiler on failure."""
    try:
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, start_new_session=True)
    except OSError as exc:
        raise KernelBuildError(f"C compiler '{compiler}' could not be started: {exc}") from None
    try:
        output, _ = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(process)
        raise KernelBuildError(
            f"C compiler '{compiler}' did not finish compiling {SOURCE.name} in {timeout:g} s and was stopped "
            f"(set CC to another compiler, {COMPILE_TIMEOUT_ENV} to a longer limit, or EYECOSIM_KERNEL=python)"
        ) from None
    except BaseException:
        _kill_group(process)
        raise
    if process.returncode != 0:
        text = output.decode("utf-8", "replace").strip()[:2000]
        raise KernelBuildError(f"C compiler '{compiler}' failed on {SOURCE} (exit status {process.returncode}): {text}")


def _kill_group(process: subprocess.Popen) -> None:
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except OSError:
        process.kill()
    process.communicate()


def _build(source: bytes, library: Path, compiler: str) -> None:
    """Compile into a temporary sibling, fsync it, record its SHA-256, rename it into place."""
    from fmibuild.atomic import fsync_dir, temporary_sibling, write_text

    temporary = temporary_sibling(library, ".so")
    try:
        _run_compiler([compiler, *FLAGS, "-o", str(temporary), str(SOURCE), "-lm"], compiler, compile_timeout())
        with open(temporary, "rb+") as handle:
            os.fsync(handle.fileno())
        os.chmod(temporary, 0o755 & ~_umask())
        write_text(record_path(library), _sha256(temporary) + "\n")
        os.replace(temporary, library)
        fsync_dir(library.parent)
    finally:
        temporary.unlink(missing_ok=True)


def _umask() -> int:
    from fmibuild.atomic import current_umask

    return current_umask()


def ensure_built(folder: Path, source: bytes, compiler: str) -> tuple[Path, str | None]:
    """(the checked library in ``folder``, a note when a cached file was refused and rebuilt, else None).

    Raises `KernelBuildError` when it cannot be built."""
    library = library_path(folder, source, compiler)
    note = None
    if os.path.lexists(library):
        problem = file_problem(library)
        if problem is None:
            return library, None
        note = f"step kernel cache: '{library}' {problem}; it is not loaded but built again"
        library.unlink()
    _build(source, library, compiler)
    problem = file_problem(library)
    if problem is not None:  # another process replaced it meanwhile, or the disk returned other bytes
        raise KernelBuildError(f"step kernel '{library}' {problem} right after it was built")
    return library, note
