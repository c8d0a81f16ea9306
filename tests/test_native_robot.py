"""The DiamondRobot model in C (`plant_fmu/native/c/` + the generated data header) against the pure-Python `Plant`.

The hand-written ``diamond_robot.c`` with its generated ``robot_data.h`` is compiled here as a shared library with the FMU's flags
(gcc -std=c99 -O2 -fPIC -Wall -Wextra -Werror -ffp-contract=off, libm only) and driven through
ctypes beside `plant_fmu.runtime.robot.Plant` with the same parameters and inputs.

Tolerance: issue 10 item 5 asks for every output within 1e-12 (rad, rad/s, N m) over 3 s at 1 ms.
The C evaluates the same IEEE operations in the same order as the Python (no contraction, the same
libm), so the two agree bit for bit (measured: every one of the 1 248 416 values of the 32 runs).
They must: a tolerance cannot be derived for anything less, because the substep rule is
discontinuous — one rounding difference in its rate near an integer h·rate/0.1 changes the number
of RK4 substeps and the outputs by the RK4 truncation error (~1e-6 seen with fused multiply-adds,
hence the source's no-contraction pragma, tested below with the host-like flags -std=gnu99
-march=native). Between flavours that make the same operations, rounding cannot differ, and 1e-12
is the issue's bar; a wrong or reordered formula moves the outputs far more (the perturbations
alone change them by 1e-2).
Messages and return codes are compared exactly: the C gives the Python flavour's message (the
slave's text without its "FMU 'DiamondRobot' instance '<name>': " prefix) and ROBOT_DISCARD /
ROBOT_ERROR where the Python FMU returns fmi2Discard / fails initialization.
"""
from __future__ import annotations

import ctypes
import math
import random
import shutil
import struct
import subprocess
from dataclasses import fields, replace

import numpy as np
import pytest

from plant_fmu.native import DATA_NAME, MODEL_FILES, SOURCE_NAME, GenerationError, robot_sources, write_robot_sources
from plant_fmu.runtime.datasheet import load_datasheet
from plant_fmu.runtime.dynamics import FastDynamics, FastGeometry
from plant_fmu.runtime.inner_loop import InverseDynamicsController
from plant_fmu.runtime.kinematics import WorkspaceError
from plant_fmu.runtime.robot import (
    INPUT_INFO,
    OUTPUT_INFO,
    PARAMETER_INFO,
    ParameterError,
    Plant,
    PlantConfig,
    StepError,
)
from plant_fmu.variants import plant_variants

SHEET = load_datasheet()
H = 1e-3
STEPS = 3000  # 3 s at 1 ms
TOLERANCE = 1e-12  # issue 10 item 5 (see the module docstring)
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off"]
OUTPUTS = list(OUTPUT_INFO)
KINDS = {kind: [f.name for f in fields(PlantConfig) if PARAMETER_INFO[f.name].type == kind]
         for kind in ("Real", "Integer", "Boolean")}

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler (gcc)")

# A test-only C file: the size of RobotModel and the header's static tables, for ctypes.
SHIM = r"""
#include "diamond_robot.h"
size_t shim_model_size(void) { return sizeof(RobotModel); }
int shim_count(int kind)
{
    switch (kind) {
    case 0: return ROBOT_N_REAL_PARAMS;
    case 1: return ROBOT_N_INT_PARAMS;
    case 2: return ROBOT_N_BOOL_PARAMS;
    case 3: return ROBOT_N_INPUTS;
    default: return ROBOT_N_OUTPUTS;
    }
}
const char *shim_name(int kind, int i)
{
    switch (kind) {
    case 0: return robot_real_param_names[i];
    case 1: return robot_int_param_names[i];
    case 2: return robot_bool_param_names[i];
    case 3: return robot_input_names[i];
    default: return robot_output_names[i];
    }
}
double shim_default(int kind, int i)
{
    switch (kind) {
    case 0: return robot_real_param_defaults[i];
    case 1: return (double)robot_int_param_defaults[i];
    default: return (double)robot_bool_param_defaults[i];
    }
}
"""


