"""`--scheduler` addresses are checked first, in seconds, with one line (issue 20, item 5): malformed
ones (`tcp://`, `foo://bar`, `tcp://[::1`), a refused port, a server that is not a Dask scheduler; a
real scheduler passes. Before, these gave tracebacks or 31 s waits."""
from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest

from orchestrator.cli.main import main
from orchestrator.sweep.dask_executor import PROBE_TIMEOUT_S, check_scheduler

ROOT = Path(__file__).resolve().parent.parent


def _listener(greeting: bytes | None):
    """A loopback server that accepts and then sends ``greeting`` (None: nothing), as a non-Dask
    service would; stops with the test (daemon thread, at most 8 connections)."""
    server = socket.create_server(("127.0.0.1", 0))
    accepted = []

    def serve():
        for _ in range(8):
            connection, _ = server.accept()
            accepted.append(connection)
            if greeting:
                connection.sendall(greeting)

    threading.Thread(target=serve, daemon=True).start()
    return server, server.getsockname()[1]


def _refused_port() -> int:
    with socket.create_server(("127.0.0.1", 0)) as probe:
        return probe.getsockname()[1]  # closed again: nothing listens there


@pytest.fixture(scope="module")
def silent():
    server, port = _listener(None)
    yield f"tcp://127.0.0.1:{port}"
    server.close()


@pytest.fixture(scope="module")
def http_like():
    server, port = _listener(b"HTTP/1.1 400 Bad Request\r\n\r\n")
    yield f"127.0.0.1:{port}"
    server.close()


@pytest.mark.parametrize("address, message", [
    ("tcp://", "scheduler address 'tcp://' has no host"),
    ("foo://bar", "scheduler address 'foo://bar': unknown protocol 'foo'"),
    ("tcp://[::1", "scheduler address 'tcp://[::1' is not an address (Invalid IPv6 URL)"),
    ("tcp://127.0.0.1:70000", "is not an address (Port out of range"),
    ("REFUSED", "ConnectionRefusedError: nothing listens on 127.0.0.1 port"),
    ("SILENT", "it is not a Dask scheduler (it sent nothing within"),
    ("HTTP", "it is not a Dask scheduler (it sent b'HTTP/1.1'"),
])
def test_a_bad_scheduler_is_one_line_in_seconds_before_anything_else(address, message, silent, http_like,
                                                                     tmp_path, capsys):
    address = {"REFUSED": f"tcp://127.0.0.1:{_refused_port()}", "SILENT": silent, "HTTP": http_like}.get(address, address)
    started = time.perf_counter()
    status = main(["sweep", str(ROOT / "scenarios" / "paper.toml"), "--out", str(tmp_path / "out"),
                   "--scheduler", address])
    elapsed = time.perf_counter() - started
    err = capsys.readouterr().err
    assert status == 2
    assert message in err and err.startswith("eyecosim sweep: dask executor: "), err
    assert len(err.strip().splitlines()) == 1, err
    assert elapsed < PROBE_TIMEOUT_S + 3, f"{elapsed:.1f} s"
    assert not (tmp_path / "out").exists()


def test_a_real_scheduler_passes_the_check():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None, silence_logs=40) as cluster:
        started = time.perf_counter()
        check_scheduler(cluster.scheduler_address)  # its handshake arrives at once
        assert time.perf_counter() - started < PROBE_TIMEOUT_S
