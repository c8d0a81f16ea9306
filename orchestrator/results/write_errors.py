"""A write that fails (a full disk, a quota, a read-only file system) as one line naming the file.

Every output of a sweep is written into its staging folder and swapped in only when all are written
(`orchestrator.results.output_folder`), so when `write_or_name` raises, the previous results in
``--out`` are still whole; the error says so.
"""
from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Callable, TypeVar

__all__ = ["ResultWriteError", "write_or_name"]

T = TypeVar("T")


class ResultWriteError(OSError):
    """An output that could not be written: names the file and the reason (e.g. ENOSPC)."""

    def __init__(self, code: int | None, message: str):
        super().__init__(code, message)
        self.message = message

    def __str__(self) -> str:
        return self.message


def write_or_name(path: str | os.PathLike, write: Callable[[Path], T], shown: str | os.PathLike | None = None) -> T:
    """``write(path)``; an OSError becomes a `ResultWriteError` naming ``shown`` (default ``path``:
    the file as the user knows it, not its staging copy) and its folder."""
    path = Path(path)
    named = Path(shown) if shown is not None else path
    try:
        return write(path)
    except ResultWriteError:
        raise
    except OSError as exc:
        reason = exc.strerror or str(exc)
        if exc.errno == errno.ENOSPC:
            reason = f"No space left on device (folder '{named.parent}')"
        raise ResultWriteError(exc.errno, f"cannot write '{named}': {reason}; nothing was replaced: the "
                                          f"previous results are unchanged") from exc
