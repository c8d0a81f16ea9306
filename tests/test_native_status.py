"""fmi2Get*Status of the native glue (fmibuild/native/c/eyecosim_fmi.c) per FMI 2.0 sec. 4.2.3.

After a discarded fmi2DoStep a master may ask fmi2GetRealStatus(fmi2LastSuccessfulTime) and
fmi2GetBooleanStatus(fmi2Terminated) (the FMU Compliance Checker does): the native FMU answers
fmi2OK with the end of the last successful step (the start time right after initialization) and
fmi2True while the last step was discarded, as the pythonfmu flavour does (a host that retries only
a non-terminated slave then stops, instead of retrying a deterministic refusal forever); a retry with
other inputs is still accepted and sets it back to fmi2False. fmi2DoStep is synchronous,
so every other kind (and a kind asked of the wrong function) is fmi2Discard. A NULL value, or a
query before initialization or after a failed one, is fmi2Error. Either sends one message naming
the function to the FMI logger and leaves last_error to the failure the host is asking about (the
step's or the initialization's). The calls go straight to the binary (ctypes, through
the functions `fmpy.fmi2.FMU2Slave` loaded) so the status itself is what is asserted.

The times are compared exactly: the FMU stores currentCommunicationPoint + communicationStepSize,
one IEEE-754 addition the test performs on the same doubles, so there is no rounding to allow for.
"""
from __future__ import annotations

import math
from ctypes import byref, c_int

import pytest

pytestmark = pytest.mark.slow

OK, DISCARD, ERROR = 0, 2, 3  # fmi2Status
DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED = 0, 1, 2, 3  # fmi2StatusKind
START, STEP = 0.25, 1e-3


@pytest.fixture(scope="module")
def flavours(tmp_path_factory):
    """{"python": path, "native": path} of DiamondRobot, built from this checkout's glue."""
    from fmibuild.native import c_compiler
    from plant_fmu.build import build_native_plant_fmu, build_plant_fmu

    if c_compiler() is None:
        pytest.skip("no C compiler: the native flavour is not built")
    root = tmp_path_factory.mktemp("status")
    (root / "python").mkdir()
    python = build_plant_fmu(root / "python")
    return {"python": python, "native": build_native_plant_fmu(python, root)}


def _query(slave, function: str, kind: int, value_type):
    """(status, value) of fmi2<function>(component, kind, &value) called on the binary."""
    value = value_type()
    status = getattr(slave.dll, f"fmi2{function}")(slave.component, kind, byref(value))
    return status, value.value


_RECORDING: dict[str, object] = {"log": None, "callbacks": None}


def _record(env, name, status, category, message) -> None:
    log = _RECORDING["log"]
    if log is not None:
        log.append((status, message.decode()))