def compile_library(directory, datasheet=None, flags=CFLAGS):
    """Generate the sources into `directory` and build them (+ the shim) as a shared library."""
    sources = [str(p) for p in write_robot_sources(directory, datasheet) if p.suffix == ".c"]
    shim = directory / "shim.c"
    shim.write_text(SHIM)
    library = directory / "libdiamond_robot.so"
    subprocess.run(["gcc", *flags, "-shared", "-o", str(library), *sources, str(shim), "-lm"],
                   check=True, capture_output=True, text=True, timeout=120)
    return library


class NativeRobot:
    """ctypes wrapper of one RobotModel of the compiled library."""

    MSG_LEN = 2048

    def __init__(self, lib):
        self.lib = lib
        self.model = ctypes.create_string_buffer(lib.shim_model_size())
        self.msg = ctypes.create_string_buffer(self.MSG_LEN)
        self._inputs = (ctypes.c_double * len(INPUT_INFO))()
        self._outputs = (ctypes.c_double * len(OUTPUT_INFO))()

    def initialize(self, config: PlantConfig) -> tuple[int, str]:
        reals = (ctypes.c_double * len(KINDS["Real"]))(*[getattr(config, n) for n in KINDS["Real"]])
        ints = (ctypes.c_int * len(KINDS["Integer"]))(*[getattr(config, n) for n in KINDS["Integer"]])
        bools = (ctypes.c_int * len(KINDS["Boolean"]))(*[int(getattr(config, n)) for n in KINDS["Boolean"]])
        status = self.lib.robot_initialize(self.model, reals, ints, bools, self.msg, self.MSG_LEN)
        return status, self.msg.value.decode()

    def step(self, t: float, h: float, inputs) -> tuple[int, str]:
        self._inputs[:] = [float(x) for x in inputs]
        status = self.lib.robot_do_step(self.model, t, h, self._inputs, self.msg, self.MSG_LEN)
        return status, self.msg.value.decode()

    def outputs(self) -> list[float]:
        self.lib.robot_outputs(self.model, self._outputs)
        return list(self._outputs)


def load_library(path):
    """The compiled library with the argument types of its functions."""
    library = ctypes.CDLL(str(path))
    double_p, int_p = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
    library.shim_model_size.restype = ctypes.c_size_t
    library.shim_name.restype = ctypes.c_char_p
    library.shim_default.restype = ctypes.c_double
    library.robot_initialize.argtypes = [ctypes.c_void_p, double_p, int_p, int_p, ctypes.c_char_p,
                                         ctypes.c_size_t]
    library.robot_do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, double_p,
                                      ctypes.c_char_p, ctypes.c_size_t]
    library.robot_outputs.argtypes = [ctypes.c_void_p, double_p]
    library.robot_outputs.restype = None
    library.robot_format_g.argtypes = [ctypes.c_double, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t]
    library.robot_format_g.restype = ctypes.c_size_t
    return library


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return load_library(compile_library(tmp_path_factory.mktemp("native_robot")))


def python_outputs(plant: Plant) -> list[float]:
    return [float(getattr(plant, name)) for name in OUTPUTS]


def python_initialize(config: PlantConfig, datasheet=None):
    """(Plant or None, expected status, expected message) of the Python flavour."""
    try:
        return Plant(config, datasheet), 0, ""
    except ParameterError as error:
        return None, 2, f"bad parameter: {error}"


def python_step(plant: Plant, t: float, h: float, inputs) -> tuple[int, str]:
    """The Python slave's do_step: fmi2Discard (1) with its message on a WorkspaceError/StepError."""
    try:
        plant.do_step(h, *inputs)
    except (WorkspaceError, StepError) as error:
        return 1, f"step from t = {t:.17g} s with h = {h:.17g} s failed: {error}"
    return 0, ""


