"""The simulated robot (`plant_fmu.runtime.robot.Plant`): integrator accuracy, energy, the IDC inner loop
against its closed form, perturbations, friction, torque limits, parameter validation, singularities,
and the seeded plant variants."""
from __future__ import annotations

import math
from dataclasses import fields, replace

import numpy as np
import pytest

from plant_fmu.reference_dynamics import ReferenceDynamics
from plant_fmu.runtime.datasheet import LINK_NAMES, load_datasheet
from plant_fmu.runtime.integrator import IntegratorError, rk4, rk4_second_order
from plant_fmu.runtime.kinematics import WorkspaceError, inverse_kinematics, joint_jacobian, tool_tip
from plant_fmu.runtime.robot import (
    INPUT_INFO,
    OUTPUT_INFO,
    PARAMETER_INFO,
    ParameterError,
    Plant,
    PlantConfig,
    StepError,
)
from plant_fmu.variants import (
    PERTURBATION_FACTORS,
    PERTURBATION_RANGE,
    VariantError,
    monte_carlo_variants,
    plant_variants,
)

SHEET = load_datasheet()
H = 1e-3  # the FMU's communication step


def simulate(plant: Plant, steps: int, inputs=lambda k: (0.0, 0.0, 0.0, 0.0), record=("y1", "y2")):
    """Step `plant` `steps` times; returns {name: array of values at t_1 .. t_steps}."""
    out = {name: np.empty(steps) for name in record}
    for k in range(steps):
        plant.do_step(H, *inputs(k))
        for name in record:
            out[name][k] = getattr(plant, name)
    return out


def second_order_step(kp: float, kd: float, amplitude: float, t: np.ndarray) -> np.ndarray:
    """Step response of amplitude * Kp / (s² + Kd s + Kp) (closed form, any damping)."""
    zeta = kd / (2.0 * math.sqrt(kp))
    wn = math.sqrt(kp)
    if zeta < 1.0:
        wd = wn * math.sqrt(1.0 - zeta ** 2)
        return amplitude * (1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))
    s1, s2 = -wn * (zeta - math.sqrt(zeta ** 2 - 1)), -wn * (zeta + math.sqrt(zeta ** 2 - 1))
    return amplitude * (1.0 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2))


# ------------------------------------------------------------------------------ integrator

def test_rk4_is_fourth_order_on_a_harmonic_oscillator():
    """Global error at t = 2 s against cos/sin; halving h divides it by 2⁴."""
    omega = 3.0
    f = lambda t, y: (y[1], -omega ** 2 * y[0])
    exact = np.array([math.cos(2 * omega), -omega * math.sin(2 * omega)])
    errors = []
    for n in (50, 100, 200, 400):
        y = rk4(f, 0.0, (1.0, 0.0), 2.0, substeps=n)
        errors.append(np.linalg.norm(np.array(y) - exact))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    np.testing.assert_allclose(orders, 4.0, atol=0.1)


def test_rk4_second_order_equals_rk4_on_the_first_order_form_and_converges():
    """q'' = -q - 0.3 q' (damped): same numbers as `rk4` on (q, v) and fourth-order convergence."""
    accel = lambda q1, q2, v1, v2: (-q1 - 0.3 * v1, -4.0 * q2)
    f = lambda t, y: (y[2], y[3], *accel(*y))
    state = (1.0, 0.5, 0.0, -0.2)
    direct = rk4(f, 0.0, state, 0.1)
    second = rk4_second_order(accel, *state, 0.1)
    np.testing.assert_allclose(second, direct, rtol=1e-15, atol=1e-16)
    # closed form of q1: exp(-0.15 t)(cos(w t) + 0.15/w sin(w t)), w = sqrt(1 - 0.15²)
    w = math.sqrt(1 - 0.15 ** 2)
    exact = math.exp(-0.3) * (math.cos(2 * w) + 0.15 / w * math.sin(2 * w))
    errors = []
    for n in (20, 40, 80):
        s = state
        for _ in range(n):
            s = rk4_second_order(accel, *s, 2.0 / n)
        errors.append(abs(s[0] - exact))
    assert np.log2(errors[0] / errors[1]) == pytest.approx(4.0, abs=0.15)
    assert np.log2(errors[1] / errors[2]) == pytest.approx(4.0, abs=0.15)


