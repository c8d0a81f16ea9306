"""The native C flavour of every FMU against the pythonfmu flavour (issue 10 items 1, 2, 5-7).

Same model description (variables, ModelStructure, units, default experiment) as the pythonfmu
flavour; FMPy's validate_fmu finds nothing; the binary needs libc and libm only and exports only
the fmi2 functions; a binary rebuilt from the shipped sources (FMPy + CMake) gives the same
outputs; the FMI state machine and bad inputs give the Python flavour's statuses and messages.

Same numbers: both flavours perform the same IEEE-754 operations in the same order (the C mirrors
the Python runtime and is compiled with -ffp-contract=off against the libm Python uses), so their
outputs are expected to be equal bit for bit; the comparisons allow the issue's 1e-12 (relative to
the signal's size), which a libm differing by an ulp in exp/sin stays far below (each such
difference is amplified by the conditioning of the ZOH and of the robot's step, see
test_native_controllers.py for the derived bound of the controllers).
"""
from __future__ import annotations

import math
import random
import re
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmu_harness import instantiate, run_ecos
from native_fmus import NATIVE_NAMES

pytestmark = pytest.mark.slow

CONTROLLERS = ("MuReduced", "MuFull", "Hinf", "PID", "Limited")
DISCARD, ERROR = 2, 3  # fmi2Status


def _description(fmu: Path) -> ElementTree.Element:
    with zipfile.ZipFile(fmu) as archive:
        return ElementTree.fromstring(archive.read("modelDescription.xml"))


def _canonical(node) -> list:
    return [(n.tag, sorted(n.attrib.items()), (n.text or "").strip()) for n in node.iter()]


@pytest.mark.parametrize("name", NATIVE_NAMES)
def test_both_flavours_have_the_same_interface(both_flavours, name):
    python, native = (_description(both_flavours[f][name]) for f in ("python", "native"))
    for attribute in ("modelName", "description", "fmiVersion", "variableNamingConvention", "author"):
        assert native.get(attribute) == python.get(attribute), attribute
    assert native.find("CoSimulation").get("modelIdentifier") == python.find("CoSimulation").get("modelIdentifier") == name
    for tag in ("ModelVariables", "ModelStructure", "UnitDefinitions", "DefaultExperiment", "LogCategories"):
        assert _canonical(native.find(tag)) == _canonical(python.find(tag)), tag
    assert native.get("guid") != python.get("guid")  # different binaries, different GUIDs
    assert native.find("CoSimulation").get("needsExecutionTool") is None
    with zipfile.ZipFile(both_flavours["python"][name]) as a, zipfile.ZipFile(both_flavours["native"][name]) as b:
        assert "documentation/index.html" in b.namelist()
        body = re.search(r"<h1>.*?<h2>Requirements", a.read("documentation/index.html").decode(), re.S).group(0)
        assert body in b.read("documentation/index.html").decode()  # the same documentation text


@pytest.mark.parametrize("name", NATIVE_NAMES)
def test_native_archive_validates_and_needs_libc_and_libm_only(both_flavours, name, tmp_path):
    from fmpy.validation import validate_fmu

    fmu = both_flavours["native"][name]
    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
        listed = [f.get("name") for f in _description(fmu).iter("File")]
        assert listed and all(f"sources/{f}" in names for f in listed)
        assert {"sources/fmi2Functions.h", "sources/fmi2FunctionTypes.h", "sources/fmi2TypesPlatform.h"} <= names
        assert not any(n.startswith("resources/") for n in names)  # no Python, no data files
        binary = tmp_path / f"{name}.so"
        binary.write_bytes(archive.read(f"binaries/linux64/{name}.so"))
    dynamic = subprocess.run(["readelf", "-d", str(binary)], capture_output=True, text=True, check=True).stdout
    needed = re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", dynamic)
    assert "python" not in dynamic.lower()
    assert set(needed) <= {"libc.so.6", "libm.so.6"}, needed
    exported = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True, text=True,
                              check=True).stdout.split("\n")
    functions = [line.split()[-1] for line in exported if len(line.split()) == 3 and line.split()[1] == "T"]
    assert "fmi2DoStep" in functions and all(f.startswith("fmi2") for f in functions), functions


