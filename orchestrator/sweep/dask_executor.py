"""A Dask distributed executor: the runs of a sweep as tasks on a Dask cluster.

``DaskExecutor(address_or_client).run(configs, progress)`` has the interface of
`orchestrator.sweep.executors.LocalExecutor`: results in the order of ``configs``, bit-identical to the
local executor (the master is deterministic and a `RunResult` is pickled back unchanged), the same
`Progress` updates (done / failed / ETA) as each task completes. At most `IN_FLIGHT_PER_THREAD` runs per
cluster thread are submitted at a time, the next one as a result returns, so a sweep of millions of runs
never sits on the scheduler as millions of tasks; memory here is then those in-flight configurations
plus the results that came back (every result is kept until the sweep's files are written: ~265 KB a
run for the paper's 3 000 steps x 11 signals; the sweep command's run store has each on disk already).

Crash isolation (our choice): every run executes in a **child process of the Dask worker** (one per
worker thread, reused from run to run, started with `subprocess` so it works inside Dask's daemonic
worker processes), running the same worker loop as the local pool (`executors._worker_main`). When an
FMU kills that child (segfault, ``os._exit``, SIGKILL / the OOM killer), the Dask task itself returns
``RunResult(status="failed")`` with the exit code or signal, the next run gets a fresh child, and the
Dask worker never dies, so no KilledWorker, no worker restarts and no rescheduling of a crashing run
onto the other workers. A child also retires after a run in which an FMU returned fmi2Fatal. A run over
its time limit (`executors.run_time_limit`: ``run_timeout``, else the default from the run's length)
is failed with that reason and its child killed, as in the local pool (isolated runs only: a thread
of the worker process cannot be stopped, so ``isolate=False`` has no time limit).
``isolate=False`` runs in the worker process itself (no child process: less overhead per run, for
trusted FMUs); a crash then kills the worker, the nanny restarts it, the scheduler reschedules the
run (a task's ``retries=0`` does not cover worker deaths) until ``distributed.scheduler.allowed-failures``
deaths, then the run is reported failed with Dask's KilledWorker as the reason. Runs queued on
the same worker count those deaths too and can be lost with it (reported as KilledWorker as well).

FMU files: a `RunConfig` names local paths. On a LocalCluster (or a cluster on a shared filesystem)
the workers read them directly (``ship_fmus=False``). With ``ship_fmus=True`` (the default) each
distinct FMU is read once here, scattered to every worker (``client.scatter(..., broadcast=True)``)
and written by the worker to ``~/.cache/eyecosim/shipped-fmus/<sha256>/<file name>`` (the worker
user's private cache, `fmu_files.private_folder`; atomically, once per worker machine, rewritten if it
differs from its SHA-256), and the task runs on that copy: the FMU's content is what its SHA-256 in
the manifest says, wherever the worker is. The workers need the same Python environment (eyecosim,
FMPy, pythonfmu) as this process.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import socket
import subprocess
import sys
import threading
import uuid
from pathlib import Path
from typing import Mapping, Sequence

from fmibuild.paths import import_root
from orchestrator.cosim.config import RunConfig, RunResult

from .executors import Progress, _death_reason, check_run_timeout, run_time_limit, time_limit_error

__all__ = ["DaskExecutorError", "DaskExecutor", "run_isolated", "shipped_fmu_path", "IN_FLIGHT_PER_THREAD",
           "check_scheduler", "scheduler_endpoint"]

_CHILD_CODE = ("import sys\n"
               "from multiprocessing.connection import Connection\n"
               "from orchestrator.sweep.executors import _worker_main\n"
               "import orchestrator.cosim.master\n"
               "connection = Connection(int(sys.argv[1]))\n"
               "connection.send('ready')\n"
               "_worker_main(connection)\n"
               "import os\n"
               "os._exit(0)  # no interpreter finalization in a process that loaded FMUs (see executors)\n")
#: Runs submitted at a time per cluster thread: enough to keep every worker busy while results travel
#: back, few enough that a huge sweep is never all on the scheduler at once.
IN_FLIGHT_PER_THREAD = 3
#: How long a fresh child may take to import the orchestrator before its first run [s] (not part of
#: the run's time limit).
CHILD_START_TIMEOUT_S = 300.0


class DaskExecutorError(RuntimeError):
    """The Dask cluster cannot be reached or used; the message names the scheduler address."""


#: Protocols a scheduler address may name (Dask's); only tcp:// is probed for Dask's handshake.
SCHEDULER_PROTOCOLS = ("tcp", "tls", "ws", "wss", "inproc", "ucx")
DEFAULT_SCHEDULER_PORT = 8786
#: How long `check_scheduler` waits for the TCP connection and for the scheduler's first message [s].
PROBE_TIMEOUT_S = 5.0


def scheduler_endpoint(address: str) -> tuple[str, str, int]:
    """(protocol, host, port) of a scheduler address (``tcp://host:8786``, ``host:8786``, ``tcp://[::1]:8786``);
    `DaskExecutorError` saying what is wrong with it."""
    from urllib.parse import urlsplit

    text = address.strip()
    where = f"dask executor: scheduler address {address!r}"
    try:
        parts = urlsplit(text if "://" in text else f"tcp://{text}")
        host, port = parts.hostname, parts.port
    except ValueError as exc:
        raise DaskExecutorError(f"{where} is not an address ({exc}); expected tcp://HOST:PORT, "
                                f"e.g. tcp://127.0.0.1:8786") from None
    if parts.scheme not in SCHEDULER_PROTOCOLS:
        raise DaskExecutorError(f"{where}: unknown protocol {parts.scheme!r}; expected one of "
                                f"{', '.join(p + '://' for p in SCHEDULER_PROTOCOLS)}")
    if parts.scheme == "inproc":
        return parts.scheme, text, 0
    if not host or parts.path not in ("", "/") or parts.query or parts.fragment:
        what = "has no host" if not host else "has more than a host and a port"
        raise DaskExecutorError(f"{where} {what}; expected {parts.scheme}://HOST:PORT, e.g. tcp://127.0.0.1:8786")
    return parts.scheme, host, DEFAULT_SCHEDULER_PORT if port is None else port


def check_scheduler(address: str, timeout_s: float = PROBE_TIMEOUT_S) -> None:
    """Check, within about ``timeout_s``, that a Dask scheduler answers at ``address``: a well-formed
    address, a host that resolves, a port that accepts, and (tcp://) a first message framed as Dask's
    (the scheduler greets each connection with its handshake). `DaskExecutorError` in one line."""
    import struct

    protocol, host, port = scheduler_endpoint(address)
    if protocol in ("inproc", "ucx"):
        return
    where = f"dask executor: cannot connect to the scheduler '{address}'"
    try:
        probe = socket.create_connection((host, port), timeout=timeout_s)
    except socket.gaierror as exc:
        raise DaskExecutorError(f"{where} (host {host!r} does not resolve: {exc.strerror})") from None
    except ConnectionRefusedError:
        raise DaskExecutorError(f"{where} (ConnectionRefusedError: nothing listens on {host} port {port})") from None
    except (OSError, TimeoutError) as exc:
        raise DaskExecutorError(f"{where} ({type(exc).__name__}: {exc})") from None
    with probe:
        if protocol != "tcp":
            return
        received, closed = b"", False
        try:
            while len(received) < 8:
                chunk = probe.recv(8 - len(received))
                closed = not chunk
                if closed:
                    break
                received += chunk
        except (OSError, TimeoutError):
            pass
    size = struct.unpack("<Q", received)[0] if len(received) == 8 else 0
    if not 0 < size < 1 << 26:  # a handshake is a few hundred bytes
        said = (f"sent {received[:8]!r}" if received else "closed the connection" if closed else
                f"sent nothing within {timeout_s:g} s")
        raise DaskExecutorError(f"{where}: something listens on {host} port {port} but it is not a Dask "
                                f"scheduler (it {said}; a scheduler greets first)")


class _Child:
    """One isolated run process: a socket to `executors._worker_main` in a fresh interpreter."""

    def __init__(self):
        parent_end, child_end = socket.socketpair()
        from multiprocessing.connection import Connection

        env = dict(os.environ)
        package_root = str(import_root())  # where our packages are: site-packages or the checkout
        env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
        self.process = subprocess.Popen([sys.executable, "-c", _CHILD_CODE, str(child_end.fileno())],
                                        pass_fds=(child_end.fileno(),), env=env,
                                        stdin=subprocess.DEVNULL)
        child_end.close()
        self.connection = Connection(parent_end.detach())
        self.ready = False

    def run(self, config: RunConfig, run_timeout: float | None = None) -> tuple[RunResult, bool]:
        """(result, whether this child is gone or retiring); killed at the run's time limit."""
        limit = run_time_limit(config, run_timeout)
        try:
            if not self.ready:  # the time limit counts from a child that has started
                if not self.connection.poll(CHILD_START_TIMEOUT_S) or self.connection.recv() != "ready":
                    raise EOFError("the child did not start")
                self.ready = True
            self.connection.send((0, config))
            if not self.connection.poll(limit):
                self.process.kill()
                self.process.wait()
                self.connection.close()
                return RunResult(run_id=config.run_id, labels=dict(config.labels), status="failed",
                                 error=time_limit_error(config, limit, run_timeout is not None),
                                 wall_time_s=limit), True
            _, result, retire = self.connection.recv()
            if retire:
                self.close()
            return result, retire
        except (EOFError, OSError):  # the child died during the run
            try:
                exitcode = self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                exitcode = None
            self.connection.close()
            return RunResult(run_id=config.run_id, labels=dict(config.labels), status="failed",
                             error=f"run '{config.run_id}': {_death_reason(exitcode)} during the run"), True

    def close(self) -> None:
        try:
            self.connection.send(None)
        except (OSError, ValueError):
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.connection.close()


_children = threading.local()


def run_isolated(config: RunConfig, run_timeout: float | None = None) -> RunResult:
    """Run one configuration in this thread's child process (started or replaced as needed)."""
    child = getattr(_children, "child", None)
    if child is None or child.process.poll() is not None:
        child = _children.child = _Child()
    result, gone = child.run(config, run_timeout)
    if gone:
        _children.child = None
    return result


def shipped_fmu_path(digest: str, name: str, data: bytes, root: str | os.PathLike | None = None) -> Path:
    """The worker-local copy of a shipped FMU, written once (atomically) and checked by SHA-256."""
    if hashlib.sha256(data).hexdigest() != digest:
        raise DaskExecutorError(f"shipped FMU '{name}': SHA-256 {hashlib.sha256(data).hexdigest()}; "
                                f"expected {digest}")
    from orchestrator.cosim.fmu_files import private_folder, user_cache_dir

    # the worker user's own cache folder, not the shared temp folder; a copy that differs is rewritten
    folder = (Path(root) if root else private_folder(user_cache_dir("shipped-fmus"), "shipped-FMU folder")) / digest
    target = folder / name
    if not target.is_file() or hashlib.sha256(target.read_bytes()).hexdigest() != digest:
        from fmibuild.atomic import write_bytes

        write_bytes(target, data)
    return target


def _task(config: RunConfig, isolate: bool, shipped: Mapping[str, tuple[str, bytes]] | None,
          run_timeout: float | None = None) -> RunResult:
    """The Dask task: localize the FMU paths if they were shipped, then run (isolated or not)."""
    if shipped:
        def local(fmu):
            if fmu.path not in shipped:
                return fmu
            digest, data = shipped[fmu.path]
            return dataclasses.replace(fmu, path=str(shipped_fmu_path(digest, Path(fmu.path).name, data)))

        run_config = dataclasses.replace(config, fmus=tuple(local(f) for f in config.fmus))
    else:
        run_config = config
    if isolate:
        result = run_isolated(run_config, run_timeout)
    else:
        from orchestrator.cosim.master import run_safely

        result = run_safely(run_config)
    return result


def _identity(value):
    return value


class DaskExecutor:
    """Runs configurations on a Dask cluster; results in the order of ``configs``.

    ``scheduler`` is an address (``tcp://host:8786``) or a ``distributed.Client``; a client made
    from an address is closed after each `run`. ``connect_timeout_s`` defaults to Dask's
    ``distributed.comm.timeouts.connect``.
    """

    def __init__(self, scheduler, *, isolate: bool = True, ship_fmus: bool = True,
                 connect_timeout_s: float | None = None, run_timeout: float | None = None):
        self.scheduler = scheduler
        self.run_timeout = check_run_timeout(run_timeout, "dask executor: run_timeout")
        self.connect_timeout_s = connect_timeout_s
        self.isolate = isolate
        self.ship_fmus = ship_fmus
        self.jobs: int | None = None  # the cluster's thread count, known once connected

    def _client(self):
        import dask
        from distributed import Client

        if not isinstance(self.scheduler, str):
            return self.scheduler, False
        check_scheduler(self.scheduler, min(PROBE_TIMEOUT_S, self.connect_timeout_s or PROBE_TIMEOUT_S))
        try:
            timeout = (f"{self.connect_timeout_s}s" if self.connect_timeout_s is not None
                       else dask.config.get("distributed.comm.timeouts.connect"))
            return Client(self.scheduler, timeout=timeout), True
        except (OSError, TimeoutError) as exc:
            raise DaskExecutorError(f"dask executor: cannot connect to the scheduler "
                                    f"'{self.scheduler}' ({type(exc).__name__}: {exc})") from exc

    def _shipped(self, client, config: RunConfig, shipped: dict) -> dict | None:
        """{path: future of (sha256, bytes)} for the FMUs of ``config``, each read and sent on first sight."""
        if not self.ship_fmus:
            return None
        for fmu in config.fmus:
            if fmu.path not in shipped:
                data = Path(fmu.path).read_bytes()
                payload = (hashlib.sha256(data).hexdigest(), data)
                if self.isolate:  # workers do not die: one copy per worker, sent once
                    [shipped[fmu.path]] = client.scatter([payload], broadcast=True)
                else:  # a task, so the scheduler can recompute it when a crash takes a worker down
                    shipped[fmu.path] = client.submit(_identity, payload, pure=False)
        return {fmu.path: shipped[fmu.path] for fmu in config.fmus}

    def run(self, configs: Sequence[RunConfig], progress: Progress | None = None,
            keep_results: bool = True) -> list[RunResult]:
        """Submit at most `IN_FLIGHT_PER_THREAD` runs per cluster thread, the next as each one returns
        (configs are drawn from ``configs`` one at a time: a lazy sweep is never expanded)."""
        from distributed import as_completed

        if not len(configs):
            return []
        client, owned = self._client()
        in_flight: dict[str, tuple[int, RunConfig, object]] = {}
        try:
            futures = as_completed(loop=client.loop)
            self.jobs = sum(client.nthreads().values()) or None
            limit = max(2, IN_FLIGHT_PER_THREAD * (self.jobs or 1))
            shipped: dict = {}
            batch = uuid.uuid4().hex
            pending = iter(enumerate(configs))
            results: list[RunResult | None] = [None] * len(configs) if keep_results else []

            def submit_next() -> None:
                item = next(pending, None)
                if item is not None:
                    index, config = item
                    future = client.submit(_task, config, self.isolate, self._shipped(client, config, shipped),
                                           self.run_timeout, pure=False, retries=0,
                                           key=f"eyecosim-run-{index}-{batch}")
                    in_flight[future.key] = (index, config, future)
                    futures.add(future)

            for _ in range(limit):
                submit_next()
            for future in futures:
                index, config, _ = in_flight.pop(future.key)
                result = self._result(future, config)
                if keep_results:
                    results[index] = result
                submit_next()
                if progress is not None:
                    progress.update(result)
            return results  # type: ignore[return-value]
        except BaseException:
            if in_flight:
                client.cancel([future for _, _, future in in_flight.values()])
            raise
        finally:
            if owned:
                client.close()

    @staticmethod
    def _result(future, config: RunConfig) -> RunResult:
        try:
            return future.result()
        except Exception as exc:  # KilledWorker, CommClosedError, a task that could not run
            return RunResult(run_id=config.run_id, labels=dict(config.labels), status="failed",
                             error=f"run '{config.run_id}': the Dask task failed ({type(exc).__name__}: {exc})")
