"""FMU state and t_k = k H stepping of the native controllers, timed in a C host (no Python in the loop).

Run: .venv/bin/python benchmarks/fmu_state.py [--repeats N]   (after `eyecosim build`: fmus/*.fmu)

1. Save + restore of a controller (issue 16 item 4, goal <= 1 us): fmi2GetFMUstate into the same
   state and fmi2SetFMUstate, 10^6 times, on MuFull (order 14 per channel), Hinf and PID.
2. Stepping MuFull and Hinf as FMPy and fmusim do (issue 18 item 6): t_k = k H, h_k = t_{k+1} - t_k
   (h_k varies in its last bits) against a constant h, 10^5 steps of 1 ms, with the binary as built
   ("after": the discretization is reused within ec_time_tolerance) and with the same sources but
   the exact comparison of eaa7583 (`h != m->h`, "before"), compiled here by patching that one line.
Prints the median of the repeats in microseconds per call or step.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

ROOT = Path(__file__).resolve().parent.parent
FMUS = ROOT / "fmus"
sys.path.insert(0, str(ROOT))

DRIVER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m; }
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec * 1e6 + t.tv_nsec / 1e3; }
#define SYM(T, name) T *name = (T *)dlsym(lib, #name)
/* argv: library guid mode(state|constant|kh) count; prints microseconds per call or step */
int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    long count = argc > 4 ? atol(argv[4]) : 0, k;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference vr[2] = {0, 1};
    fmi2Real r[2] = {0.1, -0.05};
    double a, b, H = 1e-3;
    fmi2FMUstate s = NULL;
    fmi2Component c;
    if (!lib || argc != 5) { fprintf(stderr, "%s\n", lib ? "usage" : dlerror()); return 1; }
    SYM(fmi2InstantiateTYPE, fmi2Instantiate); SYM(fmi2DoStepTYPE, fmi2DoStep); SYM(fmi2SetRealTYPE, fmi2SetReal);
    SYM(fmi2SetupExperimentTYPE, fmi2SetupExperiment); SYM(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode);
    SYM(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode); SYM(fmi2GetFMUstateTYPE, fmi2GetFMUstate);
    SYM(fmi2SetFMUstateTYPE, fmi2SetFMUstate); SYM(fmi2FreeFMUstateTYPE, fmi2FreeFMUstate);
    c = fmi2Instantiate("bench", fmi2CoSimulation, argv[2], "", &cb, 0, 0);
    if (c == NULL) return 2;
    fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0); fmi2EnterInitializationMode(c); fmi2ExitInitializationMode(c);
    fmi2SetReal(c, vr, 2, r);
    for (k = 0; k < 100; k++) if (fmi2DoStep(c, (double)k * H, H, 1) != fmi2OK) return 3;
    if (strcmp(argv[3], "state") == 0) {
        if (fmi2GetFMUstate == NULL || fmi2GetFMUstate(c, &s) != fmi2OK) return 4;
        a = now();
        for (k = 0; k < count; k++) {
            if (fmi2GetFMUstate(c, &s) != fmi2OK || fmi2SetFMUstate(c, s) != fmi2OK) return 5;
        }
        b = now();
        fmi2FreeFMUstate(c, &s);
    } else {
        int kh = strcmp(argv[3], "kh") == 0;
        a = now();
        for (k = 100; k < 100 + count; k++) {
            double t = (double)k * H, h = kh ? (double)(k + 1) * H - t : H;
            if (fmi2DoStep(c, t, h, 1) != fmi2OK) return 6;
        }
        b = now();
    }
    printf("%.4f\n", (b - a) / (double)count);
    return 0;
}
"""

BEFORE = ("    if (!m->has_step || !(fabs(h - m->h) <= ec_time_tolerance(t, m->h))) {",
          "    if (!m->has_step || h != m->h) {")


def _compile(fmu: Path, folder: Path, before: bool = False) -> tuple[Path, str]:
    """(shared library, GUID) compiled from the FMU's sources with the shipped flags."""
    from fmibuild.native import c_compiler, compile_flags

    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    sources = folder / "sources"
    if before:
        model = sources / "controller_model.c"
        text = model.read_text()
        if BEFORE[0] not in text:
            raise SystemExit(f"{model}: the reuse comparison was not found; update BEFORE")
        model.write_text(text.replace(*BEFORE))
    library = folder / "model.so"
    c_files = [str(sources / f.get("name")) for f in root.iter("File")]
    extra = ["-Wno-unused-parameter"] if before else []   # the exact comparison does not use t
    subprocess.run([c_compiler(), *compile_flags(), *extra, "-shared", "-I", str(sources), "-o", str(library), *c_files,
                    "-lm"], check=True)
    return library, root.get("guid")


def _median(driver: Path, library: Path, guid: str, mode: str, count: int, repeats: int) -> float:
    values = [float(subprocess.run([str(driver), str(library), guid, mode, str(count)], check=True,
                                   capture_output=True, text=True).stdout) for _ in range(repeats)]
    return statistics.median(values)


def main() -> None:
    from fmibuild.native import c_compiler, fmi_headers

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory(prefix="bench_fmu_state_") as tmp:
        tmp = Path(tmp)
        for name, data in fmi_headers().items():
            (tmp / name).write_bytes(data)
        (tmp / "driver.c").write_text(DRIVER)
        driver = tmp / "driver"
        subprocess.run([c_compiler(), "-O2", "-I", str(tmp), "-o", str(driver), str(tmp / "driver.c"), "-ldl"],
                       check=True)
        for name in ("MuFull", "Hinf", "PID"):
            library, guid = _compile(FMUS / f"{name}.fmu", tmp / name)
            value = _median(driver, library, guid, "state", 1_000_000, args.repeats)
            print(f"{name}: fmi2GetFMUstate (into the same state) + fmi2SetFMUstate: {value:.3f} us")
        for name in ("MuFull", "Hinf"):
            for label, before in (("before", True), ("after", False)):
                library, guid = _compile(FMUS / f"{name}.fmu", tmp / f"{name}_{label}", before)
                constant = _median(driver, library, guid, "constant", 100_000, args.repeats)
                kh = _median(driver, library, guid, "kh", 100_000, args.repeats)
                print(f"{name} {label}: doStep constant h {constant:.3f} us, t_k = k H {kh:.3f} us")


if __name__ == "__main__":
    main()
