"""The order-4 tuning for the 1 kHz sampled loop (issue 17 item 1).

The tuning's fast pieces are checked against independent ones: its ZOH polynomials against
`sampled.zoh` + `discrete_freqresp` (matrix exponential of the state-space controller), its sampled
stability test against `sampled_is_stable` and a closed-form boundary; the
shipped order-4 mu controllers of the paper preset against the issue's targets in both loops.
"""
import math

import control
import numpy as np
import pytest
from design_run import paper_design

from controller_fmu.mu import analyse_controller
from controller_fmu.problem import paper_problem
from controller_fmu.reduction import reduction_candidates
from controller_fmu.sampled import (
    SampledLoopFamily,
    discrete_freqresp,
    nyquist_frequency,
    sampled_grid,
    sampled_is_stable,
    sampled_rp_mu,
    zoh,
)
from controller_fmu.tuning import (
    SAMPLED_TUNING_LOW,
    ZpkController,
    _expm_minus_identity,
    _ZpkParameters,
    tune_reduced,
    zoh_realization,
    zoh_response,
)

H = 1e-3
EPS = np.finfo(float).eps
#: The issue's targets for the shipped order-4 mu controller, continuous and sampled at once.
TARGETS = {"phi": 0.900, "gamma": 0.830}


def _controller():
    """An order-4 controller with a lead mode near pi/h, a slow pole and a complex pair (like ours)."""
    return ZpkController(30.0, (complex(-2.0), complex(-60.0), complex(-40.0, 30.0), complex(-40.0, -30.0)),
                         (complex(-1e-3), complex(-150.0), complex(-900.0, 400.0), complex(-900.0, -400.0)))


def test_zoh_realization_matches_the_state_space_zoh():
    K = _controller()
    params = _ZpkParameters(K, (1e-4, 0.999 * nyquist_frequency(H)))
    omega = sampled_grid(H)
    omega = omega[omega >= SAMPLED_TUNING_LOW]
    ours = zoh_response(zoh_realization(params.factors(params.theta0), H), np.expm1(1j * omega * H))
    reference = discrete_freqresp(zoh(K.state_space(), H), omega, H)
    # Both are exact ZOHs of K up to rounding, through different realizations (companion form in s h,
    # Taylor series of e^M - I; balanced modal form, scipy's expm). Each is backward stable in its
    # realization, so they differ by about (condition of the resolvent) * eps: |K_d| / dist(z, poles)
    # grows to ~1e3 at the slow pole (1 - 1e-6) seen from |z - 1| >= 5e-4, times a 1e2 factor for the
    # companion form's scaling; 1e6 eps bounds that.
    assert np.max(np.abs(ours - reference) / np.abs(reference)) < 1e6 * EPS


def test_expm_minus_identity_agrees_with_scipy():
    from scipy.linalg import expm

    rng = np.random.default_rng(7)
    for scale in (0.01, 0.5, 3.0):  # the tuning's blocks: roots times h, magnitudes <= pi
        M = rng.standard_normal((5, 5)) * scale
        # scaling-and-squaring error: ~ squarings * ||M|| * eps relative (here <= 5 squarings)
        E = _expm_minus_identity(M)
        assert np.allclose(E + np.eye(5), expm(M), rtol=0, atol=1e3 * EPS * np.abs(expm(M)).max())
    # the point of e^M - I: a slow mode's small entry keeps its digits (e^{-1e-9} - 1 = -1e-9 (1 - 5e-10))
    assert _expm_minus_identity(np.array([[-1e-9]]))[0, 0] == pytest.approx(math.expm1(-1e-9), rel=1e-15)


def test_sampled_loop_family_finds_the_closed_form_stability_boundary():
    """u = k e with G = a/(s + a): G_d = (1 - q)/(z - q), q = e^{-ah}; unstable above k = (1 + q)/(1 - q)."""
    a = 200.0
    G = control.tf([a], [1.0, a])
    q = math.exp(-a * H)
    k_limit = (1 + q) / (1 - q)
    family = SampledLoopFamily([G], H)
    empty, column, row = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros(0)
    assert family.stable(empty, column, row, k_limit * (1 - 1e-6))
    assert not family.stable(empty, column, row, k_limit * (1 + 1e-6))


