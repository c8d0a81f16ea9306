"""Order reduction (Fig. 10, Sec. V): Hankel singular values, balanced reduction, order-4 controllers."""
import control
import numpy as np
import pytest

from controller_fmu.loops import StateSpaceData, as_ss, freqresp, is_stable
from controller_fmu.mu import analyse_controller
from controller_fmu.reduction import (
    ReductionError,
    balanced_reduction,
    hankel_singular_values,
    modal_realization,
    tune_reduced,
)
from controller_fmu.spec import read_spec
from design_run import paper_design, uncertainty_set_members
from tolerances import freqresp_error, hsv_error, tf_error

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