def _logging_instance(fmu):
    """(FMU2Slave instantiated, {name: valueReference}, [(status, message)] its logger receives).

    fmpy's logger proxy (which formats the FMU's "%s", message) keeps one logger per process, and every
    later FMU2Slave of the process (default callbacks too) calls it: so it is installed once, for the
    life of the process (a per-instance logger would dangle once its instance is gone, and the next
    FMU's message in another test file would call freed memory), and records into this instance's list."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy

    log: list[tuple[int, str]] = []
    if _RECORDING["callbacks"] is None:
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(_record)
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        addLoggerProxy(byref(callbacks))
        _RECORDING["callbacks"] = callbacks
    _RECORDING["log"] = log
    callbacks = _RECORDING["callbacks"]
    description = read_model_description(str(fmu))
    slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="instance")
    slave.instantiate(callbacks=callbacks)
    return slave, {v.name: v.valueReference for v in description.modelVariables}, log


def _initialized(fmu, **integers):
    slave, refs, log = _logging_instance(fmu)
    slave.setupExperiment(startTime=START)
    for name, value in integers.items():
        slave.setInteger([refs[name]], [value])
    slave.enterInitializationMode()
    return slave, refs, log


def _value_types():
    from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2String

    return {"GetStatus": c_int, "GetRealStatus": fmi2Real, "GetIntegerStatus": fmi2Integer,
            "GetBooleanStatus": fmi2Boolean, "GetStringStatus": fmi2String}


def _step_until_discard(slave, refs, steps: int = 3) -> tuple[float, float]:
    """Take `steps` good steps from START (checking the time after each), then one with u1 = NaN
    that is discarded; (last good time, time of the failed step) - the same number."""
    from fmpy.fmi1 import FMICallException

    t = START
    for _ in range(steps):
        slave.doStep(t, STEP)
        t = t + STEP
        status, value = _query(slave, "GetRealStatus", LAST_SUCCESSFUL_TIME, _value_types()["GetRealStatus"])
        assert (status, value) == (OK, t)
    slave.setReal([refs["u1"]], [math.nan])
    with pytest.raises(FMICallException, match="discard"):
        slave.doStep(t, STEP)
    return t, t


@pytest.mark.parametrize("flavour", ["native", "python"])
def test_last_successful_time_is_the_start_then_the_end_of_the_last_good_step(flavours, flavour):
    slave, refs, log = _initialized(flavours[flavour])
    slave.exitInitializationMode()
    types = _value_types()
    status, initial = _query(slave, "GetRealStatus", LAST_SUCCESSFUL_TIME, types["GetRealStatus"])
    # pythonfmu 0.7.0 answers NaN before the first step (docs/interop.md, native section)
    assert (status, initial) == (OK, START) if flavour == "native" else status == OK and math.isnan(initial)
    last_good, _ = _step_until_discard(slave, refs)
    assert _query(slave, "GetRealStatus", LAST_SUCCESSFUL_TIME, types["GetRealStatus"]) == (OK, last_good)
    slave.terminate()
    assert _query(slave, "GetRealStatus", LAST_SUCCESSFUL_TIME, types["GetRealStatus"]) == (OK, last_good)
    slave.freeInstance()


@pytest.mark.parametrize("flavour", ["native", "python"])
def test_a_discarded_step_asks_to_terminate_and_can_still_be_retried(flavours, flavour):
    slave, refs, log = _initialized(flavours[flavour])
    slave.exitInitializationMode()
    types = _value_types()
    assert _query(slave, "GetBooleanStatus", TERMINATED, types["GetBooleanStatus"]) == (OK, 0)
    last_good, failed_at = _step_until_discard(slave, refs)
    (message,) = slave.getString([refs["last_error"]])
    assert b"input u1 = nan" in message
    assert _query(slave, "GetBooleanStatus", TERMINATED, types["GetBooleanStatus"]) == (OK, 1)
    slave.setReal([refs["u1"]], [0.1])
    slave.doStep(failed_at, STEP)  # the retry from the same point succeeds
    assert _query(slave, "GetRealStatus", LAST_SUCCESSFUL_TIME, types["GetRealStatus"]) == (OK, last_good + STEP)
    # the native flavour withdraws the request after a good step; pythonfmu 0.7.0 keeps answering fmi2True
    expected = 0 if flavour == "native" else 1
    assert _query(slave, "GetBooleanStatus", TERMINATED, types["GetBooleanStatus"]) == (OK, expected)
    slave.freeInstance()


# (function, kind): status kinds a synchronous slave cannot give, or asked of the wrong function
UNAVAILABLE = [
    ("GetStatus", DO_STEP_STATUS), ("GetStatus", LAST_SUCCESSFUL_TIME), ("GetStatus", TERMINATED),
    ("GetStringStatus", PENDING_STATUS), ("GetStringStatus", LAST_SUCCESSFUL_TIME),
    ("GetRealStatus", DO_STEP_STATUS), ("GetRealStatus", TERMINATED),
    ("GetBooleanStatus", LAST_SUCCESSFUL_TIME), ("GetBooleanStatus", PENDING_STATUS),
    ("GetIntegerStatus", LAST_SUCCESSFUL_TIME), ("GetIntegerStatus", TERMINATED),
    ("GetRealStatus", 7), ("GetBooleanStatus", -1),
]


@pytest.mark.parametrize("function, kind", UNAVAILABLE)
def test_native_unavailable_status_kind_is_discarded_and_keeps_last_error(flavours, function, kind):
    slave, refs, log = _initialized(flavours["native"])
    slave.exitInitializationMode()
    _step_until_discard(slave, refs)
    (before,) = slave.getString([refs["last_error"]])
    del log[:]
    status, _ = _query(slave, function, kind, _value_types()[function])
    assert status == DISCARD
    [(logged, message)] = log
    assert logged == DISCARD
    assert message.startswith(f"FMU 'DiamondRobot' instance 'instance': fmi2{function}: status kind ")
    (after,) = slave.getString([refs["last_error"]])
    assert after == before and b"input u1 = nan" in after  # the step's failure is still reported
    slave.freeInstance()


@pytest.mark.parametrize("function", sorted(_value_types()))
@pytest.mark.parametrize("when, expected", [
    ("instantiated", "called in state instantiated; expected step complete or terminated"),
    ("initialization", "called in state initialization mode; expected step complete or terminated"),
    ("failed initialization", "called in state failed initialization; expected step complete or terminated"),
    ("NULL value", "value is NULL; expected a pointer to receive the status"),
])
def test_native_status_query_errors(flavours, function, when, expected):
    from fmpy.fmi1 import FMICallException

    slave, refs, log = _initialized(flavours["native"], **({"substeps": 0} if when == "failed initialization" else {}))
    if when == "instantiated":
        slave.freeInstance()
        slave, refs, log = _logging_instance(flavours["native"])
    elif when == "failed initialization":
        with pytest.raises(FMICallException, match="error"):
            slave.exitInitializationMode()
    elif when == "NULL value":
        slave.exitInitializationMode()
    (before,) = slave.getString([refs["last_error"]])
    del log[:]
    kind = LAST_SUCCESSFUL_TIME if function == "GetRealStatus" else TERMINATED
    if when == "NULL value":
        status = getattr(slave.dll, f"fmi2{function}")(slave.component, kind, None)
    else:
        status, _ = _query(slave, function, kind, _value_types()[function])
    assert status == ERROR
    [(logged, message)] = log
    assert logged == ERROR
    assert message.startswith(f"FMU 'DiamondRobot' instance 'instance': fmi2{function}: {expected}")
    (after,) = slave.getString([refs["last_error"]])
    assert after == before  # logged only: last_error keeps what it reported (the init failure, or none)
    if when == "failed initialization":
        assert b"substeps = 0" in after
    slave.freeInstance()


SANITIZED_HARNESS = r"""
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

