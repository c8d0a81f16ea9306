"""Executors (orchestrator.sweep.executors): order, determinism across -j, failures and crashes isolated, progress."""
from __future__ import annotations

import io

import pytest
from toy_fmus import build_toy_gain, build_toy_plant, isolated_fmu_cache

from orchestrator.cosim.config import Connection, FmuInstance, RunConfig, RunResult, SaturationConfig
from orchestrator.sweep.executors import InProcessExecutor, LocalExecutor, Progress, default_jobs

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    return str(build_toy_plant(out, "X")), str(build_toy_gain(out, "X"))


def sweep(fmus, faults=None):
    """Six loops with different gains; ``faults`` maps a run index to plant parameters (fault switches)."""
    plant, gain = fmus
    runs = []
    for i, g in enumerate((0.1, 0.3, 0.5, 0.7, 0.9, 1.1)):
        plant_params = {"a": 0.9, "b": 0.2, "x0": 0.1 * i, **(faults or {}).get(i, {})}
        runs.append(RunConfig(
            run_id=f"g{i}", labels={"gain": str(g)},
            fmus=(FmuInstance("ctrl", gain, {"g": g, "r": 1.0}), FmuInstance("plant", plant, plant_params)),
            connections=(Connection(("plant", "y"), ("ctrl", "y")),
                         Connection(("ctrl", "u"), ("plant", "u"), SaturationConfig(-0.15, 0.15, 3.0))),
            references=(), start_time=0.0, stop_time=0.5, step_size=0.005, order=("ctrl", "plant")))
    return runs


def _same(a: list[RunResult], b: list[RunResult]) -> None:
    assert [r.run_id for r in a] == [r.run_id for r in b]
    for x, y in zip(a, b, strict=False):
        assert x.status == y.status and x.error == y.error
        assert x.time.tobytes() == y.time.tobytes()
        assert x.signals.keys() == y.signals.keys()
        for name in x.signals:
            assert x.signals[name].tobytes() == y.signals[name].tobytes(), (x.run_id, name)


def test_results_are_in_order_and_identical_for_any_number_of_workers(fmus):
    configs = sweep(fmus)
    one = LocalExecutor(jobs=1).run(configs)
    two = LocalExecutor(jobs=2).run(configs)
    here = InProcessExecutor().run(configs)
    assert [r.run_id for r in one] == [c.run_id for c in configs]
    assert all(r.status == "ok" for r in one)
    _same(one, two)
    _same(one, here)
    # the gains differ, so the runs differ: the comparison above could fail
    assert one[0].signals["plant.y"].tobytes() != one[1].signals["plant.y"].tobytes()


def test_a_failing_run_and_a_crashing_worker_do_not_lose_the_others(fmus):
    configs = sweep(fmus, faults={1: {"nan_time": 0.2}, 3: {"crash_time": 0.1}, 4: {"fail_time": 0.1}})
    results = LocalExecutor(jobs=2).run(configs)
    status = [r.status for r in results]
    assert status == ["ok", "failed", "ok", "failed", "failed", "ok"]
    assert f"plant.y = nan at t = {41 * 0.005!r} s" in results[1].error  # the grid point t_41, exactly
    assert "run 'g3': the worker process was killed by SIGKILL during the run" == results[3].error
    assert "'plant': fmi2DoStep returned Fatal" in results[4].error  # and its worker retired
    reference = InProcessExecutor().run([configs[i] for i in (0, 2, 5)])
    _same([results[i] for i in (0, 2, 5)], reference)


def test_progress_counts_done_and_failed_and_estimates_time():
    stream = io.StringIO()
    progress = Progress(4, stream=stream, interactive=False)
    for status in ("ok", "failed", "ok", "ok"):
        progress.update(RunResult(run_id="r", labels={}, status=status))
    progress.close()
    lines = stream.getvalue().splitlines()
    assert lines[-1].startswith("runs 4/4 done, 1 failed, ") and lines[-1].endswith("ETA 0 s")
    assert "\r" not in stream.getvalue()  # plain lines when not a terminal
    tty = io.StringIO()
    bar = Progress(2, stream=tty, interactive=True)
    bar.update(RunResult(run_id="r", labels={}, status="ok"))
    bar.update(RunResult(run_id="r", labels={}, status="ok"))
    bar.close()
    assert tty.getvalue().startswith("\r[") and "2/2 done, 0 failed" in tty.getvalue()


@pytest.mark.parametrize("jobs, message", [(0, r"jobs 0; expected an integer >= 1"), (-2, r"jobs -2"), (1.5, r"jobs 1\.5")])
def test_bad_job_count(jobs, message):
    with pytest.raises(ValueError, match=message):
        LocalExecutor(jobs=jobs)


def test_default_jobs_is_the_usable_core_count():
    import os

    assert default_jobs() == len(os.sched_getaffinity(0))


def test_ctrl_c_stops_every_worker_at_once(fmus):
    import multiprocessing

    class Interrupting:
        def update(self, result):
            raise KeyboardInterrupt

        def close(self):
            pass

    with pytest.raises(KeyboardInterrupt):
        LocalExecutor(jobs=2).run(sweep(fmus), Interrupting())
    assert multiprocessing.active_children() == []
