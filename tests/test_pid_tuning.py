"""The PID baseline (paper Sec. V, Fig. 14): its constraints, checked independently of the tuner's own
polynomial arithmetic (python-control state-space feedback, frequency responses, exact step responses).
"""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
from tolerances import EPS, SAFETY, freqresp_error

from controller_fmu.identification import SecondOrderModel
from controller_fmu.pid_tuning import (
    PidTuning,
    PidTuningError,
    controller_budget,
    evaluate_pid,
    pid_transfer_function,
    tune_pid,
)

# The paper's nominal plants (Eq. 3) and its effort weights alpha (Sec. III).
G1 = control.tf([25.86], [1.0, 9.058, 32.32])
G2 = control.tf([25.47], [1.0, 8.432, 25.47])
ALPHA = {"phi": 0.018, "gamma": 0.02}
OMEGA_CHECK = np.logspace(-4, 6, 40001)


def perturbed_family(G, seed):
    """15 second-order plants within +-10 % of G's wn, zeta and gain (a seeded stand-in for the robot's)."""
    num, den = control.tfdata(G)
    den = np.asarray(den[0][0], dtype=float)
    wn = math.sqrt(den[2])
    zeta = den[1] / (2 * wn)
    gain = num[0][0][-1] / den[2]
    rng = np.random.default_rng(seed)
    factors = 1 + 0.1 * rng.uniform(-1, 1, size=(15, 3))
    return tuple(SecondOrderModel(zeta * a, wn * b, gain * c, 0, 0).tf() for a, b, c in factors)


@pytest.fixture(scope="module")
def tuned():
    out = {}
    for name, G, seed in (("phi", G1, 1), ("gamma", G2, 2)):
        perturbed = perturbed_family(G, seed)
        out[name] = (G, perturbed, tune_pid(G, ALPHA[name], perturbed))
    return out


def _loop(G, gains: PidTuning):
    K = control.ss(gains.transfer_function())
    L = control.ss(G) * K
    S = control.feedback(control.ss([], [], [], [[1.0]]), L)
    KS = control.feedback(K, control.ss(G))
    return S, KS


def _peak(sys) -> float:
    mag = np.abs(sys.frequency_response(OMEGA_CHECK).complex).ravel()
    return float(max(np.max(mag), abs(float(np.squeeze(sys.D)))))


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_pid_meets_sensitivity_peak_bound(tuned, name):
    G, _, gains = tuned[name]
    S, _ = _loop(G, gains)
    assert _peak(S) <= gains.ms_bound
    assert gains.ms == pytest.approx(_peak(S), rel=1e-6)


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_pid_meets_effort_bound(tuned, name):
    """||W_u K S||_inf <= 1 with W_u = alpha, the effort weight of the H-inf and mu designs."""
    G, _, gains = tuned[name]
    _, KS = _loop(G, gains)
    effort = ALPHA[name] * _peak(KS)
    assert effort <= 1.0
    assert gains.effort_norm == pytest.approx(effort, rel=1e-6)


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_pid_stabilizes_nominal_and_every_perturbed_plant(tuned, name):
    G, perturbed, gains = tuned[name]
    K = control.ss(gains.transfer_function())
    worst = max(
        float(np.max(control.poles(control.feedback(control.ss(g) * K, control.ss([], [], [], [[1.0]]))).real))
        for g in (G,) + perturbed
    )
    assert worst < 0.0
    assert gains.max_pole_real == pytest.approx(worst, rel=1e-6)


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_reported_iae_is_the_exact_step_error_integral(tuned, name):
    """IAE recomputed from python-control's exact (matrix-exponential) step response of S."""
    G, _, gains = tuned[name]
    S, _ = _loop(G, gains)
    t = np.arange(int(round(gains.horizon / 1e-3)) + 1) * 1e-3
    _, e = control.step_response(S, t)
    assert gains.iae == pytest.approx(np.trapezoid(np.abs(e), t), rel=1e-6)


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_pid_gains_are_nonnegative_and_filter_not_faster_than_a_step(tuned, name):
    gains = tuned[name][2].gains  # the one PID type, runtime.spec.PidGains
    assert gains.kp >= 0 and gains.ki > 0 and gains.kd >= 0
    assert gains.tf >= 1e-3


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_pid_beats_its_feasible_start(tuned, name):
    """The tuner improves on a feasible PI of the same effort budget (small gains, no derivative)."""
    G, perturbed, gains = tuned[name]
    start = evaluate_pid(G, ALPHA[name], 0.25, 1.0, 1e-6, 0.02, perturbed)
    assert start.ms <= 2 and start.effort_norm <= 1 and start.max_pole_real < 0
    assert gains.iae < start.iae


