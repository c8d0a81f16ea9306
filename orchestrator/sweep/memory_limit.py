"""The memory limit of each worker process: an FMU that leaks fails its own run, not the machine.

Every worker (the local pool's and the Dask executor's isolated children) sets its address-space limit
(``RLIMIT_AS``, soft limit only) before its first run: an allocation past it fails (MemoryError in
Python, NULL from malloc in C), so the run fails with a reason that names the limit, the worker is
retired and the sweep goes on. The limit is, first found: ``--memory-limit``, the scenario's
``simulation.memory_limit``, ``$EYECOSIM_MEMORY_LIMIT``, else `default_memory_limit`: 8 GiB, but no
more than the machine's memory shared among the workers (a run of ours needs 0.16 GiB of address
space with the native FMUs, 0.29 GiB with the pythonfmu ones). ``none`` switches it off.
"""
from __future__ import annotations

import os
import sys

from fmibuild.archive import parse_byte_size

__all__ = ["MEMORY_LIMIT_ENV", "DEFAULT_MEMORY_LIMIT", "MIN_DEFAULT_MEMORY_LIMIT", "parse_memory_limit",
           "default_memory_limit", "memory_limit", "apply_memory_limit", "format_bytes", "memory_note",
           "is_memory_failure", "current_memory_limit"]

MEMORY_LIMIT_ENV = "EYECOSIM_MEMORY_LIMIT"
#: The default limit of a worker's address space, before the share of the machine's memory.
DEFAULT_MEMORY_LIMIT = 8 << 30
#: The default is never below this (a worker with our FMUs needs 0.3 GiB).
MIN_DEFAULT_MEMORY_LIMIT = 1 << 30
_WHERE = f"--memory-limit, simulation.memory_limit or ${MEMORY_LIMIT_ENV}"


def parse_memory_limit(text: str | int, what: str) -> int:
    """A limit in bytes from ``"4G"``, ``"512M"``, ``"2147483648"`` (K, M, G are powers of 1024) or 0
    for ``"none"``; `ValueError` naming ``what`` for anything else."""
    if isinstance(text, str) and text.strip().lower() in ("none", "unlimited"):
        return 0
    try:
        return parse_byte_size(str(text), what)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a memory limit (e.g. 4G, 512M, 2147483648, or none)") from None


def _physical_memory() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, OSError, ValueError):
        return None


def default_memory_limit(workers: int | None = None) -> int:
    """`DEFAULT_MEMORY_LIMIT`, or the machine's memory divided among ``workers`` when that is less
    (never below `MIN_DEFAULT_MEMORY_LIMIT`)."""
    physical = _physical_memory()
    if not physical:
        return DEFAULT_MEMORY_LIMIT
    share = physical // max(1, workers or 1)
    return max(MIN_DEFAULT_MEMORY_LIMIT, min(DEFAULT_MEMORY_LIMIT, share))


def memory_limit(given: int | None = None, workers: int | None = None) -> int:
    """The limit in bytes (0: none): ``given`` (the option or the scenario), else the environment's,
    else the default. `ValueError` for a bad ``$EYECOSIM_MEMORY_LIMIT``."""
    if given is not None:
        return int(given)
    configured = os.environ.get(MEMORY_LIMIT_ENV, "").strip()
    if configured:
        return parse_memory_limit(configured, f"environment variable {MEMORY_LIMIT_ENV}")
    return default_memory_limit(workers)


def apply_memory_limit(limit: int) -> None:
    """Set this process's soft ``RLIMIT_AS`` to ``limit`` bytes (0: leave it); never above the hard limit."""
    if not limit or not sys.platform.startswith(("linux", "darwin", "freebsd")):
        return
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    wanted = limit if hard == resource.RLIM_INFINITY else min(limit, hard)
    if soft == resource.RLIM_INFINITY or wanted < soft:
        resource.setrlimit(resource.RLIMIT_AS, (wanted, hard))


def current_memory_limit() -> int:
    """This process's soft ``RLIMIT_AS`` in bytes (0: none, or no such limit on this platform)."""
    try:
        import resource
    except ImportError:
        return 0
    soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    return 0 if soft == resource.RLIM_INFINITY else int(soft)


def format_bytes(size: int) -> str:
    """``8 GiB``, ``512 MiB``, ``1.5 GiB``."""
    for unit, shift in (("GiB", 30), ("MiB", 20), ("KiB", 10)):
        if size >= 1 << shift:
            return f"{size / (1 << shift):.4g} {unit}"
    return f"{size} bytes"


def memory_note(limit: int) -> str:
    """What a run that ran out of memory is told: the limit and where it is set."""
    return (f"the worker's memory limit of {format_bytes(limit)} was reached (an FMU or the run allocating "
            f"too much?); raise it with {_WHERE}")


_MEMORY_WORDS = ("MemoryError", "Cannot allocate memory", "out of memory", "Unable to allocate", "bad_alloc")


def is_memory_failure(error: str | None, limit: int) -> bool:
    """Whether a failed run's error, in a worker under ``limit``, says that memory ran out: its words
    or an address space peak within 64 MiB of the limit."""
    if not limit:
        return False
    if error and any(word in error for word in _MEMORY_WORDS):
        return True
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            peak = next((int(line.split()[1]) * 1024 for line in status if line.startswith("VmPeak:")), 0)
    except (OSError, ValueError, IndexError):
        return False
    return peak > limit - (64 << 20)
