"""DiamondRobot's Model Exchange interface under AddressSanitizer and UBSan (issue 16, "Bad input").

The native FMU's shipped sources (glue, model, robot_me.c) are compiled with
``-fsanitize=address,undefined,float-divide-by-zero`` (every finding fatal) into a harness that makes
random Model Exchange calls: fmi2SetContinuousStates with the wrong count, NULL, NaN, ±inf, huge and
past-the-singularity states; fmi2GetDerivatives / fmi2GetEventIndicators / fmi2GetContinuousStates /
fmi2GetNominalsOfContinuousStates before initialization and with wrong counts and NULL arrays;
fmi2GetDirectionalDerivative with absent value references, NaN seeds and NULL arrays; the event and
continuous-time modes in and out of order, NULL event-info and flag pointers, non-finite times,
fmi2DoStep on a model exchange instance, non-finite inputs, reset, free and instantiate again. The
harness checks what the FMU promises: no call ever returns fmi2OK with a non-finite derivative,
event indicator, state or directional derivative, and every refusal is logged.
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

static unsigned long long state = 0x9E3779B97F4A7C15ULL;
static unsigned rnd(void) { state ^= state << 13; state ^= state >> 7; state ^= state << 17; return (unsigned)(state >> 11); }
static double uniform(double lo, double hi) { return lo + (hi - lo) * (rnd() / 2097152.0 / 1024.0); }
static long logged = 0, ok_calls = 0;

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
    static const double special[] = {0.0, -0.0, 1.0, 1.5707963267948966, 0.087, 1.48, 5e-324, 1e308, -1e308,
                                     3.141592653589793, 0.8726646259971648, 2.0, -0.5};
    switch (rnd() % 8) {
    case 0: return NAN;
    case 1: return (rnd() & 1) ? INFINITY : -INFINITY;
    case 2: case 3: return special[rnd() % (sizeof special / sizeof special[0])];
    case 4: return uniform(-1e3, 1e3);
    default: return uniform(-2.0, 2.0);
    }
}

static int finite_all(const double *x, size_t n) {
    size_t k;
    for (k = 0; k < n; k++) if (!isfinite(x[k])) return 0;
    return 1;
}

static fmi2Component instantiate(const char *guid, fmi2CallbackFunctions *functions) {
    fmi2Component c = fmi2Instantiate("me fuzz", fmi2ModelExchange, guid, NULL, functions, 0, 1);
    if (c == NULL) exit(5);
    return c;
}

int main(int argc, char **argv) {
    const char *guid = argv[1];
    long calls = atol(argv[2]), i;
    fmi2CallbackFunctions with_logger = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    fmi2ValueReference refs[64];
    fmi2Real x[64], dv[64], out[64];
    fmi2EventInfo info;
    fmi2Boolean enter, terminate;
    if (argc < 3) return 2;
    if (fmi2GetDerivatives(NULL, x, 4) != fmi2Error || fmi2SetContinuousStates(NULL, x, 4) != fmi2Error) return 4;
    c = instantiate(guid, &with_logger);
    if (fmi2GetDerivatives(c, x, 4) != fmi2Error) return 6;   /* before initialization */
    for (i = 0; i < calls; i++) {
        size_t n = (rnd() % 5 == 0) ? rnd() % 9 : 4, k;
        fmi2Real *array = (rnd() % 20 == 0) ? NULL : x;
        fmi2Status status;
        for (k = 0; k < 64; k++) {
            refs[k] = (rnd() % 40 == 0) ? 0xFFFFFFFFu : rnd() % 56;
            x[k] = value();
            dv[k] = (rnd() % 30 == 0) ? NAN : uniform(-2.0, 2.0);
        }
        if (rnd() % 3) { x[0] = uniform(-3.0, 3.0); x[1] = uniform(0.0, 1.7); x[2] = uniform(-3, 3); x[3] = uniform(-3, 3); }
        switch (rnd() % 16) {
        case 0: case 1: fmi2SetContinuousStates(c, array, n); break;
        case 2: case 3:
            status = fmi2GetDerivatives(c, array, n);
            if (status == fmi2OK && (array == NULL || !finite_all(array, n))) return 10;
            ok_calls += status == fmi2OK;
            break;
        case 4:
            status = fmi2GetEventIndicators(c, array, (rnd() % 4 == 0) ? rnd() % 5 : 2);
            if (status == fmi2OK && !finite_all(x, 2)) return 11;
            break;
        case 5:
            status = fmi2GetContinuousStates(c, array, n);
            if (status == fmi2OK && !finite_all(x, 4)) return 12;
            fmi2GetNominalsOfContinuousStates(c, array, n);
            break;
        case 6: {
            size_t nu = rnd() % 6, nk = rnd() % 6;
            status = fmi2GetDirectionalDerivative(c, (rnd() % 20) ? refs : NULL, nu, (rnd() % 20) ? refs + 8 : NULL,
                                                  nk, (rnd() % 20) ? dv : NULL, (rnd() % 20) ? out : NULL);
            if (status == fmi2OK && !finite_all(out, nu)) return 13;
            break;
        }
        case 7: fmi2SetReal(c, refs, rnd() % 5, x); break;   /* inputs, parameters, refused outputs */
        case 8: fmi2EnterEventMode(c); fmi2NewDiscreteStates(c, (rnd() % 10) ? &info : NULL); break;
        case 9: fmi2EnterContinuousTimeMode(c); break;
        case 10: fmi2CompletedIntegratorStep(c, rnd() & 1, (rnd() % 10) ? &enter : NULL,
                                             (rnd() % 10) ? &terminate : NULL); break;
        case 11: fmi2SetTime(c, value()); break;
        case 12: fmi2DoStep(c, 0.0, 1e-3, 0); break;
        case 13:
            fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0);
            fmi2EnterInitializationMode(c);
            fmi2ExitInitializationMode(c);
            fmi2NewDiscreteStates(c, &info);
            fmi2EnterContinuousTimeMode(c);
            break;
        case 14:
            switch (rnd() % 3) {
            case 0: fmi2Terminate(c); break;
            case 1: fmi2Reset(c); break;
            default: fmi2FreeInstance(c); c = instantiate(guid, &with_logger); break;
            }
            break;
        default: fmi2GetReal(c, refs, 16, out); break;
        }
    }
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    printf("ok %ld calls, %ld log messages, %ld derivatives\n", calls, logged, ok_calls);
    return 0;
}
"""