@pytest.mark.parametrize("h, substeps, pattern", [
    (0.1, 0, r"substeps = 0; expected an integer >= 1"),
    (0.1, 1.5, r"substeps = 1.5; expected an integer >= 1"),
    (0.0, 1, r"step size h = 0.0; expected a positive number"),
    (-1e-3, 2, r"step size h = -0.001"),
])
def test_rk4_rejects_bad_steps(h, substeps, pattern):
    with pytest.raises(IntegratorError, match=pattern):
        rk4(lambda t, y: y, 0.0, (1.0,), h, substeps)


# ------------------------------------------------------------------------------ energy

def test_kinetic_energy_is_conserved_without_gravity_torque_and_friction():
    plant = Plant(PlantConfig(input_mode=1, gravity_on=False, phi_dot0=0.6, gamma_dot0=0.1, substeps=4))
    reference = ReferenceDynamics(SHEET, plant.config.link_factors(), gravity_on=False)
    energy0 = reference.kinetic_energy(*plant.state)
    momentum0 = (np.array(plant.dynamics.mass_matrix(plant.phi, plant.gamma)) @ plant.state[2:])[0]
    out = simulate(plant, 2000, record=("gamma", "phi_dot", "gamma_dot"))
    assert np.ptp(out["gamma"]) > 0.1  # a real motion: gamma swings by more than 0.1 rad
    energy = reference.kinetic_energy(*plant.state)
    assert abs(energy - energy0) <= 1e-6 * energy0
    # phi is cyclic without gravity: its momentum (M Ẋ)_phi is conserved too (Noether)
    momentum = (np.array(plant.dynamics.mass_matrix(plant.phi, plant.gamma)) @ plant.state[2:])[0]
    assert abs(momentum - momentum0) <= 1e-6 * abs(momentum0)


@pytest.mark.parametrize("factors", [{}, dict(plant_variants()[3][1])])
def test_total_energy_is_conserved_with_gravity(factors):
    """A ballistic arc: launched upward from low, the tool rises against gravity and falls back."""
    plant = Plant(PlantConfig(input_mode=1, phi0=-math.pi / 2, gamma0=1.4, phi_dot0=1.0, gamma_dot0=-4.0,
                              substeps=4, **factors))
    reference = ReferenceDynamics(SHEET, plant.config.link_factors())
    total = lambda: reference.kinetic_energy(*plant.state) + reference.potential_energy(plant.phi, plant.gamma)
    energy0 = total()
    largest_kinetic, drift = 0.0, 0.0
    for k in range(250):
        plant.do_step(H)
        if k % 10 == 9:
            largest_kinetic = max(largest_kinetic, plant.kinetic_energy())
            drift = max(drift, abs(total() - energy0))
    assert plant.gamma_dot > 0.0  # it came back down
    assert drift <= 1e-6 * largest_kinetic


@pytest.mark.parametrize("friction", [dict(viscous1=2e-3, viscous2=1e-3), dict(coulomb1=1e-3, coulomb2=2e-3)])
def test_friction_dissipates_energy(friction):
    free = Plant(PlantConfig(input_mode=1, gravity_on=False, phi_dot0=0.8, gamma_dot0=0.2, substeps=2))
    rubbing = Plant(replace(free.config, **friction))
    energies = []
    for _ in range(40):
        simulate(free, 25), simulate(rubbing, 25)
        energies.append(rubbing.kinetic_energy())
    assert np.all(np.diff(energies) < 0.0)  # strictly decreasing
    assert energies[-1] < 0.9 * free.kinetic_energy()


