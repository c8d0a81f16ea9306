"""Resumable sweeps: a per-run result store in the output folder, and an executor that uses it.

A sweep stopped mid-way (Ctrl-C, SIGKILL, a power cut) keeps the runs that had finished: each
successful `RunResult` is written into ``OUT/store/<run_id>~<key>.h5`` (a run file of
`orchestrator.results.run_file`: HDF5 data, never pickle or anything that executes) as it comes back (by a writer
thread, so the executor hands out the next run meanwhile; Ctrl-C waits for it, a SIGKILL or power cut
loses at most the `STORE_BACKLOG` results not yet written), atomically (temporary file +
``os.replace``), so the store never holds a partial entry. Each entry
carries the key of its run: the SHA-256 of the `RunConfig` (all fields, floats by ``repr``) and of
the SHA-256 of every FMU archive the run uses. Rerunning the same command loads the entries whose
key matches and runs only the others; a changed scenario, parameter or rebuilt FMU changes the key,
so a stale entry is never reused (it is overwritten by the new run). An entry that cannot be read as a
run file of this format (damaged, truncated, foreign, hostile) is a missing entry: its run runs again,
and such entries are named once on the stream.

Only successful runs are stored: a failed run is run again on resume (a crash may have been an
out-of-memory kill that does not recur). The final files (metrics.csv, results.h5, results.mat,
per-run CSVs) are assembled from the results as before, so a resumed sweep writes the same files as
an uninterrupted one; only the timing fields (``wall_time_s``, ``fmu_time_s`` and the manifest's
timings) differ, a resumed run keeping the timings of the process that ran it.
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import queue
import re
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Mapping

from orchestrator.cosim.config import RunConfig, RunResult
from orchestrator.cosim.references import FloatTable
from orchestrator.results.export import config_json
from orchestrator.results.run_file import RunFileError, read_run_file, read_run_metrics, write_run_file

from .collect import Collector
from .executors import Executor, Progress
from .spool import RunSpool, SpooledResults

__all__ = ["STORE_FORMAT", "RESUME_CHUNK", "RunStoreError", "run_key", "RunStore", "ResumingExecutor"]

STORE_FORMAT = "eyecosim-run-store-1"  # of the run key (unchanged: a key stays valid across store formats)
ENTRY_SUFFIX = ".h5"
RESUME_CHUNK = 20_000  # runs looked up at a time when resuming a larger sweep
STORE_BACKLOG = 32  # results at most waiting for the store's writer thread
_SAFE_NAME = re.compile(r"[A-Za-z0-9_.=+,\-]+")  # no "~": it separates the key


class RunStoreError(ValueError):
    """A store folder that is not a folder, an FMU without a hash, a result given for another run."""


def _canonical(value: object) -> object:
    """Floats as repr (bit-exact, inf/nan included), tuples as lists, mappings sorted."""
    if isinstance(value, float):
        return {"float": repr(value)}
    if isinstance(value, FloatTable):  # a CSV reference's column: its SHA-256, not millions of numbers
        return {"float64": value.sha256, "n": len(value)}
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    return value


def run_key(config: RunConfig, fmu_hashes: Mapping[str, str]) -> str:
    """SHA-256 of a run: its whole configuration plus the SHA-256 of each FMU archive it uses.

    Raises `RunStoreError` when an FMU of the run has no hash in ``fmu_hashes``.
    """
    digests = []
    for fmu in config.fmus:
        if fmu.path not in fmu_hashes:
            raise RunStoreError(f"run '{config.run_id}': FMU '{fmu.path}' of instance '{fmu.name}' "
                                f"has no SHA-256 among the {len(fmu_hashes)} given")
        digests.append([fmu.name, fmu_hashes[fmu.path]])
    payload = {"format": STORE_FORMAT, "config": _canonical(dataclasses.asdict(config)), "fmus": digests}
    text = json.dumps(payload, sort_keys=True, default=repr, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class RunStore:
    """The folder of finished runs: ``<folder>/<run_id>.h5``, one run file each
    (`orchestrator.results.run_file`: data only, never unpickled or executed).

    An entry that is damaged, truncated, foreign (not a run file of this format, e.g. a ``.pkl`` of an
    older version or a planted file) or made for another key is a missing entry: the run runs again,
    and the entries found unusable are named once (`ignored`)."""

    def __init__(self, folder: str | os.PathLike, fmu_hashes: Mapping[str, str], signals: bool = True):
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise RunStoreError(f"run store '{self.folder}': exists and is not a folder")
        self.fmu_hashes = dict(fmu_hashes)
        self.signals = signals  # False: entries hold metrics' inputs only (--signals none)
        self.ignored: list[str] = []  # entries found damaged or foreign, by file name
        self.metrics: dict[str, list | None] = {}  # metric rows of loaded entries without signals

    def path(self, config: RunConfig) -> Path:
        """Where the entry of ``config`` lives: ``<run_id>~<16 hex digits of its key>.h5``, or
        ``_<sha256 of the id>~<key>.h5`` for an id that is not a plain file name (a slash, a space, a
        leading dot, over 200 characters). The key in the name: a run of a changed configuration
        never overwrites the entry the previous ``results.h5`` links to (it stays whole)."""
        tag = f"~{run_key(config, self.fmu_hashes)[:16]}{ENTRY_SUFFIX}"
        if (_SAFE_NAME.fullmatch(config.run_id) and not config.run_id.startswith(".")
                and len(config.run_id) <= 200):  # a longer name than the file system takes: hashed
            return self.folder / f"{config.run_id}{tag}"
        return self.folder / f"_{hashlib.sha256(config.run_id.encode('utf-8')).hexdigest()[:32]}{tag}"

    def prune(self, keep: set[str]) -> None:
        """Remove the entries not named in ``keep`` (stale runs no result file links to any more)."""
        try:
            with os.scandir(self.folder) as entries:
                stale = [e.path for e in entries if e.name.endswith(ENTRY_SUFFIX) and e.name not in keep]
        except OSError:
            return
        for path in stale:
            with contextlib.suppress(OSError):
                os.unlink(path)

    def has_entries(self) -> bool:
        """Whether the store holds any entry at all (a fresh sweep skips looking up each run)."""
        try:
            with os.scandir(self.folder) as entries:
                return any(True for _ in entries)
        except OSError:
            return False

    def foreign(self) -> list[str]:
        """Files in the store that are not entries of this format (never read; named once)."""
        try:
            with os.scandir(self.folder) as entries:
                return sorted(e.name for e in entries if not e.name.endswith(ENTRY_SUFFIX) and not e.name.startswith("."))
        except OSError:
            return []

    def load(self, config: RunConfig) -> RunResult | None:
        """The stored result of ``config``, or None when absent, unusable, made for another key, or
        without the signals this store wants (an entry of ``--signals none`` for a full sweep)."""
        path = self.path(config)
        if not path.exists():
            return None
        try:
            key, result = read_run_file(path)
            metrics = read_run_metrics(path) if result.time is None else None
        except RunFileError:
            self.ignored.append(path.name)  # damaged, foreign or hostile: run it again
            return None
        if key != run_key(config, self.fmu_hashes) or result.run_id != config.run_id or result.status != "ok":
            return None  # a stale entry (another configuration or FMU): overwritten by the new run
        if result.time is None and (self.signals or metrics is None):
            return None  # no signals, or no numbers either: run it again
        self.metrics[result.run_id] = metrics
        return result

    def save(self, config: RunConfig, result: RunResult, metrics: list | None = None) -> Path | None:
        """Store a successful result atomically (with its metric rows, when given); a failed one is
        not stored (returns None)."""
        if result.status != "ok":
            return None
        if result.run_id != config.run_id:
            raise RunStoreError(f"run store: result '{result.run_id}' given for run '{config.run_id}'")
        return write_run_file(self.path(config), result, config_json=config_json(config),
                              key=run_key(config, self.fmu_hashes), signals=self.signals, metrics=metrics)

    def say_ignored(self, stream: IO[str]) -> None:
        """Name, once, the entries that could not be used (and files that are no entries)."""
        names = [*self.ignored, *self.foreign()]
        if names:
            shown = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
            print(f"run store '{self.folder}': {len(names)} damaged or foreign entr{'y' if len(names) == 1 else 'ies'} "
                  f"ignored, their runs run again: {shown}", file=stream)
        self.ignored = []


class _Tracked(Sequence):
    """``configs`` as the executor sees them, remembering each one it has taken (with its index in
    the whole sweep: ``positions[i]``, or ``offset + i``) until its result comes back (so a lazy sweep
    is never expanded into a dict of every run)."""

    def __init__(self, configs: Sequence[RunConfig], positions: Sequence[int] | None = None, offset: int = 0):
        self.configs = configs
        self.positions = positions
        self.offset = offset
        self.in_flight: dict[str, tuple[int, RunConfig]] = {}

    def __len__(self) -> int:
        return len(self.configs)

    def _position(self, index: int) -> int:
        return self.positions[index] if self.positions is not None else self.offset + index

    def __getitem__(self, index):
        config = self.configs[index]
        if isinstance(config, RunConfig):
            self.in_flight[config.run_id] = (self._position(index % len(self.configs)), config)
        return config

    def __iter__(self):
        for index, config in enumerate(self.configs):
            self.in_flight[config.run_id] = (self._position(index), config)
            yield config

    def take(self, run_id: str) -> tuple[int, RunConfig] | None:
        return self.in_flight.pop(run_id, None)


class _StoringProgress:
    """Hands each result to the real progress display and to a writer thread that stores it.

    Why a thread: writing an entry takes a few ms (HDF5 with compression), which
    the executor's loop would otherwise spend before it hands out the next run. The thread writes in
    arrival order and is at most `STORE_BACKLOG` results behind; `close` (always called, also on
    Ctrl-C) waits until every result handed over is stored. A SIGKILL loses at most that backlog.
    """

    def __init__(self, store: RunStore, configs: _Tracked, progress: Progress | None, stream: IO[str],
                 collector: Collector | None = None):
        self.store = store
        self.collector = collector
        self.configs = configs
        self.progress = progress
        self.stream = stream
        self.broken: OSError | None = None
        self._failure: BaseException | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=STORE_BACKLOG)
        self._writer: threading.Thread | None = None

    def update(self, result: RunResult) -> None:
        taken = self.configs.take(result.run_id)
        index, config = taken if taken is not None else (-1, None)
        if config is not None and self.collector is not None:
            self.collector.accept(config, result)  # the metrics, while the signals are at hand
        if config is not None and self.broken is None and result.status == "ok":
            if self._writer is None:
                self._writer = threading.Thread(target=self._write_all, name="run-store", daemon=True)
                self._writer.start()
            self._queue.put((index, config, result))
        elif config is not None and self.collector is not None:
            self.collector.finish(index, result, None)  # failed, or the store cannot be written
        if self.progress is not None:
            self.progress.update(result)

    def _write_all(self) -> None:
        # Ctrl-C / SIGTERM are the main thread's: blocked here, the kernel delivers them to it at once
        # (delivered to this thread they waited for the main thread's next wake-up, and a CI run saw a
        # SIGINT not stop the sweep at all)
        if hasattr(signal, "pthread_sigmask"):
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        while (item := self._queue.get()) is not None:
            index, config, result = item
            if self.broken is not None or self._failure is not None:
                if self.collector is not None:
                    self.collector.finish(index, result, None)  # kept in memory: nowhere else to be
                continue
            try:
                rows = self.collector.rows.get(result.run_id) if self.collector is not None else None
                path = self.store.save(config, result, metrics=rows if not self.store.signals else None)
            except OSError as exc:  # e.g. a full disk: the sweep goes on, its runs kept in memory
                self.broken = exc
                print(f"run store '{self.store.folder}': cannot write ({exc}); the sweep goes on "
                      f"without storing its runs", file=self.stream)
                path = None
            except BaseException as exc:  # raised by close(), in the caller's thread
                self._failure = exc
                continue
            if self.collector is not None:
                if path is not None:
                    self.collector.written(result, path.name)
                self.collector.finish(index, result, path.name if path is not None else None)

    def close(self) -> None:
        """Wait until every result handed over is stored; raise what the writer could not handle."""
        if self._writer is not None:
            self._queue.put(None)
            self._writer.join()
            self._writer = None
        if self._failure is not None:
            raise self._failure


def _takes_keep_results(executor) -> bool:
    """Whether ``executor.run`` accepts ``keep_results`` (ours do; a caller's may not)."""
    import inspect

    try:
        return "keep_results" in inspect.signature(executor.run).parameters
    except (TypeError, ValueError):
        return False


class ResumingExecutor:
    """Wraps any executor: runs found in the store are loaded, the others run and are stored.

    Results come back in the order of ``configs`` and are those of the wrapped executor (a stored
    result is the stored result of an earlier run of the same configuration on the same FMUs).
    The progress display counts only the runs that actually run; the number resumed is printed.
    ``reuse=False`` runs everything (and stores it anew), so a fresh sweep is resumable too.
    """

    def __init__(self, executor: Executor, store: RunStore, stream: IO[str] | None = None,
                 reuse: bool = True, collector: Collector | None = None):
        self.executor = executor
        self.store = store
        self.collector = collector  # given: metrics computed and signals dropped as runs come back
        self.reuse = reuse
        self.stream = stream if stream is not None else sys.stderr
        self.resumed = 0

    @property
    def jobs(self) -> int | None:
        """The wrapped executor's worker count."""
        return getattr(self.executor, "jobs", None)

    @property
    def spool(self) -> RunSpool | None:
        """Where the runs go instead of a list, when the collector spools them."""
        return self.collector.spool if self.collector is not None else None

    def _results(self, results: list) -> Sequence[RunResult]:
        return SpooledResults(self.spool) if self.spool is not None else results

    def run(self, configs: Sequence[RunConfig], progress: Progress | None = None) -> Sequence[RunResult]:
        if not self.reuse or not self.store.has_entries():  # nothing to resume: run lazily, at once
            self.resumed = 0
            tracked = _Tracked(configs)
            return self._results(self._run_storing(tracked, progress))
        if len(configs) > RESUME_CHUNK:  # a huge sweep: look up and run a chunk at a time
            return self._results(self._run_in_chunks(configs, progress))
        results: list[RunResult | None] = [self._load(config, i) for i, config in enumerate(configs)]
        todo = [(i, c) for i, (c, r) in enumerate(zip(configs, results, strict=False)) if r is None]
        if self.spool is not None:
            results = []  # spooled: nothing of a run stays here
        self.resumed = len(configs) - len(todo)
        self.store.say_ignored(self.stream)
        if self.resumed:
            print(f"resumed {self.resumed} of {len(configs)} run(s) from '{self.store.folder}'",
                  file=self.stream)
        if progress is not None:
            progress.total = len(todo)
        if todo:
            todo_configs = _Tracked([c for _, c in todo], positions=[i for i, _ in todo])
            fresh = self._run_storing(todo_configs, progress)
            for (index, _), result in zip(todo, fresh, strict=False):
                results[index] = result
        return self._results(results)  # type: ignore[arg-type]

    def _load(self, config: RunConfig, index: int) -> RunResult | None:
        """A stored run (run ``index`` of the sweep), measured and handed to the collector as a fresh
        one would be."""
        result = self.store.load(config)
        if result is not None and self.collector is not None:
            rows = self.store.metrics.pop(result.run_id, None)
            if rows is not None:  # a --signals none entry: its numbers, as stored
                self.collector.rows[result.run_id] = rows
            else:
                self.collector.accept(config, result)
            name = self.store.path(config).name
            self.collector.written(result, name)
            self.collector.finish(index, result, name)
        return result

    def _run_storing(self, configs: _Tracked, progress: Progress | None) -> list[RunResult]:
        """The wrapped executor's run, each result stored as it comes back (all of them by the return;
        spooled: none, the wrapped executor keeping none when it can)."""
        storing = _StoringProgress(self.store, configs, progress, self.stream, self.collector)
        try:
            if self.spool is not None and _takes_keep_results(self.executor):
                self.executor.run(configs, storing, keep_results=False)
                return []
            results = self.executor.run(configs, storing)
            return [] if self.spool is not None else results
        finally:
            storing.close()

    def _run_in_chunks(self, configs: Sequence[RunConfig], progress: Progress | None) -> list[RunResult]:
        """Resume a sweep of more than `RESUME_CHUNK` runs without looking every run up first: each
        chunk's stored runs are loaded and the others run before the next chunk is looked at, so
        the first run starts at once. The progress counts resumed runs as done; the number resumed
        is printed at the end."""
        import itertools

        results: list[RunResult] = []
        self.resumed = 0
        pending = iter(configs)
        offset = 0
        while True:
            chunk = list(itertools.islice(pending, RESUME_CHUNK))
            if not chunk:
                break
            loaded = [self._load(config, offset + i) for i, config in enumerate(chunk)]
            todo = _Tracked([c for c, r in zip(chunk, loaded, strict=False) if r is None],
                            positions=[offset + i for i, r in enumerate(loaded) if r is None])
            for result in loaded:
                if result is not None and progress is not None:
                    progress.update(result)
            self.resumed += len(chunk) - len(todo)
            fresh = iter(self._run_storing(todo, progress) if len(todo) else ())
            if self.spool is None:
                results.extend(r if r is not None else next(fresh) for r in loaded)
            offset += len(chunk)
            del chunk, loaded
        self.store.say_ignored(self.stream)
        if self.resumed:
            print(f"resumed {self.resumed} of {len(configs)} run(s) from '{self.store.folder}'", file=self.stream)
        return results