def assert_same_run(lib, config, steps, datasheet=None):
    """Both flavours from `config` through `steps` [(t, h, inputs)] (or a function of (plant, k)
    giving the k-th of them, for inputs fed back from the Python plant's state; None ends the run):
    same status and message at initialization and at every step, outputs within TOLERANCE after
    each (also after a refused step: both keep the last good state). Returns (max deviation,
    steps that failed)."""
    native = NativeRobot(lib)
    plant, status, message = python_initialize(config, datasheet)
    assert native.initialize(config) == (status, message)
    if plant is None:
        return 0.0, 0
    worst = float(np.max(np.abs(np.subtract(native.outputs(), python_outputs(plant)))))
    failures = 0
    if callable(steps):
        step_at = steps
        counter = iter(range(10 ** 9))
        steps = iter(lambda: step_at(plant, next(counter)), None)
    for t, h, inputs in steps:
        expected = python_step(plant, t, h, inputs)
        assert native.step(t, h, inputs) == expected, (t, h, inputs)
        failures += expected[0] != 0
        deviation = np.max(np.abs(np.subtract(native.outputs(), python_outputs(plant))))
        assert deviation <= TOLERANCE, (t, h, inputs)
        worst = max(worst, float(deviation))
    return worst, failures


# ------------------------------------------------------------------------------ the generated sources

def test_sources_compile_warning_free_and_need_only_libc_and_libm(tmp_path):
    library = compile_library(tmp_path)
    if shutil.which("readelf") is None:
        pytest.skip("readelf not available")
    dynamic = subprocess.run(["readelf", "-d", str(library)], check=True, capture_output=True, text=True).stdout
    needed = {line.split("[")[1].split("]")[0] for line in dynamic.splitlines() if "(NEEDED)" in line}
    assert needed <= {"libm.so.6", "libc.so.6"}, needed


def test_header_tables_are_the_fmu_variables_in_plantconfig_order(lib):
    names = {kind: [lib.shim_name(k, i).decode() for i in range(lib.shim_count(k))]
             for k, kind in enumerate(("Real", "Integer", "Boolean", "inputs", "outputs"))}
    assert names["Real"] == KINDS["Real"] and names["Integer"] == KINDS["Integer"]
    assert names["Boolean"] == KINDS["Boolean"] == ["gravity_on"]
    assert names["inputs"] == list(INPUT_INFO) and names["outputs"] == OUTPUTS
    defaults = PlantConfig()
    for k, kind in enumerate(("Real", "Integer", "Boolean")):
        assert [lib.shim_default(k, i) for i in range(len(KINDS[kind]))] == \
            [float(getattr(defaults, name)) for name in KINDS[kind]]


def test_data_sheet_numbers_are_generated_not_typed():
    """A different data sheet gives a different data header: every mass, length, arc and moment
    comes from it, and the hand-written C holds no number of the data sheet."""
    sources = robot_sources()
    base = sources[DATA_NAME]
    link = SHEET.links[2]
    heavier = replace(SHEET, links=SHEET.links[:2] + (replace(link, mass=link.mass * 1.5),) + SHEET.links[3:])
    changed = robot_sources(heavier)[DATA_NAME]
    assert robot_sources(heavier)[SOURCE_NAME] == sources[SOURCE_NAME]
    assert all(repr(link.mass) not in sources[name] for name in MODEL_FILES)
    assert repr(link.mass) in base and repr(link.mass) not in changed and repr(link.mass * 1.5) in changed
    for value in (SHEET.proximal_arc, SHEET.distal_arc, *SHEET.gravity):
        assert repr(value) in base
    for link in SHEET.links:
        for value in (link.mass, link.com_distance, link.com_arc, *link.inertia_com):
            assert repr(value) in base, (link.name, value)
    assert all("${" not in text for text in sources.values())


def test_an_output_the_c_does_not_compute_fails_the_generation(monkeypatch):
    """OUTPUT_INFO and the hand-written robot_outputs must list the same outputs in the same order."""
    from plant_fmu.native import generate

    monkeypatch.setattr(generate, "OUTPUT_INFO", {**OUTPUT_INFO, "extra": None})
    with pytest.raises(GenerationError, match=r"computes \['phi', 'gamma'"):
        robot_sources()


