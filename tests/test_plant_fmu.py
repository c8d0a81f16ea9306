"""DiamondRobot.fmu: its variables, equality with the pure `Plant`, errors, instances, hosts.

The reference is the pure model (`plant_fmu.runtime.robot.Plant`) stepped directly: the slave must be a
lossless forwarder, so the FMU must reproduce it to 1e-12 through FMPy and (to the CSV's six
decimals) through ecos, a host process without Python.
"""
from __future__ import annotations

import re
import shutil
import zipfile
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from fmu_harness import ECOS_CSV_RESOLUTION, FmuRunner, instantiate, run_ecos, run_fmpy

from fmibuild import check_fmu
from plant_fmu.build import build_plant_fmu
from plant_fmu.runtime.datasheet import load_datasheet
from plant_fmu.runtime.robot import INPUT_INFO, OUTPUT_INFO, PARAMETER_INFO, Plant, PlantConfig

OUTPUTS = list(OUTPUT_INFO)


@pytest.fixture(scope="session")
def plant_fmu(tmp_path_factory) -> Path:
    return build_plant_fmu(tmp_path_factory.mktemp("plant_fmu"))


def _pure_run(config: PlantConfig, inputs: np.ndarray, h: float) -> np.ndarray:
    """Outputs before each step k (rows), stepping the pure Plant with inputs[k] = (u1, u2, τ1, τ2)."""
    plant = Plant(config, load_datasheet())
    rows = []
    for row in inputs:
        rows.append([getattr(plant, name) for name in OUTPUTS])
        plant.do_step(h, *row)
    rows.append([getattr(plant, name) for name in OUTPUTS])
    return np.array(rows)


def _fmu_run(runner: FmuRunner, inputs: np.ndarray, h: float) -> np.ndarray:
    in_vrs = [runner.refs[n] for n in INPUT_INFO]
    rows = []
    for k, row in enumerate(inputs):
        rows.append(runner.real(OUTPUTS))
        runner.slave.setReal(in_vrs, list(row))
        runner.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    rows.append(runner.real(OUTPUTS))
    return np.array(rows)


def _setpoint_inputs(steps: int, h: float) -> np.ndarray:
    t = np.arange(steps) * h
    return np.column_stack([0.05 * np.sin(7.0 * t), -0.04 * (t > 0.1), 0 * t, 0 * t])


def test_archive_has_no_problem(plant_fmu):
    assert check_fmu(plant_fmu) == []


def test_variables_are_the_interface(plant_fmu):
    """docs/interfaces.md: inputs, outputs and every PlantConfig field as a parameter."""
    from fmpy import read_model_description

    description = read_model_description(str(plant_fmu))
    by_name = {v.name: v for v in description.modelVariables}
    inputs = {n for n, v in by_name.items() if v.causality == "input"}
    outputs = {n for n, v in by_name.items() if v.causality == "output"}
    parameters = {n for n, v in by_name.items() if v.causality == "parameter"}
    assert inputs == {"u1", "u2", "tau_cmd1", "tau_cmd2"}
    assert outputs == set(OUTPUTS) | {"last_error"}
    assert parameters == {f.name for f in fields(PlantConfig)}
    assert {by_name[n].type for n in ("input_mode", "substeps")} == {"Integer"}
    assert by_name["gravity_on"].type == "Boolean"
    for name in parameters:
        variable, info = by_name[name], PARAMETER_INFO[name]
        assert variable.variability == "fixed" and variable.initial == "exact"
        assert variable.description == info.description
        if info.type == "Real":
            assert variable.unit == (info.unit or "1")
            assert variable.min == (None if info.min is None else f"{info.min:.16g}")
            assert variable.max == (None if info.max is None else f"{info.max:.16g}")
        elif info.type == "Integer":
            assert (variable.min, variable.max) == (str(info.min), str(info.max))
    defaults = PlantConfig()
    assert float(by_name["gamma0"].start) == defaults.gamma0
    assert int(by_name["substeps"].start) == defaults.substeps
    for name in OUTPUTS:
        assert by_name[name].unit == OUTPUT_INFO[name].unit
    # every output depends on the continuous states only, but the applied torques, which Model
    # Exchange evaluates with the current inputs (co-simulation: the last step's; declared for both)
    states = {"phi", "gamma", "phi_dot", "gamma_dot"}
    for output in description.outputs:
        names = {d.name for d in output.dependencies}
        expected = states | (inputs if output.variable.name in ("tau1", "tau2") else set())
        assert names == (set() if output.variable.name == "last_error" else expected), output.variable.name
    assert [d.variable.name for d in description.derivatives] == ["phi_dot", "gamma_dot", "phi_ddot", "gamma_ddot"]
    assert [d.variable.derivative.name for d in description.derivatives] == ["phi", "gamma", "phi_dot", "gamma_dot"]


