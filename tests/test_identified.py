"""Identification of our robot (paper Sec. II on plant_fmu): the identified preset and Fig. 3's data.

Physics used: on the nominal robot the IDC + PD inner loop is exactly Kp/(s^2 + Kd s + Kp) per channel
and exactly decoupled (plant_fmu/runtime/inner_loop.py), so its identified model must be that one and its
cross-coupling zero; the incremental step response of a perturbed robot is linear in the step for
small steps (superposition about the sagged equilibrium).
"""
from __future__ import annotations

import math

import control
import numpy as np
import pytest

from controller_fmu.identification import IdentificationError, median_response_index, weight_bound_margin
from orchestrator.study.identified import (
    CHANNELS,
    cross_coupling_response,
    default_plant_fmu,
    identified_problem,
    identify_robot,
)
from plant_fmu.runtime.inner_loop import DEFAULT_KD, DEFAULT_KP
from plant_fmu.variants import plant_variants


@pytest.fixture(scope="session")
def robot_fmu(tmp_path_factory):
    """DiamondRobot.fmu built from this checkout."""
    from plant_fmu.build import build_plant_fmu

    return build_plant_fmu(tmp_path_factory.mktemp("identified_plant_fmu"))


@pytest.fixture(scope="session")
def robot_identification():
    """All 16 robots on the pure model (48 runs of 3 s at h = 1 ms)."""
    return identify_robot(None)


@pytest.mark.parametrize("index, name", [(0, "phi"), (1, "gamma")])
def test_nominal_robot_is_the_inner_loop_second_order_system(robot_identification, index, name):
    ch = robot_identification.channel(name)
    model = ch.models[ch.variant_names.index("nominal")]
    kp, kd = DEFAULT_KP[index], DEFAULT_KD[index]
    assert model.wn == pytest.approx(math.sqrt(kp), abs=1e-3)
    assert model.zeta == pytest.approx(kd / (2 * math.sqrt(kp)), abs=1e-3)
    assert model.gain == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_nominal_robot_is_decoupled(robot_identification, name):
    ch = robot_identification.channel(name)
    assert ch.coupling[ch.variant_names.index("nominal")] < 1e-12


def test_every_robot_and_channel_is_identified(robot_identification):
    names = [name for name, _ in plant_variants()]
    for ch in robot_identification.channels:
        assert ch.variant_names == tuple(names)
        assert len(ch.models) == 16 and ch.responses.shape == (16, ch.t.size)
        assert all(0 < m.zeta < 1 and m.wn > 0 and m.gain > 0 for m in ch.models)
        assert ch.t[0] == 0.0 and ch.t[-1] == pytest.approx(3.0)


def test_perturbed_robots_differ_from_the_nominal(robot_identification):
    """+-10 % link parameters must show in the models (otherwise the variants were not applied)."""
    for ch in robot_identification.channels:
        wns = np.array([m.wn for m in ch.models])
        assert np.ptp(wns) > 0.05 * np.mean(wns)


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_nominal_model_is_the_median_response(robot_identification, name):
    ch = robot_identification.channel(name)
    assert ch.nominal_index == median_response_index(ch.responses)
    median = np.median(ch.responses, axis=0)
    distance = np.sqrt(np.mean((ch.responses - median) ** 2, axis=1))
    assert np.all(distance[ch.nominal_index] <= distance)
    assert ch.nominal is ch.models[ch.nominal_index]
    assert len(ch.perturbed) == 15 and ch.nominal not in ch.perturbed


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_weight_bounds_the_robot_profiles_on_a_fine_grid(robot_identification, name):
    """Eq. 5 recomputed with python-control's frequency responses on a grid 25x finer than the fit's."""
    ch = robot_identification.channel(name)
    omega = np.logspace(-3, 3, 9001)
    g_o = ch.nominal.tf().frequency_response(omega).complex.ravel()
    profiles = np.array([np.abs(m.tf().frequency_response(omega).complex.ravel() / g_o - 1) for m in ch.models])
    assert weight_bound_margin(ch.weight.W, omega, profiles) >= 1.0 - 1e-9
    assert np.all(np.real(control.poles(ch.weight.W)) < 0) and np.all(np.real(control.zeros(ch.weight.W)) < 0)
    # least excess: the weight touches the worst profile somewhere (a smaller gain would fail)
    assert weight_bound_margin(ch.weight.W, omega, profiles) < 1.0 + 1e-3