def test_the_command_line_writes_the_three_files(tmp_path, capsys):
    from plant_fmu.native.generate import main

    assert main([]) == 2 and "usage: python -m plant_fmu.native OUT_DIR" in capsys.readouterr().err
    assert main([str(tmp_path / "out")]) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted([*MODEL_FILES, DATA_NAME])
    assert (tmp_path / "out" / SOURCE_NAME).read_text() == robot_sources()[SOURCE_NAME]


def test_a_data_sheet_with_a_non_finite_number_is_refused():
    bad = replace(SHEET, gravity=(0.0, math.inf, 0.0))
    with pytest.raises(GenerationError, match=r"non-finite number inf"):
        robot_sources(bad)


# ------------------------------------------------------------------------------ same numbers

def setpoint_inputs(k: int) -> tuple[float, float, float, float]:
    """Steps and a sine on both channels (the commands of the paper's tests are steps)."""
    t = k * H
    return (0.1 if t >= 0.2 else 0.0) + 0.05 * math.sin(2.0 * math.pi * 1.5 * t), \
        (-0.08 if t >= 0.9 else 0.0) + 0.03 * math.sin(2.0 * math.pi * 0.7 * t), 0.0, 0.0


class TorqueCommander:
    """Torque-mode commands: a 1 kHz (zero-order hold) nominal IDC + PD computed from the Python
    plant's state, tracking a moving target, so the robot moves across the workspace for 3 s."""

    def __init__(self, config: PlantConfig):
        self.geometry = FastGeometry(SHEET)
        self.controller = InverseDynamicsController(FastDynamics(SHEET, None, config.gravity_on, self.geometry))
        self.config = config

    def __call__(self, plant: Plant, k: int) -> tuple[float, float, float, float]:
        t = k * H
        target = (self.config.phi0 + 0.2 * math.sin(2.0 * math.pi * 0.8 * t),
                  self.config.gamma0 + (0.1 if t >= 1.0 else -0.05))
        tau = self.controller.torque(self.geometry.evaluate(plant.phi, plant.gamma), plant.phi, plant.gamma,
                                     plant.phi_dot, plant.gamma_dot, *target)
        return 0.0, 0.0, tau[0], tau[1]


def run_3_seconds(lib, config: PlantConfig):
    """(python outputs, native outputs) [STEPS + 1, n] from t = 0 to 3 s at 1 ms."""
    plant, native = Plant(config), NativeRobot(lib)
    assert native.initialize(config) == (0, "")
    commander = TorqueCommander(config) if config.input_mode == 1 else None
    expected, actual = [python_outputs(plant)], [native.outputs()]
    for k in range(STEPS):
        inputs = commander(plant, k) if commander else setpoint_inputs(k)
        plant.do_step(H, *inputs)
        assert native.step(k * H, H, inputs) == (0, "")
        expected.append(python_outputs(plant))
        actual.append(native.outputs())
    return np.array(expected), np.array(actual)


@pytest.mark.slow
@pytest.mark.parametrize("input_mode", [0, 1], ids=["setpoint", "torque"])
@pytest.mark.parametrize("name, factors", plant_variants(), ids=[name for name, _ in plant_variants()])
def test_the_16_robots_give_the_same_outputs_over_3_s(lib, name, factors, input_mode):
    expected, actual = run_3_seconds(lib, PlantConfig(input_mode=input_mode, **factors))
    deviation = np.abs(actual - expected)
    assert deviation.max() <= TOLERANCE, (OUTPUTS[int(np.argmax(deviation.max(axis=0)))], deviation.max())
    # the run is not trivial: the robot moved and the torques were not zero
    assert np.ptp(expected[:, OUTPUTS.index("phi")]) > 0.05 and np.ptp(expected[:, OUTPUTS.index("gamma")]) > 0.05
    assert np.max(np.abs(expected[:, OUTPUTS.index("tau1")])) > 0.01


