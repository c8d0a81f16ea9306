"""Cost of stepping our FMUs through FMPy, and where it goes.

Run: .venv/bin/python benchmarks/fmu_step.py [--steps N] [--repeats N]

1. DiamondRobot.fmu stepped by `fmpy.fmi2.FMU2Slave` at h = 1 ms for 3 s (3000 steps): wall time of
   the whole loop (goal <= 150 ms), doStep only and doStep + set 2 inputs + get 2 outputs.
2. Median per-step cost split into layers, each measured on its own:
   model       `Plant.do_step` called directly
   slave       the FMU's own slave object, `do_step` called from Python (model + forwarding)
   pythonfmu   the raw ctypes `fmi2DoStep` minus the slave and minus a bare ctypes call
               (pythonfmu's C++ -> Python call: GIL, argument building, log-queue check)
   ctypes      a bare ctypes call into the FMU (fmi2GetTypesPlatform, no Python inside)
   FMPy        `FMU2Slave.doStep` minus the raw ctypes `fmi2DoStep` (FMPy's checked `_call`)
   get/set     `FMU2Slave.getReal/setReal` of 2 values, the raw ctypes fmi2GetReal (pythonfmu's
               list building + our table-driven `get_real`) and `get_real` called from Python
3. Controller FMUs of order 4 and 14 (2 channels, seeded random stable specs): median cost of one
   communication step = setReal(r1, r2, y1, y2) + doStep + getReal(u1, u2) (goal <= 15 us for 4).
"""
from __future__ import annotations

import argparse
import ctypes
import importlib
import json
import math
import platform
import random
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["main"]


def _median_ns(function, count: int) -> float:
    """Median of `count` individual timings of ``function()`` minus the timer's own cost [ns]."""
    clock = time.perf_counter_ns
    empty = []
    for _ in range(min(count, 2000)):
        start = clock()
        empty.append(clock() - start)
    samples = []
    for _ in range(count):
        start = clock()
        function()
        samples.append(clock() - start)
    return statistics.median(samples) - statistics.median(empty)


def _open(fmu: Path, work: Path, name: str = "bench"):
    """A fresh extraction (never over a loaded binary) instantiated and initialized by FMPy."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    description = read_model_description(str(fmu))
    directory = extract(str(fmu), unzipdir=tempfile.mkdtemp(prefix=f"{fmu.stem}_{name}_", dir=work))
    slave = FMU2Slave(guid=description.guid, unzipDirectory=directory,
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    refs = {v.name: v.valueReference for v in description.modelVariables}
    return slave, refs, Path(directory)


def _python_slave(directory: Path):
    """The FMU's slave class instantiated in this process from the extracted archive."""
    resources = directory / "resources"
    module_name = (resources / "slavemodule.txt").read_text().strip()
    sys.path.insert(0, str(resources))
    try:
        module = importlib.import_module(module_name)
    finally:
        sys.path.remove(str(resources))
    cls = getattr(module, module.__all__[0])
    slave = cls(instance_name="python", resources=str(resources))
    slave.exit_initialization_mode()
    return slave


def bench_plant(work: Path, steps: int, repeats: int) -> dict[str, float]:
    from plant_fmu.build import build_plant_fmu
    from plant_fmu.runtime.robot import Plant, PlantConfig

    fmu = build_plant_fmu(work / "fmus")
    h = 1e-3
    results: dict[str, float] = {}

    def loop(with_io: bool) -> tuple[float, float]:
        slave, refs, _ = _open(fmu, work, f"loop{int(with_io)}")
        in_vrs, out_vrs = [refs["u1"], refs["u2"]], [refs["y1"], refs["y2"]]
        do_step, set_real, get_real = slave.doStep, slave.setReal, slave.getReal
        start, cpu_start = time.perf_counter(), time.process_time()
        for k in range(steps):
            if with_io:
                set_real(in_vrs, [0.05, 0.05 * math.sin(2.0 * k * h)])
            do_step(currentCommunicationPoint=k * h, communicationStepSize=h)
            if with_io:
                get_real(out_vrs)
        elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        slave.terminate()
        slave.freeInstance()
        return elapsed, cpu

    for label, with_io in (("doStep only", False), ("doStep + set 2 + get 2", True)):
        runs = [loop(with_io) for _ in range(repeats)]
        results[f"wall {label} [ms]"] = 1e3 * statistics.median(r[0] for r in runs)
        results[f"cpu  {label} [ms]"] = 1e3 * statistics.median(r[1] for r in runs)

    # per-layer medians, each on a fresh state, same inputs (u1 = 0.05 held)
    plant = Plant(PlantConfig())
    results["model Plant.do_step [us]"] = _median_ns(lambda: plant.do_step(h, 0.05, 0.0), steps) / 1e3

    fmpy_slave, refs, directory = _open(fmu, work, "layers")
    python_slave = _python_slave(directory)
    python_slave.u1 = 0.05
    results["slave do_step from Python [us]"] = _median_ns(lambda: python_slave.do_step(0.0, h), steps) / 1e3

    fmpy_slave.setReal([refs["u1"]], [0.05])
    raw_do_step = fmpy_slave.dll.fmi2DoStep
    raw_do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    raw_do_step.restype = ctypes.c_int
    component = fmpy_slave.component
    results["raw ctypes fmi2DoStep [us]"] = _median_ns(lambda: raw_do_step(component, 0.0, h, 1), steps) / 1e3
    bare = fmpy_slave.dll.fmi2GetTypesPlatform
    bare.restype = ctypes.c_char_p
    results["bare ctypes call [us]"] = _median_ns(bare, steps) / 1e3
    results["FMU2Slave.doStep [us]"] = _median_ns(
        lambda: fmpy_slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=h), steps) / 1e3
    vrs = [refs["y1"], refs["y2"]]
    results["FMU2Slave.getReal(2) [us]"] = _median_ns(lambda: fmpy_slave.getReal(vrs), steps) / 1e3
    results["slave get_real(2) from Python [us]"] = _median_ns(lambda: python_slave.get_real(vrs), steps) / 1e3
    raw_get = fmpy_slave.dll.fmi2GetReal
    c_vrs = (ctypes.c_uint * 2)(*vrs)
    c_values = (ctypes.c_double * 2)()
    results["raw ctypes fmi2GetReal(2) [us]"] = _median_ns(
        lambda: raw_get(component, c_vrs, 2, c_values), steps) / 1e3
    in_vrs = [refs["u1"], refs["u2"]]
    results["FMU2Slave.setReal(2) [us]"] = _median_ns(lambda: fmpy_slave.setReal(in_vrs, [0.05, 0.0]), steps) / 1e3
    fmpy_slave.terminate()
    fmpy_slave.freeInstance()
    return results


