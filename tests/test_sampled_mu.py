"""The sampled-data loop (ZOH controller with the ZOH plant) and controllers fit for it.

Checked against closed forms (ZOH of first-order systems, the sampled RP mu of a first-order loop,
the stability boundary of a sampled proportional loop, residualization of a known fast mode) and
against an independent evaluation with python-control's c2d and feedback.
"""
import math

import control
import numpy as np
import pytest

from controller_fmu.hinf import augmented_plant, design_hinf, digital_controller, hinf_norm, lower_lft
from controller_fmu.loops import as_ss, freqresp
from controller_fmu.mu import analyse_controller
from controller_fmu.printed import printed_controller
from controller_fmu.problem import ChannelProblem, SynthesisError, paper_problem
from controller_fmu.reduction import fast_modes, modal_realization, residualize_fast_modes
from controller_fmu.sampled import (
    nyquist_frequency,
    sampled_grid,
    sampled_is_stable,
    sampled_rp_mu,
    zoh,
)
from controller_fmu.weights import effort_weight, performance_weight

H = 1e-3
EPS = np.finfo(float).eps
PAPER = paper_problem()


def _first_order_channel(a: float = 20.0) -> ChannelProblem:
    return ChannelProblem(name="phi", G=control.tf([a], [1.0, a]), W=control.tf([0.5, 0.05], [1.0, 10.0]),
                          alpha=0.02, a_mu=0.75)


def test_zoh_of_first_order_lag_closed_form():
    a = 37.0
    d = zoh(control.tf([a], [1.0, a]), H)
    # a/(s + a) held over h: x+ = e^{-ah} x + (1 - e^{-ah}) u / a * a (with C = a scaling absorbed)
    pole = math.exp(-a * H)
    assert d.A[0, 0] == pytest.approx(pole, rel=10 * EPS)
    np.testing.assert_allclose(d.C @ d.B, [[1.0 - pole]], rtol=1e-12)
    assert d.D[0, 0] == 0.0


def test_sampled_mu_of_first_order_loop_matches_the_closed_form():
    """G = a/(s+a), K = k (s+b)/(s+c): G_d = (1-e^{-ah})/(z-e^{-ah}), K_d = k + k(b-c)(1-e^{-ch})/(c (z-e^{-ch}))."""
    a, k, b, c = 20.0, 3.0, 5.0, 400.0
    channel = _first_order_channel(a)
    K = control.tf([k, k * b], [1.0, c])
    omega = sampled_grid(H, 200)
    z = np.exp(1j * omega * H)
    gd = (1 - math.exp(-a * H)) / (z - math.exp(-a * H))
    kd = k + k * (b - c) * (1 - math.exp(-c * H)) / (c * (z - math.exp(-c * H)))
    s = 1 / (1 + gd * kd)
    w = freqresp(channel.W, omega)[:, 0, 0]
    ws = freqresp(performance_weight(0.75), omega)[:, 0, 0]
    expected = np.abs(w * gd * kd * s) + np.sqrt(np.abs(ws * s) ** 2 + np.abs(0.02 * kd * s) ** 2)
    result = sampled_rp_mu(channel, K, H, omega=omega)
    # a few operations on numbers of order one, each with relative error ~eps; e^{-ch} itself ~eps
    np.testing.assert_allclose(result.mu, expected, rtol=1e3 * EPS)
    assert result.peak_mu == pytest.approx(np.max(expected), rel=1e3 * EPS)
    assert result.omega[-1] == pytest.approx(math.pi / H, rel=1e-12)


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_sampled_mu_matches_python_control_c2d_and_feedback(name):
    """Independent evaluation: control.c2d (zoh) of plant and controller, control.feedback, frequency response."""
    ch = PAPER.channel(name)
    K = printed_controller(name)
    omega = sampled_grid(H, 150)
    Gd = control.c2d(control.ss(ch.G), H, method="zoh")
    Kd = control.c2d(modal_realization(K).to_control(), H, method="zoh")
    L = Gd * Kd
    S = control.feedback(control.ss([], [], [], [[1.0]], H), L)
    resp = lambda sys: np.array([complex(sys(np.exp(1j * w * H))) for w in omega])  # noqa: E731
    s, l, kd = resp(S), resp(L), resp(Kd)
    w = freqresp(ch.W, omega)[:, 0, 0]
    ws = freqresp(performance_weight(ch.a_mu), omega)[:, 0, 0]
    expected = np.abs(w * l * s) + np.sqrt(np.abs(ws * s) ** 2 + np.abs(ch.alpha * kd * s) ** 2)
    result = sampled_rp_mu(ch, K, H, omega=omega)
    # state space throughout; the discrete poles e^{ph} of the slow modes (p ~ 1e-3) sit 1e-6 from
    # z = 1, so resolvents near w -> 0 are conditioned ~1/(w h) <= 1e7: error <= 1e7 * eps ~ 1e-9
    np.testing.assert_allclose(result.mu, expected, rtol=1e-8)