def _loop(fmu: Path, steps: int, h: float, seed: int, parameters=None, inputs=None, amplitude=0.2):
    """Random inputs held per step; every Real output before each step; returns an array."""
    slave, refs, description, directory = instantiate(fmu)
    try:
        types = {v.name: v.type for v in description.modelVariables}
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for key, value in (parameters or {}).items():
            {"Real": slave.setReal, "Boolean": slave.setBoolean, "Integer": slave.setInteger,
             "String": slave.setString}[types[key]]([refs[key]], [value])
        slave.exitInitializationMode()
        names = inputs or [v.name for v in description.modelVariables if v.causality == "input"]
        outputs = [refs[v.name] for v in description.modelVariables
                   if v.causality == "output" and v.type == "Real"]
        rng = random.Random(seed)
        rows = []
        for k in range(steps):
            if names:
                slave.setReal([refs[n] for n in names], [rng.uniform(-amplitude, amplitude) for _ in names])
            rows.append(slave.getReal(outputs))
            slave.doStep(k * h, h)
        slave.terminate()
        return np.array(rows)
    finally:
        slave.freeInstance()
        shutil.rmtree(directory, ignore_errors=True)


def _assert_same(native, python):
    scale = np.maximum(np.max(np.abs(python), axis=0), 1e-300)
    assert np.all(np.abs(native - python) <= 1e-12 * scale), np.max(np.abs(native - python) / scale)


@pytest.mark.parametrize("name", CONTROLLERS + ("Saturation",))
def test_controllers_give_the_python_numbers(both_flavours, name):
    for parameters in ({}, {"limits_on": True} if name != "Saturation" else {"lower1": -0.1, "upper2": 0.05}):
        python = _loop(both_flavours["python"][name], 400, 1e-3, seed=7, parameters=parameters)
        native = _loop(both_flavours["native"][name], 400, 1e-3, seed=7, parameters=parameters)
        _assert_same(native, python)


def test_controller_rediscretizes_when_the_step_changes(both_flavours):
    """Exact ZOH for each step size used, also when the host changes it (and back)."""
    results = {}
    for flavour in ("python", "native"):
        slave, refs, _, directory = instantiate(both_flavours[flavour]["MuFull"])
        try:
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            t, rows = 0.0, []
            for k, h in enumerate([1e-3] * 5 + [2.5e-3] * 5 + [1e-3] * 3 + [1e-4] * 4):
                slave.setReal([refs["r1"], refs["y2"]], [math.sin(k), 0.1 * k])
                rows.append(slave.getReal([refs["u1"], refs["u2"]]))
                slave.doStep(t, h)
                t += h
            results[flavour] = np.array(rows)
        finally:
            slave.freeInstance()
            shutil.rmtree(directory, ignore_errors=True)
    _assert_same(results["native"], results["python"])


def test_robot_gives_the_python_numbers(both_flavours):
    """The nominal robot in both input modes, 0.5 s (in torque mode without gravity, which nothing
    compensates there). The full 3 s x 16 robots check is the robot model's own test."""
    for mode, inputs, parameters in ((0, ["u1", "u2"], {}), (1, ["tau_cmd1", "tau_cmd2"], {"gravity_on": False})):
        parameters = {"input_mode": mode, **parameters}
        steps = 500
        python = _loop(both_flavours["python"]["DiamondRobot"], steps, 1e-3, 3, parameters, inputs, 0.05)
        native = _loop(both_flavours["native"]["DiamondRobot"], steps, 1e-3, 3, parameters, inputs, 0.05)
        _assert_same(native, python)


