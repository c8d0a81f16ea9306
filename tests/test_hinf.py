"""H-infinity mixed sensitivity (Eq. 7) by gamma bisection over sb10fd, against the paper's Sec. V."""
import control
import numpy as np
import pytest
from tolerances import freqresp_error

from controller_fmu.hinf import (
    _try_gamma,
    augmented_plant,
    design_hinf,
    hinf_bisection,
    hinf_norm,
    lower_lft,
    mixed_sensitivity,
)
from controller_fmu.loops import StateSpaceData, as_ss, freqresp, loop_response
from controller_fmu.problem import SynthesisError, paper_problem
from controller_fmu.weights import effort_weight, performance_weight

PAPER = paper_problem()
# Sec. V: "gamma_opt = 0.9987 and gamma_opt = 0.9953, respectively for two channels"
PAPER_GAMMA = {"phi": 0.9987, "gamma": 0.9953}
OMEGA = np.logspace(-4, 6, 3000)


@pytest.fixture(scope="module")
def designs():
    return {ch.name: design_hinf(ch) for ch in PAPER.channels}


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_gamma_matches_paper_sec_v(designs, name):
    assert designs[name].gamma == pytest.approx(PAPER_GAMMA[name], abs=1e-3)


def test_wt_peak_about_045_on_channel_1(designs):
    # Sec. V, Fig. 8: "the WT transfer function, whose maximum value is about 0.45"
    assert designs["phi"].wt_peak == pytest.approx(0.45, abs=0.02)


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_closed_loop_stable_and_within_gamma_on_dense_grid(designs, name):
    ch = PAPER.channel(name)
    d = designs[name]
    loop = loop_response(ch.G, d.K, OMEGA)
    ws = freqresp(performance_weight(ch.a_hinf), OMEGA)[:, 0, 0]
    w = freqresp(ch.W, OMEGA)[:, 0, 0]
    # the stacked column [W_s S; W_u K S; W T] has gain sqrt of the sum of squares
    gain = np.sqrt(np.abs(ws * loop.S) ** 2 + np.abs(ch.alpha * loop.KS) ** 2 + np.abs(w * loop.T) ** 2)
    assert np.max(gain) <= d.gamma * (1 + 1e-6)
    poles = np.linalg.eigvals(lower_lft(augmented_plant(ch.G, performance_weight(1), effort_weight(ch.alpha), ch.W), d.K).A)
    assert np.all(poles.real < 0)
    # the three blocks' peaks, each below gamma
    assert max(d.ws_s_peak, d.wu_ks_peak, d.wt_peak) <= d.gamma * (1 + 1e-6)


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_bisection_is_optimal_no_controller_one_permille_below(designs, name):
    ch = PAPER.channel(name)
    P = augmented_plant(ch.G, performance_weight(1.0), effort_weight(ch.alpha), ch.W)
    assert _try_gamma(P, designs[name].gamma * (1 - 1e-3), 1, 1) is None
    assert _try_gamma(P, designs[name].gamma * (1 + 1e-3), 1, 1) is not None


@pytest.mark.filterwarnings("ignore:connect\\(\\) is deprecated:FutureWarning")
@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_agrees_with_control_mixsyn(designs, name):
    ch = PAPER.channel(name)
    _, _, info = control.mixsyn(ch.G, performance_weight(1.0), effort_weight(ch.alpha), ch.W)
    assert designs[name].gamma == pytest.approx(info[0], abs=1e-3)


def test_augmented_plant_closed_loop_is_the_mixed_sensitivity_stack(designs):
    # F_l(P, K) must equal [W_s S; W_u K S; W T] computed from the loop directly.
    ch = PAPER.channel("phi")
    Ws, Wu = performance_weight(1.0), effort_weight(ch.alpha)
    K = designs["phi"].K
    omega = OMEGA[::10]
    closed = lower_lft(augmented_plant(ch.G, Ws, Wu, ch.W), K)
    cl = freqresp(closed, omega)[:, :, 0]
    loop = loop_response(ch.G, K, omega)
    ws, w = freqresp(Ws, omega)[:, 0, 0], freqresp(ch.W, omega)[:, 0, 0]
    expected = np.stack([ws * loop.S, ch.alpha * loop.KS, w * loop.T], axis=1)
    # Derived bound, not measured (K has a pole near 6e8 rad/s, so plain rtol is machine-dependent):
    # each response is known to freqresp_error (its componentwise condition·ε), and S = 1/(1 + GK)
    # carries δS = |S|²(|K| δG + |G| δK) into KS and T = GKS to first order; add the closed loop's own.
    dg, dk, dws, dw = (freqresp_error(sys, omega)[:, 0, 0] for sys in (ch.G, K, Ws, ch.W))
    g, k, s, t = (np.abs(x) for x in (loop.G, loop.K, loop.S, loop.T))
    ds = s ** 2 * (k * dg + g * dk)
    bound = np.stack([np.abs(ws) * ds + s * dws, ch.alpha * (s * dk + k * ds),
                      np.abs(w) * (k * s * dg + g * s * dk + g * k * ds) + t * dw], axis=1)
    bound += freqresp_error(closed, omega)[:, :, 0]
    assert np.all(np.abs(cl - expected) <= bound)
    assert np.median(bound / np.abs(expected)) < 1e-3  # still sharp: a wrong term is off by O(1)