static long logged = 0;
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    char text[2048];
    va_list args;
    (void)env; (void)name; (void)status; (void)category;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    logged++;
}

/* Every query, kind and pointer (NULL or not) on c; returns the number of fmi2OK answers. */
static int query_all(fmi2Component c) {
    static const int kinds[] = {-1, 0, 1, 2, 3, 4, 2147483647};
    int k, ok = 0;
    for (k = 0; k < (int)(sizeof kinds / sizeof kinds[0]); k++) {
        fmi2StatusKind s = (fmi2StatusKind)kinds[k];
        fmi2Status status; fmi2Real real; fmi2Integer integer; fmi2Boolean boolean; fmi2String string = NULL;
        ok += fmi2GetStatus(c, s, &status) == fmi2OK;
        ok += fmi2GetRealStatus(c, s, &real) == fmi2OK;
        ok += fmi2GetIntegerStatus(c, s, &integer) == fmi2OK;
        ok += fmi2GetBooleanStatus(c, s, &boolean) == fmi2OK;
        ok += fmi2GetStringStatus(c, s, &string) == fmi2OK;
        if (fmi2GetStatus(c, s, NULL) != fmi2Error || fmi2GetRealStatus(c, s, NULL) != fmi2Error ||
            fmi2GetIntegerStatus(c, s, NULL) != fmi2Error || fmi2GetBooleanStatus(c, s, NULL) != fmi2Error ||
            fmi2GetStringStatus(c, s, NULL) != fmi2Error) return -1000;
    }
    return ok;
}