SIGNALS = [
    ("constant", {"value": 0.3}),
    ("step", {"amplitude": 0.1, "time": 0.25, "initial": -0.02}),
    ("multistep", {"times": [0.1, 0.2, 0.35], "values": [0.1, -0.1, 0.05], "initial": 0.01}),
    ("sine", {"amplitude": 0.05, "frequency_hz": 2.5, "phase_deg": 30.0, "offset": 0.01}),
    ("ramp", {"slope": 0.4, "start_time": 0.1, "stop_time": 0.3, "initial": 0.02}),
    ("cone", {"channel": "phi", "half_angle_deg": 10.0, "period": 0.4, "ramp_time": 0.1}),
    ("cone", {"channel": "gamma", "half_angle_deg": 12.0, "period": 0.3, "phase_deg": 45.0, "deviation": False}),
    ("csv", {"column": "x", "times": [0.0, 0.1, 0.3], "values": [0.0, 0.2, -0.1]}),
]


@pytest.mark.parametrize("kind, params", SIGNALS, ids=[f"{k}-{i}" for i, (k, _) in enumerate(SIGNALS)])
def test_reference_gives_the_python_signal(both_flavours, kind, params):
    from orchestrator.cosim.config import ReferenceConfig
    from orchestrator.reference_fmu.parameters import fmu_parameters

    parameters = fmu_parameters(ReferenceConfig(("c", "r1"), kind, params))
    python = _loop(both_flavours["python"]["Reference"], 450, 1e-3, 0, parameters)
    native = _loop(both_flavours["native"]["Reference"], 450, 1e-3, 0, parameters)
    assert np.array_equal(native, python)  # the same code, operation by operation (tests/test_reference_semantics.py)


def _messages(fmu: Path, actions) -> tuple[list, str]:
    """Run `actions(slave, refs)` (a list of (status, message-or-None) per FMI call) and last_error."""
    from fmpy.fmi1 import FMICallException

    slave, refs, _, directory = instantiate(fmu)
    try:
        statuses = []
        for call in actions(slave, refs):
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


BAD_PARAMETERS = [
    ("Limited", {"u_min1": 1.0, "u_max1": -1.0, "limits_on": True},
     "FMU 'Limited' instance 'instance': bad parameter: channel 1 (phi): limits u_min = 1 > u_max = -1; "
     "expected u_min \u2264 u_max"),
    ("PID", {"u_min2": math.nan, "limits_on": True},
     "FMU 'PID' instance 'instance': bad parameter: channel 2 (gamma): limit u_min is nan; expected a number or None"),
    ("Saturation", {"lower2": math.inf, "upper2": math.inf},
     "FMU 'Saturation' instance 'instance': bad parameter: channel 2 (lower2, upper2): limits [inf, inf] admit "
     "no value; expected lower < +inf and upper > -inf"),
    ("Reference", {"kind": 3, "times": "0.1 0.2 0.3", "values": "1"},
     "FMU 'Reference' instance 'instance': bad parameter 'values' has length 1; expected 3 (the length of 'times')"),
    ("Reference", {"amplitude": math.inf},
     "FMU 'Reference' instance 'instance': bad parameter 'amplitude' = inf; expected a finite number"),
    *[("Reference", parameters, None) for parameters in (
        {"kind": 8}, {"kind": -1}, {"kind": 6, "channel": 0}, {"kind": 7, "times": "", "values": ""},
        {"kind": 7, "times": "1 x", "values": "1 2"}, {"kind": 3, "times": "1e-400 -0", "values": "1 2"},
        {"kind": 4, "frequency_hz": 0.0}, {"kind": 6, "half_angle_deg": -1.0}, {"kind": 6, "ramp_time": -1e-300})],
    ("DiamondRobot", {"substeps": 0}, None),
    ("DiamondRobot", {"gamma0": 3.0}, None),
]


