"""Open and check an FMU archive before anything runs it, and extract it once into a private, verified cache.

`read_fmu_info` refuses (``FmuFileError`` naming the file and the first problem) an archive for which
`fmibuild.archive.inspect_fmu` has any finding: the same checker `eyecosim validate` reports, so
validate flags everything run refuses (zip slip, absolute members, symlinks, duplicate members, size
limit, DTDs/entities, FMI version, model exchange only, binary, GUID mismatch).

The SHA-256 of the archive is both the cache key and the fingerprint written to the run manifest.
The cache lives in the user's own cache folder (``$EYECOSIM_FMU_CACHE``, else
``$XDG_CACHE_HOME/eyecosim/fmu``, else ``~/.cache/eyecosim/fmu``), created 0700; a cache folder that
is a symbolic link, owned by another user or writable by group or others is refused
(`FmuCacheError`). Each entry ``<sha256>/`` holds the extracted FMU in ``fmu/`` and
``content.json``, the SHA-256 of every extracted file, written by us at extraction and checked before
a cached copy is reused: a copy that differs (a file changed, added, removed or replaced by a link)
is discarded with a warning and extracted again. Extraction streams each member with a byte count
(the size limit holds whatever the zip headers claim), builds the path from the member name's
parts (never from modelName), goes to a staging folder and is renamed into place, so two processes
extracting the same FMU at once never see a half-written folder.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import tempfile
import threading
import warnings
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

from fmibuild.archive import (
    MAX_BYTES_ENV,
    FmuVariable,
    binary_platform,
    inspect_fmu,
    max_fmu_bytes,
    member_path,
    unsafe_member_reason,
)

__all__ = [
    "FmuFileError",
    "FmuCacheError",
    "FmuCacheWarning",
    "FmuVariable",
    "FmuInfo",
    "sha256_of",
    "read_fmu_info",
    "describe",
    "extract_fmu",
    "cache_root",
    "secure_cache_root",
    "user_cache_dir",
    "private_folder",
    "binary_platform",
]

_CACHE_ENV = "EYECOSIM_FMU_CACHE"
_CONTENT = "content.json"
_CONTENT_FORMAT = "eyecosim-fmu-cache-content"


class FmuFileError(ValueError):
    """An FMU archive that cannot be used; the message names the file and what is wrong with it."""


class FmuCacheError(FmuFileError):
    """The extraction cache folder cannot be trusted or used; the message names the folder."""


class FmuCacheWarning(UserWarning):
    """A cached copy of an FMU differed from what we extracted; it was discarded and extracted again."""


@dataclass(frozen=True)
class FmuInfo:
    """A checked FMI 2.0 co-simulation archive: identity, fingerprint and variables."""

    path: str
    sha256: str
    model_name: str
    guid: str
    model_identifier: str
    variables: tuple[FmuVariable, ...]

    def variable(self, name: str) -> FmuVariable:
        """The variable called ``name``; `FmuFileError` listing the known names if there is none."""
        for var in self.variables:
            if var.name == name:
                return var
        known = ", ".join(v.name for v in self.variables)
        raise FmuFileError(f"FMU '{self.path}': no variable '{name}'; it has: {known}")

    def by_causality(self, causality: str) -> tuple[FmuVariable, ...]:
        """The variables with the given causality (``input``, ``output``, ``parameter``, ...)."""
        return tuple(v for v in self.variables if v.causality == causality)


# ---- fingerprints -------------------------------------------------------------------------------

_sha_memo: dict[tuple[str, int, int], str] = {}
_memo_lock = threading.Lock()


def sha256_of(path: str | os.PathLike) -> str:
    """The SHA-256 of a file (hex); memoised per process on (path, size, mtime)."""
    real = os.path.realpath(os.fspath(path))
    try:
        st = os.stat(real)
    except OSError as exc:
        raise FmuFileError(f"FMU '{os.fspath(path)}': cannot read the file ({exc.strerror})") from None
    key = (real, st.st_size, st.st_mtime_ns)
    with _memo_lock:
        if key in _sha_memo:
            return _sha_memo[key]
    value = _file_sha256(real)
    with _memo_lock:
        _sha_memo[key] = value
    return value


def _file_sha256(path: str | os.PathLike) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


# ---- checks ---------------------------------------------------------------------------------------

_info_memo: dict[tuple[str, int, int, int, int], FmuInfo] = {}


def _max_bytes() -> int:
    try:
        return max_fmu_bytes()
    except ValueError as exc:
        raise FmuFileError(str(exc)) from None


def read_fmu_info(path: str | os.PathLike) -> FmuInfo:
    """Check an FMU archive without extracting it; return its identity and variables.

    Raises `FmuFileError` naming the file and the first problem `inspect_fmu` found (the count of
    the others; `eyecosim validate` lists them all). A file already checked in this process (same
    path, size, modification time and size limit) is not read again.
    """
    path_str = os.fspath(path)
    if not os.path.isfile(path_str):
        raise FmuFileError(f"FMU '{path_str}': no such file")
    limit = _max_bytes()
    st = os.stat(path_str)
    key = (path_str, st.st_ino, st.st_size, st.st_mtime_ns, limit)
    with _memo_lock:
        known = _info_memo.get(key)
    if known is not None:
        return known
    report = inspect_fmu(path_str, max_bytes=limit)
    if report.findings:
        more = len(report.findings) - 1
        tail = f" (and {more} more problem(s); `eyecosim validate` lists them)" if more else ""
        raise FmuFileError(f"FMU '{path_str}': {report.findings[0]}{tail}")
    root = report.root
    assert root is not None  # no findings: the model description was parsed
    info = FmuInfo(
        path=path_str,
        sha256=sha256_of(path_str),
        model_name=root.get("modelName", ""),
        guid=root.get("guid", ""),
        model_identifier=report.model_identifier,
        variables=report.variables,
    )
    with _memo_lock:
        _info_memo[key] = info
    return info


def describe(path: str | os.PathLike) -> tuple[FmuVariable, ...]:
    """The variables of a checked FMU: name, value reference, causality, variability, type, unit, start."""
    return read_fmu_info(path).variables


# ---- the cache folder -----------------------------------------------------------------------------

def user_cache_dir(kind: str) -> Path:
    """``$XDG_CACHE_HOME/eyecosim/<kind>``, else ``~/.cache/eyecosim/<kind>`` (a relative XDG value is ignored)."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "eyecosim" / kind


