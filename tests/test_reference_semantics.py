"""One reference semantics (issue 19 item 1, issue 20 item 6): the master's reference blocks and both
flavours of Reference.fmu give the same double at every sample, and bad parameters fail
fmi2ExitInitializationMode in both flavours with the same message naming the parameter.

Same value, bit for bit: the master and the pythonfmu flavour run the same code
(`orchestrator.cosim.reference_formulas`), the native flavour its C twin with the same IEEE-754
operations in the same order (compiled with -ffp-contract=off against the libm Python uses), on the
same grid t_k = t0 + k h. A master block drives a Saturation.fmu input (recorded as that input), a
Reference.fmu instance of the same reference outputs r, both in one run.
"""
from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmu_harness import instantiate

from orchestrator.cosim.config import FmuInstance, ReferenceConfig, RunConfig
from orchestrator.cosim.master import simulate
from orchestrator.cosim.signals import make_signal
from orchestrator.reference_fmu.parameters import fmu_parameters

DISCARD, ERROR = 2, 3  # fmi2Status

SIGNALS = [
    ("constant", {"value": 0.3}),
    ("step", {"amplitude": 1.0, "time": 0.34}),
    ("step", {"amplitude": -0.1, "time": 0.3, "initial": 0.02}),
    ("multistep", {"times": [0.15, 0.2, 0.34, 0.41], "values": [0.1, -0.1, 0.05, 0.2], "initial": 0.01}),
    ("sine", {"amplitude": 0.05, "frequency_hz": 2.5, "phase_deg": 30.0, "offset": 0.01}),
    ("ramp", {"slope": 0.4, "start_time": 0.13, "stop_time": 0.3, "initial": 0.02}),
    ("ramp", {"slope": -0.7, "start_time": 0.2}),
    ("cone", {"channel": "phi", "half_angle_deg": 10.0, "period": 0.4, "ramp_time": 0.1}),
    ("cone", {"channel": "gamma", "half_angle_deg": 12.0, "period": 0.3, "phase_deg": 45.0, "deviation": False}),
    ("csv", {"column": "x", "times": [0.1, 0.17, 0.3, 0.34], "values": [0.0, 0.2, -0.1, 0.4]}),
]
GRIDS = [(0.1, 1e-3), (0.037, 7e-4), (0.0, 3e-3), (0.21, 1.3e-3)]  # start times and steps, none a power of two


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from controller_fmu.fmu_build import build_saturation_fmu
    from fmibuild.native import c_compiler
    from orchestrator.reference_fmu.build import build_native_reference_fmu, build_reference_fmu

    folder = tmp_path_factory.mktemp("reference_semantics")
    python = build_reference_fmu(folder / "python")
    built = {"python": python, "Saturation": build_saturation_fmu(folder / "python")}
    if c_compiler() is not None:
        built["native"] = build_native_reference_fmu(python, folder / "native")
    return built


def _flavours(fmus):
    return [name for name in ("python", "native") if name in fmus]


def _run(fmus, flavour, start, h, steps=None):
    """One run: every reference as a master block into a Saturation input and as a Reference.fmu instance."""
    instances, connections, references = [], [], []
    for index, (kind, params) in enumerate(SIGNALS):
        reference = ReferenceConfig((f"sat{index}", "in1"), kind, params)
        instances += [FmuInstance(f"sat{index}", str(fmus["Saturation"]), {"lower1": -10.0, "upper1": 10.0}),
                      FmuInstance(f"ref{index}", str(fmus[flavour]), fmu_parameters(reference))]
        references.append(reference)
    record = tuple((name, variable) for index in range(len(SIGNALS))
                   for name, variable in ((f"sat{index}", "in1"), (f"ref{index}", "r")))
    steps = steps or round((0.6 - start) / h)
    run = RunConfig(run_id="semantics", fmus=tuple(instances), connections=tuple(connections),
                    references=tuple(references), start_time=start, stop_time=start + steps * h, step_size=h,
                    algorithm="jacobi", record=record)
    return simulate(run)


@pytest.mark.parametrize("start, h", GRIDS)
def test_master_blocks_and_both_flavours_give_the_same_value_at_every_sample(fmus, start, h):
    results = {flavour: _run(fmus, flavour, start, h) for flavour in _flavours(fmus)}
    for flavour, result in results.items():
        assert np.array_equal(result.time, start + np.arange(len(result.time)) * h)
        for index, (kind, params) in enumerate(SIGNALS):
            block, component = result.signals[f"sat{index}.in1"], result.signals[f"ref{index}.r"]
            assert np.array_equal(block, component), (flavour, kind, np.flatnonzero(block != component)[:5])
            assert np.array_equal(block, make_signal(kind, params)(result.time)), (flavour, kind)
    # the signals do something on these grids: every step and multistep switched, every other kind varies
    for index, (kind, _params) in enumerate(SIGNALS):
        values = results["python"].signals[f"ref{index}.r"]
        assert kind == "constant" or len(np.unique(values)) > 1, kind


