"""Second-order identification from step responses, the median model and the uncertainty weight fit.

References: the paper's Eq. 1-2 (second-order model from overshoot and peak time), Eq. 5 (multiplicative
profile), Eq. 6 (first-order weight). Test data are closed-form responses of known systems, never our
own output.
"""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.signal

from controller_fmu.identification import (
    IdentificationError,
    SecondOrderModel,
    fit_uncertainty_weight,
    median_response_index,
    multiplicative_profiles,
    second_order_from_step,
    second_order_step_response,
    weight_bound_margin,
)

H = 1e-3  # the communication step of the identification runs [s]


def underdamped_step(t, zeta, wn, gain):
    """Textbook unit-step response of gain wn^2/(s^2 + 2 zeta wn s + wn^2), 0 < zeta < 1."""
    wd = wn * math.sqrt(1 - zeta**2)
    return gain * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)))


def overdamped_step(t, p1, p2, gain):
    """Unit-step response of gain p1 p2/((s + p1)(s + p2)), p1 != p2 (partial fractions)."""
    return gain * (1 - (p2 * np.exp(-p1 * t) - p1 * np.exp(-p2 * t)) / (p2 - p1))


# (zeta, wn, gain, record length: the envelope e^{-zeta wn t} is below 1e-6 over the final 10 %): the two nominal inner loops of the robot (zeta = Kd/(2 sqrt Kp),
# wn = sqrt Kp with Kp = 32.32, 25.47 and Kd = 9.058, 8.432), a lightly damped and a fast system.
KNOWN_SYSTEMS = [
    (9.058 / (2 * math.sqrt(32.32)), math.sqrt(32.32), 1.0, 4.0),
    (8.432 / (2 * math.sqrt(25.47)), math.sqrt(25.47), 1.0, 4.0),
    (0.3, 10.0, 0.8, 6.0),
    (0.1, 4.0, 2.5, 45.0),
    (0.5, 30.0, 1.3, 1.2),
]


@pytest.mark.parametrize("zeta, wn, gain, t_end", KNOWN_SYSTEMS)
@pytest.mark.parametrize("amplitude", [0.1, -0.05])
def test_recovers_known_second_order_system(zeta, wn, gain, t_end, amplitude):
    t = np.arange(int(round(t_end / H)) + 1) * H
    model = second_order_from_step(t, amplitude * underdamped_step(t, zeta, wn, gain), amplitude)
    assert model.method == "peak"
    assert model.zeta == pytest.approx(zeta, abs=1e-4)
    assert model.wn == pytest.approx(wn, abs=1e-4)
    assert model.gain == pytest.approx(gain, rel=1e-6)
    # the features Eq. 2 inverts: M_p = 100 exp(-pi zeta / sqrt(1 - zeta^2)), P = pi / wd
    assert model.overshoot_pct == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=1e-4)
    assert model.peak_time == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta**2)), abs=1e-5)


def test_parabolic_peak_beats_the_sample_grid():
    """Without interpolation the peak time is off by up to h/2; with it, far less (here on a 10 ms grid,
    the true peak at 1.005 s, halfway between two samples)."""
    zeta = 0.4
    wn = math.pi / 1.005 / math.sqrt(1 - zeta**2)
    t = np.arange(0, 8.0, 1e-2)
    model = second_order_from_step(t, underdamped_step(t, zeta, wn, 1.0), 1.0)
    true_peak = math.pi / (wn * math.sqrt(1 - zeta**2))
    sample_error = abs(t[np.argmax(underdamped_step(t, zeta, wn, 1.0))] - true_peak)
    assert sample_error == pytest.approx(5e-3, rel=1e-6)
    assert abs(model.peak_time - true_peak) < sample_error / 100
    assert model.wn == pytest.approx(wn, rel=1e-4)


def test_step_at_later_time_with_offset_is_the_same_model():
    """A record that starts at t0 with an output offset identifies the same model (time-invariance)."""
    zeta, wn, gain = 0.6, 8.0, 1.1
    tau = np.arange(0, 3.0 + H / 2, H)
    base = second_order_from_step(tau, 0.2 * underdamped_step(tau, zeta, wn, gain), 0.2)
    shifted = second_order_from_step(tau + 5.0, 0.7 + 0.2 * underdamped_step(tau, zeta, wn, gain), 0.2)
    for field in ("zeta", "wn", "gain", "overshoot_pct", "peak_time"):
        assert getattr(shifted, field) == pytest.approx(getattr(base, field), rel=1e-9)