def test_viscous_power_balance():
    """dT/dt = −b θ̇ᵀθ̇ in torque mode with viscous friction only (no gravity, zero torque)."""
    plant = Plant(PlantConfig(input_mode=1, gravity_on=False, phi_dot0=0.8, gamma_dot0=0.2, substeps=8,
                              viscous1=2e-3, viscous2=2e-3))

    def power():
        (_, a1), _ = joint_jacobian(plant.phi, plant.gamma, SHEET.proximal_arc, SHEET.distal_arc)
        rates = np.array([plant.phi_dot + a1 * plant.gamma_dot, plant.phi_dot - a1 * plant.gamma_dot])
        return -2e-3 * rates @ rates

    energy0, power0 = plant.kinetic_energy(), power()
    plant.do_step(1e-3)
    energy1, power1 = plant.kinetic_energy(), power()
    # trapezoidal rule: second-order accurate in the step
    assert (energy1 - energy0) / 1e-3 == pytest.approx(0.5 * (power0 + power1), rel=1e-5)


# ------------------------------------------------------------------------------ the inner loop

def test_idc_decouples_the_channels_on_the_nominal_robot():
    """The paper's Fig. 3: a sinusoid on channel 1, channel 2 stays at its setpoint."""
    plant = Plant(PlantConfig())
    out = simulate(plant, 3000, inputs=lambda k: (0.2 * math.sin(2 * math.pi * 0.5 * (k + 1) * H), 0, 0, 0))
    assert np.max(np.abs(out["y1"])) > 0.1
    assert np.max(np.abs(out["y2"])) <= 1e-6


@pytest.mark.parametrize("u1, u2", [(0.1, 0.0), (0.0, -0.15), (-0.2, 0.1)])
def test_nominal_step_response_is_the_closed_form_second_order(u1, u2):
    cfg = PlantConfig()
    plant = Plant(cfg)
    out = simulate(plant, 3000, inputs=lambda k: (u1, u2, 0, 0))
    t = H * np.arange(1, 3001)
    assert np.max(np.abs(out["y1"] - second_order_step(cfg.Kp1, cfg.Kd1, u1, t))) <= 1e-6
    assert np.max(np.abs(out["y2"] - second_order_step(cfg.Kp2, cfg.Kd2, u2, t))) <= 1e-6


def test_gains_set_the_closed_loop():
    cfg = PlantConfig(Kp1=60.0, Kd1=20.0, Kp2=10.0, Kd2=3.0)  # an overdamped and an underdamped channel
    out = simulate(Plant(cfg), 2000, inputs=lambda k: (0.05, 0.05, 0, 0))
    t = H * np.arange(1, 2001)
    assert np.max(np.abs(out["y1"] - second_order_step(60.0, 20.0, 0.05, t))) <= 1e-6
    assert np.max(np.abs(out["y2"] - second_order_step(10.0, 3.0, 0.05, t))) <= 1e-6


@pytest.mark.parametrize("name", ["pert01", "pert08", "pert15"])
def test_ten_percent_perturbation_changes_the_step_response_and_settles(name):
    """The perturbed robot settles where the PD force balances the IDC's model error:
    M̂ Kp (X* − X) = G(X) − Ĝ(X) at rest (Ẍ = Ẋ = 0 in M Ẍ + C Ẋ + G = Jᵀ τ)."""
    factors = dict(plant_variants())[name]
    cfg = PlantConfig(**factors)
    plant = Plant(cfg)
    out = simulate(plant, 8000, inputs=lambda k: (0.1, 0.1, 0, 0), record=("y1", "y2", "phi_dot", "gamma_dot"))
    t = H * np.arange(1, 8001)
    nominal = (second_order_step(cfg.Kp1, cfg.Kd1, 0.1, t), second_order_step(cfg.Kp2, cfg.Kd2, 0.1, t))
    difference = max(np.max(np.abs(out["y1"] - nominal[0])), np.max(np.abs(out["y2"] - nominal[1])))
    assert difference > 1e-4  # measurable: 100 times the nominal model's accuracy
    last = t > 7.0
    for channel in ("phi_dot", "gamma_dot", "y1", "y2"):
        assert np.ptp(out[channel][last]) < 1e-4  # settled
    target = np.array([cfg.phi0 + 0.1, cfg.gamma0 + 0.1])
    pose = np.array([plant.phi, plant.gamma])
    m_hat = np.array(plant.nominal.mass_matrix(*pose))
    pd_force = m_hat @ (np.array([cfg.Kp1, cfg.Kp2]) * (target - pose))
    model_error = np.subtract(plant.dynamics.gravity_vector(*pose), plant.nominal.gravity_vector(*pose))
    np.testing.assert_allclose(pd_force, model_error, rtol=1e-3, atol=1e-5)