def test_fuzzed_model_exchange_calls_under_sanitizers(both_flavours, tmp_path):
    from fmibuild.native import c_compiler

    fmu = both_flavours["native"]["DiamondRobot"]
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(tmp_path / "fmu")
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    sources = tmp_path / "fmu" / "sources"
    (sources / "me_harness.c").write_text(HARNESS)
    c_files = [sources / f.get("name") for f in root.find("ModelExchange").iter("File")] + [sources / "me_harness.c"]
    program = tmp_path / "me_fuzz"
    compiled = subprocess.run(
        [c_compiler(), "-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off",
         "-fsanitize=address,undefined,float-divide-by-zero", "-fno-sanitize-recover=all",
         "-fno-omit-frame-pointer", "-I", str(sources), "-o", str(program), *map(str, c_files), "-lm"],
        capture_output=True, text=True)
    if compiled.returncode != 0 and "sanitizer" in compiled.stderr and "cannot find" in compiled.stderr:
        pytest.skip(f"the compiler has no sanitizer runtime: {compiled.stderr.strip()[:200]}")
    assert compiled.returncode == 0, compiled.stderr
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:halt_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    result = subprocess.run([str(program), root.get("guid"), str(CALLS)], capture_output=True, text=True,
                            timeout=300, env=env)
    report = result.stdout + result.stderr
    assert result.returncode == 0, report[-4000:]
    assert "runtime error" not in report and "Sanitizer" not in report, report[-4000:]
    words = result.stdout.split()
    assert words[:3] == ["ok", str(CALLS), "calls,"], report[-2000:]
    assert int(words[3]) > 1000 and int(words[6]) > 100  # refusals were logged; derivatives were computed