def test_sampled_mu_tends_to_the_continuous_mu_as_h_goes_to_zero():
    ch = PAPER.channel("phi")
    K = printed_controller("phi")
    omega = np.logspace(-2, 2, 80)
    continuous = analyse_controller(ch, K, omega=omega).mu
    for h in (1e-3, 1e-4, 1e-5):
        sampled = sampled_rp_mu(ch, K, h, omega=omega).mu
        # ZOH is the continuous loop plus a half-sample delay to first order: the loop functions
        # change by O(w h |T|); mu is of order one here, w <= 100 rad/s
        assert np.max(np.abs(sampled - continuous)) <= 2 * 100 * h


def test_sampled_stability_boundary_of_a_proportional_loop():
    """u = k e with G_d = (1-q)/(z-q), q = e^{-ah}: the closed-loop pole q - k (1-q) leaves the unit
    circle at k = (1+q)/(1-q)."""
    a = 200.0
    G = control.tf([a], [1.0, a])
    q = math.exp(-a * H)
    k_limit = (1 + q) / (1 - q)
    assert sampled_is_stable(G, control.tf([k_limit * (1 - 1e-6)], [1]), H)
    assert not sampled_is_stable(G, control.tf([k_limit * (1 + 1e-6)], [1]), H)
    # the continuous loop is stable for every k > 0: the instability is the sampling's
    assert np.all(np.linalg.eigvals(as_ss(control.feedback(G * k_limit * 2, 1)).A).real < 0)


def test_grid_above_nyquist_and_bad_sample_time_raise():
    ch = PAPER.channel("phi")
    with pytest.raises(SynthesisError, match="above the Nyquist frequency"):
        sampled_rp_mu(ch, printed_controller("phi"), H, omega=np.array([1.0, 4000.0]))
    for h in (0.0, -1e-3, float("nan")):
        with pytest.raises(SynthesisError, match="sample time h"):
            nyquist_frequency(h)


def test_residualizing_a_known_fast_mode_keeps_its_dc_gain():
    """K = 1/(s+1) + g p/(s+p) with p far above pi/h: residualized, K_r = 1/(s+1) + g exactly."""
    g, p = 55.0, 4.65e5
    K = control.tf([1], [1, 1]) + control.tf([g * p], [1, p])
    Kr = residualize_fast_modes(K, nyquist_frequency(H))
    assert Kr.order == 1 and fast_modes(Kr, nyquist_frequency(H)).size == 0
    omega = np.logspace(-3, 5, 50)
    expected = 1 / (1j * omega + 1) + g
    # Schur + Sylvester on a 2x2 of condition ~p: error ~ p * eps relative
    np.testing.assert_allclose(freqresp(Kr, omega)[:, 0, 0], expected, rtol=1e2 * p * EPS)
    # and the change against K itself is the fast mode's g (1 - p/(jw + p)), |.| <= g w / p
    full = freqresp(K, omega)[:, 0, 0]
    assert np.all(np.abs(freqresp(Kr, omega)[:, 0, 0] - full) <= g * omega / p * (1 + 1e-6) + 1e-9)


def test_residualizing_without_fast_modes_returns_the_controller():
    K = as_ss(control.tf([1, 2], [1, 30]))
    assert residualize_fast_modes(K, 1e3) is K


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_digital_hinf_controller_has_no_mode_above_nyquist_and_stays_near_optimal(name):
    ch = PAPER.channel(name)
    optimal = design_hinf(ch)
    assert fast_modes(optimal.K, nyquist_frequency(H)).size > 0  # the optimum's far mode (docs/design.md)
    P = augmented_plant(ch.G, performance_weight(ch.a_hinf), effort_weight(ch.alpha), ch.W)
    digital = digital_controller(P, optimal.gamma, H, channel=name)
    poles = np.linalg.eigvals(digital.K.A)
    assert np.all(np.abs(poles) < math.pi / H) and np.all(poles.real < 0)
    # the shipped controller meets the gamma it was made for, at most one ladder step (1 %) above the optimum
    norm = hinf_norm(lower_lft(P, digital.K))
    assert norm == pytest.approx(digital.norm, rel=1e-9)
    assert norm <= digital.gamma * (1 + 1e-6)
    assert optimal.gamma <= digital.gamma <= optimal.gamma * 1.01