@pytest.mark.parametrize("changes", [
    {"viscous1": 0.02, "viscous2": 0.01, "coulomb1": 0.01, "coulomb2": 0.02},
    {"tau_max1": 0.6, "tau_max2": 0.48, "Kp1": 300.0, "Kd1": 30.0},
    {"gravity_on": False, "phi_dot0": 0.4, "gamma_dot0": -0.3},
    {"substeps": 3, "insertion_depth": 0.0},
    {"insertion_depth": 0.1, "phi0": -2.0, "gamma0": 1.2, "singularity_margin": 0.2},
    {"input_mode": 1, "coulomb1": 0.05, "tau_max2": 0.15, "mass_factor_distal_2": 3.0, "com_factor_proximal_1": 0.5},
], ids=["friction", "torque-limits", "no-gravity", "substeps", "depth-and-pose", "torque-mode-friction"])
def test_friction_limits_gravity_and_substeps_give_the_same_outputs(lib, changes):
    config = replace(PlantConfig(), **changes)
    commander = TorqueCommander(config)

    def step_at(plant, k):
        if k == 1000:
            return None
        return k * H, H, commander(plant, k) if config.input_mode == 1 else setpoint_inputs(k)

    worst, failures = assert_same_run(lib, config, step_at)
    assert failures == 0 and worst <= TOLERANCE


@pytest.mark.slow
def test_host_flags_with_fused_multiply_add_give_the_same_numbers(tmp_path):
    """A host compiling the sources in GNU C mode for its own CPU (FMA where it has it, which GNU C
    modes contract into by default) still gets the Python numbers: the source turns contraction off
    itself."""
    flags = ["-std=gnu99", "-O2", "-march=native", "-fPIC", "-Wall", "-Wextra", "-Werror"]
    host = load_library(compile_library(tmp_path, flags=flags))
    for name, factors in plant_variants()[:2]:
        for input_mode in (0, 1):
            expected, actual = run_3_seconds(host, PlantConfig(input_mode=input_mode, **factors))
            assert np.array_equal(expected, actual), (name, input_mode, np.max(np.abs(expected - actual)))


def test_initialize_again_resets_to_the_initial_state(lib):
    native, config = NativeRobot(lib), PlantConfig(phi_dot0=0.1)
    assert native.initialize(config) == (0, "")
    initial = native.outputs()
    for k in range(50):
        native.step(k * H, H, (0.1, 0.0, 0.0, 0.0))
    assert native.outputs() != initial
    assert native.initialize(config) == (0, "")
    assert native.outputs() == initial == python_outputs(Plant(config))


# ------------------------------------------------------------------------------ errors

def bad_parameter_cases():
    """Every range bound of PARAMETER_INFO just outside (both sides), NaN and ±inf for every Real,
    and the workspace checks on gamma0."""
    cases = []
    for name, info in PARAMETER_INFO.items():
        if info.type == "Boolean":
            continue
        integer = info.type == "Integer"
        for bound, direction in ((info.min, -1), (info.max, 1)):
            if bound is not None:
                outside = bound + direction if integer else (
                    bound + direction * max(abs(bound), 1.0) * 1e-3 if bound != 0 else -1e-300)
                cases.append((name, int(outside) if integer else float(outside)))
        if not integer:
            cases += [(name, math.nan), (name, math.inf), (name, -math.inf)]
    margin = PlantConfig().singularity_margin
    low, high = abs(SHEET.proximal_arc - SHEET.distal_arc), SHEET.proximal_arc + SHEET.distal_arc
    cases += [("gamma0", low + margin), ("gamma0", high - margin), ("gamma0", 0.01), ("gamma0", 1.5)]
    return cases


@pytest.mark.parametrize("field, value", bad_parameter_cases())
def test_every_bad_parameter_gives_the_python_message_and_an_error(lib, field, value):
    config = replace(PlantConfig(), **{field: value})
    plant, status, message = python_initialize(config)
    assert plant is None and status == 2 and message.startswith(f"bad parameter: parameter {field} = ")
    native = NativeRobot(lib)
    assert native.initialize(config) == (status, message)
    # a failed initialization leaves no usable model behind
    assert native.step(0.0, H, (0.0,) * 4) == \
        (2, "robot_do_step: the model is not initialized (robot_initialize failed or was not called)")