def cache_root() -> Path:
    """Where extracted FMUs live: ``$EYECOSIM_FMU_CACHE``, ``$XDG_CACHE_HOME/eyecosim/fmu`` or ``~/.cache/eyecosim/fmu``."""
    configured = os.environ.get(_CACHE_ENV)
    if configured:
        return Path(os.path.abspath(configured))
    return user_cache_dir("fmu")


def _uid() -> int:
    return os.getuid() if hasattr(os, "getuid") else 0


def _refuse(root: Path, problem: str, what: str = "FMU cache folder", override: str | None = _CACHE_ENV) -> FmuCacheError:
    fix = f"remove it, or set {override} to a folder of your own" if override else "remove it"
    return FmuCacheError(f"{what} '{root}' {problem}; it could hold code another user put there, so it is "
                         f"not used ({fix})")


def _trusted_folder_problem(folder: Path) -> str | None:
    """Why ``folder`` is not a private folder of ours (a link, not a folder, another owner, writable by others)."""
    st = os.lstat(folder)
    if stat.S_ISLNK(st.st_mode):
        return "is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    if st.st_uid != _uid():
        return f"is owned by uid {st.st_uid}, not by you (uid {_uid()})"
    if st.st_mode & 0o022:
        return f"is writable by group or others (mode {stat.S_IMODE(st.st_mode):04o}; expected 0700)"
    return None


