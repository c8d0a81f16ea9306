"""Crash isolation: an FMU that kills its process (exit code, SIGSEGV, SIGKILL) or exhausts an
RLIMIT_AS cap fails only its own run, with its reason, and the sweep goes on, on both executors."""
from __future__ import annotations

import faulthandler

import pytest
from crash_fmus import CRASH_MODES, build_crash_plant, crash_loop_runs
from dask_cluster import local_cluster
from toy_fmus import build_toy_gain, isolated_fmu_cache

from orchestrator.sweep.executors import InProcessExecutor, LocalExecutor

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)
client = pytest.fixture(scope="module")(local_cluster)

MODES = (0, 1, 0, 2, 3, 0, 4, 0)  # healthy runs between every kind of crash


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("crash-fmus")
    return str(build_crash_plant(out)), str(build_toy_gain(out, "Crash"))


@pytest.fixture(scope="module")
def healthy_reference(fmus):
    """The healthy runs alone, in this process: what the crashing sweep must still produce."""
    runs = crash_loop_runs(*fmus, MODES)
    return {r.run_id: r for r in InProcessExecutor().run([c for c, m in zip(runs, MODES, strict=False) if m == 0])}


def _check(results, runs, reference):
    assert [r.run_id for r in results] == [c.run_id for c in runs]
    for result, mode in zip(results, MODES, strict=False):
        if mode == 0:
            assert result.status == "ok", result.error
            expected = reference[result.run_id]
            assert result.signals.keys() == expected.signals.keys()
            for name in expected.signals:
                assert result.signals[name].tobytes() == expected.signals[name].tobytes(), (result.run_id, name)
        else:
            assert result.status == "failed"
            assert result.error.startswith(f"run '{result.run_id}': ")
            assert CRASH_MODES[mode][1] in result.error, result.error
    memory = results[MODES.index(4)]
    assert "MemoryError" in memory.error and "address space exhausted" in memory.error


def test_local_executor_records_each_crash_with_its_reason_and_finishes_the_others(fmus, healthy_reference):
    runs = crash_loop_runs(*fmus, MODES)
    enabled = faulthandler.is_enabled()
    faulthandler.disable()  # pytest's handler would print the forked worker's segfault traceback
    try:
        results = LocalExecutor(jobs=2).run(runs)
    finally:
        if enabled:
            faulthandler.enable()
    _check(results, runs, healthy_reference)


@pytest.mark.interop
def test_dask_executor_records_each_crash_with_its_reason_and_finishes_the_others(fmus, healthy_reference, client):
    from orchestrator.sweep.dask_executor import DaskExecutor

    runs = crash_loop_runs(*fmus, MODES)
    workers_before = set(client.scheduler_info()["workers"])
    _check(DaskExecutor(client).run(runs), runs, healthy_reference)
    # the crashes happened in the per-run child processes: no Dask worker died or was replaced
    assert set(client.scheduler_info()["workers"]) == workers_before


@pytest.mark.interop
def test_without_isolation_a_crash_kills_dask_workers_and_is_reported_as_killed_worker(fmus, healthy_reference, client):
    """The alternative design (isolate=False): Dask restarts the dead workers and, after its
    allowed failures, reports KilledWorker for the crashing run. Runs the scheduler had queued on
    the same worker count those deaths too and may be lost with it (why isolation is the default);
    whatever does come back is right."""
    from orchestrator.sweep.dask_executor import DaskExecutor

    modes = (0, 1, 0)
    runs = crash_loop_runs(*fmus, modes)
    results = DaskExecutor(client, isolate=False).run(runs)
    assert [r.run_id for r in results] == [c.run_id for c in runs]
    assert results[1].status == "failed"
    assert results[1].error.startswith("run 'r1_exit': the Dask task failed (KilledWorker: ")
    for result in (results[0], results[2]):
        if result.status == "ok":
            expected = healthy_reference[result.run_id]
            assert all(result.signals[n].tobytes() == expected.signals[n].tobytes() for n in expected.signals)
        else:  # collateral: queued on a worker that the crash took down
            assert "KilledWorker" in result.error