def test_pid_state_space_is_the_transfer_function(tuned):
    from controller_fmu.runtime.pid import pid_state_space

    gains = tuned["phi"][2].gains
    A, B, C, D = pid_state_space(gains.kp, gains.ki, gains.kd, gains.tf)  # what the specs store
    ss_resp = control.ss(A, B, C, D).frequency_response(OMEGA_CHECK[::100]).complex.ravel()
    w = OMEGA_CHECK[::100]
    terms = (gains.kp, gains.ki / (1j * w), gains.kd * 1j * w / (gains.tf * 1j * w + 1))
    closed = sum(terms)
    # Derived: the state space's evaluation is known to freqresp_error, the closed form to a few
    # roundings of each of its terms (it cancels where they do, so bound by their sizes, not |K|).
    bound = freqresp_error(control.ss(A, B, C, D), w)[:, 0, 0] + SAFETY * 8 * EPS * sum(np.abs(t) for t in terms)
    assert np.all(np.abs(ss_resp - closed) <= bound)


def test_pid_tuning_is_reproducible(tuned):
    G, perturbed, gains = tuned["gamma"]
    again = tune_pid(G, ALPHA["gamma"], perturbed)
    assert again == gains


def test_tighter_sensitivity_bound_is_respected_and_costs_iae(tuned):
    """With Ms <= 1.1, below the Ms the looser design reached, the bound binds and the IAE rises."""
    G, perturbed, loose = tuned["phi"]
    assert loose.ms > 1.1
    tight = tune_pid(G, ALPHA["phi"], perturbed, ms_bound=1.1)
    S, _ = _loop(G, tight)
    assert _peak(S) <= 1.1
    assert tight.ms == pytest.approx(1.1, rel=1e-2)
    assert tight.iae > loose.iae


def test_effort_bound_below_one_is_respected():
    """The PID given the effort the mu controller actually uses (here 0.5) stays within it."""
    gains = tune_pid(G1, ALPHA["phi"], effort_bound=0.5)
    _, KS = _loop(G1, gains)
    assert ALPHA["phi"] * _peak(KS) <= 0.5
    assert gains.effort_norm == pytest.approx(0.5, rel=2e-3)  # binding: more effort always helps IAE


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_controller_budget_of_the_pid_is_what_the_tuner_reports(tuned, name):
    """State-space budget (controller_fmu.loops) against the tuner's polynomial one, same controller."""
    G, _, gains = tuned[name]
    budget = controller_budget(G, gains.transfer_function(), ALPHA[name])
    assert budget.ms == pytest.approx(gains.ms, rel=1e-6)
    assert budget.effort_norm == pytest.approx(gains.effort_norm, rel=1e-6)


def test_pid_given_a_controllers_budget_stays_within_it():
    """The fair comparison in one line: the paper's printed C_mu1 (Eq. 15) on G1 sets Ms and effort."""
    s = control.tf("s")
    c_mu1 = 33730 * (s + 0.03857) * (s**2 + 12.95 * s + 43.93) / ((s + 1153) * (s + 116.3) * (s + 0.0406) * (s + 0.001))
    budget = controller_budget(G1, c_mu1, ALPHA["phi"])
    S = control.feedback(control.ss([], [], [], [[1.0]]), control.ss(G1) * control.ss(c_mu1))
    assert budget.ms == pytest.approx(_peak(S), rel=1e-6)
    gains = tune_pid(G1, ALPHA["phi"], ms_bound=budget.ms, effort_bound=budget.effort_norm)
    S_pid, KS_pid = _loop(G1, gains)
    assert _peak(S_pid) <= budget.ms
    assert ALPHA["phi"] * _peak(KS_pid) <= budget.effort_norm