@pytest.mark.parametrize("name, parameters, message", BAD_PARAMETERS)
def test_bad_parameters_fail_initialization_with_the_python_message(both_flavours, name, parameters, message):
    def actions(slave, refs):
        types = {"times": slave.setString, "values": slave.setString, "limits_on": slave.setBoolean,
                 "substeps": slave.setInteger, "kind": slave.setInteger, "channel": slave.setInteger}
        yield lambda: slave.setupExperiment(startTime=0.0)
        for key, value in parameters.items():
            yield lambda key=key, value=value: types.get(key, slave.setReal)([refs[key]], [value])
        yield slave.enterInitializationMode
        yield slave.exitInitializationMode
        yield lambda: slave.doStep(0.0, 1e-3)

    python_status, python_error = _messages(both_flavours["python"][name], actions)
    native_status, native_error = _messages(both_flavours["native"][name], actions)
    assert native_error == python_error and native_error
    if message is not None:
        assert native_error == message
    assert python_status[-2] != 0 and native_status[-2] == ERROR  # (pythonfmu: fmi2Fatal)
    assert native_status[-1] == python_status[-1] == DISCARD  # a step after a failed initialization is refused


@pytest.mark.parametrize("name", CONTROLLERS + ("Saturation",))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_discards_the_step_with_the_python_message(both_flavours, name, bad):
    port = "in2" if name == "Saturation" else "y2"

    def actions(slave, refs):
        yield lambda: slave.setupExperiment(startTime=0.0)
        yield slave.enterInitializationMode
        yield slave.exitInitializationMode
        yield lambda: slave.doStep(0.0, 1e-3)
        yield lambda: slave.setReal([refs[port]], [bad])
        yield lambda: slave.doStep(1e-3, 1e-3)
        yield lambda: slave.setReal([refs[port]], [0.5])
        yield lambda: slave.doStep(1e-3, 1e-3)   # a finite input again: the step is taken

    python = _messages(both_flavours["python"][name], actions)
    native = _messages(both_flavours["native"][name], actions)
    assert native == python
    assert native[0][-3:] == [DISCARD, 0, 0] and "expected a finite number" in native[1]
    if name == "Saturation":
        assert native[1] == (f"FMU 'Saturation' instance 'instance' at t = 0.001: channel 2 (lower2, upper2): "
                             f"input in2 = {bad:.17g}; expected a finite number")


@pytest.mark.parametrize("step", [0.0, -1e-3, math.nan, math.inf])
def test_bad_step_size_discards_with_the_python_message(both_flavours, step):
    def actions(slave, refs):
        yield lambda: slave.setupExperiment(startTime=0.0)
        yield slave.enterInitializationMode
        yield slave.exitInitializationMode
        yield lambda: slave.doStep(0.5, step)

    for name in ("MuReduced", "PID", "DiamondRobot"):
        python = _messages(both_flavours["python"][name], actions)
        native = _messages(both_flavours["native"][name], actions)
        assert native == python, name
        assert native[0][-1] == DISCARD


def test_state_machine_misuse_is_an_error_with_a_message(both_flavours):
    from fmpy.fmi1 import FMICallException

    fmu = both_flavours["native"]["MuReduced"]
    logged = []
    slave, refs, _, directory = instantiate(fmu)
    try:
        with pytest.raises(FMICallException) as early:
            slave.doStep(0.0, 1e-3)
        assert early.value.status == ERROR
        (error,) = slave.getString([refs["last_error"]])
        assert error.decode() == ("FMU 'MuReduced' instance 'instance': fmi2DoStep: called in state "
                                  "instantiated; expected step complete (after fmi2ExitInitializationMode)")
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setBoolean([refs["limits_on"]], [True])  # fixed parameters: settable until initialized
        slave.exitInitializationMode()
        with pytest.raises(FMICallException) as late:
            slave.setReal([refs["u_min1"]], [-1.0])
        assert late.value.status == ERROR
        (error,) = slave.getString([refs["last_error"]])
        assert "variable 'u_min1' (valueReference 7) is a fixed parameter; it cannot be set after initialization" in error.decode()
        with pytest.raises(FMICallException):
            slave.setReal([refs["u1"]], [1.0])  # an output
        with pytest.raises(FMICallException):
            slave.getReal([999])  # no such variable
        with pytest.raises(FMICallException):
            slave.getReal([refs["limits_on"]])  # a Boolean read as Real
        slave.setReal([refs["r1"]], [0.1])  # inputs stay settable
        slave.doStep(0.0, 1e-3)
        slave.terminate()
        logged.append(True)
    finally:
        slave.freeInstance()
        shutil.rmtree(directory, ignore_errors=True)
    assert logged


