"""An output folder (``--out``) that always holds one complete result set, and one writer at a time.

`OutputFolder(out, command, names=...)`:

* refuses at once (`OutputFolderError`, one line) an ``--out`` that is an existing file, is not
  writable, lies under a file, or is a folder holding entries the command does not write (we never
  replace a folder of the user's own files), before any simulation or design starts;
* takes an exclusive lock (``flock`` on ``<parent>/.<name>.eyecosim-lock``, released by the kernel
  when the process dies, even by SIGKILL); a second command writing the same ``--out`` is refused
  at once naming the process that holds it;
* gives a staging folder ``<parent>/.<name>.staging-<random>`` for the new result set; `commit`
  swaps it in for ``--out`` with one atomic rename (``renameat2(RENAME_EXCHANGE)`` on Linux; two
  renames elsewhere, the old set back in place on the next start if a kill fell between them), then
  removes the old set. A failure, Ctrl-C, SIGTERM or SIGKILL before the swap leaves ``--out`` as it
  was (the previous result set); after it, the new one. Leftover staging folders of a killed command
  are removed by the next command on that folder.
* ``store=True`` keeps the resumable run store ``OUT/store/`` (`orchestrator.sweep.resume`): it lives in
  ``--out`` while the runs execute and moves into the new set at the swap (a store stranded in a
  staging folder by a kill is moved back on the next start).
"""
from __future__ import annotations

import contextlib
import errno
import fnmatch
import os
import secrets
import shutil
from pathlib import Path
from typing import Iterable, Sequence

from fmibuild.atomic import swap_dir

__all__ = ["OutputFolderError", "OutputFolder", "check_output_folder", "list_files", "file_name", "swap_in",
           "STORE", "NAME_LIMIT"]

STORE = "store"
NAME_LIMIT = 200  # bytes of a file name we write (NAME_MAX is 255; room for our temporary prefixes)


class OutputFolderError(ValueError):
    """An ``--out`` that cannot be written, holds someone else's files or is in use."""


def _describe(option: str, out: Path) -> str:
    return f"{option} '{out}'"


def _ours(name: str, names: Sequence[str]) -> bool:
    """An entry the command writes, or the lock or staging folder of an output folder inside."""
    if name.startswith(".") and (name.endswith(".eyecosim-lock") or ".staging-" in name or ".old-" in name):
        return True
    return any(fnmatch.fnmatchcase(name, pattern) for pattern in names)


def _probe(folder: Path, where: str) -> None:
    """Prove ``folder`` writable by making and removing a folder in it (os.access lies for root,
    ACLs and read-only mounts)."""
    probe = folder / f".eyecosim-probe-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        os.mkdir(probe)
        os.rmdir(probe)
    except OSError as exc:
        raise OutputFolderError(f"{where} is not writable: cannot create files in '{folder}': "
                                f"{exc.strerror or exc}") from None


def check_output_folder(out: str | os.PathLike, names: Sequence[str] | None = None,
                        option: str = "--out") -> Path:
    """Refuse an output folder that cannot hold our results; returns it as a Path.

    ``names``: glob patterns of the entries the command writes at the folder's top level; an
    existing folder with any other entry is refused (None: any content is accepted).
    """
    out = Path(out)
    where = _describe(option, out)
    if out.is_symlink() and not out.exists():
        raise OutputFolderError(f"{where} is a dangling symbolic link; expected a folder")
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"{where} is an existing file; expected a folder (or a new name)")
    ancestor = out.parent if out.parent != out else out
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputFolderError(f"{where} is not writable: '{ancestor}' is a file, so the folder "
                                f"cannot be created")
    _probe(ancestor, where)
    if out.is_dir():
        _probe(out, where)
        if names is not None:
            foreign = sorted(entry.name for entry in out.iterdir() if not _ours(entry.name, names))
            if foreign:
                shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
                raise OutputFolderError(
                    f"{where} holds files this command does not write ({shown}); it would replace "
                    f"them: choose a new or empty folder")
    if len(out.name.encode()) > NAME_LIMIT:
        raise OutputFolderError(f"{where}: the folder name is {len(out.name.encode())} bytes long; "
                                f"expected at most {NAME_LIMIT}")
    return out


def file_name(stem: str, suffix: str = "", limit: int = NAME_LIMIT) -> str:
    """``stem + suffix``, or, when longer than ``limit`` bytes, the stem cut and followed by ``~``
    and 16 hex digits of its SHA-256 (distinct stems keep distinct names)."""
    if len((stem + suffix).encode("utf-8")) <= limit:
        return stem + suffix
    import hashlib

    tag = "~" + hashlib.sha256(stem.encode("utf-8")).hexdigest()[:16]
    room = limit - len((tag + suffix).encode("utf-8"))
    cut = stem.encode("utf-8")[:room].decode("utf-8", "ignore")
    return cut + tag + suffix


