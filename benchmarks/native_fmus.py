"""The native C flavour against the pythonfmu flavour: speed, and the full paper sweep's metrics.

Run: .venv/bin/python benchmarks/native_fmus.py [--repeats N] [--sweep]
(after `eyecosim build`: fmus/ holds the native flavour, fmus/python/ the pythonfmu one)

1. DiamondRobot.fmu, 3 s at 1 ms: per step setReal(u1, u2) + doStep + getReal(y1, y2); median wall
   time of the whole loop (issue 10 goal: native <= 15 ms through FMPy's `FMU2Slave`), through three
   bindings: FMPy's `FMU2Slave` wrappers, bare cffi calls (the master's binding, orchestrator.cosim.fmi2_cffi,
   bound as functools.partial) and a C driver (dlopen, no Python). The same loop on the native
   Saturation.fmu (in1, in2 -> out1, out2: a clamp, next to no work) is the binding's floor; robot -
   floor is what the robot model itself costs through that binding.
2. A controller's fmi2DoStep inside the FMU (MuReduced, order 4, and MuFull, order 14): a C driver
   (dlopen, no Python in the loop) times 10^5 doSteps with clock_gettime (goal <= 1 us).
3. The paper's closed loop (scenarios/paper.toml: its plant parameters, PID, the step_phi reference, no
   saturation), the sampled algorithm's 7 FMI calls per step (controller setReal(r1, r2, y1, y2),
   getReal(u1, u2); plant setReal(u1, u2); both doStep; plant getReal(y1, y2, phi, gamma)): per step
   in a C driver (what the two native FMUs cost) and through the master's cffi binding (Fmi2Instance's
   bound calls on RealBuffers, no master logic): the master's step minus these is its own Python work.
4. --sweep: the paper sweep (scenarios/paper.toml, 480 runs) with each flavour; every value of
   metrics.csv compared (issue 10 item 5: within 1e-9) and the wall time of each sweep.
"""
from __future__ import annotations

import argparse
import csv
import os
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


# Each loop by FMU (file stem = model identifier): the inputs set to LOOP_VALUES and the outputs read per step.
LOOPS = {"DiamondRobot": (("u1", "u2"), ("y1", "y2")), "Saturation": (("in1", "in2"), ("out1", "out2"))}
LOOP_VALUES = (0.05, 0.02)
LOOP_STEPS, LOOP_H = 3000, 1e-3