def test_simulate_fmu_equals_the_pure_plant(plant_fmu):
    """fmpy.simulate_fmu with constant inputs = Plant.do_step stepped directly, to 1e-12."""
    from fmpy import simulate_fmu

    h, steps = 0.001, 300
    start = {"u1": 0.05, "u2": -0.03, "substeps": 2}
    result = simulate_fmu(str(plant_fmu), stop_time=steps * h, step_size=h, output_interval=h,
                          start_values=start, output=OUTPUTS)
    inputs = np.tile([0.05, -0.03, 0.0, 0.0], (steps, 1))
    expected = _pure_run(PlantConfig(substeps=2), inputs, h)
    assert len(result) == steps + 1
    np.testing.assert_allclose(result["time"], np.arange(steps + 1) * h, rtol=0, atol=1e-15)
    for j, name in enumerate(OUTPUTS):
        np.testing.assert_allclose(result[name], expected[:, j], rtol=0, atol=1e-12, err_msg=name)
    assert np.ptp(result["phi"]) > 1e-3  # the robot moved


def test_hand_loop_equals_the_pure_plant(plant_fmu):
    """FMU2Slave with time-varying setpoint inputs = the pure Plant, to 1e-12."""
    h, steps = 0.001, 400
    inputs = _setpoint_inputs(steps, h)
    runner = FmuRunner(plant_fmu)
    try:
        got = _fmu_run(runner, inputs, h)
    finally:
        runner.close()
    np.testing.assert_allclose(got, _pure_run(PlantConfig(), inputs, h), rtol=0, atol=1e-12)


def test_fmu_never_imports_the_hosts_plant_fmu(plant_fmu):
    """This process has plant_fmu importable; the FMU's model is its own copy in its archive."""
    import sys

    import plant_fmu.runtime.robot as host_robot

    with zipfile.ZipFile(plant_fmu) as archive:
        package = archive.read("resources/slavemodule.txt").decode()[: -len("_slave")]
    runner = FmuRunner(plant_fmu)
    try:
        # the first instance in this process imported it from its extraction (later ones reuse it)
        shipped = sys.modules[f"{package}.model.robot"]
        assert Path(shipped.__file__).as_posix().endswith(f"/resources/{package}/model/robot.py")
        assert not Path(shipped.__file__).resolve().is_relative_to(Path(host_robot.__file__).parent)
        assert shipped is not host_robot and shipped.Plant is not host_robot.Plant
        slave_module = sys.modules[f"{package}.slave"]
        assert slave_module.Plant is shipped.Plant
    finally:
        runner.close()


def test_two_instances_with_different_parameters(plant_fmu):
    """Side by side, stepped interleaved: each instance equals its own pure Plant."""
    h, steps = 0.001, 200
    inputs = _setpoint_inputs(steps, h)
    heavy = {"mass_factor_distal_1": 1.8, "inertia_factor_proximal_2": 0.6, "Kp1": 50.0}
    torque = {"input_mode": 1, "gravity_on": False, "viscous1": 0.01}
    torque_inputs = np.column_stack([0 * inputs[:, 0], 0 * inputs[:, 0],
                                     0.02 + 0 * inputs[:, 0], -0.01 + 0 * inputs[:, 0]])
    runners = [FmuRunner(plant_fmu, "heavy", heavy), FmuRunner(plant_fmu, "torque", torque)]
    tables = [[], []]
    try:
        for k in range(steps):
            for runner, table, row in zip(runners, tables, (inputs[k], torque_inputs[k]), strict=False):
                table.append(runner.real(OUTPUTS))
                runner.slave.setReal([runner.refs[n] for n in INPUT_INFO], list(row))
                runner.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    finally:
        for runner in runners:
            runner.close()
    expected_heavy = _pure_run(PlantConfig(**heavy), inputs, h)[:-1]
    expected_torque = _pure_run(PlantConfig(**torque), torque_inputs, h)[:-1]
    np.testing.assert_allclose(np.array(tables[0]), expected_heavy, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(tables[1]), expected_torque, rtol=0, atol=1e-12)
    assert not np.allclose(expected_heavy, expected_torque)


