"""The native C flavour against the pythonfmu flavour: speed, and the full paper sweep's metrics.

Run: .venv/bin/python benchmarks/native_fmus.py [--repeats N] [--sweep]
(after `eyecosim build`: fmus/ holds the native flavour, fmus/python/ the pythonfmu one)

1. DiamondRobot.fmu, 3 s at 1 ms through FMPy's `FMU2Slave`: per step doStep + setReal(u1, u2) +
   getReal(y1, y2); median wall time of the whole loop per flavour (issue 10 goal: native <= 15 ms).
2. A controller's fmi2DoStep inside the FMU (MuReduced, order 4, and MuFull, order 14): a C driver
   (dlopen, no Python in the loop) times 10^5 doSteps with clock_gettime (goal <= 1 us).
3. --sweep: the paper sweep (scenarios/paper.toml, 480 runs) with each flavour; every value of
   metrics.csv compared (issue 10 item 5: within 1e-9) and the wall time of each sweep.
"""
from __future__ import annotations

import argparse
import csv
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FMUS = ROOT / "fmus"

DRIVER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m; }
int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    long steps = atol(argv[3]), k;
    struct timespec a, b;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2InstantiateTYPE *inst; fmi2DoStepTYPE *step; fmi2SetRealTYPE *set;
    fmi2SetupExperimentTYPE *setup; fmi2EnterInitializationModeTYPE *enter; fmi2ExitInitializationModeTYPE *leave;
    fmi2Component c;
    fmi2ValueReference vr[1] = {0};
    fmi2Real value[1] = {0.1};
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    inst = (fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate"); step = (fmi2DoStepTYPE *)dlsym(lib, "fmi2DoStep");
    set = (fmi2SetRealTYPE *)dlsym(lib, "fmi2SetReal"); setup = (fmi2SetupExperimentTYPE *)dlsym(lib, "fmi2SetupExperiment");
    enter = (fmi2EnterInitializationModeTYPE *)dlsym(lib, "fmi2EnterInitializationMode");
    leave = (fmi2ExitInitializationModeTYPE *)dlsym(lib, "fmi2ExitInitializationMode");
    c = inst("bench", fmi2CoSimulation, argv[2], "", &cb, 0, 0);
    setup(c, 0, 0.0, 0.0, 0, 0.0); enter(c); leave(c); set(c, vr, 1, value);
    step(c, 0.0, 1e-3, 1);
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (k = 1; k <= steps; k++) step(c, (double)k * 1e-3, 1e-3, 1);
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.6f\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / (double)steps / 1e3);
    return 0;
}
"""


def robot_loop_ms(fmu: Path, repeats: int) -> float:
    """Median wall time [ms] of 3 s at 1 ms: doStep + setReal(2) + getReal(2) per step."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    description = read_model_description(str(fmu))
    refs = {v.name: v.valueReference for v in description.modelVariables}
    directory = extract(str(fmu))
    times = []
    try:
        for _ in range(repeats):
            slave = FMU2Slave(guid=description.guid, unzipDirectory=directory, modelIdentifier="DiamondRobot",
                              instanceName="bench")
            slave.instantiate()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            inputs, outputs = [refs["u1"], refs["u2"]], [refs["y1"], refs["y2"]]
            started = time.perf_counter()
            for k in range(3000):
                slave.setReal(inputs, [0.05, 0.02])
                slave.doStep(k * 1e-3, 1e-3)
                slave.getReal(outputs)
            times.append((time.perf_counter() - started) * 1e3)
            slave.terminate()
            slave.freeInstance()
    finally:
        shutil.rmtree(directory, ignore_errors=True)
    return statistics.median(times)


def controller_step_us(fmu: Path, steps: int) -> float:
    """fmi2DoStep inside the native FMU [us], timed by a C driver."""
    import zipfile
    from xml.etree import ElementTree

    from fmibuild.native import c_compiler

    with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(fmu) as archive:
        archive.extractall(tmp)
        guid = ElementTree.fromstring(archive.read("modelDescription.xml")).get("guid")
        (Path(tmp) / "driver.c").write_text(DRIVER)
        subprocess.run([c_compiler(), "-O2", "-I", f"{tmp}/sources", "-o", f"{tmp}/driver", f"{tmp}/driver.c", "-ldl"],
                       check=True)
        library = f"{tmp}/binaries/linux64/{fmu.stem}.so"
        out = subprocess.run([f"{tmp}/driver", library, guid, str(steps)], check=True, capture_output=True, text=True)
        return float(out.stdout)


def sweep_comparison() -> None:
    from orchestrator.cli import main as cli

    with tempfile.TemporaryDirectory() as tmp:
        walls, rows = {}, {}
        for flavour, folder in (("native", FMUS), ("python", FMUS / "python")):
            started = time.perf_counter()
            assert cli(["sweep", str(ROOT / "scenarios" / "paper.toml"), "--out", f"{tmp}/{flavour}",
                        "--fmu-dir", str(folder), "--no-plots", "--no-csv", "--fresh"]) == 0
            walls[flavour] = time.perf_counter() - started
            with open(f"{tmp}/{flavour}/metrics.csv", newline="") as handle:
                rows[flavour] = list(csv.DictReader(handle))
        worst, compared = 0.0, 0
        for a, b in zip(rows["native"], rows["python"]):
            for key, value in b.items():
                try:
                    x, y = float(a[key]), float(value)
                except ValueError:
                    assert a[key] == value, key
                    continue
                if x == x and y == y:
                    worst = max(worst, abs(x - y) / max(abs(y), 1e-300))
                    compared += 1
        print(f"paper sweep: native {walls['native']:.1f} s, python {walls['python']:.1f} s wall; "
              f"{len(rows['native'])} rows, {compared} values, worst relative difference {worst:.3g} (goal <= 1e-9)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=100_000, help="doSteps timed in the C driver")
    parser.add_argument("--sweep", action="store_true", help="also run the full paper sweep with both flavours")
    args = parser.parse_args(argv)
    print(f"{platform.processor() or platform.machine()}, Python {sys.version.split()[0]}")
    for flavour, folder in (("native", FMUS), ("python", FMUS / "python")):
        print(f"DiamondRobot 3 s at 1 ms, FMU2Slave doStep + set 2 + get 2 ({flavour}): "
              f"{robot_loop_ms(folder / 'DiamondRobot.fmu', args.repeats):.1f} ms")
    for name in ("MuReduced", "MuFull"):
        print(f"{name} fmi2DoStep inside the native FMU: {controller_step_us(FMUS / f'{name}.fmu', args.steps):.3f} us")
    if args.sweep:
        sweep_comparison()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