def list_files(folder: str | os.PathLike, skip: Iterable[str] = (STORE,)) -> list[str]:
    """Every file under ``folder`` as a sorted POSIX path relative to it (top-level ``skip`` left out)."""
    folder = Path(folder)
    skipped = set(skip)
    found = []
    for root, dirs, files in os.walk(folder):
        relative = Path(root).relative_to(folder)
        if relative == Path("."):
            dirs[:] = [d for d in dirs if d not in skipped]
            files = [f for f in files if f not in skipped]
        found.extend((relative / name).as_posix() for name in files)
    return sorted(found)


def swap_in(stage: str | os.PathLike, target: str | os.PathLike) -> None:
    """`fmibuild.atomic.swap_dir` (the one implementation; kept under this name for callers)."""
    swap_dir(stage, target)


class OutputFolder:
    """The staging, lock and swap of one command's ``--out`` (see the module docstring).

    Use as a context manager: ``with OutputFolder(out, "sweep", names) as folder:`` write into
    ``folder.stage``, then ``folder.commit()``; leaving the block without a commit discards the stage.
    """

    def __init__(self, out: str | os.PathLike, command: str, names: Sequence[str] | None = None,
                 store: bool = False, option: str = "--out"):
        self.out = Path(out)
        if self.out.is_symlink() and self.out.is_dir():  # swap the folder it points to, keep the link
            self.out = self.out.resolve()
        self.command = command
        self.names = names
        self.store = store
        self.option = option
        self.stage: Path | None = None
        self._lock: int | None = None

    @property
    def lock_path(self) -> Path:
        """The lock file beside the folder (kept: removing it would race with a new locker)."""
        return self.out.parent / f".{self.out.name}.eyecosim-lock"

    def _prefix(self, kind: str) -> str:
        return f".{self.out.name}.{kind}-"

    def __enter__(self) -> "OutputFolder":
        check_output_folder(self.out, self.names, self.option)
        try:
            self.out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputFolderError(f"{_describe(self.option, self.out)}: cannot create its parent "
                                    f"folder: {exc.strerror or exc}") from exc
        self._acquire()
        try:
            self._recover()
            check_output_folder(self.out, self.names, self.option)  # again, now that we own it
            self.stage = self.out.parent / f"{self._prefix('staging')}{os.getpid()}-{secrets.token_hex(4)}"
            os.mkdir(self.stage)  # 0777 minus the umask
        except BaseException:
            self._release()
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        try:
            if self.stage is not None and self.stage.exists():
                shutil.rmtree(self.stage, ignore_errors=True)
        finally:
            self._release()

    # -- lock -------------------------------------------------------------------------------
    def _acquire(self) -> None:
        import fcntl

        try:
            handle = os.open(self.lock_path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666)
        except OSError as exc:
            raise OutputFolderError(f"{_describe(self.option, self.out)} cannot be locked: "
                                    f"'{self.lock_path}': {exc.strerror or exc}") from exc
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = ""
            with contextlib.suppress(OSError, ValueError):
                holder = os.pread(handle, 200, 0).decode("utf-8", "replace").strip()
            os.close(handle)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise OutputFolderError(
                    f"{_describe(self.option, self.out)} is being written by another eyecosim command"
                    f"{f' ({holder})' if holder else ''}; wait for it to finish or choose another "
                    f"folder") from None
            raise OutputFolderError(f"{_describe(self.option, self.out)} cannot be locked: "
                                    f"{exc.strerror or exc}") from exc
        with contextlib.suppress(OSError):
            os.ftruncate(handle, 0)
            os.pwrite(handle, f"eyecosim {self.command}, pid {os.getpid()}\n".encode(), 0)
        self._lock = handle

    def _release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)  # closing the descriptor releases the flock
            self._lock = None

    # -- leftovers of a killed command ------------------------------------------------------
    def _leftovers(self) -> list[Path]:
        parent = self.out.parent
        prefixes = (self._prefix("staging"), self._prefix("old"))
        return sorted(p for p in parent.iterdir() if p.name.startswith(prefixes) and p.is_dir()
                      and not p.is_symlink())

    def _recover(self) -> None:
        """With the lock held: put back an old set or a store stranded by a kill, drop the rest."""
        leftovers = self._leftovers()
        if not self.out.exists():
            old = [p for p in leftovers if p.name.startswith(self._prefix("old"))]
            if old:  # killed between the two renames of a swap without RENAME_EXCHANGE
                os.rename(old[0], self.out)
                leftovers.remove(old[0])
        for folder in leftovers:
            stranded = folder / STORE
            if self.store and stranded.is_dir() and not (self.out / STORE).exists():
                self.out.mkdir(exist_ok=True)
                os.rename(stranded, self.out / STORE)
            shutil.rmtree(folder, ignore_errors=True)

    # -- the swap ---------------------------------------------------------------------------
    def files(self) -> list[str]:
        """The files of the staged set so far (relative POSIX paths, the store left out)."""
        assert self.stage is not None
        return list_files(self.stage)

    def commit(self) -> Path:
        """Swap the staged set in for ``--out`` (the store moves along); returns ``--out``."""
        assert self.stage is not None, "commit() outside the with block"
        stage = self.stage
        if self.store and (self.out / STORE).is_dir() and not (stage / STORE).exists():
            os.rename(self.out / STORE, stage / STORE)
        swap_dir(stage, self.out)
        self.stage = None
        return self.out
