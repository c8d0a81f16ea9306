"""mu-synthesis by D-K iteration (Sec. IV-V) on the paper preset, run once (design_run.paper_design)."""

import numpy as np
import pytest
from design_run import paper_design, uncertainty_set_members
from tolerances import EPS, SAFETY, freqresp_error, tf_error

from controller_fmu.dk import DScaleFit, fit_dscale, scaled_plant
from controller_fmu.hinf import augmented_plant
from controller_fmu.loops import freqresp, is_stable
from controller_fmu.mu import analyse_controller
from controller_fmu.problem import SynthesisError
from controller_fmu.spec import read_spec
from controller_fmu.weights import effort_weight, performance_weight

# Sec. V: "the initial structured singular value of 1.197 is reduced to 0.892 for the first channel
# ... through four iterations the structure singular value of 1.072 is reduced to 0.833"
PAPER_FINAL_MU = {"phi": 0.892, "gamma": 0.833}

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run():
    return paper_design()


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_history_non_increasing_and_reaches_paper(run, name):
    history = run.summary["channels"][name]["mu"]["history"]
    assert len(history) >= 2
    assert all(b <= a for a, b in zip(history, history[1:], strict=False))
    assert history[-1] <= PAPER_FINAL_MU[name]
    assert history[-1] < history[0]  # D-K improved on the unscaled first step


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_full_controller_mu_recomputed_from_its_spec(run, name):
    ch = run.problem.channel(name)
    _, systems = read_spec(run.folder / "MuFull.json")
    K = systems[0 if name == "phi" else 1]
    analysis = analyse_controller(ch, K)
    mu = run.summary["channels"][name]["mu"]
    assert analysis.peak_mu == pytest.approx(mu["peak_full"], rel=1e-9)
    # the shipped MuFull is the K step at gamma a little above the D-K optimum (every mode below pi/h,
    # docs/design.md): its peak mu lies between the best iterate's and that gamma
    shipped = mu["full_shipped"]
    assert mu["history"][-1] * (1 - 1e-9) <= analysis.peak_mu
    assert analysis.peak_mu <= mu["history"][-1] * (1 + shipped["gamma_above_optimum"]) * (1 + 1e-9)
    assert analysis.all_stable
    # order = plant (2) + W_s (3) + W (1) + D and D^-1 (2 x dscale order)
    assert K.nstates == mu["order_full"] == 6 + 2 * mu["dscale_order"]


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_full_controller_robustly_stable_for_members_of_the_uncertainty_set(run, name):
    ch = run.problem.channel(name)
    _, systems = read_spec(run.folder / "MuFull.json")
    K = systems[0 if name == "phi" else 1]
    for Gp in uncertainty_set_members(ch.G, ch.W):
        assert is_stable(Gp, K)


def test_dscale_fit_recovers_a_known_scale():
    omega = np.logspace(-3, 4, 300)
    true = DScaleFit(gain=2.0, zeros=(0.5, 40.0), poles=(3.0, 400.0))
    fit = fit_dscale(omega, true.magnitude(omega), np.ones_like(omega), order=2)
    np.testing.assert_allclose(fit.magnitude(omega), true.magnitude(omega), rtol=1e-5)
    assert all(z > 0 for z in fit.zeros) and all(p > 0 for p in fit.poles)  # stable, minimum phase


def test_dscale_fit_is_stable_minimum_phase_for_rough_data():
    omega = np.logspace(-3, 5, 200)
    rough = np.exp(np.sin(3 * np.log(omega)))  # not a rational function
    fit = fit_dscale(omega, rough, np.ones_like(omega), order=3)
    tf = fit.transfer_function()
    assert np.all(np.real(tf.poles()) < 0) and np.all(np.real(tf.zeros()) < 0)
    assert fit.order == 3


def test_dscale_state_space_matches_its_transfer_function():
    d = DScaleFit(gain=0.3, zeros=(0.01, 5.0, 1e4), poles=(0.2, 50.0, 3e3))
    omega = np.logspace(-4, 6, 50)
    # Derived: the product of 3 first-order factors rounds within 4·3 + 1 roundings of ε (times
    # SAFETY), the state space is known to freqresp_error, the polynomial form to tf_error.
    product_error = SAFETY * 13 * EPS
    for inverse, expected in ((False, d.magnitude(omega)), (True, 1.0 / d.magnitude(omega))):
        system = d.state_space(inverse=inverse)
        response = freqresp(system, omega)[:, 0, 0]
        bound = freqresp_error(system, omega)[:, 0, 0] + product_error * expected
        assert np.all(np.abs(np.abs(response) - expected) <= bound)
    tf = d.transfer_function()
    values = np.abs([complex(tf(1j * w)) for w in omega])
    assert np.all(np.abs(values - d.magnitude(omega)) <= tf_error(tf, omega) + product_error * d.magnitude(omega))


def test_scaled_plant_is_d_p_d_inverse(run):
    ch = run.problem.channel("phi")
    P = augmented_plant(ch.G, performance_weight(0.75), effort_weight(ch.alpha), ch.W, uncertainty_input=True)
    d = DScaleFit(gain=3.0, zeros=(0.1, 20.0), poles=(1.0, 200.0))
    omega = np.logspace(-3, 4, 40)
    scaled = freqresp(scaled_plant(P, d), omega)
    plain = freqresp(P, omega)
    dj = np.array([complex(d.transfer_function()(1j * w)) for w in omega])
    expected = plain.copy()
    expected[:, 0, :] *= dj[:, None]
    expected[:, :, 0] /= dj[:, None]
    # Derived: each response within freqresp_error; P's entries are scaled by |d|, 1/|d| or 1, and
    # carry d's relative error (tf_error / |d|) once per scaling.
    factor = np.ones(plain.shape)
    factor[:, 0, :] *= np.abs(dj)[:, None]
    factor[:, :, 0] /= np.abs(dj)[:, None]
    rel_d = tf_error(d.transfer_function(), omega) / np.abs(dj)
    bound = (freqresp_error(scaled_plant(P, d), omega) + freqresp_error(P, omega) * factor
             + 2 * np.abs(expected) * rel_d[:, None, None])
    assert np.all(np.abs(scaled - expected) <= bound)


def test_negative_dscale_order_rejected():
    with pytest.raises(SynthesisError, match="D-scale fit: order must be >= 0; got -1"):
        fit_dscale(np.array([1.0, 2.0]), np.array([1.0, 1.0]), np.array([1.0, 1.0]), order=-1)