def test_reset_recreates_the_slave(plant_fmu):
    """After fmi2Reset the instance has default parameters and the initial state again."""
    h, steps = 0.001, 50
    inputs = _setpoint_inputs(steps, h)
    runner = FmuRunner(plant_fmu, parameters={"phi0": 1.2, "Kd2": 3.0})
    try:
        _fmu_run(runner, inputs, h)
        runner.slave.reset()
        runner.slave.setupExperiment(startTime=0.0)
        runner.slave.enterInitializationMode()
        runner.slave.exitInitializationMode()
        (phi0,) = runner.real(["phi"])
        got = _fmu_run(runner, inputs, h)
    finally:
        runner.close()
    assert phi0 == PlantConfig().phi0
    np.testing.assert_allclose(got, _pure_run(PlantConfig(), inputs, h), rtol=0, atol=1e-12)


def test_data_sheet_comes_from_the_archive_resources(plant_fmu, tmp_path, monkeypatch):
    """Edit resources/diamond.toml in an extracted copy: the FMU follows that file, not plant_fmu/data
    nor the working directory."""
    from fmpy import extract

    directory = Path(extract(str(plant_fmu), unzipdir=str(tmp_path / "unzipped")))
    sheet = directory / "resources" / "diamond.toml"
    text = sheet.read_text()
    edited, count = re.subn(r"(\[links\.distal_1\][^\[]*?mass\s*=\s*)([0-9.eE+-]+)",
                            lambda m: m.group(1) + repr(2.0 * float(m.group(2))), text)
    assert count == 1
    sheet.write_text(edited)
    monkeypatch.chdir(tmp_path)
    h, steps = 0.001, 100
    inputs = _setpoint_inputs(steps, h)
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    description = read_model_description(str(plant_fmu))
    slave = FMU2Slave(guid=description.guid, unzipDirectory=str(directory),
                      modelIdentifier="DiamondRobot", instanceName="edited")
    slave.instantiate()
    refs = {v.name: v.valueReference for v in description.modelVariables}
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    rows = []
    for k, row in enumerate(inputs):
        rows.append(slave.getReal([refs[n] for n in OUTPUTS]))
        slave.setReal([refs[n] for n in INPUT_INFO], list(row))
        slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    slave.terminate()
    slave.freeInstance()
    edited_plant = _pure_run_with_sheet(sheet, inputs, h)
    np.testing.assert_allclose(np.array(rows), edited_plant, rtol=0, atol=1e-12)
    assert not np.allclose(edited_plant, _pure_run(PlantConfig(), inputs, h)[:-1], atol=1e-9)


def _pure_run_with_sheet(sheet: Path, inputs: np.ndarray, h: float) -> np.ndarray:
    plant = Plant(PlantConfig(), load_datasheet(sheet))
    rows = []
    for row in inputs:
        rows.append([getattr(plant, name) for name in OUTPUTS])
        plant.do_step(h, *row)
    return np.array(rows)


@pytest.mark.parametrize("parameters, message", [
    ({"mass_factor_distal_1": -1.0}, r"parameter mass_factor_distal_1 = -1; expected a value in \[0.1, 10\]"),
    ({"inertia_factor_proximal_2": 0.0}, r"parameter inertia_factor_proximal_2 = 0; expected"),
    ({"substeps": 0}, r"parameter substeps = 0; expected a value in \[1, 1000\]"),
    ({"input_mode": 2}, r"parameter input_mode = 2; expected a value in \[0, 1\]"),
    ({"gamma0": 0.05}, r"parameter gamma0 = 0.050000000000000003 rad is within the singularity margin"),
    ({"gamma0": 1.55}, r"parameter gamma0 = 1.55 rad is within the singularity margin"),
    ({"viscous2": -0.1}, r"parameter viscous2 = -0.10000000000000001; expected a value in \[0, 10\] N.m.s/rad"),
    ({"singularity_margin": 0.9}, r"parameter singularity_margin = 0.90000000000000002; expected a value in \[0.001, 0.5\]"),
    ({"insertion_depth": 0.5}, r"parameter insertion_depth = 0.5; expected a value in \[0, 0.1\] m"),
    ({"phi0": 1e17}, r"parameter phi0 = 1e\+17; expected a value in \[-6.28319, 6.28319\] rad"),
    ({"Kd2": 1e5}, r"parameter Kd2 = 100000; expected a value in \[0, 10000\] 1/s"),
])
def test_bad_parameters_fail_initialization(plant_fmu, parameters, message):
    """fmi2ExitInitializationMode fails; the message names parameter, value and allowed range."""
    from fmpy.fmi1 import FMICallException

    slave, refs, description, directory = instantiate(plant_fmu)
    types = {v.name: v.type for v in description.modelVariables}
    try:
        slave.setupExperiment(startTime=0.0)
        for name, value in parameters.items():
            setter = slave.setInteger if types[name] == "Integer" else slave.setReal
            setter([refs[name]], [value])
        slave.enterInitializationMode()
        with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
            slave.exitInitializationMode()
        (error,) = slave.getString([refs["last_error"]])
        error = error.decode()
        assert error.startswith("FMU 'DiamondRobot' instance 'instance': bad parameter: ")
        assert re.search(message, error), error
    finally:
        slave.freeInstance()
        shutil.rmtree(directory, ignore_errors=True)


