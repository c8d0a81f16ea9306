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
* `atomic_path(path)`: a temporary path for writers that insist on a file name (h5py, matplotlib,
  zipfile, a compiler); it exists, empty, with the right permissions, when the block starts.
"""
from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path
from typing import IO, Iterator

__all__ = ["atomic_path", "atomic_open", "write_bytes", "write_text", "temporary_sibling", "fsync_dir",
           "current_umask"]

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
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path next to ``path`` (created empty); moved onto ``path`` only if the block
    finishes. ``suffix`` lets writers that choose a format from the name (matplotlib) see it."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = temporary_sibling(target, suffix)
    try:
        yield temporary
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
