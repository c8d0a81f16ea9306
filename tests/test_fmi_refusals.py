"""What FMI forbids, refused by both flavours of every FMU (issue 20 item 6); the table in
docs/interfaces.md ("Calls FMI forbids") is this test's output.

Each call runs on a fresh instance of Saturation, Reference, MuFull, PID and DiamondRobot in both
flavours; the statuses are collected into a markdown table which must equal the one in the docs
(``EYECOSIM_WRITE_TABLES=1`` rewrites it). Where both flavours refuse a step they say the same words.

The step on t_k = k H is accepted although t_{k-1} + H differs from k H in the last bits: the glue
compares within 8 DBL_EPSILON max(|t|, |h|) (`fmibuild.runtime.step_rules.time_tolerance`), and the
rounding of k H and of t_{k-1} + H is at most one half ulp of t each.
"""
from __future__ import annotations

import math
import os
import re
import shutil
from pathlib import Path

import pytest
from fmu_harness import instantiate

DOCS = Path(__file__).resolve().parent.parent / "docs" / "interfaces.md"
BEGIN, END = "<!-- refusals table: tests/test_fmi_refusals.py -->", "<!-- end of refusals table -->"
FMUS = ("Saturation", "Reference", "MuFull", "PID", "DiamondRobot")
STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal"}
BAD_PARAMETER = {"Saturation": ("Real", {"lower1": 1.0, "upper1": -1.0}),
                 "Reference": ("Integer", {"kind": 99}),
                 "MuFull": ("Real", {"u_min1": 1.0, "u_max1": -1.0}),
                 "PID": ("Real", {"u_min1": 1.0, "u_max1": -1.0}),
                 "DiamondRobot": ("Integer", {"substeps": 0})}
H = 0.1


def _steps(*points):
    """Set up at 0, initialize, then fmi2DoStep at each (t, h); the last call is the one judged."""
    def run(slave, refs, name):
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        for t, h in points[:-1]:
            slave.doStep(t, h)
        return lambda: slave.doStep(*points[-1])
    return run


def _setup_nan(slave, refs, name):
    return lambda: slave.setupExperiment(startTime=math.nan)


def _step_before_initialization(slave, refs, name):
    return lambda: slave.doStep(0.0, H)


def _step_after_failed_initialization(slave, refs, name):
    from fmpy.fmi1 import FMICallException

    kind, values = BAD_PARAMETER[name]
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    if name in ("MuFull", "PID"):
        slave.setBoolean([refs["limits_on"]], [True])
    setter = {"Real": slave.setReal, "Integer": slave.setInteger, "String": slave.setString}[kind]
    setter([refs[k] for k in values], list(values.values()))
    with pytest.raises(FMICallException):
        slave.exitInitializationMode()
    return lambda: slave.doStep(0.0, H)


CALLS = {
    "`fmi2SetupExperiment(startTime = NaN)`": _setup_nan,
    "`fmi2DoStep` before initialization": _step_before_initialization,
    "`fmi2DoStep` after a failed initialization": _step_after_failed_initialization,
    "`fmi2DoStep(NaN, H)`": _steps((math.nan, H)),
    "`fmi2DoStep(inf, H)`": _steps((math.inf, H)),
    "`fmi2DoStep(0, 0)`": _steps((0.0, 0.0)),
    "`fmi2DoStep(0, -H)`": _steps((0.0, -H)),
    "`fmi2DoStep(0, NaN)`": _steps((0.0, math.nan)),
    "`fmi2DoStep(0, inf)`": _steps((0.0, math.inf)),
    "`fmi2DoStep(-5, H)` after `fmi2DoStep(0, H)`": _steps((0.0, H), (-5.0, H)),
    "`fmi2DoStep(2H, H)` after `fmi2DoStep(0, H)` (a skipped point)": _steps((0.0, H), (2 * H, H)),
    "`fmi2DoStep(0.5, H)` as the first step (start time 0)": _steps((0.5, H)),
    "`fmi2DoStep(k H, H)`, k = 0 … 9 (t_k = k H, H = 0.1)": _steps(*[(k * H, H) for k in range(10)]),
}


def _judge(fmu, name, prepare) -> tuple[str, str]:
    """(status of the judged call, last_error afterwards)."""
    from fmpy.fmi1 import FMICallException

    slave, refs, _, directory = instantiate(fmu)
    try:
        call = prepare(slave, refs, name)
        try:
            call()
            status = 0
        except FMICallException as exc:
            status = exc.status
        error = ""
        if status != 4:   # pythonfmu answers nothing after fmi2Fatal
            (raw,) = slave.getString([refs["last_error"]])
            error = raw.decode()
        return STATUS[status], error
    finally:
        try:
            slave.freeInstance()
        finally:
            shutil.rmtree(directory, ignore_errors=True)


def _cell(statuses: dict[str, str]) -> str:
    if len(set(statuses.values())) == 1:
        return next(iter(statuses.values()))
    return ", ".join(f"{status} ({name})" for name, status in statuses.items())


@pytest.fixture(scope="module")
def observed(both_flavours):
    table = {}
    for label, prepare in CALLS.items():
        row = {}
        for flavour in ("native", "python"):
            row[flavour] = {name: _judge(both_flavours[flavour][name], name, prepare) for name in FMUS}
        table[label] = row
    return table


def _markdown(observed) -> str:
    lines = ["| call | native | pythonfmu |", "|---|---|---|"]
    for label, row in observed.items():
        cells = [_cell({name: judged[0] for name, judged in row[flavour].items()}) for flavour in ("native", "python")]
        lines.append(f"| {label} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def test_both_flavours_refuse_what_fmi_forbids(observed):
    for label, row in observed.items():
        for name in FMUS:
            native, python = row["native"][name][0], row["python"][name][0]
            if label.startswith("`fmi2DoStep(k H"):
                assert native == python == "fmi2OK", (label, name)
            else:
                assert native != "fmi2OK" and python != "fmi2OK", (label, name, native, python)
            if native == python == "fmi2Discard" and "failed" not in label:
                assert row["native"][name][1] == row["python"][name][1], (label, name)
                assert re.search(r"fmi2DoStep: (currentCommunicationPoint|communicationStepSize) is ",
                                 row["native"][name][1]), row["native"][name][1]


def test_the_refusals_table_in_the_docs_is_this_tests_output(observed):
    text = DOCS.read_text(encoding="utf-8")
    table = _markdown(observed)
    if os.environ.get("EYECOSIM_WRITE_TABLES") == "1":
        before, rest = text.split(BEGIN)
        _, after = rest.split(END)
        DOCS.write_text(f"{before}{BEGIN}\n{table}\n{END}{after}", encoding="utf-8")
        text = DOCS.read_text(encoding="utf-8")
    assert f"{BEGIN}\n{table}\n{END}" in text, table