def test_hinf_norm_of_first_order_lag():
    # ||k/(s + a)||_inf = k/a
    assert hinf_norm(as_ss(control.tf([3.0], [1.0, 2.0]))) == pytest.approx(1.5, rel=1e-9)


def test_bisection_on_problem_with_known_optimum():
    # G = 1/(s+1) is stable, so K = 0 is admissible and costs sup_w sqrt(|W_s|^2 + |W W_0|^2) = 0.5
    # (W G u vanishes with u): the optimum gamma is at most 0.5, and its controller must keep
    # |W_s S| below gamma on a dense grid (an independent check of the acceptance test).
    G = control.tf([1.0], [1.0, 1.0])
    design = mixed_sensitivity(G, control.tf([0.5], [1.0, 1.0]), control.tf([1.0], [1.0]),
                               control.tf([0.01], [1.0, 100.0]), channel="phi")
    assert design.gamma <= 0.5 + 1e-4
    loop = loop_response(G, design.K, OMEGA)
    assert np.max(np.abs(0.5 / (1j * OMEGA + 1) * loop.S)) <= design.gamma * (1 + 1e-6)


G1 = PAPER.channel("phi").G
W1 = PAPER.channel("phi").W
WS = performance_weight(1.0)
WU = effort_weight(0.018)

BAD_PROBLEMS = [
    ({"Ws": control.tf([1.0], [1.0, -1.0])}, r"channel 'phi': weight W_s is unstable"),
    ({"W": control.tf([1.0, 0.0, 0.0], [1.0, 1.0])}, r"channel 'phi': weight W is improper"),
    ({"Ws": control.tf([1.0], [1.0, 0.0])}, r"channel 'phi': weight W_s has a pole on the imaginary axis"),
    ({"G": control.tf([1.0], [1.0, 0.0, 4.0])}, r"channel 'phi': plant G has a pole on the imaginary axis"),
    ({"G": control.tf([1.0], [1.0, 1.0, 0.0])}, r"channel 'phi': plant G has a pole on the imaginary axis"),
    ({"Wu": control.tf([0.0], [1.0])}, r"channel 'phi': D12 is rank deficient"),
    ({"G": control.tf([1.0, 1.0], [1.0, 2.0])}, r"channel 'phi': plant G must be strictly proper"),
]


@pytest.mark.parametrize("override, message", BAD_PROBLEMS)
def test_bad_problems_raise_synthesis_error(override, message):
    args = {"G": G1, "Ws": WS, "Wu": WU, "W": W1}
    args.update(override)
    with pytest.raises(SynthesisError, match=message):
        mixed_sensitivity(args["G"], args["Ws"], args["Wu"], args["W"], channel="phi")


def test_d21_rank_deficient_raises():
    P = augmented_plant(G1, WS, WU, W1)
    D = P.D.copy()
    D[-1, 0] = 0.0  # the measurement no longer sees the exogenous input
    with pytest.raises(SynthesisError, match=r"channel 'gamma': D21 is rank deficient"):
        hinf_bisection(StateSpaceData(P.A, P.B, P.C, D), channel="gamma")


def test_unstabilizable_plant_raises_instead_of_slycot_error():
    # u does not reach the unstable state: no stabilizing controller exists
    A = np.array([[1.0, 0.0], [0.0, -1.0]])
    B = np.array([[1.0, 0.0], [0.0, 1.0]])
    C = np.array([[1.0, 1.0], [1.0, 1.0]])
    D = np.array([[0.0, 1.0], [1.0, 0.0]])
    with pytest.raises(SynthesisError, match="no stabilizing H-infinity controller found"):
        hinf_bisection(StateSpaceData(A, B, C, D), channel="phi", gamma_max=1e3)
