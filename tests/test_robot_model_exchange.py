"""Model Exchange of the native DiamondRobot.fmu (issue 16 item 5).

The same FMU also implements FMI 2.0 Model Exchange: states x = (phi, gamma, phi_dot, gamma_dot),
derivatives from the dynamics the co-simulation step integrates, the singularity margin as event
indicators, exact directional derivatives. Checked here: the model descriptions of the two flavours
differ by <ModelExchange> alone; the derivatives are the Python plant's acceleration bit for bit;
the directional derivatives against central differences (tolerance from step size and curvature);
the linearization at the operating point is the IDC + PD loop's decoupled second-order model; FMPy's
ModelExchange run of the paper step agrees with the co-simulation run within the two solvers' own
error estimates; every misuse is refused with a message.
"""
from __future__ import annotations

import ctypes
import math
import sys
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2Real

from plant_fmu.build import build_native_plant_fmu, build_plant_fmu
from plant_fmu.runtime.robot import INPUT_INFO, OUTPUT_INFO, Plant, PlantConfig
from plant_fmu.runtime.states import ACCELERATIONS, STATES

EPS = sys.float_info.epsilon
pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the native FMU is built for linux64")


@pytest.fixture(scope="module")
def robot_fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("robot_me")
    python_fmu = build_plant_fmu(folder / "python")
    return python_fmu, build_native_plant_fmu(python_fmu, folder)


class MeRobot:
    """The native robot instantiated as Model Exchange through FMPy, initialized with `parameters`."""

    def __init__(self, fmu, directory, parameters=None, initialize=True):
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.model = FMU2Model(guid=self.md.guid, unzipDirectory=directory,
                               modelIdentifier=self.md.modelExchange.modelIdentifier, instanceName="me")
        self.model.instantiate()
        if initialize:
            self.model.setupExperiment(startTime=0.0)
            self.model.enterInitializationMode()
            for name, value in (parameters or {}).items():
                if isinstance(value, bool):
                    self.model.setBoolean([self.vr[name]], [value])
                elif isinstance(value, int):
                    self.model.setInteger([self.vr[name]], [value])
                else:
                    self.model.setReal([self.vr[name]], [value])
            self.model.exitInitializationMode()
            self.model.newDiscreteStates()
            self.model.enterContinuousTimeMode()

    def set_inputs(self, u):
        self.model.setReal([self.vr[n] for n in INPUT_INFO], list(u))

    def set_state(self, x):
        self.model.setContinuousStates((fmi2Real * 4)(*x), 4)

    def state(self):
        x = (fmi2Real * 4)()
        self.model.getContinuousStates(x, 4)
        return list(x)

    def derivatives(self):
        dx = (fmi2Real * 4)()
        self.model.getDerivatives(dx, 4)
        return list(dx)

    def outputs(self):
        return self.model.getReal([self.vr[n] for n in OUTPUT_INFO])

    def jacobian(self, unknowns, knowns):
        """[d unknown_i / d known_j] by fmi2GetDirectionalDerivative, one seed per known."""
        refs = [self.vr[n] for n in unknowns]
        return np.array([self.model.getDirectionalDerivative(refs, [self.vr[k]], [1.0]) for k in knowns]).T

    def last_error(self):
        return self.model.getString([self.vr["last_error"]])[0].decode()

    def close(self):
        self.model.terminate()
        self.model.freeInstance()


@pytest.fixture(scope="module")
def unzipped(robot_fmus, tmp_path_factory):
    return extract(str(robot_fmus[1]), str(tmp_path_factory.mktemp("robot_me_unzipped")))


DERIVATIVES = ["phi_dot", "gamma_dot", *ACCELERATIONS]


# ------------------------------------------------------------------------------ the model description

def _canonical(root, drop_model_exchange):
    """The description without what differs by construction between flavours (GUID, tool, time,
    needsExecutionTool, the native's SourceFiles) and, if asked, without <ModelExchange>."""
    for key in ("guid", "generationTool", "generationDateAndTime"):
        root.attrib.pop(key, None)
    cosim = root.find("CoSimulation")
    cosim.attrib.pop("needsExecutionTool", None)
    for files in cosim.findall("SourceFiles"):
        cosim.remove(files)
    me = root.find("ModelExchange")
    if drop_model_exchange and me is not None:
        root.remove(me)
    return [(n.tag, sorted(n.attrib.items()), (n.text or "").strip()) for n in root.iter()]


