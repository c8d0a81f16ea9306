"""fmi2Get*Status of the native glue (fmibuild/native/c/eyecosim_fmi.c) per FMI 2.0 sec. 4.2.3.

After a discarded fmi2DoStep a master may ask fmi2GetRealStatus(fmi2LastSuccessfulTime) and
fmi2GetBooleanStatus(fmi2Terminated) (the FMU Compliance Checker does): the native FMU answers
fmi2OK with the end of the last successful step (the start time right after initialization) and
fmi2False (it never asks to stop; the discarded step can be retried). fmi2DoStep is synchronous,
so every other kind (and a kind asked of the wrong function) is fmi2Discard, leaving last_error to
the failure it reports. A NULL value, or a query before initialization or after a failed one, is
fmi2Error with a message naming the function. The calls go straight to the binary (ctypes, through
the functions `fmpy.fmi2.FMU2Slave` loaded) so the status itself is what is asserted.

The times are compared exactly: the FMU stores currentCommunicationPoint + communicationStepSize,
one IEEE-754 addition the test performs on the same doubles, so there is no rounding to allow for.
"""
from __future__ import annotations

import math
from ctypes import byref, c_int

import pytest

from fmu_harness import instantiate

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


def _initialized(fmu, **integers):
    slave, refs, _, _ = instantiate(fmu)
    slave.setupExperiment(startTime=START)
    for name, value in integers.items():
        slave.setInteger([refs[name]], [value])
    slave.enterInitializationMode()
    return slave, refs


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
    slave, refs = _initialized(flavours[flavour])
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


def test_native_never_terminates_itself_and_a_discarded_step_can_be_retried(flavours):
    slave, refs = _initialized(flavours["native"])
    slave.exitInitializationMode()
    types = _value_types()
    assert _query(slave, "GetBooleanStatus", TERMINATED, types["GetBooleanStatus"]) == (OK, 0)
    last_good, failed_at = _step_until_discard(slave, refs)
    (message,) = slave.getString([refs["last_error"]])
    assert b"input u1 = nan" in message
    assert _query(slave, "GetBooleanStatus", TERMINATED, types["GetBooleanStatus"]) == (OK, 0)
    slave.setReal([refs["u1"]], [0.1])
    slave.doStep(failed_at, STEP)  # the retry from the same point succeeds
    assert _query(slave, "GetRealStatus", LAST_SUCCESSFUL_TIME, types["GetRealStatus"]) == (OK, last_good + STEP)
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
def test_native_unavailable_status_kind_is_discarded_and_keeps_last_error(flavours, function, kind, capsys):
    slave, refs = _initialized(flavours["native"])
    slave.exitInitializationMode()
    _step_until_discard(slave, refs)
    (before,) = slave.getString([refs["last_error"]])
    capsys.readouterr()
    status, _ = _query(slave, function, kind, _value_types()[function])
    assert status == DISCARD
    # fmpy's default logger prints "[DISCARD] <message>"
    assert capsys.readouterr().out.startswith(f"[DISCARD] FMU 'DiamondRobot' instance 'instance': fmi2{function}: "
                                              "status kind ")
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
def test_native_status_query_errors(flavours, function, when, expected, capsys):
    from fmpy.fmi1 import FMICallException

    slave, refs = _initialized(flavours["native"], **({"substeps": 0} if when == "failed initialization" else {}))
    if when == "instantiated":
        slave.freeInstance()
        slave, refs, _, _ = instantiate(flavours["native"])
    elif when == "failed initialization":
        with pytest.raises(FMICallException, match="error"):
            slave.exitInitializationMode()
    elif when == "NULL value":
        slave.exitInitializationMode()
    (before,) = slave.getString([refs["last_error"]])
    capsys.readouterr()
    kind = LAST_SUCCESSFUL_TIME if function == "GetRealStatus" else TERMINATED
    if when == "NULL value":
        status = getattr(slave.dll, f"fmi2{function}")(slave.component, kind, None)
    else:
        status, _ = _query(slave, function, kind, _value_types()[function])
    assert status == ERROR
    assert capsys.readouterr().out.startswith(
        f"[ERROR] FMU 'DiamondRobot' instance 'instance': fmi2{function}: {expected}")
    (after,) = slave.getString([refs["last_error"]])
    assert after == before  # logged only: last_error keeps what it reported (the init failure, or none)
    if when == "failed initialization":
        assert b"substeps = 0" in after
    slave.freeInstance()
