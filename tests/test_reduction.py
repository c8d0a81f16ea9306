"""Order reduction (Fig. 10, Sec. V): Hankel singular values, balanced reduction, order-4 controllers."""
import control
import numpy as np
import pytest
from design_run import paper_design, uncertainty_set_members
from tolerances import freqresp_error, hsv_error, tf_error

from controller_fmu.loops import StateSpaceData, as_ss, freqresp, is_stable
from controller_fmu.mu import analyse_controller
from controller_fmu.reduction import (
    ReductionError,
    balanced_reduction,
    hankel_singular_values,
    modal_realization,
)
from controller_fmu.spec import read_spec
from controller_fmu.tuning import tune_reduced

OMEGA = np.logspace(-4, 7, 800)


@pytest.fixture(scope="module")
def run():
    return paper_design()


def _channel_system(path, name):
    _, systems = read_spec(path)
    return systems[0 if name == "phi" else 1]


def test_hsv_of_first_order_system_closed_form():
    # G = b c/(s + a): P = b^2/(2a), Q = c^2/(2a), sigma = |b c|/(2a)
    assert hankel_singular_values(control.tf([6.0], [1.0, 3.0])) == pytest.approx([1.0], rel=1e-12)


def test_hsv_agree_with_slycot_on_a_well_conditioned_system():
    sys = control.tf([1.0, 3.0, 2.0], [1.0, 6.0, 11.0, 6.0, 0.5])
    np.testing.assert_allclose(hankel_singular_values(sys), control.hsvd(control.ss(sys)), rtol=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_hsv_of_stiff_dk_controller_finite_and_realization_invariant(run, name):
    K = as_ss(_channel_system(run.folder / "MuFull.json", name))
    hsv = hankel_singular_values(K)
    assert np.all(np.isfinite(hsv)) and np.all(hsv > 0)
    assert np.all(np.diff(hsv) <= 0)
    # a badly scaled similarity transform changes the realization, not the Hankel singular values
    T = np.diag(np.logspace(-3, 3, K.order)) @ (np.eye(K.order) + 0.1 * np.triu(np.ones((K.order, K.order)), 1))
    Ti = np.linalg.inv(T)
    other = StateSpaceData(Ti @ K.A @ T, Ti @ K.B, K.C @ T, K.D)
    # Derived: each realization's HSVs are known to hsv_error (absolute, ∝ σ_1: a stiff realization
    # determines its small HSVs only that far, and another BLAS computes them differently).
    bound = hsv_error(K, hsv[0])
    assert np.all(np.abs(hankel_singular_values(other) - hsv) <= bound + hsv_error(other, hsv[0]))
    assert np.all(np.abs(np.array(run.summary["channels"][name]["mu"]["hankel_singular_values"]) - hsv) <= 2 * bound)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_balanced_truncation_error_bound(run, name):
    # ||K - K_r||_inf <= 2 * (sum of the discarded Hankel singular values)
    K = as_ss(_channel_system(run.folder / "MuFull.json", name))
    hsv = hankel_singular_values(K)
    for order in (4, 8):
        Kr = balanced_reduction(K, order, "truncate")
        error = np.max(np.abs(freqresp(K, OMEGA) - freqresp(Kr, OMEGA)))
        assert Kr.order == order
        assert error <= 2 * np.sum(hsv[order:]) * (1 + 1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_reduced_controllers_order_4_robust_performance_and_stable(run, name):
    ch = run.problem.channel(name)
    Kr = _channel_system(run.folder / "MuReduced.json", name)
    analysis = analyse_controller(ch, Kr)
    assert Kr.nstates == 4 == run.summary["channels"][name]["mu"]["order_reduced"]
    assert analysis.peak_mu < 1.0
    assert analysis.peak_mu == pytest.approx(run.summary["channels"][name]["mu"]["peak_reduced"], rel=1e-9)
    assert analysis.nominal_stable
    assert len(ch.perturbed) == 15
    assert all(analysis.perturbed_stable)
    for Gp in uncertainty_set_members(ch.G, ch.W):
        assert is_stable(Gp, Kr)
    assert np.all(np.linalg.eigvals(np.asarray(Kr.A)).real < 0)


def test_defective_controller_falls_back_to_lyapunov_hsv():
    # A Jordan block (double pole at -1) has no modal form; the fallback must still be exact:
    # G = 1/(s+1)^2: the Lyapunov equations give P = [[1/4, 1/4], [1/4, 1/2]], Q = [[1/2, 1/4], [1/4, 1/4]],
    # eig(PQ) = (3 +- 2 sqrt 2)/16, so the Hankel singular values are (sqrt 2 +- 1)/4.
    K = control.ss([[-1.0, 1.0], [0.0, -1.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]])
    np.testing.assert_allclose(hankel_singular_values(K), [(np.sqrt(2) + 1) / 4, (np.sqrt(2) - 1) / 4], rtol=1e-9)
    ref = np.array([complex(control.tf(K)(1j * w)) for w in OMEGA[::40]])
    modal = modal_realization(K)  # derived: each evaluation within its own bound (tests/tolerances.py)
    bound = freqresp_error(modal, OMEGA[::40])[:, 0, 0] + tf_error(control.tf(K), OMEGA[::40])
    assert np.all(np.abs(freqresp(modal, OMEGA[::40])[:, 0, 0] - ref) <= bound)


def test_modal_realization_same_frequency_response():
    sys = control.tf([1e5, 3e6, 1.0], [1.0, 1e5 + 2.001, 2.001e5 + 0.002, 0.2])
    modal = modal_realization(sys)
    ref = np.array([complex(sys(1j * w)) for w in OMEGA[::20]])
    # Derived: poles 1e-6 .. 1e5 apart, so the polynomial form is ill-conditioned (tf_error says how).
    bound = freqresp_error(modal, OMEGA[::20])[:, 0, 0] + tf_error(sys, OMEGA[::20])
    assert np.all(np.abs(freqresp(modal, OMEGA[::20])[:, 0, 0] - ref) <= bound)


def test_tune_reduced_never_worse(run):
    ch = run.problem.channel("gamma")
    start = balanced_reduction(as_ss(_channel_system(run.folder / "MuFull.json", "gamma")), 4, "truncate")
    tuned = tune_reduced(ch, start, max_evaluations=300)
    assert analyse_controller(ch, tuned).peak_mu <= analyse_controller(ch, start).peak_mu + 1e-9


BAD = [
    (lambda: hankel_singular_values(control.tf([1.0], [1.0, -1.0])), "need a stable controller"),
    (lambda: balanced_reduction(control.tf([1.0], [1.0, 1.0]), 3), r"reduced order 3 is outside 0..1"),
    (lambda: balanced_reduction(control.tf([1.0], [1.0, 1.0]), 0, "hankel"), "method 'hankel'"),
    (lambda: balanced_reduction(control.tf([1.0], [1.0, 0.0, -1.0]), 1), "needs a stable controller"),
]


@pytest.mark.parametrize("call, message", BAD)
def test_bad_reductions_raise(call, message):
    with pytest.raises(ReductionError, match=message):
        call()


def _random_real_polynomial(rng, degree):
    """Real roots and conjugate pairs of magnitudes 1e-3..1e3, either sign, times a signed gain."""
    roots = []
    while len(roots) < degree:
        if degree - len(roots) >= 2 and rng.random() < 0.5:
            z = complex(rng.normal() * 10 ** rng.uniform(-3, 3), abs(rng.normal()) * 10 ** rng.uniform(-3, 3))
            roots += [z, z.conjugate()]
        else:
            roots.append(rng.normal() * 10 ** rng.uniform(-3, 3))
    return np.real(np.poly(roots)) * rng.uniform(0.1, 10) * rng.choice([-1.0, 1.0])


def test_routh_test_agrees_with_the_roots():
    from controller_fmu.loops import hurwitz_stable

    rng = np.random.default_rng(13)
    for degree in range(1, 11):
        polys = np.array([_random_real_polynomial(rng, degree) for _ in range(300)])
        expected = [bool(np.all(np.roots(p).real < 0)) for p in polys]
        assert hurwitz_stable(polys).tolist() == expected
    assert hurwitz_stable(np.array([[2.0], [-3.0]])).tolist() == [True, True]  # no roots
    # marginal (roots on the axis), zero leading coefficient, non-finite: not stable
    assert hurwitz_stable(np.array([[1.0, 0.0, 1.0], [1.0, 1.0, 0.0], [0.0, 1.0, 1.0], [1.0, np.nan, 1.0]])).tolist() \
        == [False] * 4


def test_loop_family_stability_with_margin_and_pole_real_parts():
    from controller_fmu.loops import LoopFamily

    # G = 1/(s^2 + 2 s + 1) with K = k: char s^2 + 2 s + 1 + k, poles -1 +- j sqrt(k): real part -1
    family = LoopFamily.of_systems([control.tf([1.0], [1.0, 2.0, 1.0])], controller_degree=0)
    assert family.max_pole_real(np.array([3.0]), np.array([1.0])) == pytest.approx(-1.0, rel=1e-12)
    assert family.stable(np.array([3.0]), np.array([1.0]), margin=0.999)
    assert not family.stable(np.array([3.0]), np.array([1.0]), margin=1.001)


def test_tuning_parametrization_gives_the_controller_it_decodes(run):
    # the tuning evaluates K from real factors; the shipped K comes from the decoded roots: same K
    from controller_fmu.tuning import _zpk_of, _ZpkParameters

    ch = run.problem.channels[0]
    K = as_ss(_channel_system(run.folder / "MuReduced.json", "phi"))
    start = _zpk_of(K)
    params = _ZpkParameters(start, (1e-4, 3e3))
    theta = params.theta0 + np.random.default_rng(1).normal(scale=0.05, size=params.theta0.size)
    factors = params.factors(theta)
    decoded = params.controller(theta)
    s = 1j * OMEGA
    expected = decoded.gain * np.prod([s - z for z in decoded.zeros], axis=0) / np.prod([s - p for p in decoded.poles], axis=0)
    got = params.response(factors, s, -OMEGA * OMEGA)
    # each factor s - r (or its pair's quadratic) rounds its root and its value by a few eps relative to
    # |s| + |r|: relative error of the factor <= 8 eps (|s| + |r|)/|s - r|, summed over the factors
    roots = np.array(decoded.zeros + decoded.poles)
    factor_error = 8 * np.finfo(float).eps * (np.abs(s)[:, None] + np.abs(roots)[None, :]) / np.abs(s[:, None] - roots[None, :])
    assert np.all(np.abs(got - expected) <= np.abs(expected) * np.sum(factor_error, axis=1))
    num, den = params.polynomials(factors)
    ref_num, ref_den = decoded.polynomials()
    np.testing.assert_allclose(num, ref_num, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref_num)))
    np.testing.assert_allclose(den, ref_den, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref_den)))
    assert ch.name == "phi"