int main(int argc, char **argv) {
    fmi2CallbackFunctions with_logger = {logger, NULL, NULL, NULL, NULL};
    fmi2CallbackFunctions without_logger = {NULL, NULL, NULL, NULL, NULL};
    const fmi2ValueReference u1 = 0, substeps = (fmi2ValueReference)atoi(argv[2]);
    const fmi2Real nan_value = 0.0 / 0.0;
    const fmi2Integer zero = 0;
    int round, answers[7];
    (void)argc;
    if (query_all(NULL) != 0) return 2;
    for (round = 0; round < 2; round++) {
        fmi2Component c = fmi2Instantiate("status", fmi2CoSimulation, argv[1], NULL,
                                          round ? &without_logger : &with_logger, 0, 0);
        if (c == NULL) return 3;
        answers[0] = query_all(c);                                  /* instantiated */
        fmi2SetupExperiment(c, 0, 0.0, 0.25, 0, 0.0);
        fmi2EnterInitializationMode(c);
        answers[1] = query_all(c);                                  /* initialization mode */
        fmi2ExitInitializationMode(c);
        answers[2] = query_all(c);                                  /* step complete */
        fmi2DoStep(c, 0.25, 1e-3, fmi2True);
        fmi2SetReal(c, &u1, 1, &nan_value);
        if (fmi2DoStep(c, 0.251, 1e-3, fmi2True) != fmi2Discard) return 4;
        answers[3] = query_all(c);                                  /* after a discard */
        fmi2Terminate(c);
        answers[4] = query_all(c);                                  /* terminated */
        fmi2Reset(c);
        answers[5] = query_all(c);                                  /* reset: instantiated */
        fmi2SetInteger(c, &substeps, 1, &zero);
        fmi2EnterInitializationMode(c);
        fmi2ExitInitializationMode(c);
        answers[6] = query_all(c);                                  /* failed initialization */
        fmi2FreeInstance(c);
        printf("%d %d %d %d %d %d %d\n", answers[0], answers[1], answers[2], answers[3], answers[4],
               answers[5], answers[6]);
    }
    printf("logged %ld\n", logged);
    return 0;
}
"""


def test_native_status_queries_under_sanitizers(flavours, tmp_path):
    """Every query x kind (valid, out of range) x value pointer (NULL or not) in every state, with
    and without a logger, compiled with the shipped sources under ASan + UBSan: no finding, exactly
    the two answerable queries are fmi2OK once initialized (and never before or after a failed
    initialization), every NULL value is fmi2Error, and the round without a logger (NULL) is as safe."""
    import os
    import subprocess
    import zipfile
    from xml.etree import ElementTree

    from fmibuild.native import c_compiler

    with zipfile.ZipFile(flavours["native"]) as archive:
        archive.extractall(tmp_path)
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    substeps = next(v.get("valueReference") for v in root.iter("ScalarVariable") if v.get("name") == "substeps")
    sources = tmp_path / "sources"
    (sources / "status_harness.c").write_text(SANITIZED_HARNESS)
    c_files = [sources / f.get("name") for f in root.find("CoSimulation").iter("File")] + [sources / "status_harness.c"]
    program = tmp_path / "status"
    compiled = subprocess.run(
        [c_compiler(), "-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off",
         "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer",
         "-I", str(sources), "-o", str(program), *map(str, c_files), "-lm"], capture_output=True, text=True)
    if compiled.returncode != 0 and "sanitizer" in compiled.stderr and "cannot find" in compiled.stderr:
        pytest.skip(f"the compiler has no sanitizer runtime: {compiled.stderr.strip()[:200]}")
    assert compiled.returncode == 0, compiled.stderr
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    result = subprocess.run([str(program), root.get("guid"), substeps], capture_output=True, text=True,
                            timeout=120, env=env)
    report = result.stdout + result.stderr
    assert result.returncode == 0, report[-4000:]
    assert "runtime error" not in report and "Sanitizer" not in report, report[-4000:]
    # states: instantiated, initialization, step complete, after discard, terminated, reset, failed init
    with_logger, without_logger, logged = result.stdout.splitlines()
    assert with_logger == without_logger == "0 0 2 2 2 0 0"
    assert int(logged.split()[1]) > 0