def test_model_transfer_function_has_the_identified_step():
    model = SecondOrderModel(zeta=0.45, wn=6.0, gain=0.9, overshoot_pct=0.0, peak_time=0.0)
    t = np.linspace(0, 3, 301)
    _, y = control.step_response(model.tf(), t)
    np.testing.assert_allclose(y, underdamped_step(t, 0.45, 6.0, 0.9), atol=1e-9)


@pytest.mark.parametrize("zeta", [0.0, 0.3, 0.999999, 1.0, 1.000001, 2.5, 40.0])
def test_closed_form_step_matches_exact_simulation(zeta):
    """second_order_step_response against scipy's step (matrix exponential), across zeta = 1."""
    wn, gain = 3.0, 1.7
    t = np.linspace(0, 5, 501)
    _, y = scipy.signal.step(([gain * wn**2], [1, 2 * zeta * wn, wn**2]), T=t)
    np.testing.assert_allclose(second_order_step_response(t, zeta, wn, gain), y, atol=1e-8)


def test_overdamped_response_raises_without_fallback():
    t = np.arange(0, 5.0, H)
    with pytest.raises(IdentificationError, match="no overshoot.*Eq. 2 needs M_p > 0"):
        second_order_from_step(t, overdamped_step(t, 2.0, 9.0, 1.0), 1.0)


@pytest.mark.parametrize("p1, p2", [(2.0, 9.0), (4.0, 4.5), (1.5, 30.0)])
def test_least_squares_fallback_recovers_overdamped_system(p1, p2):
    """Documented fallback: (s + p1)(s + p2) = s^2 + 2 zeta wn s + wn^2 with wn^2 = p1 p2."""
    t = np.arange(0, 6.0, H)
    model = second_order_from_step(t, 0.1 * overdamped_step(t, p1, p2, 1.2), 0.1, fallback="least_squares")
    assert model.method == "least_squares"
    assert model.wn == pytest.approx(math.sqrt(p1 * p2), rel=1e-6)
    assert model.zeta == pytest.approx((p1 + p2) / (2 * math.sqrt(p1 * p2)), rel=1e-6)
    assert model.gain == pytest.approx(1.2, rel=1e-8)
    assert model.overshoot_pct == 0.0 and model.peak_time == math.inf


def test_least_squares_fallback_is_not_used_when_there_is_overshoot():
    t = np.arange(0, 4.0, H)
    model = second_order_from_step(t, underdamped_step(t, 0.5, 5.0, 1.0), 1.0, fallback="least_squares")
    assert model.method == "peak"


_T = np.arange(0, 3.0, H)
BAD_RESPONSES = [
    # (t, y, amplitude, kwargs, message pattern)
    (_T, 0.5 * _T, 1.0, {}, "has not settled"),  # a ramp
    (_T, underdamped_step(_T, 0.05, 3.0, 1.0), 1.0, {}, "has not settled"),  # rings past the record
    (_T, 1 - np.exp(-0.3 * _T), 1.0, {}, "has not settled"),  # a slow first order, far from steady
    (_T, np.zeros_like(_T), 1.0, {}, "final value .* is zero"),
    (_T, underdamped_step(_T, 0.5, 5, 1)[:-1], 1.0, {}, r"y has 2999 samples; expected 3000"),
    (_T, np.where(_T > 1, np.nan, 0.0), 1.0, {}, r"y\[1001\] is nan"),
    (_T[::-1], underdamped_step(_T, 0.5, 5, 1), 1.0, {}, "strictly increasing"),
    (_T, underdamped_step(_T, 0.5, 5, 1), 0.0, {}, "amplitude must be finite and nonzero"),
    (_T[:5], underdamped_step(_T[:5], 0.5, 5, 1), 1.0, {}, "at least 10 samples"),
    (_T, underdamped_step(_T, 0.5, 5, 1), 1.0, {"fallback": "spline"}, "fallback must be None or 'least_squares'"),
    (_T, underdamped_step(_T, 0.5, 5, 1), 1.0, {"settle_tolerance": 0.0}, "settle_tolerance must be in"),
    (np.stack([_T, _T]), np.stack([_T, _T]), 1.0, {}, "must be 1-D arrays"),
]


@pytest.mark.parametrize("t, y, amplitude, kwargs, pattern", BAD_RESPONSES)
def test_bad_responses_raise_identification_error(t, y, amplitude, kwargs, pattern):
    with pytest.raises(IdentificationError, match=pattern):
        second_order_from_step(t, y, amplitude, **kwargs)


def test_non_settling_response_raises_even_with_fallback():
    with pytest.raises(IdentificationError, match="has not settled"):
        second_order_from_step(_T, 0.5 * _T, 1.0, fallback="least_squares")