def test_singular_state_discards_the_step_with_pose_and_margin(plant_fmu):
    """Torque mode pushing γ to 0: the step is discarded (fmi2Discard), the message gives φ, γ and
    the margin, and the outputs stay at the last good, finite state."""
    from fmpy.fmi1 import FMICallException

    h = 0.001
    runner = FmuRunner(plant_fmu, parameters={"input_mode": 1})
    plant = Plant(PlantConfig(input_mode=1), load_datasheet())
    try:
        runner.slave.setReal([runner.refs["tau_cmd1"], runner.refs["tau_cmd2"]], [0.5, -0.5])
        k = 0
        with pytest.raises(FMICallException) as failure:
            while k < 1000:
                runner.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
                plant.do_step(h, 0.0, 0.0, 0.5, -0.5)
                k += 1
        assert failure.value.status == 2  # fmi2Discard
        assert 50 < k < 1000
        (error,) = runner.slave.getString([runner.refs["last_error"]])
        error = error.decode()
        assert re.search(rf"step from t = {k * h:.17g} s with h = 0.001 s failed: pose phi = [0-9.]+ rad, "
                         r"gamma = [0-9.]+ rad .* from the singularity gamma -> 0 .*the singularity "
                         r"margin is 0.0872665 rad", error), error
        values = np.array(runner.real(OUTPUTS))
        assert np.all(np.isfinite(values))
        np.testing.assert_allclose(values, [getattr(plant, n) for n in OUTPUTS], rtol=0, atol=1e-12)
    finally:
        runner.close()


@pytest.mark.slow
def test_plant_and_two_controller_fmus_in_one_process(plant_fmu, tmp_path):
    """A closed loop plant + controller A while controller B runs alongside: every FMU equals its
    reference (pure Plant; scipy ZOH of each controller's spec)."""
    import json

    from scipy import signal

    from controller_fmu.fmu_build import build_controller_fmu

    def spec(name, gains):
        channels = [{"name": ch, "A": [[-10.0]], "B": [[1.0]], "C": [[g * 10.0]], "D": [[g]]}
                    for ch, g in zip(("phi", "gamma"), gains, strict=False)]
        data = {"format": "eyecosim-controller", "format_version": 1, "name": name, "kind": "lti",
                "method": "lead test", "preset": "test", "channels": channels, "design": {},
                "package_version": "0.1.0", "created": "2026-12-13T06:00:00Z"}
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps(data))
        return build_controller_fmu(path, tmp_path / "fmus"), gains

    (fmu_a, gains_a), (fmu_b, gains_b) = spec("LoopA", (0.8, 0.6)), spec("LoopB", (2.0, 3.0))
    h, steps, reference = 0.001, 300, (0.05, -0.03)
    plant, a, b = FmuRunner(plant_fmu, "plant"), FmuRunner(fmu_a, "a"), FmuRunner(fmu_b, "b")
    got_y, got_b = [], []
    try:
        for runner in (a, b):
            runner.slave.setReal([runner.refs["r1"], runner.refs["r2"]], list(reference))
        for k in range(steps):
            y = plant.real(["y1", "y2"])
            got_y.append(y)
            for runner in (a, b):
                runner.slave.setReal([runner.refs["y1"], runner.refs["y2"]], y)
            u = a.real(["u1", "u2"])
            got_b.append(b.real(["u1", "u2"]))
            plant.slave.setReal([plant.refs["u1"], plant.refs["u2"]], u)
            for runner in (plant, a, b):
                runner.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    finally:
        for runner in (plant, a, b):
            runner.close()

    def zoh(gain):
        system = tuple(np.array(m) for m in ([[-10.0]], [[1.0]], [[gain * 10.0]], [[gain]]))
        ad, bd, cd, dd, _ = signal.cont2discrete(system, h)
        return ad.item(), bd.item(), cd.item(), dd.item()

    pure = Plant(PlantConfig(), load_datasheet())
    xa, xb = [0.0, 0.0], [0.0, 0.0]
    want_y, want_b = [], []
    for _ in range(steps):
        y = (pure.y1, pure.y2)
        want_y.append(y)
        u, ub = [], []
        for i in range(2):
            e = reference[i] - y[i]
            ad, bd, cd, dd = zoh(gains_a[i])
            u.append(cd * xa[i] + dd * e)
            xa[i] = ad * xa[i] + bd * e
            ad, bd, cd, dd = zoh(gains_b[i])
            ub.append(cd * xb[i] + dd * e)
            xb[i] = ad * xb[i] + bd * e
        want_b.append(ub)
        pure.do_step(h, u[0], u[1])
    np.testing.assert_allclose(np.array(got_y), np.array(want_y), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(got_b), np.array(want_b), rtol=0, atol=1e-12)
    assert abs(want_y[-1][0]) > 1e-3  # the loop moved the robot