def test_the_model_descriptions_differ_by_the_model_exchange_element_alone(robot_fmus):
    python_root, native_root = (ElementTree.fromstring(zipfile.ZipFile(f).read("modelDescription.xml"))
                                for f in robot_fmus)
    assert python_root.find("ModelExchange") is None
    me = native_root.find("ModelExchange")
    assert me is not None and me.get("providesDirectionalDerivative") == "true"
    assert me.get("modelIdentifier") == native_root.find("CoSimulation").get("modelIdentifier")
    assert _canonical(python_root, False) == _canonical(native_root, True)
    assert _canonical(python_root, False) != _canonical(
        ElementTree.fromstring(zipfile.ZipFile(robot_fmus[1]).read("modelDescription.xml")), False)
    md = read_model_description(str(robot_fmus[1]))
    assert [d.variable.name for d in md.derivatives] == DERIVATIVES
    assert [d.variable.derivative.name for d in md.derivatives] == list(STATES)


def test_the_number_of_event_indicators_is_declared(robot_fmus):
    md = read_model_description(str(robot_fmus[1]))
    assert md.numberOfEventIndicators == 2


# ------------------------------------------------------------------------------ derivatives

@pytest.mark.parametrize("parameters, inputs", [
    ({}, (0.02, -0.03, 0.0, 0.0)),
    ({"mass_factor_distal_1": 1.4, "viscous1": 0.05, "coulomb2": 0.02, "tau_max1": 0.3}, (0.1, 0.05, 0.0, 0.0)),
    ({"input_mode": 1, "phi_dot0": 0.3, "gamma_dot0": -0.2}, (0.0, 0.0, 0.01, -0.02)),
])
def test_the_derivatives_are_the_python_plant_s_acceleration_bit_for_bit(robot_fmus, unzipped, parameters, inputs):
    """Same dynamics code as a co-simulation step: the Python plant's acceleration at the same state
    with the same inputs held (Plant._held, what do_step holds), equal to the last bit."""
    robot = MeRobot(robot_fmus[1], unzipped, parameters)
    try:
        plant = Plant(PlantConfig(**parameters))
        for x in (plant.state, (plant.phi + 0.1, plant.gamma - 0.2, 0.4, -0.7)):
            robot.set_inputs(inputs)
            robot.set_state(x)
            plant._set_state(*x)
            plant._held[:] = [plant.config.phi0 + inputs[0], plant.config.gamma0 + inputs[1], inputs[2], inputs[3]]
            assert robot.derivatives() == [x[2], x[3], *plant.acceleration()]
            outputs = dict(zip(OUTPUT_INFO, robot.outputs(), strict=True))
            assert [outputs[n] for n in OUTPUT_INFO] == [float(getattr(plant, n)) for n in OUTPUT_INFO]
            assert robot.model.getReal([robot.vr[n] for n in ACCELERATIONS]) == list(plant.acceleration())
    finally:
        robot.close()


def _fd_check(values, h, analytic, at, floor):
    """Central differences of `values(t)` (a vector function of one variable) at 0 against
    `analytic`. Tolerance: the central difference's truncation h^2/6 |f'''| (f''' estimated by the
    third difference at 10 h, with a factor 4 for its own variation), the rounding of the values,
    2 * 4 eps max(|f|, floor) / (2 h) (each value within a few ulps of the largest intermediate it is
    computed from, `floor`), and the rounding of
    the perturbed argument `at` +- h (off by up to eps |at| each: 2 eps |at| |f'| / h)."""
    f = {k: np.asarray(values(k * h)) for k in (-1, 1)}
    big = 10.0 * h
    third = (np.asarray(values(2 * big)) - 2 * np.asarray(values(big)) + 2 * np.asarray(values(-big))
             - np.asarray(values(-2 * big))) / (2 * big ** 3)
    scale = np.maximum(np.maximum(np.abs(f[1]), np.abs(f[-1])), floor)
    central = (f[1] - f[-1]) / (2 * h)
    tolerance = (4.0 * h ** 2 / 6.0 * np.abs(third) + 8.0 * EPS * scale / (2 * h)
                 + 2.0 * EPS * abs(at) * np.abs(analytic) / h + 1e-300)
    assert np.all(np.abs(central - analytic) <= tolerance), (central, analytic, tolerance)
    return central


