"""The from-rest sweeps with and without the shared start simulated once (orchestrator.cosim.checkpoint).

Each scenario's runs are executed on the default pool (``-j`` workers, `LocalExecutor`) twice per
repetition, alternating: as separate runs (every run from t = 0) and grouped (`GroupingExecutor`: the
step_phi run of each controller, robot and saturation simulated whole, its state saved at 1.5 s, the
step_gamma run started from it). Printed per scenario: the wall time of each (median and min over the
repetitions), the speed-up, the CPU time (this process and its joined workers: less sensitive to load), the steps simulated and the grouping's own time in the parent; the results
of the last repetition are checked bit-identical signal by signal.

Run: .venv/bin/python benchmarks/state_reuse.py [-j 2] [--repeat 3] [--in-process]
     [--scenario scenarios/paper_settled.toml --scenario scenarios/paper_large_step.toml]
``--in-process`` runs everything in this process (no pool: the pure simulation cost).
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ["scenarios/paper_settled.toml", "scenarios/paper_large_step.toml"]


def _executor(jobs: int, in_process: bool):
    from orchestrator.sweep.executors import InProcessExecutor, LocalExecutor

    return InProcessExecutor() if in_process else LocalExecutor(jobs=jobs)


def _same(plain, reused) -> None:
    for a, b in zip(plain, reused, strict=True):
        assert a.run_id == b.run_id and a.status == b.status == "ok", (a.run_id, a.error, b.error)
        for name, column in a.signals.items():
            assert np.array_equal(column.view(np.uint64), b.signals[name].view(np.uint64)), (a.run_id, name)


def _cpu() -> float:
    """CPU seconds of this process and of its finished (joined) worker processes: robust under load."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def bench(scenario: str, jobs: int, repeat: int, in_process: bool) -> dict:
    from orchestrator.cosim.checkpoint import RunGroup
    from orchestrator.sweep.grouping import GroupingExecutor, group_runs
    from orchestrator.sweep.pipeline import prepare

    runs = list(prepare(ROOT / scenario).runs)
    tic = time.perf_counter()
    tasks, why = group_runs(runs, jobs)
    grouping_s = time.perf_counter() - tic
    assert why is None, why
    n_steps = round((runs[0].stop_time - runs[0].start_time) / runs[0].step_size)
    simulated = sum(n_steps + (t.n_runs - 1) * (n_steps - t.split) if isinstance(t, RunGroup) else n_steps
                    for t in tasks)
    _executor(jobs, in_process).run(runs[:2 * jobs])  # warm: kernel, FMU cache, page cache
    times: dict[str, list[float]] = {"plain": [], "reuse": []}
    cpu: dict[str, list[float]] = {"plain": [], "reuse": []}
    results = {}
    for _ in range(repeat):
        for mode in ("plain", "reuse"):
            executor = _executor(jobs, in_process)
            if mode == "reuse":
                executor = GroupingExecutor(executor)
            tic, cpu_tic = time.perf_counter(), _cpu()
            results[mode] = executor.run(runs)
            times[mode].append(time.perf_counter() - tic)
            cpu[mode].append(_cpu() - cpu_tic)
    _same(results["plain"], results["reuse"])
    median = {k: statistics.median(v) for k, v in times.items()}
    cpu_median = {k: statistics.median(v) for k, v in cpu.items()}
    return {"scenario": scenario, "runs": len(runs), "tasks": len(tasks), "steps_plain": len(runs) * n_steps,
            "steps_reuse": simulated, "grouping_s": grouping_s, "median": median, "cpu": cpu_median,
            "min": {k: min(v) for k, v in times.items()}, "speedup": median["plain"] / median["reuse"],
            "cpu_speedup": cpu_median["plain"] / cpu_median["reuse"]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append")
    parser.add_argument("-j", "--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--in-process", action="store_true")
    args = parser.parse_args(argv)
    where = "in process" if args.in_process else f"{args.jobs} workers"
    print(f"load before: {os.getloadavg()[0]:.2f} (1 min); {where}; {args.repeat} repetition(s)")
    for scenario in args.scenario or SCENARIOS:
        r = bench(scenario, args.jobs, args.repeat, args.in_process)
        print(f"{r['scenario']}: {r['runs']} runs in {r['tasks']} tasks; steps simulated {r['steps_plain']} -> "
              f"{r['steps_reuse']} ({r['steps_plain'] / r['steps_reuse']:.2f}x fewer); grouping "
              f"{r['grouping_s']:.3f} s")
        print(f"  from t = 0: median {r['median']['plain']:.2f} s (min {r['min']['plain']:.2f}); shared start "
              f"once: median {r['median']['reuse']:.2f} s (min {r['min']['reuse']:.2f}); speed-up "
              f"{r['speedup']:.2f}x; results bit-identical")
        print(f"  CPU (this process + workers): median {r['cpu']['plain']:.2f} s -> {r['cpu']['reuse']:.2f} s, "
              f"{r['cpu_speedup']:.2f}x")
    print(f"load after: {os.getloadavg()[0]:.2f} (1 min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