def test_robust_stability_weight_is_respected_when_given(tuned):
    """With W = (2s + 1)/(s + 20) (|W| -> 2 at high frequency) ||W T||_inf <= 1 binds: checked on
    python-control's complementary sensitivity, and it costs IAE against the unweighted tuning."""
    _, perturbed, unweighted = tuned["phi"]
    W = control.tf([2.0, 1.0], [1.0, 20.0])
    gains = tune_pid(G1, ALPHA["phi"], perturbed, weight=W)
    K = control.ss(gains.transfer_function())
    T = control.feedback(control.ss(G1) * K, control.ss([], [], [], [[1.0]]))
    wt = float(np.max(np.abs((control.ss(W) * T).frequency_response(OMEGA_CHECK).complex)))
    assert wt <= 1.0
    assert gains.wt_norm == pytest.approx(wt, rel=1e-6)
    assert gains.wt_norm > 0.99  # binding
    assert gains.iae > unweighted.iae


@pytest.mark.parametrize("args, kwargs, pattern", [
    ((G1, 0.0), {}, "alpha must be a finite positive number; got 0.0"),
    ((G1, 0.018), {"ms_bound": 1.0}, "ms_bound must exceed 1"),
    ((G1, 0.018), {"effort_bound": 0.0}, "effort_bound must be a finite positive number"),
    ((G1, 0.018), {"horizon": -1.0}, "horizon must be a finite positive number"),
    ((G1, 0.018), {"dt": 5.0}, r"dt \(5.0\) must be smaller than horizon"),
    ((control.tf([1.0, 2.0], [1.0, 3.0]), 0.018), {}, "G must be strictly proper"),
    ((control.tf([1.0], [1.0, 1.0], 0.01), 0.018), {}, "G must be continuous-time"),
    ((np.eye(2), 0.018), {}, "G must be a python-control LTI system; got ndarray"),
    ((G1, 0.018, (G1, control.tf([1.0, 0.0, 0.0], [1.0, 1.0]))), {}, r"perturbed\[1\] must be strictly proper"),
    ((G1, 0.018), {"weight": control.tf([1.0, 0.0], [1.0])}, "weight must be proper; numerator degree 1 > denominator degree 0"),
    ((G1, 0.018), {"weight": 0.5}, "weight must be a python-control LTI system; got float"),
])
def test_bad_input_raises(args, kwargs, pattern):
    with pytest.raises(PidTuningError, match=pattern):
        tune_pid(*args, **kwargs)


@pytest.mark.parametrize("G, K, alpha, pattern", [
    (G1, G1, 0.0, "alpha must be a finite positive number"),
    (G1, "PID", 0.018, "K must be a python-control LTI system; got str"),
    (control.tf([1.0, 0.0], [1.0, 1.0]), G1, 0.018, "G must be strictly proper"),
])
def test_controller_budget_bad_input(G, K, alpha, pattern):
    with pytest.raises(PidTuningError, match=pattern):
        controller_budget(G, K, alpha)


def test_unattainable_constraints_raise():
    """alpha = 10 allows |K S| <= 0.1 only; an unstable plant cannot be stabilized with so little gain."""
    unstable = control.tf([1.0], [1.0, -5.0, 4.0])
    with pytest.raises(PidTuningError, match="no start point meets"):
        tune_pid(unstable, 10.0)


@pytest.mark.parametrize("tf_value", [0.0, -1.0])
def test_pid_transfer_function_rejects_bad_filter(tf_value):
    with pytest.raises(PidTuningError, match="tf must be > 0"):
        pid_transfer_function(1.0, 1.0, 0.1, tf_value)
