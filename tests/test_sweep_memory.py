"""A sweep's memory does not grow with its run count (issue 20 item 4): what the result path keeps
of each run goes to a spool file in the staging folder, not to Python objects.

The sweep of 4N runs and the one of N runs go through `run_sweep` (run store, collector, metrics,
aggregate, results.h5, manifest) with ``--signals none``; the Python memory they allocate beyond
their inputs (tracemalloc's peak over the sweep, minus what was allocated when the runs were selected,
i.e. the scenario's expanded runs) is compared. Bound, derived: what may still grow with the run
count is a sweep-order index (two int64 a run: 16 B, built twice at most while reading the spool)
and the ``run_order`` attribute of results.h5 (the run ids as one JSON text and a list of them:
about 2 x (49 + len(id)) B a run, ids here under 40 characters), so at most 256 B a run; plus 64 KB
for allocations independent of the run count whose peak may fall differently (buffers of json, csv,
h5py). What every run used to keep (its `RunResult`, labels and two metric rows as dicts: about
1.9 KB, measured by benchmarks/store_memory.py) exceeds that bound several times over.
"""
from __future__ import annotations

import dataclasses
import tracemalloc
from pathlib import Path

import pytest
from toy_fmus import build_toy_controller, build_toy_robot, isolated_fmu_cache, toy_loop_scenario

from orchestrator.sweep.executors import InProcessExecutor
from orchestrator.sweep.run import SweepOptions, run_sweep

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

N = 20  # gains; each gain gives 2 runs (saturation none / 0.1)
PER_RUN_BOUND = 256  # [B] see the module docstring
FIXED_SLACK = 64 * 1024  # [B]


class _Replaying:
    """Runs the first configuration for real (in this process), then hands every configuration a
    copy of that result under its own id and labels: the result path sees real signals at no
    simulation cost. Keeps no result when asked not to (as the real executors)."""

    def __init__(self):
        self.template = None

    def run(self, configs, progress=None, keep_results=True):
        results = []
        for config in configs:
            if self.template is None:
                self.template = InProcessExecutor().run([config])[0]
                assert self.template.status == "ok", self.template.error
            t = self.template
            result = dataclasses.replace(t, run_id=config.run_id, labels=dict(config.labels), time=t.time.copy(),
                                         signals={k: v.copy() for k, v in t.signals.items()}, units=dict(t.units))
            if progress is not None:
                progress.update(result)
            if keep_results:
                results.append(result)
        return results


def _sweep_peak(folder: Path, gains: int) -> tuple[int, int]:
    """(runs, Python bytes the sweep allocated at its peak beyond its selected runs)."""
    scenario = folder / f"toy{gains}.toml"
    scenario.write_text(toy_loop_scenario("M", stop_time=0.2, step_size=0.01,
                                          gains=[1.0 + k / gains for k in range(gains)]))
    baseline = {}

    def select(runs):
        baseline["bytes"] = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        return runs

    executor = _Replaying()
    tracemalloc.start()
    try:
        report = run_sweep(SweepOptions(scenario, out=folder / f"out{gains}", signals="none", select=select,
                                        executor=executor))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert report.status == "ok" and len(report.sweep.results) == 2 * gains
    assert (folder / f"out{gains}" / "metrics.csv").read_text().count("\n") == 1 + 2 * 2 * gains  # 2 channels
    return 2 * gains, peak - baseline["bytes"]


def test_a_sweeps_memory_does_not_grow_with_its_run_count(tmp_path):
    build_toy_robot(tmp_path, "M")
    build_toy_controller(tmp_path, "M")
    _sweep_peak(tmp_path, 2)  # imports, caches and the FMU loaded once, before measuring
    runs_small, small = _sweep_peak(tmp_path, N)
    runs_large, large = _sweep_peak(tmp_path, 4 * N)
    bound = PER_RUN_BOUND * (runs_large - runs_small) + FIXED_SLACK
    assert large - small <= bound, (f"{runs_small} runs: {small} B, {runs_large} runs: {large} B; grew "
                                    f"{(large - small) / (runs_large - runs_small):.0f} B a run (bound {bound} B)")


def test_a_spooled_sweep_resumes_to_the_files_of_an_uninterrupted_one(tmp_path):
    """With some store entries gone (a stopped sweep), the rerun loads the others and runs the rest;
    the spool puts them back in sweep order: metrics.csv and the manifest's runs are those of the
    uninterrupted sweep."""
    import gc
    import json

    from orchestrator.sweep.executors import InProcessExecutor as Executor

    build_toy_robot(tmp_path, "M")
    build_toy_controller(tmp_path, "M")
    scenario = tmp_path / "toy.toml"
    scenario.write_text(toy_loop_scenario("M", stop_time=0.2, step_size=0.01, gains=(1.0, 2.0, 3.0, 4.0)))
    out = tmp_path / "out"
    first = run_sweep(SweepOptions(scenario, out=out, signals="none", executor=Executor()))
    assert first.status == "ok"
    metrics, manifest = (out / "metrics.csv").read_bytes(), json.loads((out / "manifest.json").read_text())
    entries = sorted((out / "store").glob("*.h5"))
    assert len(entries) == 8
    for entry in entries[::3]:
        entry.unlink()
    again = run_sweep(SweepOptions(scenario, out=out, signals="none", executor=Executor()))
    assert again.status == "ok" and (out / "metrics.csv").read_bytes() == metrics
    rerun = json.loads((out / "manifest.json").read_text())
    assert ([(r["run_id"], r["status"], r["labels"]) for r in rerun["runs"]]
            == [(r["run_id"], r["status"], r["labels"]) for r in manifest["runs"]])
    assert len(list((out / "store").glob("*.h5"))) == 8
    del first, again  # the spools the reports read: removed with them
    gc.collect()
    assert not list(tmp_path.glob(".out.staging-*"))
