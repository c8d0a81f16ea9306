"""The substep rule (issue 11 item 6): `integrator.substeps_for`, `inner_loop.closed_loop_rate` and
`Plant.substeps_for`. Any communication step gives the right answer or a clear error.

Physics, not our own numbers: the rate bound must dominate the spectral radius of the linearised
dynamics (central differences of Ẍ(X, Ẋ)); a 10 s step on the nominal robot, whose IDC makes the
closed loop exactly linear, must equal the closed-form solution within the RK4 error bound of the
step the rule chose; and 10 s in one step must equal 10 000 steps of 1 ms within the sum of both
bounds; the plant's error falls as dt⁴.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from plant_fmu.runtime.datasheet import LINK_NAMES, load_datasheet
from plant_fmu.runtime.inner_loop import inertia_scales
from plant_fmu.runtime.integrator import (
    MAX_RATE_TIMES_STEP,
    IntegratorError,
    rk4_local_error,
    substeps_for,
)
from plant_fmu.runtime.kinematics import workspace_limits
from plant_fmu.runtime.robot import Plant, PlantConfig, StepError
from plant_fmu.variants import plant_variants

SHEET = load_datasheet()
EPS = float(np.finfo(float).eps)


# ------------------------------------------------------------------------------ the pure rule

@pytest.mark.parametrize("h, minimum, rate, expected", [
    (1e-3, 1, 30.0, 1),            # 0.03 <= 0.1: the user's minimum
    (1e-3, 4, 30.0, 4),
    (0.5, 1, 30.0, 150),           # ceil(0.5 * 30 / 0.1)
    (10.0, 1, 34.0, 3400),
    (10.0, 5000, 34.0, 5000),      # the user's substeps stay a minimum
    (1.0, 1, 0.0, 1),
])
def test_substeps_for_keeps_every_rk4_step_within_the_bound(h, minimum, rate, expected):
    n = substeps_for(h, minimum, rate)
    assert n == expected
    assert rate * h / n <= MAX_RATE_TIMES_STEP * (1 + 2 * EPS)
    assert n == minimum or rate * h / (n - 1) > MAX_RATE_TIMES_STEP  # the smallest such n


@pytest.mark.parametrize("h, minimum, rate, pattern", [
    (0.0, 1, 30.0, r"step size h = 0; expected a finite positive"),
    (math.inf, 1, 30.0, r"step size h = inf; expected a finite positive"),
    (1e-3, 0, 30.0, r"substeps = 0; expected an integer >= 1"),
    (1e-3, 1, math.nan, r"rate = nan; expected a finite rate >= 0"),
    (1e4, 1, 30.0, r"h = 10000 s needs 3000000 RK4 substeps .* expected at most 1000000 substeps, "
                   r"i.e. h <= 3333.33 s"),
])
def test_substeps_for_refuses_what_it_cannot_do(h, minimum, rate, pattern):
    with pytest.raises(IntegratorError, match=pattern):
        substeps_for(h, minimum, rate)


def test_rk4_local_error_bounds_the_amplification_factor_error():
    """|e^z − R(z)| <= rk4_local_error(|z|) on the circle |z| = 0.1 and on the real axis."""
    for z in [0.1 * np.exp(1j * a) for a in np.linspace(0, 2 * np.pi, 73)] + [-0.05, 0.01]:
        r = 1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24
        assert abs(np.exp(z) - r) <= rk4_local_error(abs(z)) * (1 + 1e-9)
    assert rk4_local_error(MAX_RATE_TIMES_STEP) < 8.6e-8
    with pytest.raises(IntegratorError, match=r"\|z\| = 7.0; the bound holds for \|z\| < 6"):
        rk4_local_error(7.0)


# ------------------------------------------------------------------------------ the rate bound

def _jacobian_spectral_radius(plant: Plant, state) -> float:
    """Spectral radius of d(Ẋ, Ẍ)/d(X, Ẋ) by central differences (step 1e-6 relative: the truncation
    error ~1e-12 relative and the rounding ~ε/1e-6 ~ 1e-10 are far below the bound's margin of >20 %)."""
    acceleration = plant._acceleration  # Ẍ(φ, γ, φ̇, γ̇) with the plant's held inputs
    x = np.array(state, dtype=float)
    jac = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = 1e-6 * max(1.0, abs(x[j]))
        jac[0:2, j] = (e[2:] * 2) / (2 * e[j])
        jac[2:, j] = (np.array(acceleration(*(x + e))) - np.array(acceleration(*(x - e)))) / (2 * e[j])
    return float(max(abs(np.linalg.eigvals(jac))))


def _extreme(value: float, kinds=("mass", "com", "inertia")) -> dict[str, float]:
    return {f"{kind}_factor_{link}": value for link in LINK_NAMES for kind in kinds}


PAPER = dict(plant_variants())
CONFIGS = {
    "nominal": PlantConfig(),
    "pert03": PlantConfig(**PAPER["pert03"]),
    "pert11": PlantConfig(**PAPER["pert11"]),
    "torque mode": PlantConfig(input_mode=1),
    "torque mode, margin 0.001": PlantConfig(input_mode=1, singularity_margin=0.001),
    "factors 0.1": PlantConfig(**_extreme(0.1)),
    "factors 10": PlantConfig(**_extreme(10.0)),
    "light links, torque mode": PlantConfig(input_mode=1, **_extreme(0.1, ("mass", "inertia"))),
    "stiff gains": PlantConfig(Kp1=1e4, Kp2=4e3, Kd1=200.0, Kd2=50.0),
    "overdamped": PlantConfig(Kp1=1.0, Kd1=300.0),
    "viscous": PlantConfig(viscous1=1.0, viscous2=0.5, input_mode=1),
    "gravity off": PlantConfig(gravity_on=False, input_mode=1),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_rate_bound_dominates_the_linearised_dynamics(name):
    """closed_loop_rate >= the spectral radius of the Jacobian over a workspace grid, at rest and at
    speeds up to 3 rad/s, with a torque held in torque mode."""
    config = CONFIGS[name]
    plant = Plant(config, SHEET)
    torque = 0.0
    if config.input_mode == 1:
        torque = 0.8
        plant.do_step(1e-6, 0.0, 0.0, torque, -torque)  # holds the torques
    low, high = workspace_limits(SHEET.proximal_arc, SHEET.distal_arc)
    margin = config.singularity_margin * 1.0001
    worst = 0.0
    for gamma in np.linspace(low + margin, high - margin, 17):
        for phi in np.linspace(0.0, 2 * np.pi, 5)[:-1]:
            for phi_dot, gamma_dot in ((0.0, 0.0), (3.0, 0.0), (0.0, 3.0), (2.0, -2.0)):
                rho = _jacobian_spectral_radius(plant, (phi, gamma, phi_dot, gamma_dot))
                bound = plant.rate_bound(abs(phi_dot) + abs(gamma_dot), torque)
                worst = max(worst, rho / bound)
    assert worst < 1.0, f"{name}: spectral radius / rate bound = {worst:.3f}"


def test_inertia_scales_bound_the_perturbed_mass_matrix():
    """low·M̂ ⪯ M ⪯ high·M̂ for the paper's robots and extreme factors (generalised eigenvalues)."""
    from plant_fmu.runtime.dynamics import FastDynamics
    nominal = FastDynamics(SHEET, None, True)
    for factors in [PAPER["pert03"], PAPER["pert07"], _extreme(0.1), _extreme(3.0, ("com",))]:
        config = PlantConfig(**factors)
        low, high, _ = inertia_scales(config.link_factors())
        robot = FastDynamics(SHEET, config.link_factors(), True)
        for gamma in np.linspace(0.1, 1.45, 10):
            m = np.array(robot.mass_matrix(0.3, gamma))
            m_hat = np.array(nominal.mass_matrix(0.3, gamma))
            eig = scipy.linalg.eigh(m, m_hat, eigvals_only=True)
            assert low * (1 - 1e-12) <= eig.min() and eig.max() <= high * (1 + 1e-12)


# ------------------------------------------------------------------------------ large steps are right

def _closed_form(kp: float, kd: float, x0: np.ndarray, t: float) -> np.ndarray:
    """(e, ė)(t) of ë = −Kp e − Kd ė from x0 = (e, ė)(0): expm of the companion matrix."""
    return scipy.linalg.expm(np.array([[0.0, 1.0], [-kp, -kd]]) * t) @ x0


def _rk4_error_bound(kp: float, kd: float, dt: float, n: int, x0: np.ndarray) -> float:
    """|x_n − x(n dt)|_∞ <= κ(V) · n · rk4_local_error(|λ| dt) · |x0|_2 for the linear channel
    x' = A x = V Λ V⁻¹ x: RK4 gives x_n = V R(Λ dt)ⁿ V⁻¹ x0 and |Rⁿ − e^{nz}| <= n |R − e^z| when
    |R(z)|, |e^z| <= 1 (asserted). Plus rounding: each step's IDC and RK4 (< 100 flops, the IDC's
    cancellation M⁻¹M̂ = I with cond(M) < 10) adds < 100 ε relative, n steps 100 n ε κ |x0|."""
    a = np.array([[0.0, 1.0], [-kp, -kd]])
    lam, v = np.linalg.eig(a)
    kappa = np.linalg.cond(v)
    for z in lam * dt:
        assert abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24) <= 1.0 and z.real <= 0
    return kappa * np.linalg.norm(x0) * (n * rk4_local_error(max(abs(lam)) * dt) + 100 * n * EPS)


@pytest.mark.parametrize("h", [10.0, 0.5, 0.05])
def test_a_large_step_on_the_nominal_robot_is_the_closed_form(h):
    """The nominal IDC loop is exactly ë = −Kp e − Kd ė per channel: a step of h must give the closed
    form within the RK4 bound of the substeps the rule chose (h = 10 s gave φ = 31 126 rad before)."""
    config = PlantConfig()
    u = (0.1, -0.05)
    plant = Plant(config, SHEET)
    plant.do_step(h, *u)
    n = plant.last_substeps
    assert 10.0 / h <= n or h < 0.1  # the rule took substeps: ρ >= 34 1/s here
    assert plant.rate_bound(0.0, 0.0) * h / n <= MAX_RATE_TIMES_STEP * (1 + 2 * EPS)
    for channel, (kp, kd, y, y_dot) in enumerate(((config.Kp1, config.Kd1, plant.y1, plant.phi_dot),
                                                  (config.Kp2, config.Kd2, plant.y2, plant.gamma_dot))):
        x0 = np.array([-u[channel], 0.0])  # e = y − u, from rest at the operating point
        exact = _closed_form(kp, kd, x0, h)
        bound = _rk4_error_bound(kp, kd, h / n, n, x0)
        assert abs(y - u[channel] - exact[0]) <= bound
        assert abs(y_dot - exact[1]) <= bound * max(abs(np.linalg.eigvals([[0, 1], [-kp, -kd]])))


def test_ten_seconds_in_one_step_equal_ten_thousand_steps_of_1_ms():
    """On a perturbed paper robot (no closed form) both runs solve the same ODE (inputs held): they
    differ by at most the sum of their RK4 bounds. Estimate per run: T·ρ·rk4_local_error(ρ dt)/(ρ dt)
    times the state's excursion, ρ the rule's rate bound (>= every |λ| of the linearisation, tested
    above) and κ ~ 10 the conditioning of the loop's modes (2–3 for the nominal channels)."""
    config = PlantConfig(**PAPER["pert03"])
    u = (0.1, -0.05)
    one = Plant(config, SHEET)
    one.do_step(10.0, *u)
    many = Plant(config, SHEET)
    for _ in range(10_000):
        many.do_step(1e-3, *u)
    assert many.last_substeps == 1
    excursion = 2.0 * math.hypot(*u) + 0.2  # the perturbed robot's settling offset (docs/model.md) ≤ 0.16 rad
    bound = 0.0
    for plant, h in ((one, 10.0), (many, 1e-3)):
        rho = plant.rate_bound(0.0, 0.0)
        z = rho * h / plant.last_substeps
        bound += 10.0 * excursion * 10.0 * rho * rk4_local_error(z) / z + 10.0 * 100 * 10_000 * EPS
    for name in ("phi", "gamma"):
        assert abs(getattr(one, name) - getattr(many, name)) <= bound, name
    for name in ("phi_dot", "gamma_dot"):
        assert abs(getattr(one, name) - getattr(many, name)) <= bound * one.rate_bound(0.0, 0.0), name


def test_the_plant_converges_with_order_four_in_the_substeps():
    """Nominal robot without gravity (its IDC loop exactly linear) and a stiff channel 1 (|λ| = 20 1/s,
    ζ = 0.5), one step of 0.2 s with 100 and 200 substeps (above the rule's 90): the errors against
    the closed form fall by 2⁴ = 16 within 16·(1 ± 0.15) (next term of the local error, relative
    |z|/6 < 0.01 at z = |λ| dt <= 0.04; rounding ~1e-15 against errors of >= 1e-11)."""
    config = PlantConfig(gravity_on=False, Kp1=400.0, Kd1=20.0)
    u = (0.02, 0.0)
    errors = []
    for substeps in (100, 200):
        plant = Plant(replace(config, substeps=substeps), SHEET)
        plant.do_step(0.2, *u)
        assert plant.last_substeps == substeps
        exact = _closed_form(config.Kp1, config.Kd1, np.array([-u[0], 0.0]), 0.2)
        errors.append(abs(plant.y1 - u[0] - exact[0]))
    assert errors[1] > 1e-11
    assert 16 * 0.85 < errors[0] / errors[1] < 16 * 1.15


@pytest.mark.parametrize("h, config, pattern", [
    (1e5, PlantConfig(), r"do_step from phi = 1.5708 rad, gamma = 0.872665 rad: step size h = 100000 s "
                         r"needs \d+ RK4 substeps .* expected at most 1000000 substeps"),
    (100.0, PlantConfig(Kp1=1e6), r"h = 100 s needs \d+ RK4 substeps \(rate bound \d+\.?\d* 1/s"),
])
def test_a_step_the_rule_cannot_take_is_refused_and_the_state_kept(h, config, pattern):
    plant = Plant(config, SHEET)
    before = plant.state
    with pytest.raises(StepError, match=pattern):
        plant.do_step(h, 0.1, 0.0)
    assert plant.state == before and plant.steps == 0
