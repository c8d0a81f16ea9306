"""Dynamics of the ARAS-Diamond: the fast formulation against the general (rotation-matrix) one,
both against physics (symmetry, positive definiteness, skew-symmetry of Ṁ − 2C, G = ∇V by finite
differences, linear scaling in the parameters) and against the data sheet's check values."""
from __future__ import annotations

import math

import numpy as np
import pytest

from plant_fmu import taylor
from plant_fmu.reference_dynamics import ReferenceDynamics
from plant_fmu.runtime.datasheet import LINK_NAMES, load_datasheet
from plant_fmu.runtime.dynamics import (
    FastDynamics,
    LinkFactors,
    dynamics_coefficients,
    make_terms_evaluator,
    perturbed_links,
)
from plant_fmu.runtime.kinematics import WorkspaceError, joint_jacobian

SHEET = load_datasheet()
ALPHA, BETA = SHEET.proximal_arc, SHEET.distal_arc
MARGIN = math.radians(3.0)
GAMMAS = [float(g) for g in np.linspace(MARGIN, ALPHA + BETA - MARGIN, 9)]
PHIS = [float(p) for p in np.linspace(-math.pi, math.pi, 7)]
GRID = [(p, g) for p in PHIS[::2] for g in GAMMAS]
# Perturbation factors != 1, different on every link and every kind.
FACTORS = {
    "proximal_1": LinkFactors(1.07, 0.92, 1.09),
    "proximal_2": LinkFactors(0.93, 1.06, 0.91),
    "distal_1": LinkFactors(1.10, 1.04, 0.95),
    "distal_2": LinkFactors(0.90, 0.97, 1.08),
}
VELOCITIES = [(0.8, -0.3), (-1.7, 2.2), (0.0, 1.1), (2.5, 0.0)]


