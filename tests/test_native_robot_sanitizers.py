"""The generated robot C (`plant_fmu.native`) on its own under AddressSanitizer and UBSan: a seeded
fuzz loop of robot_initialize / robot_do_step / robot_outputs calls (moved out of
test_native_robot.py, which compares the C with the Python `Plant`)."""
from __future__ import annotations

import shutil
import subprocess

import pytest

from fmibuild.native import compile_flags
from plant_fmu.native import write_robot_sources

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler (gcc)")

FUZZ_DRIVER = r"""
#include "diamond_robot.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static unsigned long long rng = 88172645463325252ULL;
static unsigned long long next(void) { rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17; return rng; }
static double uniform(void) { return (double)(next() >> 11) * (1.0 / 9007199254740992.0); }
static double wild(double typical)
{
    double x;
    unsigned long long bits;
    switch (next() % 9) {
    case 0: return NAN;
    case 1: return (next() & 1) ? INFINITY : -INFINITY;
    case 2: return 0.0;
    case 3: return -typical;
    case 4: return 1e300 * (uniform() - 0.5);
    case 5: bits = next(); memcpy(&x, &bits, sizeof x); return x;
    default: return typical * (0.5 + uniform());
    }
}

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 10000, i, counts[3] = {0, 0, 0};
    RobotModel *m = calloc(1, sizeof *m);
    double real[ROBOT_N_REAL_PARAMS], inputs[ROBOT_N_INPUTS], outputs[ROBOT_N_OUTPUTS];
    int ints[ROBOT_N_INT_PARAMS], bools[ROBOT_N_BOOL_PARAMS], k, code;
    if (m == NULL) return 3;
    for (i = 0; i < n; i++) {
        unsigned long long action = next() % 16;
        size_t len = (size_t)(next() % 300);
        char *msg = len > 0 ? malloc(len) : NULL;   /* exactly msg_len bytes: ASan sees any overrun */
        if (len > 0 && msg == NULL) return 3;
        if (action == 0) {
            /* the defaults varied by +-20 %, then half of the time one parameter made wild */
            for (k = 0; k < ROBOT_N_REAL_PARAMS; k++)
                real[k] = robot_real_param_defaults[k] * (0.8 + 0.4 * uniform());
            for (k = 0; k < ROBOT_N_INT_PARAMS; k++)
                ints[k] = robot_int_param_defaults[k] + (int)(next() % 2);
            for (k = 0; k < ROBOT_N_BOOL_PARAMS; k++)
                bools[k] = (int)(next() % 3);
            if (next() % 2 == 0) {
                k = (int)(next() % (ROBOT_N_REAL_PARAMS + ROBOT_N_INT_PARAMS));
                if (k < ROBOT_N_REAL_PARAMS)
                    real[k] = wild(robot_real_param_defaults[k] + 1.0);
                else
                    ints[k - ROBOT_N_REAL_PARAMS] = (int)(next() % 4001) - 2000;
            }
            code = robot_initialize(next() % 50 == 0 ? NULL : m, real, ints, bools, msg, len);
        } else if (action == 1) {
            robot_outputs(m, outputs);
            for (k = 0; k < ROBOT_N_OUTPUTS; k++)
                if (isnan(outputs[k]) && m->initialized) return 4;   /* never NaN after a good init */
            code = 0;
        } else {
            double h = next() % 8 == 0 ? wild(1e-3) : 1e-3;
            for (k = 0; k < ROBOT_N_INPUTS; k++)
                inputs[k] = next() % 20 == 0 ? wild(0.1) : 0.3 * (uniform() - 0.5);
            code = robot_do_step(next() % 100 == 0 ? NULL : m, (double)i * 1e-3, h,
                                 next() % 100 == 0 ? NULL : inputs, msg, len);
        }
        if (action != 1 && len > 0 && memchr(msg, '\0', len) == NULL) return 5;   /* always terminated */
        if (code < 0 || code > 2) return 6;
        counts[code]++;
        free(msg);
    }
    printf("%ld %ld %ld\n", counts[0], counts[1], counts[2]);
    free(m);
    return 0;
}
"""


@pytest.mark.slow
def test_a_fuzz_loop_under_address_and_undefined_behaviour_sanitizers_finds_nothing(tmp_path):
    """≥ 10 000 random initialize / do_step / outputs calls (bad and wild parameters, NaN, ±inf,
    zero, negative and huge steps and inputs, NULL pointers, message buffers of every length
    allocated to exactly msg_len) on the generated C built with -fsanitize=address,undefined and
    float-divide-by-zero (every division Python would refuse is checked before it is made)."""
    sources = [str(p) for p in write_robot_sources(tmp_path) if p.suffix == ".c"]
    driver = tmp_path / "fuzz.c"
    driver.write_text(FUZZ_DRIVER)
    binary = tmp_path / "fuzz"
    flags = [f for f in compile_flags() if f not in ("-fPIC", "-fvisibility=hidden")] + [
        "-g", "-fsanitize=address,undefined,float-divide-by-zero", "-fno-sanitize-recover=all"]
    built = subprocess.run(["gcc", *flags, "-o", str(binary), str(driver), *sources, "-lm"],
                           capture_output=True, text=True, timeout=180)
    if built.returncode != 0 and "sanitize" in built.stderr and "cannot find" in built.stderr:
        pytest.skip(f"the sanitizer runtimes are not installed: {built.stderr.strip()}")
    assert built.returncode == 0, built.stderr
    run = subprocess.run([str(binary), "12000"], capture_output=True, text=True, timeout=600,
                         env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"})
    assert run.returncode == 0 and run.stderr == "", run.stderr[-4000:]
    ok, discard, error = (int(x) for x in run.stdout.split())
    assert ok + discard + error == 12000 and min(ok, discard, error) > 0  # every path was taken