def test_identification_errors_are_caught_as_value_errors():
    """A caller that handles bad input as ValueError (the CLI's exit 2) catches an identification
    failure, with its message intact."""
    with pytest.raises(ValueError, match="has not settled") as info:
        second_order_from_step(_T, 0.5 * _T, 1.0)
    assert type(info.value) is IdentificationError


# --------------------------------------------------------------------------------------------------
# median model
# --------------------------------------------------------------------------------------------------


def _family(n=15, seed=3):
    rng = np.random.default_rng(seed)
    zetas = 0.8 * (1 + 0.15 * rng.uniform(-1, 1, n))
    wns = 5.7 * (1 + 0.15 * rng.uniform(-1, 1, n))
    gains = 1 + 0.1 * rng.uniform(-1, 1, n)
    return [SecondOrderModel(z, w, g, 0.0, 0.0) for z, w, g in zip(zetas, wns, gains, strict=False)]


def test_median_model_is_a_member_closest_to_the_pointwise_median():
    t = np.arange(0, 3.0, H)
    responses = np.array([m.step_response(t) for m in _family()])
    k = median_response_index(responses)
    assert 0 <= k < len(responses)
    median = np.median(responses, axis=0)
    distances = np.sqrt(np.mean((responses - median) ** 2, axis=1))
    assert np.all(distances[k] <= distances)


def test_median_model_follows_a_permutation_of_the_set():
    t = np.arange(0, 3.0, H)
    responses = np.array([m.step_response(t) for m in _family()])
    order = np.random.default_rng(7).permutation(len(responses))
    assert order[median_response_index(responses[order])] == median_response_index(responses)


def test_median_of_ordered_responses_is_the_middle_one():
    """Gains ordered pointwise (y_i = g_i f(t)): the pointwise median *is* the middle response."""
    t = np.arange(0, 2.0, H)
    gains = np.array([1.3, 0.7, 1.0, 1.6, 0.9])
    responses = np.outer(gains, underdamped_step(t, 0.6, 6.0, 1.0))
    assert median_response_index(responses) == 2


@pytest.mark.parametrize("responses, pattern", [
    (np.zeros(5), r"2-D array .* got shape \(5,\)"),
    (np.array([[0.0, np.inf]]), "non-finite"),
])
def test_median_bad_input(responses, pattern):
    with pytest.raises(IdentificationError, match=pattern):
        median_response_index(responses)


# --------------------------------------------------------------------------------------------------
# profiles (Eq. 5) and the weight (Eq. 6)
# --------------------------------------------------------------------------------------------------

OMEGA = np.logspace(-3, 3, 241)
OMEGA_FINE = np.logspace(-3, 3, 6001)


def test_profile_of_the_nominal_itself_is_zero_and_of_a_gain_change_is_constant():
    g_o = SecondOrderModel(0.8, 5.7, 1.0, 0, 0)
    scaled = SecondOrderModel(0.8, 5.7, 1.15, 0, 0)
    profiles = multiplicative_profiles(g_o, [g_o, scaled], OMEGA)
    assert profiles.shape == (2, OMEGA.size)
    np.testing.assert_allclose(profiles[0], 0.0, atol=1e-13)
    np.testing.assert_allclose(profiles[1], 0.15, rtol=1e-12)


def test_profile_closed_form_for_a_frequency_change():
    """G_p/G_o - 1 for the same zeta, gain and wn_p = c wn_o, evaluated by hand at w."""
    zeta, wn, c = 0.7, 5.0, 1.1
    g_o = SecondOrderModel(zeta, wn, 1.0, 0, 0).tf()
    g_p = SecondOrderModel(zeta, c * wn, 1.0, 0, 0).tf()
    s = 1j * OMEGA
    ratio = c**2 * (s**2 + 2 * zeta * wn * s + wn**2) / (s**2 + 2 * zeta * c * wn * s + (c * wn) ** 2)
    np.testing.assert_allclose(multiplicative_profiles(g_o, [g_p], OMEGA)[0], np.abs(ratio - 1), rtol=1e-10)


def test_fit_recovers_a_first_order_weight_from_its_own_magnitude():
    """The paper's W1 (Eq. 6) is its own least upper bound: the fit finds it with zero excess."""
    W1 = control.tf([0.7556, 0.7556 * 0.0017], [1, 11.71])
    fit = fit_uncertainty_weight(OMEGA, np.abs(W1(1j * OMEGA)), order=1)
    assert fit.gain == pytest.approx(0.7556, rel=1e-6)
    assert fit.zeros[0] == pytest.approx(0.0017, rel=1e-5)
    assert fit.poles[0] == pytest.approx(11.71, rel=1e-6)
    assert abs(fit.excess) < 1e-8


