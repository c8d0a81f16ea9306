"""Atomic file writes for the whole package, with the user's umask.

A file is written into a temporary sibling (``.<name>.<random>.tmp`` in the same folder), flushed to
disk and then renamed onto its target, so a reader sees the old file or the new one, never a partial
one; a failure or a KeyboardInterrupt removes the temporary file and leaves the old version alone.
The temporary file is created with ``os.open(..., 0o666)``, so the kernel applies the user's umask
exactly as for an ordinary ``open`` (``tempfile.mkstemp`` makes 0600, which a shared folder or a web
server cannot read). This is the lowest layer of the package (no eyecosim import), so every module
can use it:

* `write_bytes(path, data)`, `write_text(path, text)`: a whole file at once;
* `atomic_open(path, mode)`: a file object for writers that stream (``json.dump``, pickle, CSV);
* `swap_dir(stage, target)`: a finished folder in place of another, in one atomic exchange where
  the system offers it (Linux ``renameat2(RENAME_EXCHANGE)``), else two renames;
* `atomic_path(path)`: a temporary path for writers that insist on a file name (h5py, matplotlib,
  zipfile, a compiler); it exists, empty, with the right permissions, when the block starts.
"""
from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import secrets
import shutil
from pathlib import Path
from typing import IO, Iterator

__all__ = ["atomic_path", "atomic_open", "write_bytes", "write_text", "temporary_sibling", "fsync_dir",
           "current_umask", "swap_dir"]

_FILE_MODE = 0o666  # minus the umask, as for open(); no file we write is executable


def current_umask() -> int:
    """The process's umask (from /proc where it is shown, else set and restored at once)."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def temporary_sibling(target: str | os.PathLike, suffix: str = ".tmp") -> Path:
    """Create (exclusively, empty, mode 0666 minus the umask) a new hidden file next to ``target``."""
    target = Path(target)
    for _ in range(100):
        candidate = target.with_name(f".{target.name[:200]}.{secrets.token_hex(6)}{suffix}")
        try:
            handle = os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0),
                             _FILE_MODE)
        except FileExistsError:
            continue
        os.close(handle)
        return candidate
    raise FileExistsError(f"no free temporary name next to '{target}'")


def fsync_dir(folder: str | os.PathLike) -> None:
    """Flush a folder's entries (a rename into it) to disk where the platform allows it."""
    with contextlib.suppress(OSError):
        handle = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(handle)
        finally:
            os.close(handle)


def _fsync_file(path: Path) -> None:
    with contextlib.suppress(OSError):
        handle = os.open(path, os.O_RDONLY)
        try:
            os.fsync(handle)
        finally:
            os.close(handle)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp", durable: bool = True) -> Iterator[Path]:
    """A temporary path next to ``path`` (created empty); moved onto ``path`` only if the block
    finishes. ``suffix`` lets writers that choose a format from the name (matplotlib) see it.
    ``durable=False`` skips the fsync before the rename (a crash may then leave a damaged file under
    the name: only for files whose reader detects that, as the run store's checksummed entries)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = temporary_sibling(target, suffix)
    try:
        yield temporary
        if durable:
            _fsync_file(temporary)
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(OSError):
            temporary.unlink()
        raise


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator[IO]:
    """``open`` on a temporary file that replaces ``path`` when the block finishes without error.

    Text modes default to UTF-8 and ``newline=""`` (what is written is what lands on disk)."""
    if "b" not in mode:
        kwargs.setdefault("encoding", "utf-8")
        kwargs.setdefault("newline", "")
    with atomic_path(path) as temporary:
        with open(temporary, mode, **kwargs) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_open(path, "wb") as handle:
        handle.write(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (no newline translation); returns the path."""
    with atomic_open(path, "w", encoding=encoding) as handle:
        handle.write(text)
    return Path(path)


_RENAME_EXCHANGE = 2


def _libc_renameat2():
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        function = libc.renameat2
    except (OSError, AttributeError):
        return None
    function.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    function.restype = ctypes.c_int
    return function


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False where the system cannot."""
    function = _libc_renameat2()
    if function is None:
        return False
    at_fdcwd = -100
    if function(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(a))


def swap_dir(stage: str | os.PathLike, target: str | os.PathLike) -> None:
    """Put the finished folder ``stage`` in place of ``target`` (a sibling of it) and remove the old
    one: one atomic exchange where the system offers it, else two renames (the old folder waits as
    ``.<name>.old-*`` between them, which `orchestrator.results.output_folder.OutputFolder` puts back
    after a kill). The one folder swap of the package (output folders, the designs folder)."""
    stage, target = Path(stage), Path(target)
    fsync_dir(stage)
    if not target.exists():
        os.rename(stage, target)
    elif _exchange(stage, target):
        shutil.rmtree(stage, ignore_errors=True)  # stage now names the old folder
    else:
        old = target.parent / f".{target.name}.old-{secrets.token_hex(4)}"
        os.rename(target, old)
        os.rename(stage, target)
        shutil.rmtree(old, ignore_errors=True)
    fsync_dir(target.parent)