@pytest.mark.slow
@pytest.mark.interop
def test_ecos_runs_the_plant_without_python(plant_fmu, tmp_path):
    """`env -i ecos simulate --path DiamondRobot.fmu --stopTime 0.5 --stepSize 0.001`: succeeds in a
    process without Python and its CSV equals FMPy's run of the same scenario."""
    actions = [(0.0, "u1", 0.05), (0.2, "u2", -0.04)]
    ecos = run_ecos(plant_fmu, tmp_path, 0.5, 0.001, actions)
    fmpy = run_fmpy(plant_fmu, 0.5, 0.001, actions)
    assert ecos["phi"].shape == fmpy["phi"].shape == (500,)
    for name in OUTPUTS:
        np.testing.assert_allclose(ecos[name], fmpy[name], rtol=0, atol=ECOS_CSV_RESOLUTION, err_msg=name)
    assert np.ptp(fmpy["y1"]) > 0.01 and np.ptp(fmpy["y2"]) > 0.01
    # and with no scenario at all, the plain command of the brief
    plain = run_ecos(plant_fmu, tmp_path / "plain", 0.5, 0.001)
    np.testing.assert_allclose(plain["gamma"], run_fmpy(plant_fmu, 0.5, 0.001)["gamma"], rtol=0,
                               atol=ECOS_CSV_RESOLUTION)


@pytest.mark.parametrize("h", [10.0, 0.5])
def test_a_large_communication_step_equals_the_plant_in_one_millisecond_steps(plant_fmu, h):
    """Issue 11 item 6: h = 10 s returned fmi2OK with φ = 31 126 rad. Now the FMU takes the substeps
    the rule asks for; it must equal the pure Plant stepped by 1 ms to the RK4 error bound of
    tests/test_substep_rule.py (there: ≤ 1e-4 of the excursion; asserted here with 1e-6 rad, since
    both runs are far inside it, |λ| dt ≤ 0.02)."""
    runner = FmuRunner(plant_fmu)
    fine = Plant(PlantConfig(), load_datasheet())
    try:
        runner.slave.setReal([runner.refs["u1"], runner.refs["u2"]], [0.1, -0.05])
        runner.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
        for _ in range(round(h / 1e-3)):
            fine.do_step(1e-3, 0.1, -0.05)
        np.testing.assert_allclose(runner.real(["phi", "gamma"]), [fine.phi, fine.gamma], rtol=0, atol=1e-6)
    finally:
        runner.close()


def test_a_step_too_large_for_the_rule_is_discarded_naming_the_limit(plant_fmu):
    from fmpy.fmi1 import FMICallException

    runner = FmuRunner(plant_fmu)
    try:
        before = runner.real(OUTPUTS)
        with pytest.raises(FMICallException) as failure:
            runner.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e6)
        assert failure.value.status == 2  # fmi2Discard
        (error,) = runner.slave.getString([runner.refs["last_error"]])
        assert re.search(r"h = 1000000 s needs \d+ RK4 substeps .*expected at most 1000000 substeps, "
                         r"i.e. h <= [0-9.]+ s; the state is unchanged", error.decode()), error
        assert runner.real(OUTPUTS) == before
    finally:
        runner.close()
