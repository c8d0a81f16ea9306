"""The step kernel's cache is checked before every load (issue 20 item 3, `orchestrator.cosim.kernel_cache`).

Truncated, foreign, changed or unrecorded libraries are rebuilt and said once; a refused cache folder
(symbolic link, world-writable) is said once and the Python loop runs; a hanging or failing compiler is
named, stopped at its time limit (with what it started), and leaves no temporary ``.so``; each run says
which loop stepped it. The full load path runs in a child process (the kernel loads once per process).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from toy_fmus import have_c_compiler

from orchestrator.cosim import kernel_cache
from orchestrator.cosim.kernel_cache import KernelBuildError, ensure_built, file_problem, record_path

pytestmark = pytest.mark.skipif(not have_c_compiler(), reason="the kernel is compiled with the system C compiler")
ROOT = Path(__file__).resolve().parent.parent
SOURCE = kernel_cache.SOURCE.read_bytes()


def _compiler() -> str:
    from fmibuild.native.build import c_compiler

    return c_compiler()


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A freshly built library and its bytes (built once; each test copies it into its own folder)."""
    folder = tmp_path_factory.mktemp("kernel")
    folder.chmod(0o700)
    library, note = ensure_built(folder, SOURCE, _compiler())
    assert note is None and file_problem(library) is None
    return library.read_bytes(), record_path(library).read_text()


def _cache(tmp_path: Path, built) -> Path:
    folder = tmp_path / "kernel"
    folder.mkdir(mode=0o700)
    library = kernel_cache.library_path(folder, SOURCE, _compiler())
    library.write_bytes(built[0])
    library.chmod(0o755)
    record_path(library).write_text(built[1])
    return library


def _no_temporaries(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".")], "temporary files left behind"