@pytest.mark.parametrize("parameters", [{}, {"mass_factor_proximal_2": 0.6, "viscous2": 0.04, "input_mode": 0},
                                        {"input_mode": 1, "gravity_on": False}])
def test_directional_derivatives_equal_central_differences(robot_fmus, unzipped, parameters):
    robot = MeRobot(robot_fmus[1], unzipped, parameters)
    try:
        inputs = [0.03, -0.02, 0.01, -0.015]
        x0 = [robot.state()[0] + 0.05, robot.state()[1] - 0.1, 0.3, -0.2]
        unknowns = DERIVATIVES[2:] + list(OUTPUT_INFO)
        robot.set_inputs(inputs)
        robot.set_state(x0)
        jac = robot.jacobian(unknowns, list(STATES) + list(INPUT_INFO))

        def at(j):
            def evaluate(t):
                x, u = list(x0), list(inputs)
                if j < 4:
                    x[j] += t
                else:
                    u[j - 4] += t
                robot.set_inputs(u)
                robot.set_state(x)
                return robot.derivatives()[2:] + robot.outputs()
            return evaluate

        # the accelerations are M^-1 (J^T tau - h): their rounding is that of tau / M times cond(M)
        config = PlantConfig(**parameters)
        mass = np.array(Plant(config).dynamics.mass_matrix(x0[0], x0[1]))
        outputs = dict(zip(OUTPUT_INFO, robot.outputs(), strict=True))
        torque = abs(outputs["tau1"]) + abs(outputs["tau2"]) + config.coulomb1 + config.coulomb2
        floor = np.zeros(len(unknowns))
        floor[:2] = np.linalg.cond(mass) * torque / np.min(np.linalg.eigvalsh(mass)) + np.max(
            np.abs(robot.derivatives()[2:]))
        for j in range(8):
            _fd_check(at(j), 1e-5, jac[:, j], (x0 + inputs)[j], floor)
    finally:
        robot.close()


def test_the_linearization_is_the_idc_pd_second_order_model(robot_fmus, unzipped):
    """Nominal robot, setpoint mode, at the operating point: the IDC with the nominal model cancels
    the dynamics, so Xddot = Kp (X* - X) - Kd Xdot per channel: A = [[0, I], [-Kp, -Kd]],
    B = [[0], [Kp]], C = [I, 0] (y = X - X0), i.e. y_i/u_i = wn^2/(s^2 + 2 zeta wn s + wn^2) with
    wn^2 = Kp_i, 2 zeta wn = Kd_i, decoupled. The cancellation is exact in exact arithmetic; in
    floating point the residual is the rounding of the cancelled terms: the open robot's own
    sensitivities |d(M^-1 h)/dx| (torque mode, zero torque, the same FMU) times the conditioning of
    M (the solve) and 64 eps."""
    config = PlantConfig()
    robot = MeRobot(robot_fmus[1], unzipped)
    free = MeRobot(robot_fmus[1], unzipped, {"input_mode": 1})
    try:
        knowns = list(STATES) + ["u1", "u2"]
        jac = robot.jacobian(DERIVATIVES + ["y1", "y2"], knowns)
        open_scale = np.max(np.abs(free.jacobian(DERIVATIVES[2:], list(STATES))))
        mass = Plant(config).dynamics.mass_matrix(config.phi0, config.gamma0)
        kp, kd = np.diag([config.Kp1, config.Kp2]), np.diag([config.Kd1, config.Kd2])
        expected = np.block([[np.zeros((2, 2)), np.eye(2), np.zeros((2, 2))],
                             [-kp, -kd, kp],
                             [np.eye(2), np.zeros((2, 2)), np.zeros((2, 2))]])
        bound = 64 * EPS * np.linalg.cond(np.array(mass)) * (open_scale + config.Kp1 + config.Kp2
                                                             + config.Kd1 + config.Kd2)
        assert np.max(np.abs(jac - expected)) <= bound, (jac - expected, bound)
        a, b, c = jac[:4, :4], jac[:4, 4:], jac[4:, :4]
        for s in (0.3j, 2.0 + 5.0j, 40.0j, -3.0 + 0.1j):
            transfer = c @ np.linalg.solve(s * np.eye(4) - a, b)
            for i, (p, d) in enumerate(((config.Kp1, config.Kd1), (config.Kp2, config.Kd2))):
                wn, zeta = math.sqrt(p), d / (2.0 * math.sqrt(p))
                closed = wn ** 2 / (s ** 2 + 2 * zeta * wn * s + wn ** 2)
                assert abs(transfer[i, i] - closed) <= 1e3 * bound * abs(closed)
            assert abs(transfer[0, 1]) <= 1e3 * bound and abs(transfer[1, 0]) <= 1e3 * bound
    finally:
        robot.close()
        free.close()