LOOP_DRIVER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m; }
/* argv: library guid steps h repeats in0 in1 out0 out1; prints the wall time [ms] of each repeat */
int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    long steps = atol(argv[3]), k; int repeats = atoi(argv[5]), r;
    double h = atof(argv[4]);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference in[2], out[2];
    fmi2Real u[2] = {""" + ", ".join(map(repr, LOOP_VALUES)) + r"""}, y[2];
    struct timespec a, b;
    if (!lib || argc != 10) { fprintf(stderr, "%s\n", lib ? "usage" : dlerror()); return 1; }
    in[0] = (fmi2ValueReference)atol(argv[6]); in[1] = (fmi2ValueReference)atol(argv[7]);
    out[0] = (fmi2ValueReference)atol(argv[8]); out[1] = (fmi2ValueReference)atol(argv[9]);
    for (r = 0; r < repeats; r++) {
        fmi2InstantiateTYPE *inst = (fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate");
        fmi2SetRealTYPE *set = (fmi2SetRealTYPE *)dlsym(lib, "fmi2SetReal");
        fmi2GetRealTYPE *get = (fmi2GetRealTYPE *)dlsym(lib, "fmi2GetReal");
        fmi2DoStepTYPE *step = (fmi2DoStepTYPE *)dlsym(lib, "fmi2DoStep");
        fmi2Component c = inst("bench", fmi2CoSimulation, argv[2], "", &cb, 0, 0);
        ((fmi2SetupExperimentTYPE *)dlsym(lib, "fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0);
        ((fmi2EnterInitializationModeTYPE *)dlsym(lib, "fmi2EnterInitializationMode"))(c);
        ((fmi2ExitInitializationModeTYPE *)dlsym(lib, "fmi2ExitInitializationMode"))(c);
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (k = 0; k < steps; k++) {
            if (set(c, in, 2, u) || step(c, (double)k * h, h, fmi2True) || get(c, out, 2, y)) return 2;
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        printf("%.6f\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / 1e6);
        ((fmi2FreeInstanceTYPE *)dlsym(lib, "fmi2FreeInstance"))(c);
    }
    return 0;
}
"""


def _loop_fmu(fmu: Path):
    """(model description, [input refs], [output refs], unzip directory) of a LOOPS FMU."""
    from fmpy import extract, read_model_description

    description = read_model_description(str(fmu))
    refs = {v.name: v.valueReference for v in description.modelVariables}
    inputs, outputs = LOOPS[fmu.stem]
    return description, [refs[n] for n in inputs], [refs[n] for n in outputs], extract(str(fmu))


def fmu2slave_loop_ms(fmu: Path, repeats: int) -> float:
    """Median wall time [ms] of the loop through FMPy's FMU2Slave (setReal, doStep, getReal)."""
    from fmpy.fmi2 import FMU2Slave

    description, inputs, outputs, directory = _loop_fmu(fmu)
    times, values = [], list(LOOP_VALUES)
    try:
        for _ in range(repeats):
            slave = FMU2Slave(guid=description.guid, unzipDirectory=directory, modelIdentifier=fmu.stem,
                              instanceName="bench")
            slave.instantiate()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            started = time.perf_counter()
            for k in range(LOOP_STEPS):
                slave.setReal(inputs, values)
                slave.doStep(k * LOOP_H, LOOP_H)
                slave.getReal(outputs)
            times.append((time.perf_counter() - started) * 1e3)
            slave.terminate()
            slave.freeInstance()
    finally:
        shutil.rmtree(directory, ignore_errors=True)
    return statistics.median(times)


def cffi_loop_ms(fmu: Path, repeats: int) -> float:
    """Median wall time [ms] of the loop through bare cffi calls bound as the master binds them
    (functools.partial of the C function on fixed arrays; a non-zero status stops the loop)."""
    import functools

    from fmpy.fmi2 import FMU2Slave

    from orchestrator.cosim.fmi2_cffi import callback_functions, ffi

    description, inputs, outputs, directory = _loop_fmu(fmu)
    times = []
    try:
        loader = FMU2Slave(guid=description.guid, unzipDirectory=directory, modelIdentifier=fmu.stem)
        lib = ffi.dlopen(loader.dll._name)
        callbacks = callback_functions()  # the master's (FMPy's logger proxy)
        vr_in, vr_out = ffi.new("fmi2ValueReference[]", inputs), ffi.new("fmi2ValueReference[]", outputs)
        u, y = ffi.new("fmi2Real[]", list(LOOP_VALUES)), ffi.new("fmi2Real[2]")
        resources = Path(directory, "resources").as_uri().encode()  # pythonfmu finds its slave there
        for _ in range(repeats):
            c = lib.fmi2Instantiate(b"bench", 1, description.guid.encode(), resources, callbacks, 0, 0)
            assert c != ffi.NULL and not (lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)
                                          or lib.fmi2EnterInitializationMode(c) or lib.fmi2ExitInitializationMode(c))
            set_u = functools.partial(lib.fmi2SetReal, c, vr_in, 2, u)
            get_y = functools.partial(lib.fmi2GetReal, c, vr_out, 2, y)
            step = functools.partial(lib.fmi2DoStep, c)
            started = time.perf_counter()
            for k in range(LOOP_STEPS):
                if set_u() or step(k * LOOP_H, LOOP_H, 1) or get_y():
                    raise SystemExit(f"{fmu}: a call of the cffi loop failed at step {k}")
            times.append((time.perf_counter() - started) * 1e3)
            lib.fmi2FreeInstance(c)
    finally:
        shutil.rmtree(directory, ignore_errors=True)
    return statistics.median(times)


def c_loop_ms(fmu: Path, repeats: int) -> float:
    """Median wall time [ms] of the loop in a C driver (dlopen, no Python); native FMUs only."""
    import zipfile

    from fmibuild.native import c_compiler

    description, inputs, outputs, directory = _loop_fmu(fmu)
    try:
        with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(fmu) as archive:
            archive.extractall(tmp)
            (Path(tmp) / "loop.c").write_text(LOOP_DRIVER)
            subprocess.run([c_compiler(), "-O2", "-I", f"{tmp}/sources", "-o", f"{tmp}/loop", f"{tmp}/loop.c",
                            "-ldl"], check=True)
            out = subprocess.run([f"{tmp}/loop", f"{tmp}/binaries/linux64/{fmu.stem}.so", description.guid,
                                  str(LOOP_STEPS), repr(LOOP_H), str(repeats), *map(str, inputs + outputs)],
                                 check=True, capture_output=True, text=True)
    finally:
        shutil.rmtree(directory, ignore_errors=True)
    return statistics.median(float(line) for line in out.stdout.split())


def report_loops(repeats: int) -> None:
    """The robot loop and its floor (native Saturation) per binding; the python flavour's robot."""
    robot, floor = FMUS / "DiamondRobot.fmu", FMUS / "Saturation.fmu"
    print(f"DiamondRobot {LOOP_STEPS * LOOP_H:g} s at {LOOP_H * 1e3:g} ms, setReal 2 + doStep + getReal 2 per step "
          f"[ms, median of {repeats}]; floor = the same loop on the native Saturation.fmu")
    print(f"{'binding':<12}{'robot native':>14}{'floor':>9}{'robot - floor':>15}{'robot python':>14}")
    for binding, loop in (("FMU2Slave", fmu2slave_loop_ms), ("cffi", cffi_loop_ms), ("C driver", c_loop_ms)):
        native, base = loop(robot, repeats), loop(floor, repeats)
        python = f"{loop(FMUS / 'python' / 'DiamondRobot.fmu', repeats):14.1f}" if binding != "C driver" else f"{'-':>14}"
        print(f"{binding:<12}{native:14.2f}{base:9.2f}{native - base:15.2f}{python}")
    print("(issue 10 goal: native robot through FMU2Slave <= 15 ms)")


PAPER_DRIVER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m; }
typedef struct { fmi2Component c; fmi2SetRealTYPE *set; fmi2GetRealTYPE *get; fmi2DoStepTYPE *step; } Fmu;
/* Instantiate, set the parameters ("r<vr>=<value>" / "i<vr>=<value>", up to the token "--"), initialize. */
static int open_fmu(Fmu *f, const char *path, const char *guid, char ***args) {
    static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    f->set = (fmi2SetRealTYPE *)dlsym(lib, "fmi2SetReal"); f->get = (fmi2GetRealTYPE *)dlsym(lib, "fmi2GetReal");
    f->step = (fmi2DoStepTYPE *)dlsym(lib, "fmi2DoStep");
    f->c = ((fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate"))("bench", fmi2CoSimulation, guid, "", &cb, 0, 0);
    if (f->c == NULL) return 1;
    for (; **args && (*args)[0][0] != '-'; (*args)++) {
        fmi2ValueReference vr = (fmi2ValueReference)atol(**args + 1);
        double value = atof(strchr(**args, '=') + 1);
        fmi2Integer integer = (fmi2Integer)value;
        int status = (**args)[0] == 'i' ? ((fmi2SetIntegerTYPE *)dlsym(lib, "fmi2SetInteger"))(f->c, &vr, 1, &integer)
                                        : f->set(f->c, &vr, 1, &value);
        if (status) return 1;
    }
    if (**args) (*args)++;
    return ((fmi2SetupExperimentTYPE *)dlsym(lib, "fmi2SetupExperiment"))(f->c, 0, 0.0, 0.0, 0, 0.0)
        || ((fmi2EnterInitializationModeTYPE *)dlsym(lib, "fmi2EnterInitializationMode"))(f->c)
        || ((fmi2ExitInitializationModeTYPE *)dlsym(lib, "fmi2ExitInitializationMode"))(f->c);
}
/* argv: steps h r1 r2 | ctrl.so guid vr(r1 r2 y1 y2 u1 u2) params -- | plant.so guid vr(u1 u2 y1 y2 phi gamma) params --
 * prints the wall time per step [us] */
int main(int argc, char **argv) {
    long steps = atol(argv[1]), k; double h = atof(argv[2]);
    fmi2ValueReference cin[4], cout[2], pin[2], pout[4];
    fmi2Real cv[4] = {atof(argv[3]), atof(argv[4]), 0.0, 0.0}, u[2] = {0.0, 0.0}, y[4] = {0.0, 0.0, 0.0, 0.0};
    Fmu ctrl, plant; char **args = argv + 13; int i; struct timespec a, b;
    if (argc < 20) return 1;
    for (i = 0; i < 4; i++) cin[i] = (fmi2ValueReference)atol(argv[7 + i]);
    for (i = 0; i < 2; i++) cout[i] = (fmi2ValueReference)atol(argv[11 + i]);
    if (open_fmu(&ctrl, argv[5], argv[6], &args)) return 2;
    for (i = 0; i < 2; i++) pin[i] = (fmi2ValueReference)atol(args[2 + i]);
    for (i = 0; i < 4; i++) pout[i] = (fmi2ValueReference)atol(args[4 + i]);
    { char **pargs = args + 8; if (open_fmu(&plant, args[0], args[1], &pargs)) return 3; }
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (k = 0; k < steps; k++) {
        double t = (double)k * h;
        cv[2] = y[0]; cv[3] = y[1];
        if (ctrl.set(ctrl.c, cin, 4, cv) || ctrl.get(ctrl.c, cout, 2, u) || plant.set(plant.c, pin, 2, u)
            || ctrl.step(ctrl.c, t, h, fmi2True) || plant.step(plant.c, t, h, fmi2True) || plant.get(plant.c, pout, 4, y))
            return 4;
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.6f\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / 1e3 / (double)steps);
    return 0;
}
"""
PAPER_CONTROLLER = "PID"
PAPER_PORTS = {"controller": ("r1", "r2", "y1", "y2", "u1", "u2"), "plant": ("u1", "u2", "y1", "y2", "phi", "gamma")}


def paper_loop() -> dict:
    """From scenarios/paper.toml: h, the step_phi reference values (r1, r2) and the plant's parameters."""
    import tomllib

    scenario = tomllib.loads((ROOT / "scenarios" / "paper.toml").read_text())
    references = scenario["references"]["step_phi"]
    r1, r2 = (references[f"controller.r{i}"] for i in (1, 2))
    assert r1["kind"] == "step" and r1["time"] == 0.0 and r2["kind"] == "constant", "step_phi changed"
    return {"h": scenario["simulation"]["step_size"], "r": (float(r1["amplitude"]), float(r2["value"])),
            "parameters": scenario["fmus"]["plant"]["parameters"]}


def paper_c_us(steps: int) -> float:
    """The paper loop's 7 FMI calls per step in the C driver [us/step]."""
    import zipfile

    from fmibuild.native import c_compiler
    from orchestrator.cosim.fmu_files import read_fmu_info

    loop = paper_loop()
    with tempfile.TemporaryDirectory() as tmp:
        args = [str(steps), repr(loop["h"]), *map(repr, loop["r"])]
        for role, name in (("controller", PAPER_CONTROLLER), ("plant", "DiamondRobot")):
            info = read_fmu_info(FMUS / f"{name}.fmu")
            with zipfile.ZipFile(FMUS / f"{name}.fmu") as archive:
                archive.extractall(f"{tmp}/{name}")
            args += [f"{tmp}/{name}/binaries/linux64/{name}.so", info.guid,
                     *(str(info.variable(v).value_reference) for v in PAPER_PORTS[role])]
            for key, value in (loop["parameters"] if role == "plant" else {}).items():
                variable = info.variable(key)
                args.append(f"{'r' if variable.type == 'Real' else 'i'}{variable.value_reference}={float(value)!r}")
            args.append("--")
        (Path(tmp) / "paper.c").write_text(PAPER_DRIVER)
        subprocess.run([c_compiler(), "-O2", "-I", f"{tmp}/DiamondRobot/sources", "-o", f"{tmp}/paper", f"{tmp}/paper.c",
                        "-ldl"], check=True)
        out = subprocess.run([f"{tmp}/paper", *args], check=True, capture_output=True, text=True)
    return float(out.stdout)


def paper_cffi_us(steps: int) -> float:
    """The same 7 calls per step through the master's binding (Fmi2Instance's bound calls) [us/step]."""
    import numpy as np

    from orchestrator.cosim.fmi2_cffi import Fmi2Instance, RealBuffer, callback_functions, ffi
    from orchestrator.cosim.fmu_files import extract_fmu

    loop, values, calls, opened = paper_loop(), np.zeros(12), {}, []
    try:
        for offset, (role, name) in zip((0, 6), (("controller", PAPER_CONTROLLER), ("plant", "DiamondRobot")), strict=False):
            info, folder = extract_fmu(FMUS / f"{name}.fmu")
            inst = Fmi2Instance(role, info, folder)
            inst.instantiate(callback_functions())
            opened.append(inst)
            for key, value in (loop["parameters"] if role == "plant" else {}).items():
                inst.set_parameter(info.variable(key), value)
            inst.call("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0)
            inst.call("fmi2EnterInitializationMode")
            inst.call("fmi2ExitInitializationMode")
            refs = [info.variable(v).value_reference for v in PAPER_PORTS[role]]
            n_in = 4 if role == "controller" else 2
            calls[role] = (inst.bound_set_real(RealBuffer(refs[:n_in], values, offset)),
                           inst.bound_get_real(RealBuffer(refs[n_in:], values, offset + n_in)), inst.bound_do_step())
        (cset, cget, cstep), (pset, pget, pstep) = calls["controller"], calls["plant"]
        values[0:2] = loop["r"]
        flat, h = ffi.from_buffer("double[]", values), loop["h"]  # element copies as the master makes them
        started = time.perf_counter()
        for k in range(steps):  # values: controller r1 r2 y1 y2 u1 u2 | plant u1 u2 y1 y2 phi gamma
            t = k * h
            flat[2] = flat[8]
            flat[3] = flat[9]
            if cset() or cget():
                raise SystemExit("paper loop: a controller call failed")
            flat[6] = flat[4]
            flat[7] = flat[5]
            if pset() or cstep(t, h, 1) or pstep(t, h, 1) or pget():
                raise SystemExit("paper loop: a call failed")
        return (time.perf_counter() - started) / steps * 1e6
    finally:
        for inst in opened:
            inst.release()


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
    from orchestrator.cli.main import main as cli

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
        for a, b in zip(rows["native"], rows["python"], strict=False):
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
    print(f"load average {os.getloadavg()[0]:.2f} before")
    report_loops(args.repeats)
    for name in ("MuReduced", "MuFull"):
        print(f"{name} fmi2DoStep inside the native FMU: {controller_step_us(FMUS / f'{name}.fmu', args.steps):.3f} us")
    c_us = statistics.median(paper_c_us(args.steps) for _ in range(args.repeats))
    cffi_us = statistics.median(paper_cffi_us(args.steps // 10) for _ in range(args.repeats))
    print(f"paper loop ({PAPER_CONTROLLER} + DiamondRobot, 7 FMI calls per step), per step: C driver {c_us:.3f} us "
          f"(the native FMUs), master's cffi binding {cffi_us:.3f} us (binding {cffi_us - c_us:.3f} us)")
    if args.sweep:
        sweep_comparison()
    print(f"load average {os.getloadavg()[0]:.2f} after")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
