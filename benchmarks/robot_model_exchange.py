"""DiamondRobot's Model Exchange interface (issue 16 item 5): the cost of one derivative evaluation and
the paper step through FMPy in Model Exchange beside co-simulation.

Run: .venv/bin/python benchmarks/robot_model_exchange.py [--repeats N]
(after `eyecosim build`: fmus/DiamondRobot.fmu is the native flavour)

1. One ME derivative evaluation inside the FMU: a C driver (dlopen, no Python in the loop) times 10^5
   pairs fmi2SetContinuousStates + fmi2GetDerivatives (the state changes every call, as in an
   integrator, so nothing is reused) with clock_gettime; also fmi2GetDirectionalDerivative of the two
   accelerations for one seed (goal: the derivative evaluation <= 1 us).
2. The paper step (u2 = 0.1 rad from t = 0, 3 s) through FMPy's simulate_fmu: ModelExchange with CVode
   (relative tolerance 1e-6, FMPy's default, and 1e-9) beside CoSimulation (1 ms steps); median wall
   time of each, and the largest difference of y2 to the co-simulation run.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FMU = ROOT / "fmus" / "DiamondRobot.fmu"

DRIVER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }

int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW);
    long n = atol(argv[3]), i;
    fmi2CallbackFunctions functions = {NULL, calloc, free, NULL, NULL};
    fmi2EventInfo info;
    fmi2Real x[4], dx[4], seed = 1.0, out[2], sink = 0.0;
    fmi2ValueReference known = (fmi2ValueReference)atol(argv[4]), unknown[2];
    double t0, t1, t2;
    fmi2Component c;
    if (lib == NULL) return 2;
    unknown[0] = (fmi2ValueReference)atol(argv[5]);
    unknown[1] = (fmi2ValueReference)atol(argv[6]);
    c = ((fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate"))("bench", fmi2ModelExchange, argv[2], "", &functions, 0, 0);
    if (c == NULL) return 3;
    ((fmi2SetupExperimentTYPE *)dlsym(lib, "fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0);
    ((fmi2EnterInitializationModeTYPE *)dlsym(lib, "fmi2EnterInitializationMode"))(c);
    ((fmi2ExitInitializationModeTYPE *)dlsym(lib, "fmi2ExitInitializationMode"))(c);
    ((fmi2NewDiscreteStatesTYPE *)dlsym(lib, "fmi2NewDiscreteStates"))(c, &info);
    ((fmi2EnterContinuousTimeModeTYPE *)dlsym(lib, "fmi2EnterContinuousTimeMode"))(c);
    fmi2SetContinuousStatesTYPE *set = (fmi2SetContinuousStatesTYPE *)dlsym(lib, "fmi2SetContinuousStates");
    fmi2GetDerivativesTYPE *get = (fmi2GetDerivativesTYPE *)dlsym(lib, "fmi2GetDerivatives");
    fmi2GetDirectionalDerivativeTYPE *dd = (fmi2GetDirectionalDerivativeTYPE *)dlsym(lib, "fmi2GetDirectionalDerivative");
    ((fmi2GetContinuousStatesTYPE *)dlsym(lib, "fmi2GetContinuousStates"))(c, x, 4);
    t0 = now();
    for (i = 0; i < n; i++) {
        x[2] = 1e-6 * (double)(i % 1000);
        if (set(c, x, 4) != fmi2OK || get(c, dx, 4) != fmi2OK) return 4;
        sink += dx[2];
    }
    t1 = now();
    for (i = 0; i < n; i++) {
        x[2] = 1e-6 * (double)(i % 1000);
        set(c, x, 4);
        if (dd(c, unknown, 2, &known, 1, &seed, out) != fmi2OK) return 5;
        sink += out[0];
    }
    t2 = now();
    printf("%.4f %.4f %g\n", (t1 - t0) / n * 1e6, (t2 - t1) / n * 1e6, sink);
    return 0;
}
"""


def derivative_cost(repeats: int) -> tuple[float, float]:
    """(us per SetContinuousStates + GetDerivatives, us per SetContinuousStates + one directional
    derivative), the median of `repeats` C-driver runs of 10^5 calls each."""
    from fmpy import read_model_description

    from fmibuild.native import c_compiler

    md = read_model_description(str(FMU))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(FMU) as archive:
        archive.extractall(tmp)
        driver = Path(tmp) / "driver.c"
        driver.write_text(DRIVER)
        exe = Path(tmp) / "driver"
        subprocess.run([c_compiler(), "-O2", "-I", str(Path(tmp) / "sources"), "-o", str(exe), str(driver), "-ldl"],
                       check=True)
        library = Path(tmp) / "binaries" / "linux64" / "DiamondRobot.so"
        runs = [subprocess.run([str(exe), str(library), md.guid, "100000", str(vr["gamma"]), str(vr["phi_ddot"]),
                                str(vr["gamma_ddot"])], check=True, capture_output=True, text=True).stdout.split()
                for _ in range(repeats)]
    return statistics.median(float(r[0]) for r in runs), statistics.median(float(r[1]) for r in runs)


def paper_step(repeats: int) -> dict[str, tuple[float, float]]:
    """{run: (median wall time [s], max |y2 - y2 of co-simulation| [rad])} for the 3 s paper step."""
    from fmpy import simulate_fmu

    u = np.array([(0.0, 0.0, 0.1)], dtype=[("time", float), ("u1", float), ("u2", float)])
    runs = {"CoSimulation, h = 1 ms": dict(fmi_type="CoSimulation", step_size=1e-3),
            "ModelExchange, CVode rtol 1e-6": dict(fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-6),
            "ModelExchange, CVode rtol 1e-9": dict(fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-9)}
    results, reference = {}, None
    for name, options in runs.items():
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            result = simulate_fmu(str(FMU), stop_time=3.0, output_interval=1e-2, input=u, output=["y2"], **options)
            times.append(time.perf_counter() - start)
        if reference is None:
            reference = result["y2"]
        results[name] = (statistics.median(times), float(np.max(np.abs(result["y2"] - reference))))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}")
    evaluation, directional = derivative_cost(args.repeats)
    print(f"ME derivative evaluation (fmi2SetContinuousStates + fmi2GetDerivatives): {evaluation:.3f} us")
    print(f"ME directional derivative (fmi2SetContinuousStates + 1 seed, 2 unknowns): {directional:.3f} us")
    for name, (seconds, deviation) in paper_step(args.repeats).items():
        print(f"paper step 3 s through FMPy simulate_fmu, {name}: {seconds * 1e3:.1f} ms, "
              f"max |y2 - co-simulation| {deviation:.1e} rad")


if __name__ == "__main__":
    main()