# ------------------------------------------------------------------------------ against co-simulation

def test_the_model_exchange_run_of_the_paper_step_agrees_with_co_simulation(robot_fmus):
    """The paper step (0.1 rad on u2 from t = 0, 1 s) through FMPy: ModelExchange (CVode) against
    CoSimulation (RK4, h = 1 ms in the substeps the substep rule takes). Bound: each run's own error
    estimate, from the solver's tolerance or step: CVode's global error scales with its tolerance, so
    |y(rtol) - y(rtol/100)| estimates the error at rtol; RK4's error is 16/15 |y(dt) - y(dt/2)|
    (Richardson, order 4; dt/2 by twice the substeps). The two runs agree
    within the sum of the two estimates (their maxima over the run, times 2 for the estimates' own
    uncertainty), and ModelExchange converges to co-simulation's limit."""
    native = str(robot_fmus[1])
    u = np.array([(0.0, 0.0, 0.1)], dtype=[("time", float), ("u1", float), ("u2", float)])
    outputs = ["y1", "y2", "phi_dot", "gamma_dot"]
    result = simulate_fmu(native, fmi_type="CoSimulation", stop_time=1.0, step_size=1e-3, output_interval=1e-2,
                          input=u, output=outputs)
    cs_h = np.array([result[name] for name in outputs])
    first = Plant()
    first.do_step(1e-3, 0.0, 0.1)

    def plant_run(substeps):  # the native co-simulation's numbers (bit-identical flavours)
        plant = Plant(PlantConfig(substeps=substeps))
        rows = [[getattr(plant, name) for name in outputs]]
        for k in range(1, 1001):
            plant.do_step(1e-3, 0.0, 0.1)
            if k % 10 == 0:
                rows.append([getattr(plant, name) for name in outputs])
        return np.array(rows).T

    def me(rtol):
        r = simulate_fmu(native, fmi_type="ModelExchange", stop_time=1.0, output_interval=1e-2, input=u,
                         output=outputs, solver="CVode", relative_tolerance=rtol)
        return np.array([r[n] for n in outputs])

    cs_half = plant_run(2 * first.last_substeps)  # dt/2: twice the substeps the rule takes at 1 ms
    me_loose, me_tight = me(1e-7), me(1e-9)
    cs_error = 16.0 / 15.0 * np.abs(plant_run(first.last_substeps) - cs_half)
    me_error = np.abs(me_loose - me_tight)
    worst = np.max(np.abs(me_loose - cs_h), axis=1)  # per output, over the run (the errors' norms)
    assert np.all(worst <= 2.0 * (np.max(cs_error, axis=1) + np.max(me_error, axis=1)) + 4 * EPS * np.max(
        np.abs(cs_h), axis=1)), worst
    assert np.max(np.abs(me_tight - cs_half)) < np.max(np.abs(me_loose - cs_h))
    assert abs(me_tight[1, -1] - 0.1) < 0.01  # the step is followed (y2 -> 0.1)


# ------------------------------------------------------------------------------ events and bad input