def _ancestor_problem(folder: Path) -> str | None:
    """An ancestor another user could use to swap the folder: not owned by root or us, or world-writable without sticky bit."""
    real_parent = Path(os.path.realpath(folder.parent))
    for ancestor in (real_parent, *real_parent.parents):
        st = os.stat(ancestor)
        if st.st_uid not in (0, _uid()):
            return f"lies in '{ancestor}', owned by uid {st.st_uid}"
        if st.st_mode & stat.S_IWOTH and not st.st_mode & stat.S_ISVTX:
            return f"lies in '{ancestor}', writable by everyone without the sticky bit"
    return None


def private_folder(folder: Path, what: str = "cache folder", override: str | None = None) -> Path:
    """``folder``, created 0700 with its missing parents (as XDG asks); `FmuCacheError` when it cannot be trusted.

    Refused: a symbolic link, not a folder, not owned by us, writable by group or others, or inside
    a folder another user could swap it in. The parents are checked before the folder is created,
    so nothing is written into such a place. ``what`` and ``override`` (an environment variable
    that chooses another folder) go into the message.
    """
    folder = Path(os.path.abspath(folder))
    try:
        for missing in reversed([p for p in folder.parents if not os.path.lexists(p)]):
            try:
                os.mkdir(missing, 0o700)
            except FileExistsError:  # another process made it meanwhile
                pass
        problem = _ancestor_problem(folder)
        if problem is None:
            try:
                os.mkdir(folder, 0o700)
            except FileExistsError:
                pass
            else:
                os.chmod(folder, 0o700)  # the umask could have taken the owner's bits too
            problem = _trusted_folder_problem(folder)
    except OSError as exc:
        hint = f"; set {override} to a folder of your own" if override else ""
        raise FmuCacheError(f"{what} '{folder}' cannot be created or read ({exc.strerror}){hint}") from None
    if problem:
        raise _refuse(folder, problem, what, override)
    return folder


def secure_cache_root() -> Path:
    """The FMU cache folder (`cache_root`) as a trusted `private_folder`."""
    return private_folder(cache_root(), "FMU cache folder", _CACHE_ENV)


# ---- verified entries ----------------------------------------------------------------------------

def _content_problem(entry: Path, sha256: str) -> str | None:
    """Why the cache entry ``entry`` is not exactly what we extracted from the FMU ``sha256``, or None."""
    problem = _trusted_folder_problem(entry)
    if problem:
        return f"the entry {problem}"
    content = entry / _CONTENT
    if not content.is_file() or content.is_symlink():
        return f"no {_CONTENT}"
    try:
        recorded = json.loads(content.read_text(encoding="utf-8"))
        files = dict(recorded["files"])
        if recorded.get("format") != _CONTENT_FORMAT or recorded.get("fmu_sha256") != sha256:
            return f"{_CONTENT} is not ours or is for another archive"
    except (OSError, ValueError, KeyError, TypeError):
        return f"{_CONTENT} is unreadable"
    folder = entry / "fmu"
    if not folder.is_dir() or folder.is_symlink():
        return "no fmu/ folder"
    found: set[str] = set()
    for current, dirs, names in os.walk(folder):
        for name in (*dirs, *names):
            path = os.path.join(current, name)
            if os.path.islink(path):
                return f"'{os.path.relpath(path, folder)}' is a symbolic link"
        found.update(Path(os.path.relpath(os.path.join(current, n), folder)).as_posix() for n in names)
    if found != set(files):
        changed = sorted(found.symmetric_difference(files))
        return f"files added or removed: {', '.join(changed[:3])}"
    for name, digest in files.items():
        if _file_sha256(folder / name) != digest:
            return f"'{name}' differs from the extracted file's SHA-256"
    return None