def test_idc_holds_the_nominal_robot_with_gravity_compensation():
    """At rest on its setpoint the robot needs τ = J⁻ᵀ G, the data sheet's gravity vector."""
    plant = Plant(PlantConfig())
    plant.do_step(H)
    (_, a1), _ = joint_jacobian(plant.phi, plant.gamma, SHEET.proximal_arc, SHEET.distal_arc)
    g = SHEET.check_values.gravity_vector
    assert plant.tau1 + plant.tau2 == pytest.approx(g[0], rel=1e-4)
    assert a1 * (plant.tau1 - plant.tau2) == pytest.approx(g[1], rel=1e-4)
    assert abs(plant.y1) < 1e-12 and abs(plant.y2) < 1e-12


def test_torque_limits_clamp_the_applied_torque():
    limit = 0.5  # N m; holding the operating point against gravity takes about 0.4 N m
    limited = Plant(PlantConfig(tau_max1=limit, tau_max2=limit))
    free = Plant(PlantConfig())
    record = ("tau1", "tau2", "y1", "y2")
    taus_limited = simulate(limited, 1500, inputs=lambda k: (0.3, 0.3, 0, 0), record=record)
    taus_free = simulate(free, 1500, inputs=lambda k: (0.3, 0.3, 0, 0), record=record)
    assert max(np.max(np.abs(taus_free["tau1"])), np.max(np.abs(taus_free["tau2"]))) > limit
    for name in ("tau1", "tau2"):
        assert np.max(np.abs(taus_limited[name])) <= limit
    assert np.any(np.abs(taus_limited["tau1"]) == limit) or np.any(np.abs(taus_limited["tau2"]) == limit)
    change = max(np.max(np.abs(taus_limited["y1"] - taus_free["y1"])),
                 np.max(np.abs(taus_limited["y2"] - taus_free["y2"])))
    assert change > 1e-3  # the limit changes the response


def test_torque_mode_applies_the_commanded_torque():
    plant = Plant(PlantConfig(input_mode=1, gravity_on=False))
    plant.do_step(H, 0.5, 0.5, 0.01, -0.02)  # u1, u2 are ignored in torque mode
    assert (plant.tau1, plant.tau2) == (0.01, -0.02)
    # from rest M Ẍ = Jᵀ τ
    (_, a1), _ = joint_jacobian(plant.phi, plant.gamma, SHEET.proximal_arc, SHEET.distal_arc)
    m = np.array(plant.dynamics.mass_matrix(plant.phi, plant.gamma))
    np.testing.assert_allclose(m @ plant.acceleration() + plant.dynamics.velocity_terms(*plant.state),
                               [0.01 - 0.02, a1 * 0.03], rtol=1e-10)


@pytest.mark.parametrize("options", [{}, dict(tau_max1=0.35, tau_max2=0.5, viscous1=2e-3, coulomb2=1e-3),
                                     dict(input_mode=1, gravity_on=False, viscous2=3e-3, coulomb1=2e-3)])