def test_the_singularity_margin_ends_the_run_as_co_simulation_does(robot_fmus, unzipped):
    """Free fall (torque mode, zero torque) towards gamma -> alpha + beta: the event indicator
    crosses zero where a co-simulation step is discarded; the run ends with the same message."""
    robot = MeRobot(robot_fmus[1], unzipped, {"input_mode": 1, "phi0": -math.pi / 2, "gamma0": 1.3})
    try:
        z = (fmi2Real * 2)()
        robot.model.getEventIndicators(z, 2)
        assert z[0] > 0 and z[1] > 0
        x = robot.state()
        x[1] = 1.5708 - 0.05  # beyond high - margin (margin 5 deg)
        robot.set_state(x)
        robot.model.getEventIndicators(z, 2)
        assert z[1] < 0 < z[0]
        enter, terminate = robot.model.completedIntegratorStep()
        assert terminate and not enter
        message = robot.last_error()
        assert "fmi2CompletedIntegratorStep" in message and "from the singularity gamma -> alpha + beta" in message
        robot.model.enterEventMode()
        assert robot.model.newDiscreteStates()[1]  # terminateSimulation
    finally:
        robot.close()


def _refused(call, status=3):
    with pytest.raises(FMICallException) as failure:
        call()
    assert failure.value.status == status
    return failure.value.status


def test_model_exchange_misuse_is_refused_with_a_message(robot_fmus, unzipped):
    fresh = MeRobot(robot_fmus[1], unzipped, initialize=False)
    try:
        dx = (fmi2Real * 4)()
        _refused(lambda: fresh.model.getDerivatives(dx, 4))
        assert "fmi2GetDerivatives: called in instantiated" in fresh.last_error()
    finally:
        fresh.model.freeInstance()
    robot = MeRobot(robot_fmus[1], unzipped)
    try:
        before = robot.state()
        _refused(lambda: robot.model.setContinuousStates((fmi2Real * 3)(0.0, 0.5, 0.0), 3))
        assert "the count is 3; expected 4" in robot.last_error()
        _refused(lambda: robot.model.setContinuousStates((fmi2Real * 4)(0.0, math.nan, 0.0, 0.0), 4))
        assert "state gamma = nan; expected a finite number" in robot.last_error()
        assert robot.state() == before
        _refused(lambda: robot.model.getDerivatives((fmi2Real * 5)(), 5))
        _refused(lambda: robot.model.fmi2SetContinuousStates(robot.model.component, None, 4))
        robot.set_state([0.0, 2.0, 0.0, 0.0])  # past the singularity alpha + beta = 90 deg
        _refused(lambda: robot.model.getDerivatives(dx, 4), status=2)  # fmi2Discard
        assert "fmi2GetDerivatives: the derivatives at phi = 0 rad, gamma = 2 rad cannot be evaluated" \
            in robot.last_error()
        robot.set_state(before)
        robot.set_inputs([math.nan, 0.0, 0.0, 0.0])
        _refused(lambda: robot.model.getDerivatives(dx, 4))
        assert "input u1 = nan; expected a finite number" in robot.last_error()
        robot.set_inputs([0.0] * 4)
        _refused(lambda: robot.model.getDirectionalDerivative([robot.vr["phi_ddot"]], [robot.vr["Kp1"]], [1.0]))
        assert "is not a state or an input" in robot.last_error()
        _refused(lambda: robot.model.getDirectionalDerivative([robot.vr["Kp1"]], [robot.vr["phi"]], [1.0]))
        _refused(lambda: robot.model.getDirectionalDerivative([robot.vr["y1"]], [robot.vr["phi"]], [math.inf]))
        _refused(lambda: robot.model.newDiscreteStates())  # continuous-time mode, not event mode
        assert robot.model.dll.fmi2DoStep(ctypes.c_void_p(robot.model.component), ctypes.c_double(0.0),
                                          ctypes.c_double(1e-3), ctypes.c_int(0)) == 3
        assert "fmi2DoStep is co-simulation only" in robot.last_error()
        assert robot.derivatives()[0] == before[2]  # still usable after every refusal
    finally:
        robot.close()


def test_a_co_simulation_instance_refuses_the_model_exchange_calls(robot_fmus, unzipped):
    md = read_model_description(str(robot_fmus[1]))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="DiamondRobot", instanceName="cs")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        x = (fmi2Real * 4)()
        assert slave.dll.fmi2GetDerivatives(ctypes.c_void_p(slave.component), x, ctypes.c_size_t(4)) == 3
        slave.doStep(0.0, 1e-3)
        refs = [v.valueReference for v in md.modelVariables if v.name in ("phi_ddot", "y2")]
        assert len(slave.getDirectionalDerivative(refs, [md.modelVariables[0].valueReference], [1.0])) == 2
    finally:
        slave.terminate()
        slave.freeInstance()
