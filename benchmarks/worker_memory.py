"""The address space a worker needs for our runs, against which the default memory limit is set
(`orchestrator.sweep.memory_limit`; issue 20, item 4).

    .venv/bin/python benchmarks/worker_memory.py [SCENARIO] [FMU_DIR]

Prepares the scenario (default scenarios/paper.toml) as `eyecosim sweep` does, then runs three of its
runs, each in a forked child like a pool worker, and prints the child's VmPeak (address space, what
RLIMIT_AS bounds) and VmHWM (resident) after the run. FMU_DIR fmus/python measures the pythonfmu flavour.
"""
from __future__ import annotations

import multiprocessing
import sys

from orchestrator.sweep.pipeline import prepare


def _peaks() -> str:
    with open("/proc/self/status", encoding="ascii") as status:
        return "  ".join(line.split(":")[0] + " " + line.split()[1] + " kB" for line in status
                         if line.startswith(("VmPeak", "VmHWM")))


def _child(run) -> None:
    from orchestrator.cosim.master import run_safely

    result = run_safely(run)
    print(f"{run.run_id}: {result.status}  {_peaks()}")


def main() -> None:
    prepared = prepare(sys.argv[1] if len(sys.argv) > 1 else "scenarios/paper.toml",
                       sys.argv[2] if len(sys.argv) > 2 else None)
    print(f"parent: {_peaks()}")
    runs = list(prepared.runs)
    context = multiprocessing.get_context("fork")
    for run in runs[::max(1, len(runs) // 3)][:3]:
        process = context.Process(target=_child, args=(run,))
        process.start()
        process.join()


if __name__ == "__main__":
    main()
