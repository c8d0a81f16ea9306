"""Cost of the reference signals: the master's evaluation of each kind on a run's grid, and Reference.fmu's
initialization with a large table (both flavours: the number reader of each).

Run: .venv/bin/python benchmarks/references.py [--samples 3001] [--rows 100000]
The FMUs are built into a temporary folder first (a few seconds, not timed).
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

KINDS = [
    ("constant", {"value": 0.3}),
    ("step", {"amplitude": 0.1, "time": 0.05}),
    ("multistep", {"times": [0.5, 1.0, 1.5, 2.0], "values": [0.1, -0.1, 0.05, 0.0]}),
    ("sine", {"amplitude": 0.05, "frequency_hz": 2.5}),
    ("ramp", {"slope": 0.4, "start_time": 0.1, "stop_time": 0.3}),
    ("cone", {"channel": "phi", "half_angle_deg": 3.0, "period": 2.0, "ramp_time": 0.5}),
    ("csv", {"column": "x", "times": list(np.linspace(0.0, 3.0, 301)), "values": list(np.sin(np.arange(301)))}),
]


def _median_seconds(function, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        tic = time.perf_counter()
        function()
        times.append(time.perf_counter() - tic)
    return statistics.median(times)


def master(samples: int) -> None:
    from orchestrator.cosim.signals import make_signal

    grid = np.arange(samples) * 1e-3
    print(f"master: make_signal(kind, params)(grid of {samples} samples), median of 20")
    for kind, params in KINDS:
        seconds = _median_seconds(lambda kind=kind, params=params: make_signal(kind, params)(grid), 20)
        print(f"  {kind:9s} {seconds * 1e6:9.0f} us  ({seconds / samples * 1e9:6.0f} ns/sample)")


def fmu_initialization(rows: int) -> None:
    from fmu_harness import instantiate

    from orchestrator.reference_fmu.build import build_native_reference_fmu, build_reference_fmu
    from orchestrator.reference_fmu.tables import table_text

    rng = np.random.default_rng(1)
    times, values = table_text(np.cumsum(rng.uniform(1e-4, 1e-3, rows))), table_text(rng.normal(size=rows))
    folder = Path(tempfile.mkdtemp(prefix="bench_reference_"))
    try:
        python = build_reference_fmu(folder / "python")
        flavours = {"python": python, "native": build_native_reference_fmu(python, folder / "native")}
        print(f"Reference.fmu: csv table of {rows} rows ({len(times) + len(values)} characters), "
              f"fmi2ExitInitializationMode, median of 5")
        for flavour, fmu in flavours.items():
            def initialize(fmu=fmu):
                slave, refs, _description, directory = instantiate(fmu)
                slave.setupExperiment(startTime=0.0)
                slave.setInteger([refs["kind"]], [7])
                slave.setString([refs["times"], refs["values"]], [times, values])
                slave.enterInitializationMode()
                tic = time.perf_counter()
                slave.exitInitializationMode()
                elapsed = time.perf_counter() - tic
                slave.freeInstance()
                shutil.rmtree(directory, ignore_errors=True)
                return elapsed

            seconds = statistics.median(initialize() for _ in range(5))
            print(f"  {flavour:6s} {seconds * 1e3:8.1f} ms  ({seconds / (2 * rows) * 1e9:6.0f} ns/number)")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=3001)
    parser.add_argument("--rows", type=int, default=100_000)
    args = parser.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} CPUs")
    master(args.samples)
    fmu_initialization(args.rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
