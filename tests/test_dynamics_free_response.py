"""The gravity sag (`plant_fmu.free_response`) checked by physics: exact zeros where the IDC cancels
gravity, the settled pose against the static equilibrium solved with the general formulation
(`ReferenceDynamics`), the sensitivities against central differences, and the worst corner against
its neighbours and the sampled robots."""
from __future__ import annotations

import dataclasses
import itertools
import math

import pytest

from plant_fmu.free_response import (
    FreeResponseError,
    Sag,
    free_response,
    gravity_sag,
    gravity_sensitivities,
    inner_loop_channels,
    static_sag,
    worst_corner,
)
from plant_fmu.reference_dynamics import ReferenceDynamics
from plant_fmu.runtime.datasheet import load_datasheet
from plant_fmu.runtime.factors import FACTORS, PERTURBATION_FACTORS
from plant_fmu.runtime.robot import Plant, PlantConfig
from plant_fmu.variants import PERTURBATION_RANGE, plant_variants

SHEET = load_datasheet()
VARIANTS = dict(plant_variants())
EPS = 2.2e-16


def _config(name: str) -> PlantConfig:
    return dataclasses.replace(PlantConfig(), **VARIANTS[name])


def _reference_equilibrium(config: PlantConfig) -> tuple[float, float]:
    """X − X0 solving M̂(X) Kp (X0 − X) = G(X) − Ĝ(X) with the general formulation, by the
    fixed-point iteration X ← X0 − (M̂ Kp)⁻¹ (G − Ĝ)(X) (a contraction: |G − Ĝ|' ≪ M̂ Kp)."""
    robot = ReferenceDynamics(SHEET, config.link_factors())
    nominal = ReferenceDynamics(SHEET)
    x = [config.phi0, config.gamma0]
    for _ in range(200):
        (m11, m12), (_, m22) = nominal.mass_matrix(*x)
        g, g_hat = robot.gravity_vector(*x), nominal.gravity_vector(*x)
        r1, r2 = g[0] - g_hat[0], g[1] - g_hat[1]
        a, b, d = m11 * config.Kp1, m12 * config.Kp2, m22 * config.Kp2
        c = m12 * config.Kp1
        det = a * d - b * c
        new = [config.phi0 - (d * r1 - b * r2) / det, config.gamma0 - (a * r2 - c * r1) / det]
        if max(abs(new[0] - x[0]), abs(new[1] - x[1])) < 1e-15:
            x = new
            break
        x = new
    return x[0] - config.phi0, x[1] - config.gamma0


def test_the_nominal_robot_and_an_inertia_only_perturbation_do_not_move_at_all():
    # At rest with u = 0 the IDC applies exactly Ĝ; G = Ĝ when no mass or CoM factor changes, and the
    # inertia factors do not enter G (nor the torque at rest), so every step leaves X0 bit for bit.
    assert gravity_sag() == Sag(0.0, 0.0)
    assert static_sag() == (0.0, 0.0)
    inertia_only = PlantConfig(**{f.name: 1.1 for f in FACTORS if f.kind == "inertia"})
    assert gravity_sag(inertia_only) == Sag(0.0, 0.0)


def test_the_free_response_settles_at_the_static_equilibrium_of_the_general_formulation():
    config = _config("pert07")
    # 8 s: the PD loop's slowest mode decays like exp(−Kd/2 · t) with Kd/2 ≥ 4.2 1/s scaled by the
    # inertia ratio (≥ 0.8 within ±10 %), so the transient left is below 0.2·exp(−27) ≈ 4e-13 rad.
    *_, settled = free_response(config, t_end=8.0)
    reference = _reference_equilibrium(config)
    fast = static_sag(config)
    # Both formulations agree to ~1e-12 relative (test_dynamics); the equilibrium moves with G/(M̂Kp)
    # ≈ 2 rad per relative error of G, so 1e-10 rad covers rounding and the 4e-13 transient.
    assert fast == pytest.approx(reference, abs=1e-10)
    assert settled == pytest.approx(reference, abs=1e-10)


def test_the_peak_sag_is_the_settled_sag_plus_the_pd_loops_small_overshoot():
    config = _config("pert07")
    sag = gravity_sag(config)
    settled = static_sag(config)
    # The PD loop is damped (ζ = Kd/(2√Kp) ≥ 0.8 per channel, overshoot ≤ exp(−πζ/√(1−ζ²)) < 2 %, and
    # the inertia ratio changes ζ by √1.1 at most): the peak lies between the settled value and 1.03×.
    for peak, rest in zip(sag, settled, strict=False):
        assert math.copysign(1.0, peak) == math.copysign(1.0, rest)
        assert abs(rest) <= abs(peak) <= 1.03 * abs(rest)


