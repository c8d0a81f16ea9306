"""Executors: run a list of `RunConfig` and return their `RunResult`s, in the order given.

Every executor has one method, ``run(configs, progress=None) -> list[RunResult]``. Results depend
only on each configuration (the master is deterministic), never on how many workers ran them or in
which order they finished, so ``-j 1`` and ``-j 2`` give bit-identical results. Run failures come
back as ``RunResult(status="failed")``; they never stop the other runs. `orchestrator.sweep.dask_executor`
offers the same method on a Dask cluster, and `orchestrator.sweep.resume.ResumingExecutor` wraps any of
them with a per-run result store.

Memory: configurations are drawn one at a time (a lazy `RunSpace` is never expanded) and a worker has
one run in flight, but every result is kept until ``run`` returns, because the sweep's files (HDF5,
MAT, metrics) are written from all of them: ~265 KB a run for the paper's 3 000 steps x 11 recorded
signals (127 MB for its 480 runs); a larger sweep needs a larger ``output_interval`` or fewer recorded
variables. The sweep command also stores each result on disk as it comes back (`orchestrator.sweep.resume`).

`LocalExecutor` (the default) keeps a pool of worker processes with one task in flight each. When a
worker dies (a segfault in an FMU, ``os._exit``, the OOM killer), only its current run is lost: it is
reported as failed with the exit code or signal, a fresh worker takes its place and the sweep goes on.
A worker also retires after a run in which an FMU returned fmi2Fatal (see `_worker_main`).

Every worker runs under a memory limit (``RLIMIT_AS``, `orchestrator.sweep.memory_limit`: 8 GiB or the
machine's memory shared among the workers, ``--memory-limit``, ``simulation.memory_limit``,
``$EYECOSIM_MEMORY_LIMIT``): a run whose FMU allocates past it fails with a reason naming the limit and
its worker is replaced.

Every run has a time limit (`run_time_limit`): the executor's ``run_timeout`` (``--run-timeout``,
the scenario's ``simulation.run_timeout``) or, by default, `DEFAULT_TIMEOUT_BASE_S` plus
`DEFAULT_TIMEOUT_PER_STEP_S` per communication step (60 s + 50 ms a step: 210 s for the paper's
3 000 steps, which take ~2 s). A run over its limit (an FMU hanging in fmi2DoStep) is failed with that
reason, its worker is killed (SIGKILL) and replaced, and the sweep goes on. `eyecosim run` and a
one-run sweep use this pool too (one worker), so a crashing or hanging FMU is a failed record there
as well; `InProcessExecutor` (no isolation, no time limit) is for debugging and profiling.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import time
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import IO, Protocol, Sequence

from orchestrator.cosim.config import RunConfig, RunResult

__all__ = ["Executor", "LocalExecutor", "InProcessExecutor", "Progress", "default_jobs",
           "run_time_limit", "check_run_timeout", "time_limit_error", "DEFAULT_TIMEOUT_BASE_S",
           "DEFAULT_TIMEOUT_PER_STEP_S"]

#: Default per-run time limit: this many seconds ...
DEFAULT_TIMEOUT_BASE_S = 60.0
#: ... plus this many per communication step (~1000 times what a step of our FMUs costs).
DEFAULT_TIMEOUT_PER_STEP_S = 0.05


def check_run_timeout(value: object, where: str) -> float | None:
    """``value`` as a time limit in seconds (None = the default); `ValueError` naming ``where``
    for anything but a finite number > 0."""
    if value is None:
        return None
    import math

    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{where} {value!r}; expected a finite number of seconds > 0")
    return float(value)


def run_time_limit(config: RunConfig, run_timeout: float | None = None) -> float:
    """The time limit [s] of one run: ``run_timeout`` when given, else the default from its length; a
    task of several runs (`orchestrator.cosim.checkpoint.RunGroup`, ``n_runs``) has that many times it."""
    runs = getattr(config, "n_runs", 1)
    if run_timeout is not None:
        return float(run_timeout) * runs
    steps = max(0.0, (config.stop_time - config.start_time) / config.step_size)
    return (DEFAULT_TIMEOUT_BASE_S + DEFAULT_TIMEOUT_PER_STEP_S * steps) * runs


def time_limit_error(config: RunConfig, limit: float, given: bool) -> str:
    """The error of a run stopped at its time limit (names the limit and where it comes from)."""
    source = ("--run-timeout / simulation.run_timeout" if given else
              f"the default, {DEFAULT_TIMEOUT_BASE_S:g} s + {DEFAULT_TIMEOUT_PER_STEP_S:g} s per "
              f"communication step; set simulation.run_timeout or --run-timeout")
    return (f"run '{config.run_id}': exceeded its time limit of {limit:g} s ({source}); an FMU did not "
            f"return (hanging in a call?), its worker process was killed")


def default_jobs() -> int:
    """The number of cores this process may use (`orchestrator.results.forked.cores`)."""
    from orchestrator.results.forked import cores

    return cores()


class Progress:
    """Runs done / failed and ETA on stderr: a redrawn line on a TTY, occasional plain lines otherwise."""

    def __init__(self, total: int, stream: IO[str] | None = None, interactive: bool | None = None,
                 label: str = "runs"):
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.interactive = self.stream.isatty() if interactive is None else interactive
        self.label = label
        self.done = 0
        self.failed = 0
        self._start = time.monotonic()
        self._last_print = -1.0
        self._last_decile = -1

    def line(self) -> str:
        """The status text: ``runs 12/480 done, 1 failed, 3 s elapsed, ETA 117 s``."""
        elapsed = time.monotonic() - self._start
        eta = "?" if self.done == 0 else f"{elapsed / self.done * (self.total - self.done):.0f} s"
        return (f"{self.label} {self.done}/{self.total} done, {self.failed} failed, "
                f"{elapsed:.0f} s elapsed, ETA {eta}")

    def update(self, result: RunResult) -> None:
        """Count one finished run and redraw when it is time to."""
        self.done += 1
        if result.status != "ok":
            self.failed += 1
        now = time.monotonic()
        if self.interactive:
            if now - self._last_print >= 0.1 or self.done == self.total:
                width = 30
                filled = width * self.done // max(self.total, 1)
                self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.line()}  ")
                self.stream.flush()
                self._last_print = now
        else:
            decile = 10 * self.done // max(self.total, 1)
            if decile != self._last_decile or self.done == self.total:
                self.stream.write(self.line() + "\n")
                self.stream.flush()
                self._last_decile = decile

    def close(self) -> None:
        """End the redrawn line."""
        if self.interactive and self.done:
            self.stream.write("\n")
            self.stream.flush()


class Executor(Protocol):
    """Runs configurations; results in the order of ``configs``."""

    def run(self, configs: Sequence[RunConfig], progress: Progress | None = None) -> list[RunResult]: ...

    # optional: ``run(configs, progress, keep_results=False)`` hands each result to ``progress`` only and
    # returns an empty list (`orchestrator.sweep.spool`: a sweep's memory does not grow with its runs)


class InProcessExecutor:
    """Runs everything in this process, one after the other (debugging, profiling, tiny sweeps)."""

    def run(self, configs: Sequence[RunConfig], progress: Progress | None = None,
            keep_results: bool = True) -> list[RunResult]:
        from orchestrator.cosim.master import run_safely

        results = []
        for config in configs:
            result = run_safely(config)
            if keep_results:
                results.append(result)
            if progress is not None:
                progress.update(result)
        return results


def _die_with_parent() -> None:
    """On Linux, have the kernel SIGKILL this worker when its parent dies (a SIGKILLed sweep):
    a forked worker holds a copy of the parent's end of its pipe, so it would never see EOF and
    would wait (or block sending its result) forever as an orphan."""
    if not sys.platform.startswith("linux"):
        return
    parent = os.getppid()
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before the call
        os._exit(1)


def _worker_main(connection, memory_limit: int | None = None) -> None:
    """Worker loop: receive (index, config), send back (index, result, retire); ``None`` ends it.

    ``retire`` is true after a run in which an FMU returned fmi2Fatal: FMI 2.0 then considers every
    instance in the process corrupted, so the worker exits and the pool starts a fresh one. The worker
    runs under ``memory_limit`` bytes of address space (`memory_limit.memory_limit`: None = the
    environment's or the default; 0 = none); a run that fails of it says so and retires the worker.
    """
    from orchestrator.cosim.master import fatal_count, run_safely

    from .memory_limit import (
        apply_memory_limit,
        current_memory_limit,
        default_memory_limit,
        is_memory_failure,
        memory_note,
    )
    from .memory_limit import memory_limit as resolve_limit

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops us
    _die_with_parent()
    try:
        limit = resolve_limit(memory_limit)
    except ValueError:  # a bad $EYECOSIM_MEMORY_LIMIT where this worker runs (the parent checked its own)
        limit = default_memory_limit()
    apply_memory_limit(limit)
    while True:
        try:
            task = connection.recv()
        except (EOFError, KeyboardInterrupt):
            return
        if task is None:
            return
        index, config = task
        fatal_before = fatal_count()
        result = run_safely(config)
        retire = fatal_count() > fatal_before
        in_force = current_memory_limit()  # ours, or a lower one the FMU set itself
        if result.status != "ok" and is_memory_failure(result.error, in_force):
            result.error = f"{result.error}; {memory_note(in_force)}"
            retire = True  # what leaked stays in this process: a fresh worker takes the next run
        try:
            connection.send((index, result, retire))
        except Exception as exc:  # e.g. a result that cannot be pickled
            connection.send((index, RunResult(
                run_id=config.run_id, labels=dict(config.labels), status="failed",
                error=f"run '{config.run_id}': the worker could not send its result back ({type(exc).__name__}: {exc})"),
                retire))
        if retire:
            return


@dataclass
class _Worker:
    process: multiprocessing.process.BaseProcess
    connection: object
    task: tuple[int, RunConfig] | None = None
    deadline: float = float("inf")  # time.monotonic() when the current task's time limit expires


def _death_reason(exitcode: int | None) -> str:
    if exitcode is None:
        return "the worker process stopped answering"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"the worker process was killed by {name}"
    return f"the worker process exited with code {exitcode}"


class _LazyQueue:
    """The runs still to start, drawn from an iterator only when a worker takes one (`popleft`);
    true while any is left. A lazy `orchestrator.scenario.run_space.RunSpace` is never expanded."""

    def __init__(self, items):
        self._items = iter(items)
        self._next = next(self._items, None)

    def __bool__(self) -> bool:
        return self._next is not None

    def popleft(self):
        item, self._next = self._next, next(self._items, None)
        return item


class LocalExecutor:
    """A pool of local worker processes (default: one per core), crash-tolerant and order-preserving."""

    def __init__(self, jobs: int | None = None, start_method: str | None = None,
                 run_timeout: float | None = None, memory_limit: int | None = None):
        from .memory_limit import memory_limit as resolve_limit

        if jobs is not None and (not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1):
            raise ValueError(f"executor: jobs {jobs!r}; expected an integer >= 1")
        self.jobs = jobs or default_jobs()
        self.run_timeout = check_run_timeout(run_timeout, "executor: run_timeout")
        # each worker's address space [bytes] (0: none): given, else $EYECOSIM_MEMORY_LIMIT, else the default
        self.memory_limit = resolve_limit(memory_limit, self.jobs)
        # fork is cheap and does not re-import __main__; elsewhere spawn is the only safe choice
        default_method = "fork" if sys.platform.startswith("linux") else "spawn"
        self.context = multiprocessing.get_context(start_method or default_method)

    def _start_worker(self) -> _Worker:
        parent_end, child_end = self.context.Pipe(duplex=True)
        process = self.context.Process(target=_worker_main, args=(child_end, self.memory_limit), daemon=True)
        process.start()
        child_end.close()
        return _Worker(process, parent_end)

    def run(self, configs: Sequence[RunConfig], progress: Progress | None = None,
            keep_results: bool = True) -> list[RunResult]:
        """Results in the order of ``configs`` (``keep_results=False``: to ``progress`` only, [] returned)."""
        from orchestrator.cosim.kernel import prepare_kernel

        prepare_kernel()  # the step kernel built or checked here, before any run's time limit starts
        pool = _PoolRun(self, configs, progress, keep_results)
        try:
            for _ in range(min(self.jobs, len(configs))):
                worker = self._start_worker()
                pool.workers.append(worker)
                pool.give_task(worker)
            while any(w.task is not None for w in pool.workers):
                busy = [w for w in pool.workers if w.task is not None]
                timeout = max(0.0, min(w.deadline for w in busy) - time.monotonic())
                ready = wait([w.connection for w in busy] + [w.process.sentinel for w in busy], timeout)
                now = time.monotonic()
                for worker in busy:
                    pool.serve(worker, ready, now)
        except BaseException:  # KeyboardInterrupt included: stop the workers now, report nothing
            pool.kill_all()
            raise
        pool.dismiss()
        return pool.results  # type: ignore[return-value]


class _PoolRun:
    """One `LocalExecutor.run`: its workers, the runs waiting and the results as they come back."""

    def __init__(self, executor: LocalExecutor, configs: Sequence[RunConfig], progress: Progress | None,
                 keep_results: bool = True):
        self.executor, self.progress, self.keep_results = executor, progress, keep_results
        self.results: list[RunResult | None] = [None] * len(configs) if keep_results else []
        self.pending = _LazyQueue(enumerate(configs))  # configs taken one at a time: a huge sweep starts at once
        self.workers: list[_Worker] = []

    def finish(self, index: int, result: RunResult) -> None:
        if self.keep_results:
            self.results[index] = result
        if self.progress is not None:
            self.progress.update(result)

    def give_task(self, worker: _Worker) -> None:
        worker.task = self.pending.popleft()
        worker.deadline = time.monotonic() + run_time_limit(worker.task[1], self.executor.run_timeout)
        try:
            worker.connection.send(worker.task)
        except OSError:  # the worker has just died: its sentinel reports the run as failed
            pass

    def retire(self, worker: _Worker) -> None:
        """Drop a finished or dead worker; start a fresh one if runs are waiting."""
        worker.process.join(timeout=5)
        worker.connection.close()
        self.workers.remove(worker)
        if self.pending:
            replacement = self.executor._start_worker()
            self.workers.append(replacement)
            self.give_task(replacement)

    def serve(self, worker: _Worker, ready, now: float) -> None:
        """Handle one busy worker after `wait`: over its time limit, answered, or dead."""
        if (worker.connection not in ready and worker.process.sentinel not in ready
                and now >= worker.deadline and not worker.connection.poll()):
            worker.process.kill()  # over its time limit: SIGKILL, a fresh worker follows
            worker.process.join(timeout=5)
            index, config = worker.task
            limit = run_time_limit(config, self.executor.run_timeout)
            self.finish(index, RunResult(
                run_id=config.run_id, labels=dict(config.labels), status="failed",
                error=time_limit_error(config, limit, self.executor.run_timeout is not None),
                wall_time_s=limit))
            worker.task = None
            self.retire(worker)
            return
        if worker.connection not in ready and worker.process.sentinel not in ready:
            return
        try:
            answer = worker.connection.recv() if worker.connection.poll() else None
        except (EOFError, OSError):
            answer = None
        if answer is not None:
            index, result, leaves = answer
            worker.task = None
            if leaves:  # the worker exits by itself; a fresh one takes its place
                self.retire(worker)
            elif self.pending:
                self.give_task(worker)  # before the progress / run store see the result
            self.finish(index, result)
            return
        if worker.process.is_alive() and worker.process.sentinel not in ready:
            return
        worker.process.join(timeout=5)
        index, config = worker.task
        self.finish(index, RunResult(
            run_id=config.run_id, labels=dict(config.labels), status="failed",
            error=f"run '{config.run_id}': {_death_reason(worker.process.exitcode)} during the run"))
        worker.task = None
        self.retire(worker)

    def kill_all(self) -> None:
        for worker in self.workers:
            worker.process.kill()
        for worker in self.workers:
            worker.process.join()
            worker.connection.close()

    def dismiss(self) -> None:
        """All idle: ask the workers to leave, kill those that do not."""
        for worker in self.workers:
            try:
                worker.connection.send(None)
            except (OSError, ValueError):
                pass
        for worker in self.workers:
            worker.process.join(timeout=5)
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
            worker.connection.close()