def _extract_members(fmu_path: str, folder: Path, limit: int) -> dict[str, str]:
    """Stream every member into ``folder`` (paths from the members' name parts); the SHA-256 of each file."""
    hashes: dict[str, str] = {}
    total = 0
    with zipfile.ZipFile(fmu_path) as archive:
        for info in archive.infolist():
            if unsafe_member_reason(info):  # read_fmu_info refused these already; never write one
                raise FmuFileError(f"FMU '{fmu_path}': archive member '{info.filename}' is not safe to extract")
            relative = member_path(info.filename)
            if not relative:
                continue
            target = folder.joinpath(*relative.split("/"))
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
            digest = hashlib.sha256()
            with os.fdopen(os.open(target, flags, 0o666), "wb") as out, archive.open(info) as source:
                for chunk in iter(lambda: source.read(1 << 20), b""):
                    total += len(chunk)
                    if total > limit:
                        raise FmuFileError(f"FMU '{fmu_path}': members expand past the limit of {limit} bytes "
                                           f"(set {MAX_BYTES_ENV} or --max-fmu-bytes to allow more)")
                    digest.update(chunk)
                    out.write(chunk)
            hashes[relative] = digest.hexdigest()
    return hashes


def _extract_entry(info: FmuInfo, root: Path, entry: Path) -> None:
    """Extract ``info`` into a staging folder with its content hashes and rename it to ``entry``."""
    staging = Path(tempfile.mkdtemp(prefix=f".{info.sha256[:12]}-", dir=root))
    try:
        folder = staging / "fmu"
        folder.mkdir()
        try:
            hashes = _extract_members(info.path, folder, _max_bytes())
        except (OSError, zipfile.BadZipFile, zlib.error, EOFError) as exc:
            raise FmuFileError(f"FMU '{info.path}': cannot be extracted ({exc})") from None
        record = {"format": _CONTENT_FORMAT, "fmu_sha256": info.sha256, "files": hashes}
        (staging / _CONTENT).write_text(json.dumps(record, indent=1, sort_keys=True), encoding="utf-8")
        try:
            os.rename(staging, entry)
        except OSError:  # another process got there first; its copy is verified by the caller
            if not os.path.lexists(entry):
                raise
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


def _discard(entry: Path, root: Path) -> None:
    """Move a bad cache entry out of the way atomically, then delete it."""
    trash = Path(tempfile.mkdtemp(prefix=".discarded-", dir=root))
    try:
        os.rename(entry, trash / "entry")
    except FileNotFoundError:  # another process discarded it already
        pass
    shutil.rmtree(trash, ignore_errors=True)


_extracted: dict[str, str] = {}


def extract_fmu(path: str | os.PathLike) -> tuple[FmuInfo, str]:
    """Check an FMU and return it with the verified folder it is extracted to (once per process and archive).

    `FmuFileError` for a refused archive, `FmuCacheError` for a cache folder that cannot be trusted.
    """
    info = read_fmu_info(path)
    with _memo_lock:
        if info.sha256 in _extracted and os.path.isdir(_extracted[info.sha256]):
            return info, _extracted[info.sha256]
    root = secure_cache_root()
    entry = root / info.sha256
    if os.path.lexists(entry):
        problem = _content_problem(entry, info.sha256)
        if problem is None:
            return info, _remember(info, entry)
        warnings.warn(f"FMU cache entry '{entry}' of '{info.path}' was changed ({problem}); "
                      "discarded and extracted again", FmuCacheWarning, stacklevel=2)
        _discard(entry, root)
    _extract_entry(info, root, entry)
    problem = _content_problem(entry, info.sha256)
    if problem is not None:
        raise _refuse(root, f"holds an entry for '{info.path}' that differs from the archive ({problem})")
    return info, _remember(info, entry)


def _remember(info: FmuInfo, entry: Path) -> str:
    folder = str(entry / "fmu")
    with _memo_lock:
        _extracted[info.sha256] = folder
    return folder