def _random_spec(order: int, seed: int) -> dict:
    """Two SISO channels of `order` states: stable real and complex poles in [-40, -0.5] rad/s."""
    rng = random.Random(seed)
    channels = []
    for name in ("phi", "gamma"):
        a = [[0.0] * order for _ in range(order)]
        i = 0
        while i < order:
            if i + 1 < order and rng.random() < 0.5:
                sigma, omega = -rng.uniform(0.5, 20.0), rng.uniform(1.0, 40.0)
                a[i][i], a[i][i + 1], a[i + 1][i], a[i + 1][i + 1] = sigma, omega, -omega, sigma
                i += 2
            else:
                a[i][i] = -rng.uniform(0.5, 40.0)
                i += 1
        channels.append({"name": name, "A": a, "B": [[rng.uniform(-1, 1)] for _ in range(order)],
                         "C": [[rng.uniform(-1, 1) for _ in range(order)]], "D": [[rng.uniform(0.1, 1)]]})
    return {"format": "eyecosim-controller", "format_version": 1, "name": f"Bench{order}",
            "kind": "lti", "method": "benchmark", "preset": "bench", "channels": channels,
            "design": {}, "package_version": "0.1.0", "created": "2026-12-13T06:00:00Z"}


def bench_controller(work: Path, order: int, steps: int) -> dict[str, float]:
    from controller_fmu.fmu_build import build_controller_fmu

    spec = work / f"bench{order}.json"
    spec.write_text(json.dumps(_random_spec(order, seed=order)))
    fmu = build_controller_fmu(spec, work / "fmus")
    slave, refs, directory = _open(fmu, work)
    in_vrs = [refs[n] for n in ("r1", "r2", "y1", "y2")]
    out_vrs = [refs["u1"], refs["u2"]]
    h = 1e-3
    values = [0.01, -0.02, 0.005, 0.003]

    def communication_step():
        slave.setReal(in_vrs, values)
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
        slave.getReal(out_vrs)

    python_slave = _python_slave(directory)
    results = {
        f"order {order}: set 4 + doStep + get 2 [us]": _median_ns(communication_step, steps) / 1e3,
        f"order {order}: FMU2Slave.doStep [us]": _median_ns(
            lambda: slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=h), steps) / 1e3,
        f"order {order}: slave do_step from Python [us]": _median_ns(
            lambda: python_slave.do_step(0.0, h), steps) / 1e3,
    }
    slave.terminate()
    slave.freeInstance()
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="steps per loop (3000 = 3 s at 1 ms)")
    parser.add_argument("--repeats", type=int, default=5, help="loops per wall-time figure (median)")
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="fmu_step_"))
    try:
        print(f"python {platform.python_version()} on {platform.machine()}, "
              f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
        plant = bench_plant(work, args.steps, args.repeats)
        for key, value in plant.items():
            print(f"plant  {key:40s} {value:9.2f}")
        layers = {
            "model": plant["model Plant.do_step [us]"],
            "slave forwarding": plant["slave do_step from Python [us]"] - plant["model Plant.do_step [us]"],
            "pythonfmu C++ -> Python": plant["raw ctypes fmi2DoStep [us]"]
            - plant["slave do_step from Python [us]"] - plant["bare ctypes call [us]"],
            "ctypes call": plant["bare ctypes call [us]"],
            "FMPy wrapper": plant["FMU2Slave.doStep [us]"] - plant["raw ctypes fmi2DoStep [us]"],
        }
        for key, value in layers.items():
            print(f"layer  {key:40s} {value:9.2f} us")
        for order in (4, 14):
            for key, value in bench_controller(work, order, args.steps).items():
                print(f"ctrl   {key:40s} {value:9.2f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