def test_applied_torques_and_acceleration_satisfy_the_equations_of_motion(options):
    """At every sample M Ẍ + C Ẋ + G = Jᵀ(τ + τ_f) with τ the tau1, tau2 outputs (perturbed robot)."""
    cfg = PlantConfig(**options, **dict(plant_variants()[5][1]))
    plant = Plant(cfg)
    for k in range(300):
        plant.do_step(H, 0.2, -0.1, 0.02 * math.sin(10 * k * H), -0.01)
        if k % 50 == 49:
            phi, gamma, phi_dot, gamma_dot = plant.state
            (_, a1), _ = joint_jacobian(phi, gamma, SHEET.proximal_arc, SHEET.distal_arc)
            rates = (phi_dot + a1 * gamma_dot, phi_dot - a1 * gamma_dot)
            tau_f = [-viscous * r - coulomb * np.sign(r) for viscous, coulomb, r in
                     ((cfg.viscous1, cfg.coulomb1, rates[0]), (cfg.viscous2, cfg.coulomb2, rates[1]))]
            tau = np.array([plant.tau1, plant.tau2]) + tau_f
            m = np.array(plant.dynamics.mass_matrix(phi, gamma))
            lhs = (m @ plant.acceleration() + plant.dynamics.velocity_terms(*plant.state)
                   + plant.dynamics.gravity_vector(phi, gamma))
            rhs = np.array([[1.0, 1.0], [a1, -a1]]) @ tau
            np.testing.assert_allclose(lhs, rhs, rtol=1e-10, atol=1e-13)
            if cfg.tau_max1:
                assert abs(plant.tau1) <= cfg.tau_max1


def test_plant_torque_is_the_inner_loop_of_inner_loop_py():
    cfg = PlantConfig(**dict(plant_variants()[2][1]))
    plant = Plant(cfg)
    simulate(plant, 120, inputs=lambda k: (0.1, -0.05, 0, 0))
    geo = plant.geometry.evaluate(plant.phi, plant.gamma)
    expected = plant.controller.torque(geo, *plant.state, cfg.phi0 + 0.1, cfg.gamma0 - 0.05)
    assert (plant.tau1, plant.tau2) == pytest.approx(expected, rel=1e-13)


# ------------------------------------------------------------------------------ outputs

def test_outputs_follow_from_the_state():
    cfg = PlantConfig(phi_dot0=0.3, gamma_dot0=-0.2)
    plant = Plant(cfg)
    simulate(plant, 50, inputs=lambda k: (0.05, 0.02, 0, 0))
    assert plant.y1 == plant.phi - cfg.phi0 and plant.y2 == plant.gamma - cfg.gamma0
    theta = inverse_kinematics(plant.phi, plant.gamma, SHEET.proximal_arc, SHEET.distal_arc)
    assert (plant.theta1, plant.theta2) == pytest.approx(theta, abs=1e-13)
    assert (plant.tip_x, plant.tip_y, plant.tip_z) == pytest.approx(
        tool_tip(plant.phi, plant.gamma, cfg.insertion_depth), abs=1e-16)
    outputs = plant.outputs()
    assert set(outputs) == set(OUTPUT_INFO)
    assert all(math.isfinite(v) for v in outputs.values())


def test_reset_returns_to_the_initial_state():
    plant = Plant(PlantConfig(phi_dot0=0.1))
    initial = plant.state
    simulate(plant, 20, inputs=lambda k: (0.1, 0.1, 0, 0))
    assert plant.state != initial
    plant.reset()
    assert plant.state == initial and plant.steps == 0


def test_interface_tables_describe_every_name():
    assert list(PARAMETER_INFO) == [f.name for f in fields(PlantConfig)]
    for info in list(PARAMETER_INFO.values()) + list(OUTPUT_INFO.values()) + list(INPUT_INFO.values()):
        assert info.description
    assert set(INPUT_INFO) == {"u1", "u2", "tau_cmd1", "tau_cmd2"}
    defaults = PlantConfig()
    assert (defaults.phi0, defaults.gamma0) == pytest.approx(SHEET.operating_point, rel=1e-15)
    for name in PARAMETER_INFO:
        info, value = PARAMETER_INFO[name], getattr(defaults, name)
        assert info.min is None or value >= info.min
        assert info.max is None or value <= info.max
        if info.type == "Real":  # issue 11 item 8: every Real parameter has a declared range
            assert info.min is not None and info.max is not None, name


# ------------------------------------------------------------------------------ bad input