def test_a_step_at_0_34_from_0_1_by_1_ms_fires_at_0_33999999999999997_everywhere(fmus):
    """The sample t_240 = 0.1 + 240 * 0.001 = 0.33999999999999997 reaches the switch time 0.34
    (t >= s - 1e-9 max(1, |s|)), for the master's block and both flavours alike."""
    assert 0.1 + 240 * 1e-3 == 0.33999999999999997
    assert make_signal("step", {"amplitude": 1.0, "time": 0.34})(0.1 + 240 * 1e-3) == 1.0
    for flavour in _flavours(fmus):
        result = _run(fmus, flavour, 0.1, 1e-3, steps=250)
        assert result.time[240] == 0.33999999999999997
        for key in ("sat1.in1", "ref1.r"):
            assert result.signals[key][239] == 0.0 and result.signals[key][240] == 1.0, (flavour, key)


@pytest.mark.interop
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_libcosim_and_ecos_read_the_typed_parameters_and_tables(fmus, engine):
    """The exported component system (every kind, the tables as String parameters) in a third-party
    engine: the references it records are ours within the engines' 1e-9 (libcosim keeps time in integer
    nanoseconds: a few ulp of t; |dr/dt| <= 10 rad/s here, so <= 1e-14 expected)."""
    if engine == "libcosim":
        from orchestrator.interop.engines.libcosim import simulate_libcosim as simulate_engine
    else:
        from orchestrator.interop.engines.ecos import simulate_ecos as simulate_engine
    for flavour in _flavours(fmus):
        ours = _run(fmus, flavour, 0.0, 1e-3, steps=500)
        components = RunConfig(run_id="semantics", fmus=tuple(_components(fmus, flavour)),
                               connections=(), references=(), start_time=0.0, stop_time=0.5, step_size=1e-3,
                               algorithm="jacobi", record=tuple((f"ref{i}", "r") for i in range(len(SIGNALS))))
        theirs = simulate_engine(components)
        for index, (kind, _params) in enumerate(SIGNALS):
            mine, other = ours.signals[f"ref{index}.r"], theirs.signals[f"ref{index}.r"]
            assert len(other) == len(mine) and np.max(np.abs(other - mine)) <= 1e-9, (flavour, kind)


def _components(fmus, flavour):
    return [FmuInstance(f"ref{index}", str(fmus[flavour]), fmu_parameters(ReferenceConfig(("x", "y"), kind, params)))
            for index, (kind, params) in enumerate(SIGNALS)]


def _exit_initialization(fmu: Path, parameters: dict) -> tuple[list[int], str]:
    """Statuses of setup, the parameter sets, enter and exit initialization and one step; last_error."""
    from fmpy.fmi1 import FMICallException

    slave, refs, description, directory = instantiate(fmu)
    types = {v.name: v.type for v in description.modelVariables}
    setters = {"Real": slave.setReal, "Integer": slave.setInteger, "Boolean": slave.setBoolean,
               "String": slave.setString}
    calls = [lambda: slave.setupExperiment(startTime=0.0)]
    calls += [lambda k=k, v=v: setters[types[k]]([refs[k]], [v])
              for k, v in parameters.items()]
    calls += [slave.enterInitializationMode, slave.exitInitializationMode, lambda: slave.doStep(0.0, 1e-3)]
    statuses = []
    try:
        for call in calls:
            try:
                call()
                statuses.append(0)
            except FMICallException as exc:
                statuses.append(exc.status)
        (error,) = slave.getString([refs["last_error"]])
        return statuses, error.decode()
    finally:
        slave.freeInstance()
        shutil.rmtree(directory, ignore_errors=True)


PREFIX = "FMU 'Reference' instance 'instance': bad parameter "
BAD = [
    ({"kind": 2, "amplitude": float("1e999")}, "'amplitude' = inf; expected a finite number"),
    ({"kind": 1, "value": math.nan}, "'value' = nan; expected a finite number"),
    ({"kind": 4, "offset": -math.inf}, "'offset' = -inf; expected a finite number"),
    ({"kind": 1, "stop_time": math.inf}, "'stop_time' = inf; expected a finite number"),
    ({"kind": 3, "times": "0.1 0.2 0.3", "values": "1"}, "'values' has length 1; expected 3 (the length of 'times')"),
    ({"kind": 7, "times": "0.1", "values": "1 2"}, "'values' has length 2; expected 1 (the length of 'times')"),
    ({"kind": 7, "times": "0 1e999", "values": "1 2"}, "'times': times[1] = inf; expected a finite number"),
    ({"kind": 3, "times": "0.5 0.25", "values": "1 2"},
     "'times': times[1] = 0.25 after times[0] = 0.5; expected strictly increasing times"),
    ({"kind": 3, "times": "", "values": ""}, "'times' is empty; expected at least one number"),
    ({"kind": 3, "times": "0,5", "values": "1"}, "'times': entry 0 '0,5' is not a number; expected decimal numbers "
                                                 "with a '.' separated by spaces"),
    ({"kind": 7, "times": "0 1", "values": "1 \u00e9"}, "'values': entry 1 is not a number; expected decimal numbers "
                                                        "with a '.' separated by spaces"),
    ({"kind": 0}, "'kind' = 0; expected 1 (constant), 2 (step), 3 (multistep), 4 (sine), 5 (ramp), 6 (cone), "
                  "7 (csv)"),
    ({"kind": 6, "channel": 3}, "'channel' = 3; expected 1 (phi) or 2 (gamma)"),
    ({"kind": 6, "period": 0.0}, "'period' = 0; expected > 0"),
    ({"kind": 4, "frequency_hz": -0.1}, "'frequency_hz' = -0.10000000000000001; expected > 0"),
    ({"kind": 5, "start_time": 0.5, "stop_time": 0.25}, "'stop_time' = 0.25; expected > start_time = 0.5"),
]


