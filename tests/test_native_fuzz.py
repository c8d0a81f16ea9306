"""The native FMUs' C under AddressSanitizer and UBSan, fed random and hostile FMI calls (issue 10 item 6).

Each FMU's shipped sources are compiled once more with ``-fsanitize=address,undefined`` (every
finding fatal) into a harness program that makes ≥ 10 000 random calls: set/get of every type with
random value references (including absent ones and 2³²−1) and random lengths, NULL arrays, NULL
strings, NaN, ±inf, ±0, subnormal and huge values; fmi2DoStep with zero, negative, NaN, infinite,
huge and ordinary steps; the state machine driven in and out of order (setup, enter/exit
initialization, terminate, reset, free and instantiate again, with and without a logger, a wrong
GUID, a NULL name, model exchange); for Reference.fmu, valid and mangled tables and every kind. The harness
runs in a subprocess: it must exit 0 with no sanitizer report.
"""
from __future__ import annotations

import os
import subprocess
import zipfile
from xml.etree import ElementTree

import pytest

pytestmark = pytest.mark.slow

CALLS = 10_000

HARNESS = r"""
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

static unsigned long long state = 88172645463325252ULL;
static unsigned rnd(void) { state ^= state << 13; state ^= state >> 7; state ^= state << 17; return (unsigned)(state >> 11); }
static double uniform(double lo, double hi) { return lo + (hi - lo) * (rnd() / 2097152.0 / 1024.0); }
static long logged = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    char buffer[8192];
    va_list args;
    (void)env; (void)status;
    va_start(args, message);
    vsnprintf(buffer, sizeof buffer, message, args);
    va_end(args);
    if (name == NULL || category == NULL) abort();
    logged += (long)strlen(buffer) > 0;
}

static double value(void) {
    static const double special[] = {0.0, -0.0, 1.0, -1.0, 1e-3, 5e-324, 2.2250738585072014e-308, 1e308, -1e308,
                                     1e30, -1e30, 3.141592653589793, 0.5, 1e-12};
    switch (rnd() % 8) {
    case 0: return NAN;
    case 1: return (rnd() & 1) ? INFINITY : -INFINITY;
    case 2: return special[rnd() % (sizeof special / sizeof special[0])];
    case 3: return uniform(-1e6, 1e6);
    default: return uniform(-0.3, 0.3);
    }
}

static double step(void) {
    static const double special[] = {0.0, -1e-3, 1e308, 1e30, 5e-324, 1e-3, 1e-4, 2.5e-3, 1e-3, 1e-3};
    switch (rnd() % 6) {
    case 0: return NAN;
    case 1: return (rnd() & 1) ? INFINITY : -INFINITY;
    case 2: return special[rnd() % (sizeof special / sizeof special[0])];
    default: return uniform(0.0, 5e-3);
    }
}

static const char *const SIGNALS[] = {   /* Reference.fmu's tables (times, values) and what is not one */
    "0.1 0.2 0.35", "0.1 -0.1 0.05", "0 0.1 0.3", "0.0\t0.2\r\n-0.1", "", " ", "0.3 0.1", "1", "1e999 -1e999",
    "4.9406564584124654e-324 2.2250738585072014e-308", "0,5", "1_0", "inf nan", "0x1p3", ".", "-", "1e", "+.5e-3",
    "1.797693134862315807937289714053e308",
    "2.4703282292062327208828439643411068618252990130716238221279284125033775363510437593264991818081799618989828234772285265448189",
    "\xc3\xa9 \xe2\x80\x93 \xff", "{\"kind\": \"constant\", \"params\": {\"value\": 0.3}}",
};

static char mangled[512];
static const char *signal_text(void) {
    const char *base = SIGNALS[rnd() % (sizeof SIGNALS / sizeof SIGNALS[0])];
    size_t n = strlen(base), i;
    if (rnd() % 2) return base;
    memcpy(mangled, base, n + 1);
    for (i = 0; n && i < 1 + rnd() % 4; i++) mangled[rnd() % n] = (char)(32 + rnd() % 95);
    if (n && rnd() % 3 == 0) mangled[rnd() % n] = '\0';
    return mangled;
}

int main(int argc, char **argv) {
    const char *guid = argv[1];
    long calls = atol(argv[2]), i;
    fmi2CallbackFunctions with_logger = {logger, calloc, free, NULL, NULL};
    fmi2CallbackFunctions without_logger = {NULL, NULL, NULL, NULL, NULL};
    fmi2Component c;
    fmi2ValueReference refs[64];
    fmi2Real reals[64];
    fmi2Integer ints[64];
    fmi2Boolean bools[64];
    fmi2String strings[64];
    const char *categories[2] = {"logAll", NULL};
    if (argc < 3) return 2;
    state ^= (unsigned long long)atol(argv[3]);
    if (fmi2Instantiate(NULL, fmi2CoSimulation, guid, NULL, &with_logger, 0, 0) != NULL) return 3;
    if (fmi2Instantiate("", fmi2CoSimulation, guid, NULL, &with_logger, 0, 0) != NULL) return 3;
    if (fmi2Instantiate("x", fmi2CoSimulation, "{wrong}", NULL, &with_logger, 0, 0) != NULL) return 3;
    if (fmi2Instantiate("x", fmi2CoSimulation, NULL, NULL, &without_logger, 0, 0) != NULL) return 3;
    c = fmi2Instantiate("x", fmi2ModelExchange, guid, NULL, &with_logger, 0, 0);
    if ((c != NULL) != (argc > 4 && strcmp(argv[4], "me") == 0)) return 3;   /* only an FMU with ME */
    fmi2FreeInstance(c);
    if (fmi2Instantiate("x", fmi2CoSimulation, guid, NULL, NULL, 0, 0) != NULL) return 3;
    fmi2FreeInstance(NULL);
    if (fmi2DoStep(NULL, 0.0, 1e-3, 0) != fmi2Error || fmi2GetReal(NULL, refs, 0, reals) != fmi2Error) return 4;
    c = fmi2Instantiate("fuzz", fmi2CoSimulation, guid, NULL, &with_logger, 0, 1);
    if (c == NULL) return 5;
    for (i = 0; i < calls; i++) {
        size_t n = rnd() % 9, k;
        const fmi2ValueReference *vr = refs;
        unsigned op = rnd() % 16;
        for (k = 0; k < 64; k++) {
            refs[k] = (rnd() % 50 == 0) ? 0xFFFFFFFFu : rnd() % 72;
            reals[k] = value();
            ints[k] = (int)(rnd() % 11) - 2;   /* Reference's kinds 1..7 and beyond */
            bools[k] = (int)(rnd() % 3);
            strings[k] = (rnd() % 20 == 0) ? NULL : signal_text();
        }
        if (rnd() % 25 == 0) vr = NULL;
        switch (op) {
        case 0: case 1: fmi2SetReal(c, vr, n, rnd() % 25 ? reals : NULL); break;
        case 2: case 3: fmi2GetReal(c, vr, n, rnd() % 25 ? reals : NULL); break;
        case 4: fmi2SetInteger(c, vr, n, ints); fmi2GetInteger(c, vr, n, ints); break;
        case 5: fmi2SetBoolean(c, vr, n, bools); fmi2GetBoolean(c, vr, n, bools); break;
        case 6: fmi2SetString(c, vr, n, strings); break;
        case 7: if (fmi2GetString(c, vr, n, strings) == fmi2OK) for (k = 0; k < n; k++) if (strings[k] == NULL) return 6; break;
        case 8: case 9: case 10: fmi2DoStep(c, value(), step(), rnd() & 1); break;
        case 11:
            fmi2SetupExperiment(c, rnd() & 1, value(), (rnd() & 1) ? value() : 0.0, rnd() & 1, value());
            fmi2EnterInitializationMode(c);
            fmi2ExitInitializationMode(c);
            break;
        case 12:
            switch (rnd() % 6) {
            case 0: fmi2Terminate(c); break;
            case 1: fmi2Reset(c); break;
            case 2: fmi2EnterInitializationMode(c); break;
            case 3: fmi2ExitInitializationMode(c); break;
            case 4: fmi2SetDebugLogging(c, rnd() & 1, rnd() % 3, (rnd() & 1) ? categories : NULL); break;
            default: fmi2SetupExperiment(c, 0, 0.0, value(), 0, 0.0); break;
            }
            break;
        case 13:
            if (rnd() % 8 == 0) {
                fmi2FreeInstance(c);
                c = fmi2Instantiate("fuzz again", fmi2CoSimulation, guid, NULL,
                                    (rnd() & 1) ? &with_logger : &without_logger, 0, 0);
                if (c == NULL) return 7;
            }
            break;
        case 14: {   /* FMU state: saved, serialized, mangled (flipped, truncated, resized, random), restored */
            fmi2FMUstate s = NULL, d = NULL;
            size_t size = 0, k;
            if (fmi2GetFMUstate(c, &s) == fmi2OK && fmi2SerializedFMUstateSize(c, s, &size) == fmi2OK) {
                size_t given = size;
                char *bytes = (char *)malloc(size + 16);
                if (bytes == NULL) return 8;
                memset(bytes + size, 0, 16);
                if (fmi2SerializeFMUstate(c, s, bytes, size) != fmi2OK) return 9;
                switch (rnd() % 5) {
                case 0: break;                                              /* intact */
                case 1: bytes[rnd() % size] ^= (char)(1 + rnd() % 255); break;
                case 2: given = rnd() % size; break;                        /* truncated */
                case 3: given = size + 1 + rnd() % 16; break;               /* resized */
                default: for (k = 0; k < size; k++) bytes[k] = (char)rnd(); break;
                }
                if (fmi2DeSerializeFMUstate(c, bytes, given, &d) == fmi2OK) {
                    fmi2SetFMUstate(c, d);
                    fmi2FreeFMUstate(c, &d);
                }
                free(bytes);
            }
            if (rnd() & 1) fmi2SetFMUstate(c, s);
            if (rnd() & 1) fmi2GetFMUstate(c, &s);   /* into the same state */
            fmi2FreeFMUstate(c, &s);
            fmi2SetFMUstate(c, NULL);
            fmi2CancelStep(c);
            fmi2GetRealOutputDerivatives(c, vr, n, ints, reals);
            break;
        }
        default: {
            fmi2Status status;
            fmi2GetStatus(c, fmi2DoStepStatus, &status);
            fmi2GetReal(c, refs, 64, reals);   /* a long request */
            break;
        }
        }
    }
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    printf("ok %ld calls, %ld log messages\n", calls, logged);
    return 0;
}
"""

