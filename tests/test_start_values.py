"""Start values read back exactly: the model description's Real start of every FMU is the value the
slave starts with (pythonfmu writes 16 digits, so math.pi / 2 came out 2 ulps off), and both flavours
of an FMU start from bit-identical values (the native one takes its start table from the model
description). Compared exactly: a start is one decimal string parsed by both sides."""
from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow


def _starts(fmu) -> dict[str, float]:
    from fmpy import read_model_description

    return {v.name: float(v.start) for v in read_model_description(str(fmu)).modelVariables
            if v.type == "Real" and v.start is not None}


def _values_after_instantiation(fmu, names) -> dict[str, float]:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    description = read_model_description(str(fmu))
    refs = {v.name: v.valueReference for v in description.modelVariables}
    slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="starts")
    slave.instantiate()
    try:
        return dict(zip(names, slave.getReal([refs[n] for n in names]), strict=False))
    finally:
        slave.freeInstance()


@pytest.mark.parametrize("name", ["DiamondRobot", "Saturation", "Reference", "MuReduced", "PID"])
def test_both_flavours_start_from_the_model_description_s_exact_values(both_flavours, name):
    python, native = both_flavours["python"][name], both_flavours["native"][name]
    starts = _starts(python)
    assert starts == _starts(native)
    names = sorted(starts)
    for fmu in (python, native):
        assert _values_after_instantiation(fmu, names) == starts, fmu


def test_phi0_s_start_is_exactly_pi_over_two(both_flavours):
    import math

    assert _starts(both_flavours["native"]["DiamondRobot"])["phi0"] == math.pi / 2