def test_instantiate_refuses_a_wrong_guid_and_a_model_exchange_request(both_flavours, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu = both_flavours["native"]["Saturation"]
    directory = extract(str(fmu), unzipdir=str(tmp_path / "x"))
    description = read_model_description(str(fmu))
    slave = FMU2Slave(guid="{not-the-guid}", unzipDirectory=directory, modelIdentifier="Saturation",
                      instanceName="bad")
    with pytest.raises(Exception, match="instantiate"):  # FMPy raises a bare Exception here
        slave.instantiate()
    slave = FMU2Slave(guid=description.guid, unzipDirectory=directory, modelIdentifier="Saturation",
                      instanceName="good")
    slave.instantiate()
    slave.freeInstance()


def test_binary_rebuilt_from_the_sources_gives_the_same_outputs(both_flavours, tmp_path):
    """A host on another platform compiles sources/ (FMPy's build_platform_binary, CMake from PyPI)."""
    pytest.importorskip("cmake")
    from fmpy.build import build_platform_binary

    for name in ("MuReduced", "DiamondRobot"):
        unzipped = tmp_path / name
        with zipfile.ZipFile(both_flavours["native"][name]) as archive:
            archive.extractall(unzipped)
        shipped = (unzipped / "binaries" / "linux64" / f"{name}.so").read_bytes()
        (unzipped / "binaries" / "linux64" / f"{name}.so").unlink()
        (tmp_path / f"build-{name}").mkdir()
        build_platform_binary(unzipped, build_dir=tmp_path / f"build-{name}",
                              cmake_options={"CMAKE_C_FLAGS:STRING": "-ffp-contract=off"})
        rebuilt = unzipped / "binaries" / "linux64" / f"{name}.so"
        assert rebuilt.is_file() and rebuilt.read_bytes() != shipped
        repacked = tmp_path / f"{name}.fmu"
        with zipfile.ZipFile(repacked, "w") as archive:
            for path in unzipped.rglob("*"):
                if path.is_file():
                    archive.write(path, path.relative_to(unzipped).as_posix())
        inputs = ["u1", "u2"] if name == "DiamondRobot" else None
        ours = _loop(both_flavours["native"][name], 300, 1e-3, 5, inputs=inputs)
        theirs = _loop(repacked, 300, 1e-3, 5, inputs=inputs)
        _assert_same(theirs, ours)


def test_sources_build_with_a_function_prefix(both_flavours, tmp_path):
    """Hosts may compile the sources with FMI2_FUNCTION_PREFIX (the standard's headers prefix every
    name then; FMPy's copies ignore it): both must build with our warnings as errors."""
    from fmibuild.native import c_compiler, compile_flags

    unzipped = tmp_path / "src"
    with zipfile.ZipFile(both_flavours["native"]["Hinf"]) as archive:
        archive.extractall(unzipped)
    sources = unzipped / "sources"
    header = (sources / "fmi2Functions.h").read_text()
    standard = header.replace("#define fmi2FullName(name) name",
                              "#define fmi2Paste(a,b) a ## b\n#define fmi2PasteB(a,b) fmi2Paste(a,b)\n"
                              "#define fmi2FullName(name) fmi2PasteB(FMI2_FUNCTION_PREFIX, name)")
    assert standard != header
    (sources / "fmi2Functions.h").write_text(standard)
    c_files = [sources / f.get("name") for f in _description(both_flavours["native"]["Hinf"]).iter("File")]
    library = tmp_path / "prefixed.so"
    subprocess.run([c_compiler(), *compile_flags(), "-DFMI2_FUNCTION_PREFIX=Hinf_", "-shared", "-I", str(sources),
                    "-o", str(library), *map(str, c_files), "-lm"], check=True, capture_output=True)
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(library)], capture_output=True, text=True).stdout
    assert "Hinf_fmi2DoStep" in symbols and " fmi2DoStep" not in symbols