def rel_close(a, b, rel):
    """max |a - b| <= rel * max |b| (element-wise arrays compared on their common scale)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b))) <= rel * float(np.max(np.abs(b)))


@pytest.fixture(scope="module")
def models():
    return {
        "nominal": (ReferenceDynamics(SHEET), FastDynamics(SHEET)),
        "perturbed": (ReferenceDynamics(SHEET, FACTORS), FastDynamics(SHEET, FACTORS)),
    }


# ------------------------------------------------------------------------------ Taylor jets

def test_jets_give_exact_first_and_second_derivatives():
    t0 = 0.37
    x = taylor.Jet(t0, 1.0)
    f = taylor.sin(x) * taylor.sqrt(x * x + 1.0) / taylor.cos(x) + taylor.acos(x * 0.5) - 3.0 / x
    # closed forms of the value, f' and f'' of f(t) = tan(t) sqrt(t^2 + 1) + acos(t/2) - 3/t
    s = math.sqrt(t0 * t0 + 1)
    sec2 = 1 / math.cos(t0) ** 2
    value = math.tan(t0) * s + math.acos(t0 / 2) - 3 / t0
    d1 = sec2 * s + math.tan(t0) * t0 / s - 0.5 / math.sqrt(1 - t0 * t0 / 4) + 3 / t0 ** 2
    d2 = (2 * sec2 * math.tan(t0) * s + 2 * sec2 * t0 / s + math.tan(t0) / s ** 3
          - 0.25 * (t0 / 2) / (1 - t0 * t0 / 4) ** 1.5 - 6 / t0 ** 3)
    assert taylor.value(f) == pytest.approx(value, rel=1e-14)
    assert taylor.first(f) == pytest.approx(d1, rel=1e-13)
    assert taylor.second(f) == pytest.approx(d2, rel=1e-12)


# ------------------------------------------------------------------------------ check values

def test_check_values_of_the_data_sheet_at_the_operating_point(models):
    phi, gamma = SHEET.operating_point
    check = SHEET.check_values
    for model in models["nominal"]:
        np.testing.assert_allclose(model.mass_matrix(phi, gamma), check.mass_matrix, rtol=5e-5)
        np.testing.assert_allclose(model.gravity_vector(phi, gamma), check.gravity_vector, rtol=5e-5)
    np.testing.assert_allclose(joint_jacobian(phi, gamma, ALPHA, BETA), check.joint_jacobian, rtol=5e-5)


# ------------------------------------------------------------------------------ fast == general

@pytest.mark.parametrize("phi, gamma", GRID)
def test_fast_formulation_equals_the_general_one(models, phi, gamma):
    for reference, fast in models.values():
        assert rel_close(fast.mass_matrix(phi, gamma), reference.mass_matrix(phi, gamma), 1e-10)
        assert rel_close(fast.gravity_vector(phi, gamma), reference.gravity_vector(phi, gamma), 1e-10)
        assert fast.potential_energy(phi, gamma) == pytest.approx(reference.potential_energy(phi, gamma),
                                                                  rel=1e-10)
        for phi_dot, gamma_dot in VELOCITIES:
            state = (phi, gamma, phi_dot, gamma_dot)
            assert rel_close(fast.velocity_terms(*state), reference.velocity_terms(*state), 1e-10)
            assert fast.kinetic_energy(*state) == pytest.approx(reference.kinetic_energy(*state), rel=1e-10)


def test_perturbation_factors_change_the_dynamics(models):
    phi, gamma = SHEET.operating_point
    nominal, perturbed = models["nominal"][1], models["perturbed"][1]
    change = np.subtract(perturbed.mass_matrix(phi, gamma), nominal.mass_matrix(phi, gamma))
    assert np.max(np.abs(change)) > 1e-4 * np.max(np.abs(nominal.mass_matrix(phi, gamma)))


# ------------------------------------------------------------------------------ physics

@pytest.mark.parametrize("phi, gamma", GRID)
def test_mass_matrix_is_symmetric_positive_definite(models, phi, gamma):
    for reference, fast in models.values():
        for model in (reference, fast):
            m = np.array(model.mass_matrix(phi, gamma))
            assert m[0, 1] == pytest.approx(m[1, 0], rel=1e-12)
            assert np.all(np.linalg.eigvalsh(m) > 0.0)


@pytest.mark.parametrize("gamma", GAMMAS[::2])
def test_mass_matrix_does_not_depend_on_phi(models, gamma):
    """Turning the mechanism about the base axis a changes no inertia about O (README)."""
    reference = models["perturbed"][0]
    base = reference.mass_matrix(0.0, gamma)
    for phi in PHIS:
        assert rel_close(reference.mass_matrix(phi, gamma), base, 1e-12)


@pytest.mark.parametrize("phi, gamma", GRID)
def test_mass_matrix_derivative_matches_finite_differences(models, phi, gamma):
    fast = models["perturbed"][1]
    step = 1e-5
    numeric = (np.array(fast.mass_matrix(phi, gamma + step)) - np.array(fast.mass_matrix(phi, gamma - step))) / (2 * step)
    assert rel_close(fast.mass_matrix_derivative(phi, gamma), numeric, 1e-7)


@pytest.mark.parametrize("phi, gamma", GRID)
def test_mdot_minus_two_c_is_skew_symmetric(models, phi, gamma):
    fast = models["perturbed"][1]
    step = 1e-6
    for phi_dot, gamma_dot in VELOCITIES:
        # Ṁ along the motion by central differences of M(X + Ẋ t)
        m_dot = (np.array(fast.mass_matrix(phi + step * phi_dot, gamma + step * gamma_dot))
                 - np.array(fast.mass_matrix(phi - step * phi_dot, gamma - step * gamma_dot))) / (2 * step)
        c = np.array(fast.coriolis_matrix(phi, gamma, phi_dot, gamma_dot))
        n = m_dot - 2 * c
        assert np.max(np.abs(n + n.T)) <= 1e-7 * np.max(np.abs(m_dot) + np.abs(c) + 1e-12)
        # and C Ẋ is the velocity term of the equations of motion
        assert rel_close(c @ [phi_dot, gamma_dot], fast.velocity_terms(phi, gamma, phi_dot, gamma_dot), 1e-12)


@pytest.mark.parametrize("phi, gamma", GRID)
def test_gravity_is_the_gradient_of_the_potential(models, phi, gamma):
    step = 1e-6
    for reference, fast in models.values():
        for model in (reference, fast):
            v = model.potential_energy
            numeric = ((v(phi + step, gamma) - v(phi - step, gamma)) / (2 * step),
                       (v(phi, gamma + step) - v(phi, gamma - step)) / (2 * step))
            assert rel_close(model.gravity_vector(phi, gamma), numeric, 1e-7)


def test_velocity_terms_are_lagrange_equations_of_the_kinetic_energy(models):
    """C Ẋ = d/dt(∂T/∂Ẋ) − ∂T/∂X at Ẍ = 0, by finite differences of the general T(X, Ẋ)."""
    reference = models["perturbed"][0]
    phi, gamma, phi_dot, gamma_dot = 0.4, 0.9, 1.3, -0.7
    h = 1e-5
    t = reference.kinetic_energy

    def momentum(p, g):  # ∂T/∂Ẋ = M Ẋ
        return np.array(reference.mass_matrix(p, g)) @ [phi_dot, gamma_dot]

    d_momentum = (momentum(phi + h * phi_dot, gamma + h * gamma_dot)
                  - momentum(phi - h * phi_dot, gamma - h * gamma_dot)) / (2 * h)
    d_t = np.array([(t(phi + h, gamma, phi_dot, gamma_dot) - t(phi - h, gamma, phi_dot, gamma_dot)) / (2 * h),
                    (t(phi, gamma + h, phi_dot, gamma_dot) - t(phi, gamma - h, phi_dot, gamma_dot)) / (2 * h)])
    assert rel_close(reference.velocity_terms(phi, gamma, phi_dot, gamma_dot), d_momentum - d_t, 1e-6)


def test_kinetic_energy_is_the_quadratic_form_of_the_mass_matrix(models):
    reference = models["perturbed"][0]
    phi, gamma, phi_dot, gamma_dot = -1.1, 0.6, 0.9, 1.4
    m = np.array(reference.mass_matrix(phi, gamma))
    xd = np.array([phi_dot, gamma_dot])
    assert reference.kinetic_energy(phi, gamma, phi_dot, gamma_dot) == pytest.approx(0.5 * xd @ m @ xd, rel=1e-12)


def test_proximal_links_turn_about_the_base_axis_with_the_joint_rates(models):
    reference = models["nominal"][0]
    phi, gamma, phi_dot, gamma_dot = 0.2, 0.8, 0.5, -0.9
    (_, a1), _ = joint_jacobian(phi, gamma, ALPHA, BETA)
    omegas = reference.angular_velocities(phi, gamma, phi_dot, gamma_dot)
    np.testing.assert_allclose(omegas["proximal_1"], (0, 0, phi_dot + a1 * gamma_dot), atol=1e-13)
    np.testing.assert_allclose(omegas["proximal_2"], (0, 0, phi_dot - a1 * gamma_dot), atol=1e-13)


@pytest.mark.parametrize("phi, gamma", GRID[::4])
def test_link_angular_velocities_move_the_axes_each_link_carries(models, phi, gamma):
    """Rigid bodies: every axis fixed in a link moves as ω × axis (ȧ = 0 for the proximal links;
    distal_1 carries c and d, distal_2 carries b and d); axis rates by central differences."""
    from plant_fmu.runtime.kinematics import axes
    reference = models["nominal"][0]
    phi_dot, gamma_dot = 0.7, -0.4
    omegas = reference.angular_velocities(phi, gamma, phi_dot, gamma_dot)
    h = 1e-6
    plus = axes(phi + h * phi_dot, gamma + h * gamma_dot, ALPHA, BETA)
    minus = axes(phi - h * phi_dot, gamma - h * gamma_dot, ALPHA, BETA)
    rate = {name: (np.array(getattr(plus, name)) - np.array(getattr(minus, name))) / (2 * h) for name in "abcd"}
    now = axes(phi, gamma, ALPHA, BETA)
    carried = {"proximal_1": "ac", "proximal_2": "ab", "distal_1": "cd", "distal_2": "bd"}
    for link, names in carried.items():
        for name in names:
            np.testing.assert_allclose(np.cross(omegas[link], getattr(now, name)), rate[name], atol=1e-8)


def test_parameters_enter_linearly():
    """Scaling every mass by k scales G and the m L² parts of M by k; inertia factors leave G alone."""
    phi, gamma = 0.7, 0.9
    base = FastDynamics(SHEET)
    heavier = FastDynamics(SHEET, {name: LinkFactors(mass=1.1) for name in LINK_NAMES})
    assert rel_close(heavier.gravity_vector(phi, gamma), 1.1 * np.array(base.gravity_vector(phi, gamma)), 1e-14)
    stiffer = FastDynamics(SHEET, {name: LinkFactors(inertia=1.1) for name in LINK_NAMES})
    assert rel_close(stiffer.gravity_vector(phi, gamma), base.gravity_vector(phi, gamma), 1e-14)
    # M = M_com + M_parallel: inertia factor k scales M_com by k, mass factor k scales M_parallel by k
    m0 = np.array(base.mass_matrix(phi, gamma))
    m_inertia = np.array(stiffer.mass_matrix(phi, gamma)) - m0  # 0.1 M_com
    m_mass = np.array(heavier.mass_matrix(phi, gamma)) - m0  # 0.1 M_parallel
    assert rel_close(10 * (m_inertia + m_mass), m0, 1e-12)
    # the CoM distance enters the parallel-axis part squared and the gravity part linearly
    longer = FastDynamics(SHEET, {name: LinkFactors(com=1.1) for name in LINK_NAMES})
    assert rel_close(np.array(longer.mass_matrix(phi, gamma)) - m0, 0.21 * 10 * m_mass, 1e-12)
    assert rel_close(longer.gravity_vector(phi, gamma), 1.1 * np.array(base.gravity_vector(phi, gamma)), 1e-14)


def test_gravity_off_removes_the_potential():
    fast = FastDynamics(SHEET, FACTORS, gravity_on=False)
    reference = ReferenceDynamics(SHEET, FACTORS, gravity_on=False)
    for model in (fast, reference):
        assert model.gravity_vector(0.3, 0.8) == (0.0, 0.0)
        assert model.potential_energy(0.3, 0.8) == 0.0
    assert dynamics_coefficients(SHEET, None, gravity_on=False).kd == 0.0


def test_perturbed_links_apply_the_factors():
    links = {link.name: link for link in perturbed_links(SHEET, FACTORS)}
    for name, factor in FACTORS.items():
        original = SHEET.link(name)
        assert links[name].mass == pytest.approx(original.mass * factor.mass, rel=1e-15)
        assert links[name].com_distance == pytest.approx(original.com_distance * factor.com, rel=1e-15)
        assert links[name].inertia_com == pytest.approx(tuple(i * factor.inertia for i in original.inertia_com))
    with pytest.raises(ValueError, match=r"unknown link\(s\) \['tool'\]"):
        perturbed_links(SHEET, {"tool": LinkFactors()})


@pytest.mark.parametrize("gamma", [0.0, -0.1, ALPHA + BETA, 2.0])
def test_dynamics_refuse_singular_poses(models, gamma):
    reference, fast = models["nominal"]
    for call in (lambda: fast.mass_matrix(0.2, gamma), lambda: fast.gravity_vector(0.2, gamma),
                 lambda: reference.mass_matrix(0.2, gamma), lambda: reference.gravity_vector(0.2, gamma)):
        with pytest.raises(WorkspaceError, match=r"phi = 0.2 rad, gamma = "):
            call()


@pytest.mark.parametrize("phi, gamma", GRID)
def test_hot_path_evaluator_equals_the_fast_formulation(models, phi, gamma):
    """`make_terms_evaluator` (one geometric evaluation for robot and model) = `FastDynamics.terms`."""
    robot, model = models["perturbed"][1], models["nominal"][1]
    evaluator = make_terms_evaluator(robot, model)
    geo = robot.geometry.evaluate(phi, gamma)
    for phi_dot, gamma_dot in VELOCITIES:
        values = evaluator(phi, gamma, phi_dot, gamma_dot)
        assert rel_close(values[:5], robot.terms(geo, phi_dot, gamma_dot), 1e-14)
        assert rel_close(values[6:], model.terms(geo, phi_dot, gamma_dot), 1e-14)
        assert values[5] == pytest.approx(joint_jacobian(phi, gamma, ALPHA, BETA)[0][1], rel=1e-13)


def test_hot_path_evaluator_refuses_mismatched_models():
    with pytest.raises(ValueError, match="same gravity setting"):
        make_terms_evaluator(FastDynamics(SHEET), FastDynamics(SHEET, gravity_on=False))
    with pytest.raises(WorkspaceError, match="gamma = 0 rad"):
        make_terms_evaluator(FastDynamics(SHEET))(0.1, 0.0, 0.0, 0.0)