@pytest.mark.parametrize("parameters, message", BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_parameters_fail_exit_initialization_in_both_flavours_naming_them(fmus, parameters, message):
    answers = {flavour: _exit_initialization(fmus[flavour], parameters) for flavour in _flavours(fmus)}
    for flavour, (statuses, error) in answers.items():
        assert error == PREFIX + message, flavour
        assert statuses[:-2] == [0] * (len(statuses) - 2), flavour  # every set is accepted
        assert statuses[-2] in (ERROR, 4), (flavour, statuses)  # (pythonfmu: fmi2Fatal)
        assert statuses[-1] in (DISCARD, ERROR), (flavour, statuses)  # no step after a failed initialization
    assert len({error for _statuses, error in answers.values()}) == 1


# ------------------------------------------------------------------------------------------------------
# a host with a comma-decimal locale


HOST = r"""
import ctypes, locale, sys
from fmpy.fmi2 import FMU2Slave
from fmpy import extract, read_model_description

name = locale.setlocale(locale.LC_ALL, sys.argv[1])
libc = ctypes.CDLL(None)
libc.strtod.restype = ctypes.c_double
libc.strtod.argtypes = [ctypes.c_char_p, ctypes.c_void_p]
print("strtod", libc.strtod(b"0.5", None), locale.localeconv()["decimal_point"])
for fmu in sys.argv[2:]:
    description = read_model_description(fmu)
    refs = {v.name: v.valueReference for v in description.modelVariables}
    for parameters in ({"kind": 3, "initial": 0.125, "times": "0.25 0.5", "values": "0.5 1.5"},
                       {"kind": 5, "start_time": 0.5, "stop_time": 0.25}):
        slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(fmu),
                          modelIdentifier=description.coSimulation.modelIdentifier, instanceName="host")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        for key, value in parameters.items():
            setter = slave.setString if isinstance(value, str) else slave.setInteger if key == "kind" else slave.setReal
            setter([refs[key]], [value])
        slave.enterInitializationMode()
        try:
            slave.exitInitializationMode()
        except Exception:
            print("error", slave.getString([refs["last_error"]])[0].decode())
            continue
        values = []
        for k in range(70):
            values.append(slave.getReal([refs["r"]])[0])
            slave.doStep(k * 0.01, 0.01)
        print("r", values[0], values[30], values[60])
"""


def _comma_locale(folder: Path) -> tuple[str, dict] | None:
    """A comma-decimal locale (name, environment): an installed one, else de_DE.UTF-8 generated with
    localedef into ``folder`` (LOCPATH); None when neither is possible."""
    listed = subprocess.run(["locale", "-a"], capture_output=True, text=True).stdout.split() \
        if shutil.which("locale") else []
    for name in listed:
        if re.match(r"(de_DE|fr_FR|it_IT|es_ES|nl_NL|pt_BR|ru_RU)\.(utf8|UTF-8)$", name):
            return name, dict(os.environ)
    if shutil.which("localedef") and Path("/usr/share/i18n/locales/de_DE").is_file():
        made = subprocess.run(["localedef", "-i", "de_DE", "-f", "UTF-8", str(folder / "de_DE.UTF-8")],
                              capture_output=True, text=True)
        if (folder / "de_DE.UTF-8").is_dir():
            return "de_DE.UTF-8", {**os.environ, "LOCPATH": str(folder)}
        del made
    return None


def test_a_host_with_a_comma_decimal_locale_reads_0_5_as_0_5(fmus, tmp_path):
    found = _comma_locale(tmp_path)
    if found is None:
        pytest.skip("no comma-decimal locale installed and none can be generated (no localedef or no "
                    "/usr/share/i18n/locales/de_DE: Debian's package 'locales')")
    name, env = found
    flavours = _flavours(fmus)
    result = subprocess.run([sys.executable, "-c", HOST, name, *[str(fmus[f]) for f in flavours]],
                            capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    lines = [line for line in result.stdout.splitlines() if line.startswith(("strtod ", "r ", "error "))]
    assert lines[0] == "strtod 0.0 ,"  # the locale is live: the C library's strtod stops at the '.'
    expected = ["r 0.125 0.5 1.5",
                "error FMU 'Reference' instance 'host': bad parameter 'stop_time' = 0.25; expected > start_time = 0.5"]
    assert lines[1:] == expected * len(flavours)