@pytest.fixture(scope="module")
def family_fit():
    models = _family()
    nominal = models[median_response_index(np.array([m.step_response(np.arange(0, 3, H)) for m in models]))]
    profiles = multiplicative_profiles(nominal, models, OMEGA)
    fits = {order: fit_uncertainty_weight(OMEGA, profiles, order=order) for order in (0, 1, 2)}
    return nominal, models, profiles, fits


def test_fitted_weight_bounds_every_profile_on_the_grid_and_touches_it(family_fit):
    _, _, profiles, fits = family_fit
    for fit in fits.values():
        assert weight_bound_margin(fit.W, OMEGA, profiles) >= 1.0
        assert fit.margin == pytest.approx(1.0, abs=1e-9)  # otherwise a smaller gain would do


def test_fitted_weight_bounds_every_profile_on_a_fine_grid_after_scaling(family_fit):
    nominal, models, _, fits = family_fit
    fine = multiplicative_profiles(nominal, models, OMEGA_FINE)
    fit = fits[1]
    margin = weight_bound_margin(fit.W, OMEGA_FINE, fine)
    assert margin > 0.99  # a 241-point grid misses the peaks by little
    restored = fit.bounding(OMEGA_FINE, fine)
    assert weight_bound_margin(restored.W, OMEGA_FINE, fine) >= 1.0
    assert np.all(np.abs(restored.magnitude(OMEGA_FINE) - np.abs(restored.W(1j * OMEGA_FINE))) < 1e-12)


def test_fitted_weight_is_stable_minimum_phase_and_proper(family_fit):
    _, _, _, fits = family_fit
    for order, fit in fits.items():
        assert len(fit.zeros) == len(fit.poles) == order
        assert np.all(np.real(control.poles(fit.W)) < 0)
        assert np.all(np.real(control.zeros(fit.W)) < 0)


def test_fitted_weight_excess_is_small_and_improves_with_order(family_fit):
    """Excess: the constant bound is the order-0 fit; order 1 is far tighter; order 2 no worse."""
    _, _, profiles, fits = family_fit
    upper = np.max(profiles, axis=0)
    constant_excess = np.trapezoid(np.log(np.max(upper) / upper), np.log(OMEGA)) / np.log(OMEGA[-1] / OMEGA[0])
    assert fits[0].excess == pytest.approx(constant_excess, rel=1e-3)
    assert fits[1].excess < 0.3 * fits[0].excess
    assert fits[2].excess <= fits[1].excess + 1e-12


def test_fitted_weight_is_locally_optimal(family_fit):
    """No small move of the corner frequencies (gain re-set to touch) lowers the mean log excess."""
    _, _, profiles, fits = family_fit
    fit = fits[1]
    upper = np.max(profiles, axis=0)
    log_w = np.log(OMEGA)

    def excess(z, p):
        shape = np.sqrt((OMEGA**2 + z**2) / (OMEGA**2 + p**2))
        k = np.max(upper / shape)
        return np.trapezoid(np.log(k * shape / upper), log_w) / (log_w[-1] - log_w[0])

    base = excess(fit.zeros[0], fit.poles[0])
    for dz, dp in [(1.02, 1), (0.98, 1), (1, 1.02), (1, 0.98), (1.02, 1.02), (0.98, 0.98)]:
        assert excess(fit.zeros[0] * dz, fit.poles[0] * dp) >= base - 1e-7


@pytest.mark.parametrize("omega, profiles, order, pattern", [
    (OMEGA, np.zeros((3, OMEGA.size)), 1, "every profile is zero"),
    (OMEGA, np.ones((3, 10)), 1, r"profiles must be \(n_profiles, 241\)"),
    (OMEGA, -np.ones(OMEGA.size), 1, "finite and >= 0"),
    (OMEGA, np.ones(OMEGA.size), -1, "order must be an integer >= 0"),
    (OMEGA, np.ones(OMEGA.size), 1.5, "order must be an integer >= 0"),
    (-OMEGA, np.ones(OMEGA.size), 1, r"finite and > 0 \[rad/s\]"),
    (OMEGA[::-1], np.ones(OMEGA.size), 1, "strictly increasing"),
])
def test_weight_fit_bad_input(omega, profiles, order, pattern):
    with pytest.raises(IdentificationError, match=pattern):
        fit_uncertainty_weight(omega, profiles, order=order)