# Numbers in messages are %.17g (read back exactly; the C writes the same): 0.1 is 0.10000000000000001.
@pytest.mark.parametrize("field, value, pattern", [
    ("input_mode", 2, r"input_mode = 2; expected a value in \[0, 1\]"),
    ("input_mode", 0.0, r"input_mode = 0.0; expected an Integer"),
    ("substeps", 0, r"substeps = 0; expected a value in \[1, 1000\]"),
    ("substeps", True, r"substeps = True; expected an Integer"),
    ("mass_factor_distal_1", -0.1, r"mass_factor_distal_1 = -0.10000000000000001; expected a value in \[0.1, 10\]"),
    ("com_factor_proximal_2", 0.0, r"com_factor_proximal_2 = 0; expected a value in \[0.1, 10\]"),
    ("inertia_factor_distal_2", math.nan, r"inertia_factor_distal_2 = nan; expected a finite Real"),
    ("Kp1", -1.0, r"Kp1 = -1; expected a value in \[0, 1e\+06\] 1/s2"),
    ("Kd1", 2e4, r"Kd1 = 20000; expected a value in \[0, 10000\] 1/s"),
    ("Kd2", "8", r"Kd2 = '8'; expected a finite Real"),
    ("viscous1", -1e-3, r"viscous1 = -0.001; expected a value in \[0, 10\] N.m.s/rad"),
    ("viscous2", 11.0, r"viscous2 = 11; expected a value in \[0, 10\] N.m.s/rad"),
    ("coulomb2", -1.0, r"coulomb2 = -1;"),
    ("tau_max1", -0.5, r"tau_max1 = -0.5; expected a value in \[0, 100\] N.m"),
    ("coulomb1", 1e3, r"coulomb1 = 1000; expected a value in \[0, 100\] N.m"),
    ("gravity_on", 1, r"gravity_on = 1; expected a Boolean"),
    ("insertion_depth", 0.5, r"insertion_depth = 0.5; expected a value in \[0, 0.1\] m"),
    ("singularity_margin", 0.0, r"singularity_margin = 0; expected a value in \[0.001, 0.5\] rad"),
    ("gamma0", 0.05, r"gamma0 = 0.050000000000000003 rad is within the singularity margin 0.0872665.*expected 0.0872665 < gamma0 < 1.48353"),
    ("gamma0", 1.5, r"gamma0 = 1.5 rad is within the singularity margin"),
    ("phi0", math.inf, r"phi0 = inf; expected a finite Real"),
    ("phi0", 1e17, r"phi0 = 1e\+17; expected a value in \[-6.28319, 6.28319\] rad"),  # issue 11 item 8
    ("phi_dot0", -60.0, r"phi_dot0 = -60; expected a value in \[-50, 50\] rad/s"),
    ("gamma_dot0", 1e300, r"gamma_dot0 = 1.0000000000000001e\+300; expected a value in \[-50, 50\] rad/s"),
])
def test_bad_parameters_are_rejected_with_their_name_value_and_range(field, value, pattern):
    with pytest.raises(ParameterError, match=pattern):
        Plant(replace(PlantConfig(), **{field: value}))


def test_unknown_parameter_names_are_rejected():
    with pytest.raises(ParameterError, match=r"unknown plant parameter\(s\) \['mass_factor_tool'\]"):
        PlantConfig.from_parameters({"mass_factor_tool": 1.0})
    assert PlantConfig.from_parameters({"Kp1": 40.0}).Kp1 == 40.0


@pytest.mark.parametrize("args, pattern", [
    ((0.0,), r"step size h = 0;"),
    ((math.nan,), r"step size h = nan"),
    ((H, math.nan), r"input u1 = nan; expected a finite number"),
    ((H, 0.0, 0.0, 0.0, math.inf), r"input tau_cmd2 = inf"),
])
def test_bad_step_arguments_leave_the_state_alone(args, pattern):
    plant = Plant(PlantConfig(phi_dot0=0.2))
    plant.do_step(H, 0.01)
    before = plant.state
    with pytest.raises(StepError, match=pattern):
        plant.do_step(*args)
    assert plant.state == before


