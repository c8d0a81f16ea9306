"""A memory error inside an FMU is reported as such (issue 11 item 16), on one line, naming the instance."""
from __future__ import annotations

import faulthandler

import pytest
from crash_fmus import build_crash_plant, crash_loop_runs
from toy_fmus import build_toy_gain, isolated_fmu_cache

from orchestrator.cosim import master
from orchestrator.cosim.config import RunConfig
from orchestrator.cosim.fmi2_cffi import FmiCallError, FmiFailure
from orchestrator.sweep.executors import LocalExecutor

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

_CONFIG = RunConfig(run_id="r", fmus=(), connections=(), references=(), start_time=0.0, stop_time=1.0,
                    step_size=0.1)


@pytest.mark.parametrize(("raised", "expected"), [
    (MemoryError("numpy could not allocate 8 GiB"),
     "run 'r': out of memory: MemoryError: numpy could not allocate 8 GiB"),
    (FmiCallError([FmiFailure("plant", "fmi2Instantiate", 3, ("out of memory",))]),  # our C FMUs' message
     "run 'r': FMU instance 'plant' ran out of memory in fmi2Instantiate: FmiCallError: 1 FMU call(s) failed "
     "('plant'): FMU instance 'plant': fmi2Instantiate returned Error; FMU log: out of memory"),
    (FmiCallError([FmiFailure("ctrl", "fmi2DoStep", 3, ("Traceback:\n  line 3\nValueError('x')",))]),
     "run 'r': FmiCallError: 1 FMU call(s) failed ('ctrl'): FMU instance 'ctrl': fmi2DoStep returned Error; "
     "FMU log: Traceback: line 3 ValueError('x')"),  # not a memory error, but on one line too
])
def test_run_failure_names_a_memory_error(monkeypatch, raised, expected):
    def simulate(config, observers=()):
        raise raised

    monkeypatch.setattr(master, "simulate", simulate)
    result = master.run_safely(_CONFIG)
    assert (result.status, result.error) == ("failed", expected)


@pytest.mark.slow
def test_a_python_fmu_that_exhausts_its_address_space_is_reported_out_of_memory(tmp_path):
    """CrashPlant mode 4 caps RLIMIT_AS and allocates until MemoryError (in a worker process)."""
    plant, gain = str(build_crash_plant(tmp_path)), str(build_toy_gain(tmp_path, "Mem"))
    enabled = faulthandler.is_enabled()
    faulthandler.disable()
    try:
        [result] = LocalExecutor(jobs=1).run(crash_loop_runs(plant, gain, (4,)))
    finally:
        if enabled:
            faulthandler.enable()
    assert result.status == "failed"
    assert result.error.startswith("run 'r0_memory': FMU instance 'plant' ran out of memory in fmi2DoStep: "), \
        result.error
    assert "address space exhausted" in result.error and "\n" not in result.error