@pytest.mark.slow
def test_incremental_models_depend_on_the_step_to_first_order_only():
    """Superposition about the sagged equilibrium: the identified models of perturbed robots change
    with the step amplitude A only through the plant's curvature, i.e. by c A + O(A^2). So they change
    by < 1 % for A = 0.1 rad, and halving A halves the change (m(0.1) - m(0.05) ~ 2 (m(0.05) - m(0.025))).
    Without subtracting the free run the gain would instead change like sag / A (tens of percent)."""
    variants = plant_variants()[:3]
    runs = [identify_robot(None, variants=variants, step=a) for a in (0.1, 0.05, 0.025)]
    for c in range(2):
        for i in range(1, len(variants)):
            for field in ("zeta", "wn", "gain"):
                v1, v2, v3 = (getattr(r.channels[c].models[i], field) for r in runs)
                d1, d2 = v1 - v2, v2 - v3
                assert abs(d1) < 1e-2 * abs(v1)
                # abs: the identification's own resolution (final value over the last 0.3 s, ~1e-5)
                assert d1 == pytest.approx(2 * d2, rel=0.35, abs=2e-5 * abs(v1))


@pytest.mark.slow
def test_fmu_identification_is_the_pure_model_identification(robot_fmu):
    """The shipped FMU, stepped by the orchestrator's master, gives the same responses as the pure
    model (same equations, same RK4 grid, inputs held over each step), and records its SHA-256."""
    from orchestrator.cosim.fmu_files import sha256_of

    variants = plant_variants()[:3]
    on_fmu = identify_robot(robot_fmu, variants=variants)
    on_model = identify_robot(None, variants=variants)
    for a, b in zip(on_fmu.channels, on_model.channels, strict=False):
        np.testing.assert_allclose(a.responses, b.responses, rtol=0, atol=1e-12)
        assert a.nominal_index == b.nominal_index
    assert on_fmu.source["fmu_sha256"] == sha256_of(robot_fmu)
    assert on_fmu.source["backend"] == "FMU via orchestrator.cosim.master"
    nominal = on_fmu.channel("phi").models[0]
    assert nominal.wn == pytest.approx(math.sqrt(DEFAULT_KP[0]), abs=1e-3)
    assert nominal.zeta == pytest.approx(DEFAULT_KD[0] / (2 * math.sqrt(DEFAULT_KP[0])), abs=1e-3)


def test_fmu_cross_coupling_matches_the_pure_model(robot_fmu):
    name, params = plant_variants()[2]
    a = cross_coupling_response(robot_fmu, variant=(name, params), t_end=1.0)
    b = cross_coupling_response(None, variant=(name, params), t_end=1.0)
    np.testing.assert_allclose(a.y2, b.y2, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.t, b.t)


def test_identified_problem_is_the_design_contract(robot_identification):
    from controller_fmu.problem import DesignProblem

    problem = identified_problem(robot_identification, alpha=(0.018, 0.02), a_hinf=1.0, a_mu=0.75)
    assert isinstance(problem, DesignProblem) and problem.preset == "identified"
    for ch, (name, _, _), alpha in zip(problem.channels, CHANNELS, (0.018, 0.02), strict=False):
        ident = robot_identification.channel(name)
        assert ch.name == name and ch.alpha == alpha and ch.a_hinf == 1.0 and ch.a_mu == 0.75
        assert len(ch.perturbed) == 15
        w = np.logspace(-2, 2, 50)
        np.testing.assert_allclose(ch.G.frequency_response(w).complex, ident.nominal.tf().frequency_response(w).complex)
        np.testing.assert_allclose(ch.W.frequency_response(w).complex, ident.weight.W.frequency_response(w).complex)
    for key, value in (("h", 1e-3), ("step", 0.1), ("variants_seed", 2021)):
        assert problem.source[key] == value
    assert "pure model" in problem.source["backend"]