def test_a_margin_that_leaves_no_workspace_gives_the_python_message(tmp_path):
    """With alpha = beta = 20 deg the workspace is 0.698 rad wide: a margin of 0.4 rad leaves none."""
    sheet = replace(SHEET, proximal_arc=math.radians(20.0), distal_arc=math.radians(20.0))
    narrow = load_library(compile_library(tmp_path, sheet))
    config = PlantConfig(gamma0=0.3, singularity_margin=0.4)
    plant, status, message = python_initialize(config, sheet)
    assert status == 2 and "leaves no workspace" in message
    assert NativeRobot(narrow).initialize(config) == (status, message)


@pytest.mark.parametrize("h, inputs", [
    (0.0, (0.0, 0.0, 0.0, 0.0)),
    (-1e-3, (0.0, 0.0, 0.0, 0.0)),
    (math.nan, (0.0, 0.0, 0.0, 0.0)),
    (math.inf, (0.0, 0.0, 0.0, 0.0)),
    (H, (math.nan, 0.0, 0.0, 0.0)),
    (H, (0.0, -math.inf, 0.0, 0.0)),
    (H, (0.0, 0.0, math.inf, 0.0)),
    (H, (0.0, 0.0, 0.0, math.nan)),
])
def test_bad_step_arguments_are_discarded_with_the_python_message(lib, h, inputs):
    steps = [(k * H, H, (0.01, 0.0, 0.0, 0.0)) for k in range(5)] + [(5 * H, h, inputs), (5 * H, H, (0.0,) * 4)]
    worst, failures = assert_same_run(lib, PlantConfig(phi_dot0=0.2), steps)
    assert failures == 1


@pytest.mark.parametrize("config, tau, h, n", [
    # free fall in torque mode: gamma -> alpha + beta (tests/test_plant_model.py)
    (PlantConfig(input_mode=1, phi0=-math.pi / 2, gamma0=1.3), (0.0, 0.0), H, 2000),
    # torques pushing gamma to 0 (the lower singularity)
    (PlantConfig(input_mode=1), (0.5, -0.5), H, 1000),
    # an RK4 stage beyond alpha + beta (reported against the plant's margin)
    (PlantConfig(input_mode=1, gravity_on=False, gamma0=1.3, gamma_dot0=2.0), (0.0, 0.0), 0.5, 1),
    (PlantConfig(input_mode=1, gravity_on=False, gamma0=0.2, gamma_dot0=-3.0), (0.0, 0.0), H, 1000),
    (PlantConfig(input_mode=1, gravity_on=False, gamma0=1.4, gamma_dot0=3.0, singularity_margin=0.001),
     (0.0, 0.0), H, 1000),
], ids=["upper", "lower", "stage", "toward-lower", "small-margin"])
def test_singularities_are_discarded_with_the_python_message_and_the_last_good_state(lib, config, tau, h, n):
    steps = [(k * h, h, (0.0, 0.0) + tau) for k in range(n)]
    worst, failures = assert_same_run(lib, config, steps)
    assert failures >= 1  # every later step is refused too, from the same last good state


def test_reading_the_outputs_between_steps_changes_no_number(lib):
    """robot_outputs keeps the dynamics terms at the state for the next step's first RK4 stage: a run
    read after every step, one never read, and one re-initialized with other parameters at the same
    state (the kept terms must be dropped) give exactly (bit for bit) the numbers of a fresh model."""
    steps = [(k * H, H, (0.05 * math.sin(k / 7.0), -0.03, 0.02, -0.01)) for k in range(120)]

    def run(config, read_every_step, before=None):
        native = NativeRobot(lib)
        if before is not None:  # the same state, other terms: the kept ones are stale
            assert native.initialize(before)[0] == 0
            native.outputs()
        assert native.initialize(config)[0] == 0
        for t, h, inputs in steps:
            assert native.step(t, h, inputs)[0] == 0
            if read_every_step:
                native.outputs()
        return native.outputs()

    for mode in (0, 1):
        config = PlantConfig(input_mode=mode)
        heavier = replace(config, mass_factor_distal_1=1.3, Kp1=config.Kp1 * 0.7)
        reference = run(config, False)
        assert run(config, True) == reference
        assert run(config, True, before=heavier) == reference
        assert run(heavier, True) != reference