def test_approaching_a_singularity_raises_and_keeps_the_last_good_state():
    """Free fall (torque mode, zero torque) drives gamma to alpha + beta."""
    plant = Plant(PlantConfig(input_mode=1, phi0=-math.pi / 2, gamma0=1.3))
    good = None
    with pytest.raises(WorkspaceError, match=r"phi = -1.5\d* rad, gamma = 1.48\d* rad .*alpha \+ beta.*"
                                             r"singularity margin is 0.0872665 rad") as info:
        for _ in range(2000):
            good = plant.state
            plant.do_step(H)
    assert plant.state == good
    assert info.value.margin == pytest.approx(math.radians(5.0))
    assert all(math.isfinite(v) for v in plant.outputs().values())
    assert plant.gamma < math.pi / 2 - math.radians(5.0)


def test_a_stage_beyond_the_singularity_is_reported_against_the_plant_margin(monkeypatch):
    """One long RK4 step whose stages leave the workspace: still a WorkspaceError with the margin.
    (The substep rule would split h = 0.5 s; one substep is forced to reach that path.)"""
    plant = Plant(PlantConfig(input_mode=1, gravity_on=False, gamma0=1.3, gamma_dot0=2.0))
    monkeypatch.setattr(plant, "substeps_for", lambda h: 1)
    before = plant.state
    with pytest.raises(WorkspaceError, match=r"singularity margin is 0.0872665 rad") as info:
        plant.do_step(0.5)  # the second RK4 stage is at gamma = 1.3 + 0.25 * 2 = 1.8 > alpha + beta
    assert info.value.margin == plant.config.singularity_margin
    assert isinstance(info.value.__context__, WorkspaceError) and info.value.__context__.gamma == 1.8
    assert plant.state == before


@pytest.mark.parametrize("gamma0, gamma_dot0", [(0.2, -3.0), (1.4, 3.0)])
def test_motion_toward_either_singularity_is_refused(gamma0, gamma_dot0):
    plant = Plant(PlantConfig(input_mode=1, gravity_on=False, gamma0=gamma0, gamma_dot0=gamma_dot0))
    with pytest.raises(WorkspaceError, match=r"gamma = .*singularity margin"):
        simulate(plant, 1000)


# ------------------------------------------------------------------------------ variants

def test_plant_variants_are_a_seeded_latin_hypercube_in_the_ten_percent_box():
    variants = plant_variants()
    assert [name for name, _ in variants] == ["nominal"] + [f"pert{i:02d}" for i in range(1, 16)]
    assert variants[0][1] == {}
    low, high = PERTURBATION_RANGE
    values = np.array([[factors[name] for name in PERTURBATION_FACTORS] for _, factors in variants[1:]])
    assert values.shape == (15, 12)
    assert np.all((values >= low) & (values <= high))
    # Latin hypercube: every factor has exactly one robot in each of the 15 slices of [0.9, 1.1]
    slices = np.floor((values - low) / (high - low) * 15).astype(int)
    for column in slices.T:
        assert sorted(column) == list(range(15))
    assert plant_variants() == variants  # reproducible
    assert plant_variants(seed=7) != variants
    # every variant is a valid plant configuration
    for _, factors in variants:
        PlantConfig.from_parameters(factors).validate(SHEET)
    assert set(PERTURBATION_FACTORS) == {f"{kind}_factor_{link}" for kind in ("mass", "com", "inertia")
                                         for link in LINK_NAMES}


def test_monte_carlo_variants():
    variants = monte_carlo_variants(40, seed=3)
    assert len(variants) == 40 and variants[0][0] == "mc0001" and variants[-1][0] == "mc0040"
    values = np.array([[f[name] for name in PERTURBATION_FACTORS] for _, f in variants])
    assert np.all((values >= 0.9) & (values <= 1.1))
    assert values.std() > 0.04  # spread over the box (uniform: 0.2 / sqrt(12) = 0.058)
    assert monte_carlo_variants(40, seed=3) == variants
    with pytest.raises(VariantError, match=r"n = 0; expected an integer >= 1"):
        monte_carlo_variants(0, seed=1)
    with pytest.raises(VariantError, match=r"seed = 'x'; expected an integer"):
        plant_variants(seed="x")