@pytest.mark.parametrize("channel", [1, 2])
def test_the_sensitivities_are_the_central_differences_of_the_static_sag(channel):
    slopes = gravity_sensitivities(channel)
    step = 1e-3
    for factor in FACTORS:
        up = static_sag(PlantConfig(**{factor.name: 1.0 + step}))[channel - 1]
        down = static_sag(PlantConfig(**{factor.name: 1.0 - step}))[channel - 1]
        central = (up - down) / (2.0 * step)
        # central differences err by O(step²) (relative ~1e-6 for a curvature of O(1)/rad); Newton's
        # 1e-13 rad over 2·step adds 1e-10.
        assert slopes[factor.name] == pytest.approx(central, rel=1e-5, abs=1e-9)
    # G depends on each link's mass and CoM distance only through their product m·c.
    for link_factors in zip(*[iter(FACTORS)] * 3, strict=False):
        mass, com, inertia = (slopes[f.name] for f in link_factors)
        assert mass == pytest.approx(com, rel=1e3 * EPS) and inertia == 0.0


def test_the_worst_gamma_corner_sags_more_than_its_neighbours_and_every_sampled_robot():
    low, high = PERTURBATION_RANGE
    corner = worst_corner(2, t_end=1.5)
    assert set(corner.factors) == set(PERTURBATION_FACTORS)
    assert all(value in (low, high) for value in corner.factors.values())
    assert set(corner.neighbours) == set(PERTURBATION_FACTORS)
    assert all(abs(s.y2) <= abs(corner.sag.y2) for s in corner.neighbours.values())
    assert corner.simulations >= 2 * (1 + len(PERTURBATION_FACTORS))  # two starts, 12 neighbours each
    assert corner.sag == gravity_sag(dataclasses.replace(PlantConfig(), **corner.factors), t_end=1.5)
    # The box holds the 15 sampled robots, whose γ sag (3 s) the corner's (1.5 s, past its peak) exceeds.
    assert all(abs(gravity_sag(_config(name), t_end=1.5).y2) < abs(corner.sag.y2)
               for name in ("pert07", "pert14", "pert13"))


@pytest.mark.slow
def test_the_worst_corners_are_the_worst_of_all_mass_and_com_corners():
    # The inertia factors do not enter G; the search's neighbour check covers them. Over the 2^8
    # corners of the 8 mass/CoM factors (inertia at the upper end, as the search starts) no corner
    # sags more on either channel than the one the search finds (~20 s).
    low, high = PERTURBATION_RANGE
    corners = [worst_corner(channel, t_end=1.5) for channel in (1, 2)]
    gravity = [f.name for f in FACTORS if f.kind != "inertia"]
    inertia = {f.name: high for f in FACTORS if f.kind == "inertia"}
    largest = [0.0, 0.0]
    for ends in itertools.product((low, high), repeat=len(gravity)):
        sag = gravity_sag(dataclasses.replace(PlantConfig(), **inertia, **dict(zip(gravity, ends, strict=False))), t_end=1.5)
        largest = [max(largest[0], abs(sag.y1)), max(largest[1], abs(sag.y2))]
    assert largest[0] <= abs(corners[0].sag.y1) and largest[1] <= abs(corners[1].sag.y2)


def test_a_configuration_that_is_not_a_free_response_from_rest_is_named():
    with pytest.raises(FreeResponseError, match=r"PlantConfig.gamma_dot0 = 0.5; expected 0.0"):
        gravity_sag(PlantConfig(gamma_dot0=0.5))
    with pytest.raises(FreeResponseError, match=r"PlantConfig.input_mode = 1; expected 0"):
        static_sag(PlantConfig(input_mode=1))
    with pytest.raises(FreeResponseError, match=r"t_end = 0.0 s"):
        gravity_sag(t_end=0.0)
    with pytest.raises(FreeResponseError, match=r"channel = 3"):
        gravity_sensitivities(3)


def _second_order_step(kp: float, kd: float, t: float) -> float:
    """Unit-step response of Kp/(s² + Kd s + Kp) (underdamped: Kd² < 4 Kp), closed form."""
    sigma, omega = kd / 2.0, math.sqrt(kp - kd * kd / 4.0)
    return 1.0 - math.exp(-sigma * t) * (math.cos(omega * t) + sigma / omega * math.sin(omega * t))


@pytest.mark.parametrize("channel", [1, 2])
def test_the_nominal_robot_is_its_inner_loop_transfer_function(channel):
    (num, den), other = inner_loop_channels()[channel - 1], inner_loop_channels()[2 - channel]
    kp, kd = num[0], den[1]
    assert den == (1.0, kd, kp) and other[1][0] == 1.0
    plant = Plant(PlantConfig())
    step, h = 0.05, 1e-3
    for k in range(1, 1501):
        plant.do_step(h, step if channel == 1 else 0.0, step if channel == 2 else 0.0)
        expected = step * _second_order_step(kp, kd, k * h)
        y, cross = (plant.y1, plant.y2) if channel == 1 else (plant.y2, plant.y1)
        # RK4 at ρ·dt ≪ 0.1 errs by < 1e-10 relative over 1.5 s (docs/model.md, substep rule); the
        # exact IDC leaves the other channel at rounding level (Ẍ_other = 0 up to a few ulps of G).
        assert y == pytest.approx(expected, abs=1e-10)
        assert abs(cross) < 1e-13