@pytest.mark.slow
def test_identified_problem_without_a_result_identifies_the_default_robot_once():
    """What `orchestrator.study.presets.load_problem` calls: the checkout's FMU when built, else the model."""
    from orchestrator.study import identified

    first = identified_problem()
    hits = identified._default_identification.cache_info().hits
    again = identified_problem()
    fmu = default_plant_fmu()
    if fmu is None:
        assert "pure model" in first.source["backend"]
    else:
        from orchestrator.cosim.fmu_files import sha256_of

        assert first.source["fmu_sha256"] == sha256_of(fmu)
    assert len(first.channels) == 2 and all(len(ch.perturbed) == 15 for ch in first.channels)
    assert identified._default_identification.cache_info().hits == hits + 1
    assert again.source == first.source


def test_cross_coupling_of_the_nominal_robot_is_zero_and_y1_is_the_sine_through_g():
    """Fig. 3: u1 = A sin(w t) on the nominal robot; y2 stays 0 and y1 settles on A |G| sin(w t + arg G)."""
    data = cross_coupling_response(None, amplitude=0.1, frequency_hz=0.5, t_end=6.0)
    assert data.coupling_ratio < 1e-12
    w = 2 * math.pi * 0.5
    kp, kd = DEFAULT_KP[0], DEFAULT_KD[0]
    g = kp / ((1j * w) ** 2 + kd * 1j * w + kp)
    steady = data.t > 3.0  # transients ~ exp(-4.5 t) are below 1e-6 by then
    expected = 0.1 * abs(g) * np.sin(w * data.t + np.angle(g))
    # the input is held over each step (ZOH): the delay h/2 bounds the difference by about A |G| w h / 2
    assert np.max(np.abs(data.y1[steady] - expected[steady])) < 0.1 * abs(g) * w * 1e-3
    np.testing.assert_allclose(data.u1, 0.1 * np.sin(w * data.t))


def test_cross_coupling_of_a_perturbed_robot_is_small_but_present():
    name, params = plant_variants()[1]
    data = cross_coupling_response(None, variant=(name, params), t_end=4.0)
    assert 1e-6 < data.coupling_ratio < 0.2


@pytest.mark.parametrize("kwargs, pattern", [
    ({"step": 0.0}, "step must be a finite nonzero angle"),
    ({"step": float("nan")}, "step must be a finite nonzero angle"),
    ({"h": -1e-3}, r"h must be a finite positive number \[s\]"),
    ({"t_end": 3.0005}, "must be a whole number"),
    ({"variants": [("nominal", {})]}, "need at least 2 robots"),
    ({"variants": [("a", {}), ("a", {})]}, "variant names must be unique"),
    ({"variants": [("a", {}), ("b", 1.0)]}, r"variants\[1\] must be \(name, \{parameter: value\}\)"),
])
def test_bad_arguments_raise(kwargs, pattern):
    with pytest.raises(IdentificationError, match=pattern):
        identify_robot(None, **kwargs)


def test_missing_fmu_is_named(tmp_path):
    missing = tmp_path / "DiamondRobot.fmu"
    with pytest.raises(IdentificationError, match=r"plant FMU .*DiamondRobot.fmu' does not exist"):
        identify_robot(missing)


def test_unidentifiable_robot_names_robot_and_channel():
    """A record too short to settle fails with the robot and channel named."""
    with pytest.raises(IdentificationError, match=r"robot 'nominal', channel phi \(u1 -> y1\): step response has not settled"):
        identify_robot(None, variants=plant_variants()[:2], t_end=0.5)