def test_a_step_whose_substep_count_overflows_is_discarded_naming_the_limit(lib):
    """h = 1e300 s with a 1e200 N m command: h * rate / 0.1 overflows to inf. The C discards the step
    (state and outputs unchanged) with the substep rule's message."""
    native = NativeRobot(lib)
    assert native.initialize(PlantConfig(input_mode=1)) == (0, "")
    before = native.outputs()
    status, message = native.step(0.0, 1e300, (0.0, 0.0, 1e200, 0.0))
    assert status == 1 and message.startswith("step from t = 0 s with h = 1.0000000000000001e+300 s failed: "
                                              "do_step from phi = ")
    assert "needs inf RK4 substeps" in message and "expected at most 1000000 substeps" in message
    assert native.outputs() == before


def test_the_python_plant_discards_an_overflowing_substep_count_as_the_c_does(lib):
    """h · rate overflows to inf: both refuse the step ("needs inf RK4 substeps"), keep the state."""
    assert assert_same_run(lib, PlantConfig(input_mode=1), [(0.0, 1e300, (0.0, 0.0, 1e200, 0.0))])[1] == 1
    plant, _, _ = python_initialize(PlantConfig(input_mode=1), None)
    status, message = python_step(plant, 0.0, 1e300, (0.0, 0.0, 1e200, 0.0))
    assert status != 0 and "needs inf RK4 substeps" in message, message


def test_random_parameters_and_steps_agree_in_numbers_messages_and_codes(lib):
    """Seeded fuzz: random parameters (sometimes out of range) and steps (sometimes with a bad size,
    a non-finite input or a huge command); both flavours must agree on every status, message and
    output."""
    rng = random.Random(11)
    real = [n for n in KINDS["Real"] if n not in ("gamma0",)]
    total_failures = 0
    for _case in range(40):
        changes = {}
        for name in rng.sample(real, 6):
            info = PARAMETER_INFO[name]
            low = info.min if info.min is not None else -3.0
            high = info.max if info.max is not None else low + 3.0
            changes[name] = rng.uniform(low, high) if rng.random() < 0.95 else rng.choice(
                [low - 1.0, high + 1.0, math.nan])
        changes["gamma0"] = rng.uniform(0.1, 1.5)
        changes["input_mode"] = rng.choice([0, 1])
        changes["gravity_on"] = rng.random() < 0.7
        changes["substeps"] = rng.choice([1, 1, 2, 5])
        config = replace(PlantConfig(), **changes)
        steps, t = [], 0.0
        for _k in range(60):
            h = rng.choice([H, H, H, 1e-4, 0.02, 0.0, -H, math.nan, math.inf, 1e300])
            inputs = [rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-2, 2), rng.uniform(-2, 2)]
            if rng.random() < 0.05:
                inputs[rng.randrange(4)] = rng.choice([math.nan, math.inf, -math.inf, 1e200])
            steps.append((t, h, tuple(inputs)))
            t += H
        worst, failures = assert_same_run(lib, config, steps)
        total_failures += failures
    assert total_failures > 0  # the fuzz did reach the error paths


# ------------------------------------------------------------------------------ the C API itself