def test_sampled_loop_family_agrees_with_the_closed_loop_poles():
    problem = paper_problem()
    K = _controller()
    for channel in problem.channels:
        family = SampledLoopFamily([channel.G], H)
        verdicts = set()
        for gain in (0.01, 1.0, 100.0, 1e3, 1e4):
            Kg = ZpkController(K.gain * gain, K.zeros, K.poles)
            pg = _ZpkParameters(Kg, (1e-4, 0.999 * nyquist_frequency(H)))
            E, Bd, C, d = zoh_realization(pg.factors(pg.theta0), H)
            verdict = family.stable(E + np.eye(E.shape[0]), Bd, C, d)
            assert verdict == sampled_is_stable(channel.G, Kg.state_space(), H)
            verdicts.add(verdict)
        assert verdicts == {True, False}  # the gains span the boundary


def test_sampled_tuning_lowers_the_larger_of_both_peaks():
    """From a balanced reduction of the full mu controller, a short tuning on max(continuous, sampled)
    lowers that maximum and keeps every loop stable (the tuning returns its start if nothing is better)."""
    run = paper_design()
    channel = run.problem.channels[1]
    start = reduction_candidates(channel, [run.result.channels["gamma"].mu_full], 4)[0].K
    before = max(analyse_controller(channel, start).peak_mu, sampled_rp_mu(channel, start, H).peak_mu)
    tuned = tune_reduced(channel, start, max_evaluations=200, rounds=1, sample_time=H,
                         root_band=(1e-4, 0.999 * nyquist_frequency(H)))
    after_c, after_d = analyse_controller(channel, tuned), sampled_rp_mu(channel, tuned, H)
    assert max(after_c.peak_mu, after_d.peak_mu) <= before
    assert after_c.all_stable and after_d.all_stable


def _grid_slack(omega: np.ndarray, mu: np.ndarray) -> float:
    """How far the true peak of a smooth curve can lie above its grid maximum: half a log-grid step
    times the largest slope |d mu / d log w| seen on the grid (a Lipschitz bound between grid points)."""
    logw = np.log(omega)
    slope = np.max(np.abs(np.diff(mu) / np.diff(logw)))
    return 0.5 * float(np.max(np.diff(logw))) * slope


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_shipped_order_4_mu_controller_meets_the_targets_in_both_loops(name):
    run = paper_design()
    ch = run.summary["channels"][name]
    assert ch["mu"]["order_reduced"] == 4
    assert ch["rp_peak_mu"]["MuReduced"] <= TARGETS[name]
    assert ch["rp_peak_mu_sampled"]["MuReduced"] <= TARGETS[name]
    assert ch["stable_with_all_models"]["MuReduced"] and ch["stable_with_all_models_sampled"]["MuReduced"]
    # MuFull in the sampled loop no worse than before this issue (0.898 / 0.836)
    assert ch["rp_peak_mu_sampled"]["MuFull"] <= {"phi": 0.898, "gamma": 0.837}[name]
    # between the design's grid points the peaks rise by no more than the grid's Lipschitz slack
    channel = run.problem.channels[0 if name == "phi" else 1]
    K = run.result.channels[name].mu_reduced
    for analysis in (analyse_controller(channel, K), sampled_rp_mu(channel, K, H)):
        fine = np.logspace(np.log10(analysis.omega[0]), np.log10(analysis.omega[-1]), 4 * analysis.omega.size)
        again = (analyse_controller(channel, K, omega=fine) if analysis.omega[-1] > nyquist_frequency(H)
                 else sampled_rp_mu(channel, K, H, omega=fine))
        assert again.peak_mu <= analysis.peak_mu + _grid_slack(analysis.omega, analysis.mu) + 1e-12
    # every mode below pi/h, and the summary states the ZOH discretization and the sampled peak's terms
    assert np.max(np.abs(np.linalg.eigvals(K.A))) < nyquist_frequency(H)
    terms = ch["sampled_peak"]["MuReduced"]
    assert terms["first_command_per_rad"] == pytest.approx(float(K.D[0, 0]), rel=1e-9)
