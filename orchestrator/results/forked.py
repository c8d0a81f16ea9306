"""Work in forked processes for the writers of a sweep's files (CSVs, MAT, figures).

Why: after the runs, writing a sweep's files is one process's work on a machine with more cores
(``repr`` of 17 M floats for the CSVs, zlib for the MAT file, Agg for the figures). A forked process
inherits the results (nothing is pickled on the way there), runs one function and sends back its value
or its exception; it ends with ``os._exit`` (no interpreter shutdown in a copy of a process that
loaded FMUs, no ``finally`` of the parent's run). Where fork is not available the callers work alone.
"""
from __future__ import annotations

import os

__all__ = ["ForkedError", "Forked", "can_fork", "cores", "in_processes"]


class ForkedError(RuntimeError):
    """A forked writer ended without an answer (killed, out of memory) or with an unpicklable error."""


def cores() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def can_fork() -> bool:
    """Whether this platform can fork (Linux, macOS); elsewhere the callers work in one process."""
    import multiprocessing

    return "fork" in multiprocessing.get_all_start_methods()


class Forked:
    """``function(*args)`` in a forked process; `join` returns its value or raises its exception."""

    def __init__(self, function, *args):
        import multiprocessing

        context = multiprocessing.get_context("fork")
        self._receive, send = context.Pipe(duplex=False)
        self._process = context.Process(target=_forked_main, args=(send, function, args), daemon=True)
        self._process.start()
        send.close()
        self._name = getattr(function, "__name__", "writer")

    def join(self):
        try:
            outcome, value = self._receive.recv()
        except EOFError:
            self._process.join()
            raise ForkedError(f"{self._name}: its process ended without an answer "
                              f"(exit code {self._process.exitcode})") from None
        self._process.join()
        if outcome == "error":
            raise value
        return value

    def kill(self) -> None:
        """Stop the process if it still runs (an error or Ctrl-C here); its files are atomic."""
        if self._process.is_alive():
            self._process.kill()
        self._process.join()
        self._receive.close()


def _forked_main(send, function, args) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it kills us
    try:
        answer = ("ok", function(*args))
    except BaseException as exc:  # sent back and raised there
        answer = ("error", exc)
    try:
        send.send(answer)
    except Exception as exc:  # an exception that cannot be pickled
        send.send(("error", ForkedError(f"{type(answer[1]).__name__}: {answer[1]} ({exc})")))
    send.close()
    os._exit(0)  # no interpreter shutdown in a copy of a process that has loaded FMUs


def in_processes(tasks, jobs: int | None = None) -> list:
    """``[task() for task in tasks]``, the tasks dealt round-robin to ``jobs`` processes (this one and
    forked ones; default: the cores); the values in the order of ``tasks``."""
    tasks = list(tasks)
    jobs = min(jobs or cores(), len(tasks))
    if jobs < 2 or not can_fork():
        return [task() for task in tasks]
    children = [Forked(_share, tasks, share, jobs) for share in range(1, jobs)]
    try:
        shares = [_share(tasks, 0, jobs)] + [child.join() for child in children]
    finally:
        for child in children:
            child.kill()
    values = [None] * len(tasks)
    for share, share_values in enumerate(shares):
        values[share::jobs] = share_values
    return values


def _share(tasks, share: int, jobs: int) -> list:
    return [task() for task in tasks[share::jobs]]