def test_null_pointers_and_short_message_buffers_are_safe(lib):
    native = NativeRobot(lib)
    config = PlantConfig(Kp1=-1.0)
    reals = (ctypes.c_double * len(KINDS["Real"]))(*[getattr(config, n) for n in KINDS["Real"]])
    ints = (ctypes.c_int * len(KINDS["Integer"]))(*[getattr(config, n) for n in KINDS["Integer"]])
    bools = (ctypes.c_int * 1)(1)
    full = python_initialize(config)[2]
    size = len(full) + 16
    for length in (1, 2, 10, len(full), len(full) + 1):
        buffer = ctypes.create_string_buffer(b"x" * size, size)
        assert lib.robot_initialize(native.model, reals, ints, bools, buffer, length) == 2
        assert buffer.raw[:length] == full.encode()[:length - 1] + b"\0"
        assert buffer.raw[length:] == b"x" * (size - length)  # nothing written past msg_len
    assert lib.robot_initialize(native.model, reals, ints, bools, None, 0) == 2
    assert lib.robot_initialize(None, reals, ints, bools, native.msg, native.MSG_LEN) == 2
    assert native.msg.value == b"robot_initialize: the model pointer is NULL"
    assert lib.robot_initialize(native.model, None, ints, bools, native.msg, native.MSG_LEN) == 2
    assert native.msg.value == b"robot_initialize: a parameter array pointer is NULL"
    assert lib.robot_initialize(native.model, reals, ints, None, native.msg, native.MSG_LEN) == 2
    assert native.initialize(PlantConfig()) == (0, "")
    assert lib.robot_do_step(native.model, 0.0, H, None, native.msg, native.MSG_LEN) == 2
    assert native.msg.value == b"robot_do_step: the inputs pointer is NULL"
    assert lib.robot_do_step(None, 0.0, H, native._inputs, native.msg, native.MSG_LEN) == 2
    lib.robot_outputs(None, native._outputs)  # does nothing
    lib.robot_outputs(native.model, None)
    fresh = NativeRobot(lib)  # zeroed memory: not initialized
    assert fresh.step(0.0, H, (0.0,) * 4)[0] == 2


def _doubles(rng: random.Random, n: int):
    special = [0.0, -0.0, 1.0, -1.0, 0.1, 0.5, 1e16, 1e15, 9999999999999998.0, 1e-4, 1e-5, 0.0001234,
               123456789012345678.0, 1e22, 1e23, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
               math.pi, 0.0872664625997165, 1 / 3, 2.0 ** 53, 2.0 ** -20, 100.0, 1.5e-7, 12345.678]
    # powers of two and their neighbours: there the rounding interval is lopsided and the nearest
    # short decimal string may not read back while its neighbour does (7.120236347223045e-307)
    powers = [math.ldexp(1.0, e) for e in range(-1074, 1024)]
    special += powers + [math.nextafter(p, math.inf) for p in powers] + [math.nextafter(p, 0.0) for p in powers]
    values = special + [-x for x in special]
    values += [struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0] for _ in range(n)]
    values += [rng.uniform(-10, 10) for _ in range(n)]
    values += [10.0 ** rng.uniform(-30, 30) for _ in range(n)]
    return values


def test_numbers_in_messages_are_python_s_format_g(lib):
    """robot_format_g = Python's format(x, '.17g') / '.6g' / '.4g': the messages' numbers, "nan"
    for every NaN (printf may write "-nan")."""
    buffer = ctypes.create_string_buffer(64)
    values = _doubles(random.Random(7), 2000) + [math.nan, -math.nan, math.inf, -math.inf, 0.5, 0.00001,
                                                 999999.5, 9999995.0, 0.0001, 123456.5, 1234565.0]
    for x in values:
        for prec in (4, 6, 17):
            lib.robot_format_g(x, prec, buffer, 64)
            assert buffer.value.decode() == format(x, f".{prec}g"), (x, prec)


def test_numbers_in_messages_have_a_point_in_a_comma_locale(tmp_path):
    """A host that sets a comma-decimal locale (Qt applications do) gets the same text: '.'."""
    program = tmp_path / "locale_g.c"
    program.write_text('#include <locale.h>\n#include <stdio.h>\n#include "diamond_robot.h"\n'
                       'int main(void) { char buf[64]; const char *l = setlocale(LC_ALL, "de_DE.UTF-8");\n'
                       '  if (l == NULL) l = setlocale(LC_ALL, "fr_FR.UTF-8");\n'
                       '  robot_format_g(0.25, 17, buf, sizeof buf); printf("%s %s\\n", l ? "set" : "none", buf);'
                       ' return 0; }\n')
    sources = [str(p) for p in write_robot_sources(tmp_path) if p.suffix == ".c"]
    exe = tmp_path / "locale_g"
    subprocess.run(["gcc", *CFLAGS, "-o", str(exe), str(program), *sources, "-lm"],
                   check=True, capture_output=True, text=True, timeout=120)
    state, text = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
    if state == "none":
        pytest.skip("no comma-decimal locale (de_DE.UTF-8, fr_FR.UTF-8) installed")
    assert text == "0.25"