FMUS = ("Saturation", "Reference", "MuFull", "PID", "DiamondRobot")


@pytest.mark.parametrize("name", FMUS)
def test_fuzzed_fmi_calls_under_sanitizers(both_flavours, name, tmp_path):
    from fmibuild.native import c_compiler

    compiler = c_compiler()
    fmu = both_flavours["native"][name]
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(tmp_path)
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    sources = tmp_path / "sources"
    (sources / "fuzz_harness.c").write_text(HARNESS)
    c_files = [sources / f.get("name") for f in root.find("CoSimulation").iter("File")] + [sources / "fuzz_harness.c"]
    program = tmp_path / "fuzz"
    compiled = subprocess.run(
        [compiler, "-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off",
         "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer",
         "-I", str(sources), "-o", str(program), *map(str, c_files), "-lm"], capture_output=True, text=True)
    if compiled.returncode != 0 and "sanitizer" in compiled.stderr and "cannot find" in compiled.stderr:
        pytest.skip(f"the compiler has no sanitizer runtime: {compiled.stderr.strip()[:200]}")
    assert compiled.returncode == 0, compiled.stderr
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:halt_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    me = "me" if root.find("ModelExchange") is not None else "cs"
    result = subprocess.run([str(program), root.get("guid"), str(CALLS), str(len(name)), me], capture_output=True,
                            text=True, timeout=300, env=env)
    report = result.stdout + result.stderr
    assert result.returncode == 0, report[-4000:]
    assert "runtime error" not in report and "Sanitizer" not in report, report[-4000:]
    assert result.stdout.startswith(f"ok {CALLS} calls")
    assert int(result.stdout.split()[3]) > 100  # errors were reported through the logger