@pytest.mark.parametrize("damage, problem", [
    (lambda lib: lib.write_bytes(lib.read_bytes()[: len(lib.read_bytes()) // 2]), "does not match its SHA-256 record"),
    (lambda lib: lib.write_bytes(b"\x7fELF" + os.urandom(4000)), "does not match its SHA-256 record"),
    (lambda lib: record_path(lib).write_text("0" * 64 + "\n"), "does not match its SHA-256 record"),
    (lambda lib: record_path(lib).write_text("not a hash\n"), "unreadable SHA-256 record"),
    (lambda lib: record_path(lib).unlink(), "has no SHA-256 record"),
    (lambda lib: lib.chmod(0o777), "writable by group or others"),
], ids=["truncated", "foreign", "hash mismatch", "bad record", "no record", "world-writable file"])
def test_a_damaged_or_foreign_library_is_rebuilt_and_said(tmp_path, built, damage, problem):
    library = _cache(tmp_path, built)
    assert file_problem(library) is None
    damage(library)
    assert problem in file_problem(library)
    again, note = ensure_built(library.parent, SOURCE, _compiler())
    assert again == library and problem in note and str(library) in note
    assert file_problem(library) is None
    _no_temporaries(library.parent)


def test_a_symbolic_link_in_place_of_the_library_is_not_followed(tmp_path, built):
    library = _cache(tmp_path, built)
    elsewhere = tmp_path / "elsewhere.so"
    elsewhere.write_bytes(built[0])
    library.unlink()
    library.symlink_to(elsewhere)
    assert file_problem(library) == "is a symbolic link"
    again, note = ensure_built(library.parent, SOURCE, _compiler())
    assert "symbolic link" in note and not again.is_symlink() and file_problem(again) is None
    assert elsewhere.read_bytes() == built[0]  # the link's target was left alone


def _fake_compiler(tmp_path: Path, body: str) -> Path:
    script = tmp_path / "fake-cc"
    script.write_text("#!/bin/sh\n" + body + "\n")
    script.chmod(0o755)
    return script


def test_a_hanging_compiler_is_stopped_named_and_leaves_nothing(tmp_path, monkeypatch):
    # the script's child (sleep) holds the output pipe: only killing the process group ends the wait
    script = _fake_compiler(tmp_path, 'sleep 300 &\nsleep 300\n')
    monkeypatch.setenv(kernel_cache.COMPILE_TIMEOUT_ENV, "1")
    folder = tmp_path / "kernel"
    folder.mkdir(mode=0o700)
    tic = time.monotonic()
    with pytest.raises(KernelBuildError, match=rf"C compiler '{script}' did not finish .* in 1 s"):
        ensure_built(folder, SOURCE, str(script))
    assert time.monotonic() - tic < 10  # 1 s plus the kill; far below a sweep's run limits
    assert list(folder.iterdir()) == []


def test_a_failing_compiler_is_named_with_its_output(tmp_path):
    script = _fake_compiler(tmp_path, 'echo "fatal: no room at the inn" >&2\nexit 3')
    folder = tmp_path / "kernel"
    folder.mkdir(mode=0o700)
    with pytest.raises(KernelBuildError, match=rf"C compiler '{script}' failed .*exit status 3.*no room at the inn"):
        ensure_built(folder, SOURCE, str(script))
    assert list(folder.iterdir()) == []


def test_a_compile_time_limit_that_is_no_number_is_refused(monkeypatch):
    monkeypatch.setenv(kernel_cache.COMPILE_TIMEOUT_ENV, "soon")
    with pytest.raises(KernelBuildError, match=kernel_cache.COMPILE_TIMEOUT_ENV):
        kernel_cache.compile_timeout()


_CHILD = """
import logging, sys
logging.basicConfig(level=logging.WARNING, format="LOG %(message)s")
from orchestrator.cosim import kernel
for _ in range(3):
    problem = kernel.kernel_problem()
print("PROBLEM", problem)
"""


def _child(tmp_path: Path, **env) -> subprocess.CompletedProcess:
    full = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"), **env}
    full.pop("EYECOSIM_KERNEL", None)
    return subprocess.run([sys.executable, "-c", _CHILD], cwd=ROOT, env=full, capture_output=True, text=True,
                          timeout=120)


def test_the_whole_load_path_rebuilds_a_truncated_library_and_says_it_once(tmp_path):
    first = _child(tmp_path)
    assert "PROBLEM None" in first.stdout and "LOG" not in first.stderr, first.stderr
    (library,) = (tmp_path / "cache" / "eyecosim" / "kernel").glob("*.so")
    library.write_bytes(library.read_bytes()[:4096])  # what made every worker die of SIGBUS
    second = _child(tmp_path)
    assert "PROBLEM None" in second.stdout, second.stderr
    assert second.stderr.count("LOG ") == 1 and "does not match its SHA-256 record" in second.stderr
    assert file_problem(library) is None


@pytest.mark.parametrize("refuse", ["symlink", "world-writable"])
def test_a_refused_cache_folder_is_said_once_and_the_python_loop_runs(tmp_path, refuse):
    parent = tmp_path / "cache" / "eyecosim"
    parent.mkdir(parents=True, mode=0o700)
    if refuse == "symlink":
        (tmp_path / "other").mkdir(mode=0o700)
        (parent / "kernel").symlink_to(tmp_path / "other")
    else:
        (parent / "kernel").mkdir(mode=0o700)
        (parent / "kernel").chmod(0o777)
    done = _child(tmp_path)
    assert "PROBLEM FmuCacheError: kernel cache folder" in done.stdout, done.stdout + done.stderr
    assert done.stderr.count("LOG ") == 1 and "runs step in Python" in done.stderr
    if refuse == "symlink":
        assert not list((tmp_path / "other").iterdir())  # nothing written through the link


def test_a_hanging_compiler_in_the_load_path_is_named(tmp_path):
    script = _fake_compiler(tmp_path, "sleep 300")
    done = _child(tmp_path, CC=str(script), **{kernel_cache.COMPILE_TIMEOUT_ENV: "1"})
    assert f"C compiler '{script}' did not finish" in done.stdout
    assert done.stderr.count("LOG ") == 1


_POOL_CHILD = """
import sys
from orchestrator.cosim.config import FmuInstance, RunConfig
from orchestrator.sweep.executors import LocalExecutor
run = RunConfig(run_id="tiny", fmus=(FmuInstance("plant", sys.argv[1], {"a": 0.5}),), connections=(),
                references=(), start_time=0.0, stop_time=0.01, step_size=0.001, algorithm="sampled")
(result,) = LocalExecutor(jobs=1, run_timeout=2.0).run([run])
print("STATUS", result.status, "|", result.error, "|", result.loop)
"""


def test_a_hanging_compiler_does_not_eat_into_a_run_s_time_limit(tmp_path):
    """The compiler hangs for its whole 4 s limit, twice the run's 2 s limit: the pool builds the kernel
    before its first run starts, so the run is not stopped, and says it stepped in Python."""
    from toy_fmus import build_toy_plant

    fmu = build_toy_plant(tmp_path, "Limit")
    script = _fake_compiler(tmp_path, "sleep 300")
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"), "CC": str(script),
           kernel_cache.COMPILE_TIMEOUT_ENV: "4"}
    env.pop("EYECOSIM_KERNEL", None)
    done = subprocess.run([sys.executable, "-c", _POOL_CHILD, str(fmu)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)
    assert "STATUS ok | None | Python: the C kernel is not available" in done.stdout, done.stdout + done.stderr
    assert f"C compiler '{script}' did not finish" in done.stdout


@pytest.fixture(scope="module")
def loop_fmus(tmp_path_factory):
    from toy_fmus import build_toy_gain, build_toy_plant

    out = tmp_path_factory.mktemp("loop")
    return str(build_toy_plant(out, "Loop")), str(build_toy_gain(out, "Loop"))


def _loop(fmus, algorithm="sampled", block=None):
    from orchestrator.cosim.config import Connection, FmuInstance, RunConfig

    plant, gain = fmus
    return RunConfig(
        run_id="loop", algorithm=algorithm, start_time=0.0, stop_time=0.05, step_size=0.01,
        fmus=(FmuInstance("ctrl", gain, {"g": 0.5, "r": 1.0}), FmuInstance("plant", plant, {"a": 0.9, "b": 0.2})),
        connections=(Connection(("plant", "y"), ("ctrl", "y")), Connection(("ctrl", "u"), ("plant", "u"), block)),
        references=(), order=("ctrl", "plant"))


def test_each_run_says_which_loop_stepped_it(loop_fmus, monkeypatch):
    from orchestrator.cosim import kernel
    from orchestrator.cosim.config import SaturationConfig
    from orchestrator.cosim.master import simulate

    assert kernel.kernel_problem() is None
    assert simulate(_loop(loop_fmus)).loop == "C kernel"
    assert simulate(_loop(loop_fmus, "gauss-seidel")).loop == "C kernel"
    assert simulate(_loop(loop_fmus, "jacobi")).loop == "Python: jacobi has no C kernel"
    limited = simulate(_loop(loop_fmus, block=SaturationConfig(-1.0, 1.0, rate_limit=5.0))).loop
    assert limited.startswith("Python: instance 'plant' has a rate-limited connection block")
    monkeypatch.setenv(kernel.KERNEL_ENV, "python")
    assert simulate(_loop(loop_fmus)).loop == "Python: the C kernel is not available (EYECOSIM_KERNEL=python)"


def test_the_manifest_carries_each_run_s_loop(loop_fmus):
    from orchestrator.cosim.master import simulate
    from orchestrator.results.export import build_manifest

    results = [simulate(_loop(loop_fmus)), simulate(_loop(loop_fmus, "jacobi"))]
    manifest = build_manifest(scenario_text="", scenario_path="x.toml", fmu_hashes={}, results=results)
    assert [run["loop"] for run in manifest["runs"]] == ["C kernel", "Python: jacobi has no C kernel"]