@pytest.mark.interop
def test_native_fmus_run_in_ecos_under_env_i(both_flavours, tmp_path):
    """ecos (a C++ host, started with an empty environment: no Python anywhere) runs the native FMUs
    and gives the numbers of FMPy to ecos's CSV resolution."""
    from fmu_harness import ECOS_CSV_RESOLUTION, run_fmpy

    actions = [(0.01, "r1", 0.1), (0.05, "y2", -0.02)]
    for name in ("MuReduced", "PID"):
        fmu = both_flavours["native"][name]
        theirs = run_ecos(fmu, tmp_path / name, 0.2, 1e-3, actions)
        ours = run_fmpy(fmu, 0.2, 1e-3, actions)
        for column in ("u1", "u2"):
            n = min(len(theirs[column]), len(ours[column]))
            assert np.max(np.abs(theirs[column][:n] - ours[column][:n])) <= ECOS_CSV_RESOLUTION
    robot = run_ecos(both_flavours["native"]["DiamondRobot"], tmp_path / "robot", 0.1, 1e-3, [(0.0, "u1", 0.05)])
    assert robot["phi"][-1] > robot["phi"][0]  # the commanded offset moves the robot


@pytest.mark.interop
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_native_closed_loop_in_libcosim_and_ecos_equals_our_master(both_flavours, engine):
    """The paper's loop of native FMUs only (robot, MuReduced, Saturation and Reference instances)
    in libcosim and ecos (both C++ hosts) gives our master's numbers; and our master gives the same
    numbers with the pythonfmu flavour of every FMU (swapping flavours changes nothing else)."""
    from interop_fmus import closed_loop_run

    from orchestrator.cosim.master import simulate
    from orchestrator.interop.engines.ecos import simulate_ecos
    from orchestrator.interop.engines.libcosim import simulate_libcosim
    from orchestrator.interop.ssp import as_components

    native, python = ({"robot": f["DiamondRobot"], **f} for f in (both_flavours["native"], both_flavours["python"]))
    record = (("plant", "y1"), ("plant", "y2"), ("controller", "u1"), ("controller", "u2"))
    run = closed_loop_run(native, "MuReduced", plant="robot", stop_time=0.4, record=record)
    ours = simulate(as_components(run, native["Saturation"], native["Reference"]))
    engine_function = simulate_libcosim if engine == "libcosim" else simulate_ecos
    theirs = engine_function(run, saturation_fmu=native["Saturation"], reference_fmu=native["Reference"])
    keys = ["plant.y1", "plant.y2"] + (["controller.u1", "controller.u2"] if engine == "libcosim" else [])
    assert np.array_equal(ours.time, theirs.time)
    for key in keys:
        assert np.max(np.abs(ours.signals[key] - theirs.signals[key])) <= 1e-12, key
    assert np.max(np.abs(ours.signals["plant.y1"])) > 1e-3
    reference_run = closed_loop_run(python, "MuReduced", plant="robot", stop_time=0.4, record=record)
    reference = simulate(as_components(reference_run, python["Saturation"], python["Reference"]))
    for key in ours.signals:
        assert np.max(np.abs(ours.signals[key] - reference.signals[key])) <= 1e-12, key
