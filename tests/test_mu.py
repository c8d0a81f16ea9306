"""Robust-performance mu of the SISO loop: closed form vs. the D-scaled upper bound; NP and RS."""
import numpy as np
import pytest

from controller_fmu.hinf import design_hinf
from controller_fmu.loops import default_grid, loop_response
from controller_fmu.mu import (
    RP_BLOCKS,
    analyse_controller,
    mu_upper_bound,
    rp_dscale,
    rp_interconnection,
    rp_mu,
)
from controller_fmu.printed import printed_controller
from controller_fmu.problem import SynthesisError, paper_problem
from controller_fmu.weights import effort_weight, performance_weight

PAPER = paper_problem()
GRID = default_grid(120)


def _controllers():
    for ch in PAPER.channels:
        yield ch, "hinf", design_hinf(ch).K
        yield ch, "printed", printed_controller(ch.name)


CASES = list(_controllers())


@pytest.mark.parametrize("ch, label, K", CASES, ids=[f"{c.name}-{l}" for c, l, _ in CASES])
def test_closed_form_equals_dscale_bound(ch, label, K):
    Ws, Wu = performance_weight(ch.a_mu), effort_weight(ch.alpha)
    loop = loop_response(ch.G, K, GRID)
    bound, scales = mu_upper_bound(rp_interconnection(loop, ch.W, Ws, Wu), RP_BLOCKS)
    closed = rp_mu(loop, ch.W, Ws, Wu)
    np.testing.assert_allclose(bound, closed, rtol=1e-6)
    # and the optimal scale is the Cauchy-Schwarz one
    np.testing.assert_allclose(scales[:, 0], rp_dscale(loop, ch.W, Ws, Wu), rtol=1e-3)


def test_unscaled_norm_is_an_upper_bound_and_d_helps():
    ch = PAPER.channel("phi")
    K = design_hinf(ch).K
    Ws, Wu = performance_weight(ch.a_mu), effort_weight(ch.alpha)
    M = rp_interconnection(loop_response(ch.G, K, GRID), ch.W, Ws, Wu)
    bound, _ = mu_upper_bound(M)
    sigma = np.linalg.norm(M, ord=2, axis=(1, 2))
    assert np.all(bound <= sigma * (1 + 1e-12))
    assert np.any(bound < 0.95 * sigma)


def test_single_full_block_is_max_singular_value():
    rng = np.random.default_rng(7)
    M = rng.normal(size=(5, 3, 2)) + 1j * rng.normal(size=(5, 3, 2))
    bound, _ = mu_upper_bound(M, ((3, 2),))
    np.testing.assert_allclose(bound, np.linalg.norm(M, 2, axis=(1, 2)), rtol=1e-12)


def test_diagonal_m_gives_largest_diagonal_entry():
    # For a diagonal M and a diagonal structure of 1x1 blocks, mu = max |m_ii| exactly and D achieves it.
    M = np.diag([0.3 + 0.4j, 2.0, -1.5j])[None]
    bound, _ = mu_upper_bound(M, ((1, 1), (1, 1), (1, 1)))
    assert bound[0] == pytest.approx(2.0, rel=1e-9)


def test_rank_one_two_blocks_closed_form():
    # M = a b^T with blocks (1x1), (2x1): mu = |a1 b1| + ||a23|| |b2|
    a = np.array([0.2 + 0.1j, 0.5, -0.3j])
    b = np.array([1.5, -0.7j])
    bound, _ = mu_upper_bound(np.outer(a, b)[None])
    assert bound[0] == pytest.approx(abs(a[0] * b[0]) + np.linalg.norm(a[1:]) * abs(b[1]), rel=1e-9)


def test_hinf_controllers_fail_robust_performance_at_a_075():
    # Sec. V / Fig. 12: "The H-infinity controllers does not meet the robust performance criterion"
    for ch in PAPER.channels:
        analysis = analyse_controller(ch, design_hinf(ch).K)
        assert analysis.peak_mu > 1.0
        assert analysis.robust_stability < 1.0  # but they are robustly stable (||W T|| < 1)
        assert analysis.peak_mu >= max(analysis.robust_stability, analysis.nominal_performance)
        assert analysis.nominal_stable


def test_analysis_of_printed_c_mu1():
    ch = PAPER.channel("phi")
    analysis = analyse_controller(ch, printed_controller("phi"))
    # the paper claims mu < 1 for C_mu1 (Fig. 12), and it holds on the printed problem
    assert analysis.peak_mu < 1.0
    assert analysis.nominal_stable


def test_mu_upper_bound_shape_error():
    with pytest.raises(SynthesisError, match=r"M has shape \(2, 2\).*expects \(3, 2\)"):
        mu_upper_bound(np.zeros((4, 2, 2)), RP_BLOCKS)


@pytest.mark.parametrize("ch,kind,K", CASES, ids=[f"{c.name}-{k}" for c, k, _ in CASES])
def test_rp_mu_grid_is_the_closed_form(ch, kind, K):
    from controller_fmu.loops import freqresp
    from controller_fmu.mu import RpMuGrid

    grid = RpMuGrid(ch, ch.a_mu, GRID)
    expected = analyse_controller(ch, K, omega=GRID).mu
    # the same products in another order: each of the three terms within ~6 roundings, relative
    np.testing.assert_allclose(grid.curve(freqresp(K, GRID)[:, 0, 0]), expected, rtol=16 * np.finfo(float).eps)
