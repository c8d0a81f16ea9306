"""The stdlib controller runtime: linear algebra, expm, ZOH, LTI / PID / saturation step objects.

References are independent of the code under test: scipy.linalg.expm and scipy.signal.cont2discrete,
a 60-digit decimal Taylor series for exp, closed forms (rotations, nilpotent and triangular
matrices, first-order and PID step responses) and scipy.integrate.solve_ivp on each hold interval.
"""
from __future__ import annotations

import ast
import json
import math
import shutil
import subprocess
import sys
from decimal import Decimal, localcontext
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal
from tolerances import EPS, SAFETY, balance, expm_bound, recursion_bound, rel_fro, solve_bound, sum_bound, zoh_bounds

from controller_fmu.runtime import lti as lti_module
from controller_fmu.runtime.channels import ControllerError
from controller_fmu.runtime.linalg import LinalgError, expm, matmul, solve
from controller_fmu.runtime.lti import LtiChannel, LtiController
from controller_fmu.runtime.pid import PidChannel, PidController, pid_state_space
from controller_fmu.runtime.saturation import Saturation, saturate
from controller_fmu.runtime.zoh import DiscretizationError, zoh_discretize

RNG_SEED = 20261213


def _rel(actual, expected) -> float:
    """‖actual − expected‖₁ / ‖expected‖₁ (matrix 1-norm, or vector 1-norm)."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    order = 1 if actual.ndim == 2 else None
    return float(np.linalg.norm(actual - expected, order) / np.linalg.norm(expected, order))


def _expm_decimal(a: np.ndarray, digits: int = 60) -> np.ndarray:
    """exp(a) by a Taylor series in `digits`-digit decimal arithmetic after scaling, then squaring.

    An independent high-precision reference: the float input is converted exactly to Decimal.
    """
    n = a.shape[0]
    with localcontext() as ctx:
        ctx.prec = digits
        mat = [[Decimal(float(x)) for x in row] for row in a]
        norm = max(sum(abs(mat[i][j]) for i in range(n)) for j in range(n))
        squarings = 0
        while norm > Decimal("0.01"):
            norm /= 2
            squarings += 1
        scale = Decimal(2) ** squarings
        mat = [[x / scale for x in row] for row in mat]

        def mm(x, y):
            return [[sum(x[i][k] * y[k][j] for k in range(n)) for j in range(n)] for i in range(n)]

        result = [[Decimal(int(i == j)) for j in range(n)] for i in range(n)]
        term = [row[:] for row in result]
        for k in range(1, 26):  # (0.01)^26 / 26! is far below 1e-60
            term = [[x / k for x in row] for row in mm(term, mat)]
            result = [[r + t for r, t in zip(rr, tr, strict=False)] for rr, tr in zip(result, term, strict=False)]
        for _ in range(squarings):
            result = mm(result, result)
        return np.array([[float(x) for x in row] for row in result])


def _stiff_controller(order: int, rng: np.random.Generator, fastest: float = 1e6):
    """A stable order-`order` SISO controller with real and complex poles from 1e-3 to `fastest` rad/s.

    Modal blocks under a random orthogonal change of coordinates (as balanced realizations are:
    well-conditioned), with random B, C and D ≠ 0.
    """
    magnitudes = np.logspace(-3, np.log10(fastest), order)
    blocks = []
    i = 0
    while i < order:
        if i + 1 < order and i % 3 == 1:  # a lightly damped complex pair every few poles
            w = magnitudes[i]
            blocks.append(np.array([[-0.2 * w, w], [-w, -0.2 * w]]))
            i += 2
        else:
            blocks.append(np.array([[-magnitudes[i]]]))
            i += 1
    modal = scipy.linalg.block_diag(*blocks)
    q, _ = np.linalg.qr(rng.standard_normal((order, order)))
    a = q @ modal @ q.T
    b = rng.standard_normal((order, 1)) * np.sqrt(magnitudes)[:, None]
    c = rng.standard_normal((1, order))
    d = np.array([[0.7]])
    return a, b, c, d


# ---------------------------------------------------------------------------------------------- linalg

@pytest.mark.parametrize("n", [1, 3, 8])
def test_matmul_and_solve_match_numpy(n):
    rng = np.random.default_rng(RNG_SEED + n)
    a = rng.standard_normal((n, n)) + n * np.eye(n)
    b = rng.standard_normal((n, 2))
    # Each product (ours, the BLAS's) is within n·ε·|A||B| entrywise; a backward-stable solve leaves a
    # residual within n·ε·(|A||x| + |b|), and x within n·ε·κ(A) (both ours and LAPACK's).
    assert np.all(np.abs(np.array(matmul(a.tolist(), b.tolist())) - a @ b) <= 2 * sum_bound(
        np.abs(a)[:, :, None] * np.abs(b)[None, :, :], axis=1))
    x = np.array(solve(a.tolist(), b.tolist()))
    assert np.all(np.abs(a @ x - b) <= 2 * SAFETY * (n + 1) * EPS * (np.abs(a) @ np.abs(x) + np.abs(b)))
    assert rel_fro(x, np.linalg.solve(a, b)) < 2 * solve_bound(a)


def test_solve_pivots_on_a_zero_leading_entry():
    # Without row exchanges the first pivot would be 0.
    x = solve([[0.0, 2.0], [3.0, 1.0]], [[4.0], [5.0]])
    np.testing.assert_allclose(x, [[1.0], [2.0]], rtol=1e-15, atol=0)


def test_solve_complex_system():
    a = np.array([[1 + 2j, 0.5], [0.25j, 3 - 1j]])
    b = np.array([[1.0], [1j]])
    assert rel_fro(np.array(solve(a.tolist(), b.tolist())), np.linalg.solve(a, b)) < 2 * solve_bound(a)


@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda: solve([[1.0, 2.0], [2.0, 4.0]], [[1.0], [1.0]]), "singular"),
        (lambda: solve([[1.0, 2.0]], [[1.0]]), r"1×2; expected a square"),
        (lambda: solve([[1.0]], [[1.0], [2.0]]), r"2 rows; expected 1"),
        (lambda: matmul([[1.0, 2.0]], [[1.0, 2.0]]), r"2 columns but right factor has 1 rows"),
        (lambda: expm([[1.0, 2.0]]), r"1×2; expected a square"),
        (lambda: expm([[1.0, math.nan], [0.0, 1.0]]), r"entry \[0\]\[1\] is nan"),
    ],
)
def test_linalg_rejects_bad_arguments(call, pattern):
    with pytest.raises(LinalgError, match=pattern):
        call()


# ------------------------------------------------------------------------------------------------ expm

@pytest.mark.parametrize("n", [1, 2, 5, 12])
@pytest.mark.parametrize("radius", [1e-4, 0.05, 1.0, 5.0, 40.0])
def test_expm_random_matches_high_precision_and_scipy(n, radius):
    rng = np.random.default_rng(RNG_SEED + n)
    a = rng.standard_normal((n, n)) * radius / math.sqrt(n)  # spectral radius ≈ radius
    ours = expm(a.tolist())
    # n·ε·κ_exp(A) for a backward-stable exp (tests/tolerances.py); scipy is within the same bound.
    assert rel_fro(ours, _expm_decimal(a)) < expm_bound(a)
    assert rel_fro(ours, scipy.linalg.expm(a)) < 2 * expm_bound(a)


@pytest.mark.parametrize("radius", [0.05, 1.0, 5.0])
def test_expm_random_order_30_matches_scipy(radius):
    rng = np.random.default_rng(RNG_SEED)
    a = rng.standard_normal((30, 30)) * radius / math.sqrt(30)
    assert rel_fro(expm(a.tolist()), scipy.linalg.expm(a)) < 2 * expm_bound(a)  # both within n·ε·κ_exp


@pytest.mark.parametrize("order", [4, 14, 30])
def test_expm_stiff_zoh_matrix_matches_scipy_and_exact_modal_form(order):
    """[[A h, B h], [0, 0]] with poles 1e-3 .. 1e6 rad/s at h = 1 ms: ‖A h‖ ~ 1e3 needs many squarings."""
    rng = np.random.default_rng(RNG_SEED + order)
    h = 1e-3
    poles = -np.logspace(-3, 6, order)
    q, _ = np.linalg.qr(rng.standard_normal((order, order)))
    a = q @ np.diag(poles) @ q.T
    b = rng.standard_normal((order, 1))
    m = np.zeros((order + 1, order + 1))
    m[:order, :order], m[:order, order:] = a * h, b * h
    ours = np.array(expm(m.tolist()))
    assert rel_fro(ours, scipy.linalg.expm(m)) < 2 * expm_bound(m)
    # Exact in the eigenbasis: Ad = Q e^{Λh} Qᵀ, Bd = Q diag(expm1(λh)/λ) Qᵀ B (Q orthogonal to
    # n·ε, so the reference is itself within a few n·ε: counted once more in the bound).
    ad = q @ np.diag(np.exp(poles * h)) @ q.T
    bd = q @ np.diag(np.expm1(poles * h) / poles) @ q.T @ b
    bound_ad, bound_bd = zoh_bounds(a, b, h)
    assert rel_fro(ours[:order, :order], ad) < 2 * bound_ad
    assert rel_fro(ours[:order, order:], bd) < 2 * bound_bd
    assert not ours[order, :order].any() and ours[order, order] == 1.0


def test_expm_non_normal_stiff_matrix_matches_high_precision_reference():
    """Non-normal (similarity with cond ~ 10) and stiff: compare with a 60-digit computation."""
    rng = np.random.default_rng(RNG_SEED)
    n = 6
    t = rng.standard_normal((n, n)) + 2 * np.eye(n)
    a = t @ np.diag(-np.logspace(-3, 2.5, n)) @ np.linalg.inv(t)
    reference = _expm_decimal(a)
    assert rel_fro(expm(a.tolist()), reference) < expm_bound(a)  # κ_exp counts the non-normality


def test_zoh_of_a_modal_controller_is_exact_entry_by_entry():
    """Diagonal A (a modal realization with real poles 1e-3 .. 1e7 rad/s), h = 1 ms: the augmented
    matrix is upper triangular, and the squaring phase keeps its diagonal and superdiagonal exact
    (Code Fragment 2.1): Ad = diag(e^{λh}), Bd_i = b_i (e^{λ_i h} − 1)/λ_i to a few ulps each."""
    poles = -np.logspace(-3, 7, 9)
    b = np.linspace(1.0, 3.0, 9)
    h = 1e-3
    ad, bd, _, _ = zoh_discretize(np.diag(poles).tolist(), b[:, None].tolist(), [list(b)], [[0.0]], h)
    assert np.allclose(np.diag(ad), np.exp(poles * h), rtol=1e-15, atol=0)  # numpy vs libm exp: ≤ 1 ulp
    assert not (np.array(ad) - np.diag(np.diag(ad))).any()
    assert np.allclose(np.array(bd)[:, 0], b * np.expm1(poles * h) / poles, rtol=1e-14, atol=0)


def test_expm_upper_triangular_matches_high_precision():
    rng = np.random.default_rng(RNG_SEED)
    t = np.triu(rng.standard_normal((6, 6))) + np.diag(-np.logspace(-2, 3, 6))
    assert rel_fro(expm(t.tolist()), _expm_decimal(t)) < expm_bound(t)


@pytest.mark.parametrize("n", [3, 8])
@pytest.mark.parametrize("radius", [1.0, 40.0])
def test_expm_badly_scaled_matrix_matches_high_precision(n, radius):
    """D⁻¹ A D with D spanning 1e±4: balancing keeps the error at round-off level of the balanced A."""
    rng = np.random.default_rng(RNG_SEED + n)
    scaling = np.diag(10.0 ** rng.uniform(-4, 4, n))
    a = np.linalg.solve(scaling, rng.standard_normal((n, n)) * radius / math.sqrt(n) @ scaling)
    # Compared in balanced coordinates (an exact power-of-two similarity), with the balanced matrix's
    # condition: the bound the balancing step promises; κ_exp of a itself is up to ~1e8 times larger.
    balanced, scale = balance(a)
    in_balanced = lambda x: np.asarray(x) * scale[None, :] / scale[:, None]  # noqa: E731  D⁻¹ X D
    assert rel_fro(in_balanced(expm(a.tolist())), in_balanced(_expm_decimal(a))) < expm_bound(balanced)


def _paper_hinf_controller() -> control.StateSpace:
    """mixsyn on the paper's channel 1 (G1 Eq. 3, W1 Eq. 6, W_s Eq. 11 with a = 1, W_u = 0.018)."""
    s = control.tf("s")
    plant = 25.86 / (s ** 2 + 9.058 * s + 32.32)
    w_t = 0.7556 * (s + 0.0017) / (s + 11.71)
    w_s = (s ** 2 + 10 * s + 100) / ((s + 0.001) * (s + 10) * (0.001 * s + 1))
    controller, _, _ = control.mixsyn(plant, w_s, control.tf(0.018, 1), w_t)
    return controller


@pytest.mark.filterwarnings("ignore:connect\\(\\) is deprecated:FutureWarning")
def test_zoh_of_the_paper_s_hinf_controller_matches_high_precision():
    """A shipped kind of controller: entries up to 1e10, a pole near 5.6e8 rad/s, h = 1 ms (‖M‖₁ ~ 2e7)."""
    k = _paper_hinf_controller()
    n, h = k.nstates, 1e-3
    assert np.abs(k.poles()).max() > 1e8  # the stiffness this test is about
    m = np.zeros((n + 1, n + 1))
    m[:n, :n], m[:n, n:] = k.A * h, k.B * h
    exact = _expm_decimal(m, digits=80)
    ad, bd, _, _ = zoh_discretize(k.A.tolist(), k.B.tolist(), k.C.tolist(), k.D.tolist(), h)
    ours = np.eye(n + 1)
    ours[:n, :n], ours[:n, n:] = ad, bd
    # Derived bound (k comes from LAPACK, so its entries and any measured error differ per machine):
    # a power-of-two diagonal similarity is exact, and an exp that is backward stable after balancing
    # is accurate to n·ε·κ_exp of the balanced matrix (~1e-7 here; κ_exp of m itself is ~1e9).
    # Measured in those coordinates, so a graded 1e10-entry realization is not penalized.
    balanced, scale = balance(m)
    in_balanced = lambda x: x * scale[None, :] / scale[:, None]  # noqa: E731  D⁻¹ X D
    assert rel_fro(in_balanced(ours), in_balanced(exact)) < expm_bound(balanced)
    # scipy does not balance: its own error is bounded by the condition of m (a gross check only).
    assert rel_fro(ours, scipy.linalg.expm(m)) < expm_bound(balanced) + expm_bound(m)


@pytest.mark.parametrize("wt", [1e-6, 0.3, 2.0, 50.0, 700.0])
def test_expm_rotation_generator_is_a_rotation(wt):
    """exp([[0, −ω], [ω, 0]] t) = [[cos ωt, −sin ωt], [sin ωt, cos ωt]]."""
    rotation = np.array(expm([[0.0, -wt], [wt, 0.0]]))
    exact = np.array([[math.cos(wt), -math.sin(wt)], [math.sin(wt), math.cos(wt)]])
    # exp is conditioned like ωt here (the angle is known to ~ωt·eps), so scale the tolerance.
    assert np.abs(rotation - exact).max() < 4e-16 * max(1.0, wt) * 8
    assert np.abs(rotation @ rotation.T - np.eye(2)).max() < 1e-13


@pytest.mark.parametrize("t", [0.5, 3.0, 1e3])
def test_expm_nilpotent_is_the_finite_taylor_sum(t):
    """N³ = 0 for the 3×3 shift: exp(N t) = I + N t + N² t²/2, exactly."""
    nilpotent = [[0.0, t, 0.0], [0.0, 0.0, t], [0.0, 0.0, 0.0]]
    np.testing.assert_allclose(expm(nilpotent), [[1.0, t, t * t / 2], [0.0, 1.0, t], [0.0, 0.0, 1.0]],
                               rtol=1e-15, atol=0)


@pytest.mark.parametrize(("p", "q", "r"), [(-1.0, 2.0, -3.0), (-1e3, 5.0, -1e-3), (0.5, -1.0, 0.5 + 1e-9)])
def test_expm_upper_triangular_closed_form(p, q, r):
    """exp([[p, q], [0, r]]) = [[e^p, q (e^p − e^r)/(p − r)], [0, e^r]]."""
    off_diagonal = q * math.exp(r) * math.expm1(p - r) / (p - r)
    expected = [[math.exp(p), off_diagonal], [0.0, math.exp(r)]]
    assert np.allclose(expm([[p, q], [0.0, r]]), expected, rtol=1e-13, atol=0)


def test_expm_of_minus_a_is_the_inverse_and_diagonal_is_elementwise():
    rng = np.random.default_rng(RNG_SEED)
    a = rng.standard_normal((7, 7))
    forward, backward = np.array(expm(a.tolist())), np.array(expm((-a).tolist()))
    # Each factor within expm_bound of exp(±A), and the product rounds within n·ε, all relative to
    # ‖e^A‖‖e^-A‖ (≥ 1: the condition of the identity e^A e^-A = I).
    scale = np.linalg.norm(forward) * np.linalg.norm(backward)
    assert np.linalg.norm(forward @ backward - np.eye(7)) < (expm_bound(a) + expm_bound(-a) + SAFETY * 7 * EPS) * scale
    assert expm([[2.0, 0.0], [0.0, -700.0]]) == [[math.exp(2.0), 0.0], [0.0, math.exp(-700.0)]]
    assert expm([]) == []


# ------------------------------------------------------------------------------------------------- ZOH

@pytest.mark.parametrize("order", [1, 2, 5])
def test_zoh_matches_cont2discrete(order):
    rng = np.random.default_rng(RNG_SEED + order)
    sys = control.ss(*_stiff_controller(order, rng, fastest=100.0))
    for h in (1e-3, 0.1, 2.0):
        ad, bd, c, d = zoh_discretize(sys.A.tolist(), sys.B.tolist(), sys.C.tolist(), sys.D.tolist(), h)
        ref = scipy.signal.cont2discrete((sys.A, sys.B, sys.C, sys.D), h, method="zoh")
        bound_ad, bound_bd = zoh_bounds(sys.A, sys.B, h)  # both are exp of the same matrix
        assert rel_fro(ad, ref[0]) < 2 * bound_ad
        assert rel_fro(bd, ref[1]) < 2 * bound_bd
        assert np.array_equal(c, sys.C) and np.array_equal(d, sys.D)


def test_zoh_of_integrators_is_exact():
    """Double integrator (A singular): Ad = [[1, h], [0, 1]], Bd = [[h²/2], [h]]."""
    h = 0.01
    ad, bd, _, _ = zoh_discretize([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], h)
    np.testing.assert_allclose(ad, [[1.0, h], [0.0, 1.0]], rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(bd, [[h * h / 2], [h]], rtol=1e-14, atol=0)


def test_zoh_static_gain_has_no_state():
    assert zoh_discretize([], [], [[]], [[3.0]], 0.1) == ([], [], [[]], [[3.0]])


def test_zoh_piecewise_constant_input_equals_continuous_solution():
    """TestC2dInvariants idea: with u held on each step, the sampled state equals the ODE's solution."""
    rng = np.random.default_rng(RNG_SEED)
    a = np.array([[-2.0, 5.0, 0.0], [-5.0, -2.0, 1.0], [0.0, 0.0, -0.5]])
    b = np.array([[1.0], [0.0], [2.0]])
    h = 0.05
    ad, bd, _, _ = zoh_discretize(a.tolist(), b.tolist(), [[1.0, 0.0, 0.0]], [[0.0]], h)
    ad, bd = np.array(ad), np.array(bd)
    inputs = rng.uniform(-1.0, 1.0, 40)
    x_discrete = np.zeros(3)
    x_continuous = np.zeros(3)
    for u in inputs:
        x_discrete = ad @ x_discrete + bd[:, 0] * u
        solution = scipy.integrate.solve_ivp(lambda t, x, u=u: a @ x + b[:, 0] * u, (0.0, h), x_continuous,
                                             method="DOP853", rtol=1e-13, atol=1e-15)
        x_continuous = solution.y[:, -1]
        assert np.abs(x_discrete - x_continuous).max() < 1e-9


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (([[1.0]], [[1.0]], [[1.0]], [[0.0]], 0.0), r"step h is 0.0; expected a finite number > 0"),
        (([[1.0]], [[1.0]], [[1.0]], [[0.0]], math.nan), r"step h is nan"),
        (([[1.0, 0.0]], [[1.0]], [[1.0]], [[0.0]], 0.1), r"row 0 of A has 2 entries; expected 1"),
        (([[1.0]], [[1.0], [2.0]], [[1.0]], [[0.0]], 0.1), r"B has 2 rows; expected 1 \(the order of A\)"),
        (([[1.0]], [[1.0]], [[1.0, 2.0]], [[0.0]], 0.1), r"row 0 of C has 2 entries; expected 1"),
    ],
)
def test_zoh_rejects_bad_input(args, pattern):
    with pytest.raises(DiscretizationError, match=pattern):
        zoh_discretize(*args)


# ------------------------------------------------------------------------------------------------- LTI

@pytest.mark.parametrize("order", [4, 14])
def test_lti_stiff_controller_matches_scipy_discretization(order):
    """Poles up to 1e6 rad/s at h = 1 ms: matrices and a 300-step response agree with scipy to 1e-12."""
    rng = np.random.default_rng(RNG_SEED + order)
    a, b, c, d = _stiff_controller(order, rng)
    h = 1e-3
    channel = LtiChannel(a.tolist(), b.tolist(), c.tolist(), d.tolist(), name="phi")
    controller = LtiController([channel, LtiChannel([], [], [], [[1.0]], name="gamma")])
    controller.set_step(h)
    ad_ref, bd_ref, _, _, _ = scipy.signal.cont2discrete((a, b, c, d), h, method="zoh")
    ad, bd = channel.discrete
    bound_ad, bound_bd = zoh_bounds(a, b, h)
    assert rel_fro(ad, ad_ref) < 2 * bound_ad
    assert rel_fro(bd, bd_ref[:, 0]) < 2 * bound_bd
    errors = rng.uniform(-1.0, 1.0, 300)
    ours = np.array([controller.step([e, 0.0])[0] for e in errors])
    # The hot path is u_k = C x_k + D e_k, x_{k+1} = Ad x_k + Bd e_k with its own matrices: both
    # recursions round within recursion_bound (per-step n·ε carried by max ‖Ad^j‖) ...
    _, same_matrices, _ = scipy.signal.dlsim((np.array(ad), np.array(bd)[:, None], c, d, h), errors)
    same_bound = recursion_bound(ad, bd, c, d, errors)
    assert np.all(np.abs(ours - same_matrices[:, 0]) <= 2 * same_bound)
    # ... and with scipy's matrices the response also carries their differences (2·zoh_bounds),
    # summed over 300 steps by the slow modes (|λ(Ad)| ≈ 1 − 1e-6).
    _, reference, _ = scipy.signal.dlsim((ad_ref, bd_ref, c, d, h), errors)
    assert np.all(np.abs(ours - reference[:, 0]) <= same_bound + recursion_bound(
        ad_ref, bd_ref, c, d, errors, rel_ad=2 * bound_ad, rel_bd=2 * bound_bd))


def test_lti_output_is_pure_and_feeds_through():
    """u_k = C x_k + D e_k: repeated output() calls change nothing; at x = 0, u_0 = D e_0."""
    channel = LtiChannel([[-1.0]], [[1.0]], [[2.0]], [[0.5]])
    channel.set_step(0.1)
    assert channel.output(4.0) == 2.0
    assert channel.output(4.0) == 2.0 and channel.state == (0.0,)
    channel.advance(4.0)
    x1 = 4.0 * -math.expm1(-0.1)  # exact ZOH of x' = −x + e
    assert channel.state[0] == pytest.approx(x1, rel=1e-15)
    assert channel.output(0.0) == pytest.approx(2.0 * x1, rel=1e-15)
    channel.reset()
    assert channel.state == (0.0,)


def test_lti_first_order_step_response_at_samples_and_step_change():
    """K = k/(τs + 1): u(t) = k (1 − e^{−t/τ}) for a unit step, also after h changes mid-run."""
    k, tau = 3.0, 0.2
    channel = LtiChannel([[-1.0 / tau]], [[1.0 / tau]], [[k]], [[0.0]])
    t = 0.0
    for h, steps in ((0.01, 25), (0.04, 10), (0.01, 5)):
        channel.set_step(h)
        for _ in range(steps):
            channel.advance(1.0)
            t += h
            assert channel.output(1.0) == pytest.approx(-k * math.expm1(-t / tau), rel=1e-12)
    assert channel.step_size == 0.01


def test_lti_discretizes_once_per_distinct_step(monkeypatch):
    calls = []
    real = lti_module.zoh_discretize

    def counting(*args):
        calls.append(args[-1])
        return real(*args)

    monkeypatch.setattr(lti_module, "zoh_discretize", counting)
    channel = LtiChannel([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    for h in (0.1, 0.1, 0.2, 0.1, 0.2, 0.2):
        channel.set_step(h)
    assert calls == [0.1, 0.2]


def test_lti_static_gain_channel():
    channel = LtiChannel([], [], [], [[2.5]])
    channel.set_step(0.01)
    assert channel.order == 0
    assert channel.step(2.0) == 5.0 and channel.step(-1.0) == -2.5


def test_lti_controller_steps_each_channel_independently():
    first = LtiChannel([[-1.0]], [[1.0]], [[1.0]], [[1.0]], name="phi")
    second = LtiChannel([], [], [], [[-2.0]], name="gamma")
    controller = LtiController([first, second])
    controller.set_step(0.1)
    assert controller.output([1.0, 1.0]) == [1.0, -2.0]
    assert controller.step([1.0, 3.0]) == [1.0, -6.0]
    assert controller.output([0.0, 0.0])[0] == pytest.approx(-math.expm1(-0.1), rel=1e-15)
    with pytest.raises(ControllerError, match=r"got 1 inputs; expected 2 \(one per channel: phi, gamma\)"):
        controller.output([1.0])


def _pi_as_lti(kp: float, ki: float, **limits) -> LtiChannel:
    return LtiChannel([[0.0]], [[1.0]], [[ki]], [[kp]], **limits)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_lti_anti_windup_stops_the_integrator(sign):
    """PI 0.5 + 2/s, |u| ≤ 1, error ±1 for 5 s then ∓1: the state stops where the output saturates."""
    h = 1e-3
    limited = _pi_as_lti(0.5, 2.0, u_min=-1.0, u_max=1.0)
    free = _pi_as_lti(0.5, 2.0)
    for channel in (limited, free):
        channel.set_step(h)
    outputs = []
    for _ in range(5000):
        outputs.append(limited.step(sign))
        free.step(sign)
    # Unsaturated u = 0.5 e + 2 x reaches the limit at |x| = 0.25; conditional integration holds it there.
    assert abs(limited.state[0]) <= 0.25 + h + 1e-12
    assert abs(free.state[0]) == pytest.approx(5.0, rel=1e-9)  # the windup it prevents
    assert max(abs(u) for u in outputs) == 1.0
    # After the error reverses the limited loop leaves saturation at once; the wound-up one only when
    # 2 x − 0.5 falls below 1, i.e. after 4.25 s.
    def time_to_leave_saturation(channel: LtiChannel) -> float:
        for k in range(10000):
            if abs(channel.step(-sign)) < 1.0:
                return k * h
        return math.inf

    assert time_to_leave_saturation(limited) == 0.0
    assert time_to_leave_saturation(free) == pytest.approx(4.25, abs=2 * h)


def test_lti_anti_windup_without_feedthrough():
    """K = 1/(s (0.1 s + 1)) (D = 0), u ≤ 0.5: the output C x may not climb past the limit."""
    k = control.ss(control.tf([1.0], [0.1, 1.0, 0.0]))
    channel = LtiChannel(k.A.tolist(), k.B.tolist(), k.C.tolist(), k.D.tolist(), u_max=0.5)
    channel.set_step(1e-3)
    for _ in range(3000):
        assert channel.step(1.0) <= 0.5
    unclamped = float(np.dot(k.C[0], channel.state))
    assert 0.5 <= unclamped < 0.5 + 1e-3


@pytest.mark.parametrize(
    ("build", "pattern"),
    [
        (lambda: LtiChannel([[1.0, 0.0]], [[1.0]], [[1.0]], [[0.0]], name="phi"), r"phi: matrix A is 1×2; expected 1×1"),
        (lambda: LtiChannel([[1.0]], [[1.0, 2.0]], [[1.0]], [[0.0]]), r"matrix B is 1×2; expected 1×1"),
        (lambda: LtiChannel([[1.0]], [[1.0]], [[1.0]], [[0.0, 1.0]]), r"matrix D is 1×2; expected 1×1"),
        (lambda: LtiChannel([[math.inf]], [[1.0]], [[1.0]], [[0.0]]), r"matrix A entry \[0\]\[0\] is inf"),
        (lambda: LtiChannel([[1.0]], [[1.0]], [[1.0]], [[0.0]], u_min=1.0, u_max=0.0),
         r"limits u_min = 1(\.0)? > u_max = 0(\.0)?; expected u_min ≤ u_max"),
    ],
)
def test_lti_rejects_bad_construction(build, pattern):
    with pytest.raises(ControllerError, match=pattern):
        build()


def test_lti_rejects_misuse():
    channel = LtiChannel([[-1.0]], [[1.0]], [[1.0]], [[0.0]], name="phi")
    with pytest.raises(ControllerError, match=r"phi: advance\(\) called before set_step\(h\)"):
        channel.advance(1.0)
    with pytest.raises(ControllerError, match=r"step size h is -0\.1(0000000000000001)?; expected a finite number > 0"):
        channel.set_step(-0.1)
    channel.set_step(0.1)
    with pytest.raises(ControllerError, match=r"input e = nan; expected a finite number"):
        channel.advance(math.nan)
    with pytest.raises(ControllerError, match=r"phi: state \[1.0, 2.0\]; expected 1 finite numbers"):
        channel.set_state([1.0, 2.0])


def test_controller_state_save_and_restore_reproduces_the_run():
    """FMU get/set state: restoring a saved state replays the same outputs."""
    controller = LtiController([LtiChannel([[-1.0, 2.0], [0.0, -3.0]], [[1.0], [1.0]], [[1.0, 1.0]], [[0.1]]),
                                PidChannel(1.0, 2.0, 0.1, 0.01)])
    controller.set_step(0.01)
    for k in range(10):
        controller.step([math.sin(k), 1.0])
    saved = controller.state
    first = [controller.step([0.3, -0.2]) for _ in range(5)]
    controller.set_state(json.loads(json.dumps(saved)))
    assert [controller.step([0.3, -0.2]) for _ in range(5)] == first
    controller.reset()
    assert controller.state == ((0.0, 0.0), (0.0, 0.0))


# ------------------------------------------------------------------------------------------------- PID

@pytest.mark.parametrize(("kp", "ki", "kd", "tf"), [(2.0, 3.0, 0.5, 0.01), (1.0, 0.0, 0.2, 0.05),
                                                    (0.0, 4.0, 0.0, 1.0), (1.5, 0.0, 0.0, 1.0)])
def test_pid_state_space_is_the_parallel_pid(kp, ki, kd, tf):
    a, b, c, d = pid_state_space(kp, ki, kd, tf)
    sys = control.ss(np.array(a).reshape(len(a), len(a)), np.array(b).reshape(len(a), 1),
                     np.array(c).reshape(1, len(a)), d)
    for w in (0.01, 1.0, 30.0, 1e4):
        s = 1j * w
        assert complex(sys(s)) == pytest.approx(kp + ki / s + kd * s / (tf * s + 1), rel=1e-13)
    assert sys.nstates == (ki != 0) + (kd != 0)


@pytest.mark.parametrize("h", [1e-3, 0.01, 0.3])
def test_pid_step_response_equals_continuous_at_samples(h):
    """Unit step e: u(t) = kp + ki t + (kd/tf) e^{−t/tf}, exactly at t_k = k h."""
    kp, ki, kd, tf = 2.0, 3.0, 0.5, 0.02
    channel = PidChannel(kp, ki, kd, tf)
    channel.set_step(h)
    for k in range(60):
        t = k * h
        assert channel.step(1.0) == pytest.approx(kp + ki * t + kd / tf * math.exp(-t / tf), rel=1e-12, abs=1e-12)


def test_pid_matches_zoh_of_its_state_space_for_random_input():
    kp, ki, kd, tf, h = 1.2, 0.7, 0.05, 0.004, 1e-3
    channel = PidChannel(kp, ki, kd, tf)
    channel.set_step(h)
    a, b, c, d = (np.array(m, dtype=float) for m in pid_state_space(kp, ki, kd, tf))
    discrete = scipy.signal.cont2discrete((a, b, c, d), h, method="zoh")
    errors = np.random.default_rng(RNG_SEED).uniform(-1.0, 1.0, 400)
    _, reference, _ = scipy.signal.dlsim((*discrete[:4], h), errors)
    ours = [channel.step(e) for e in errors]
    # Two discretizations of the same system (to zoh_bounds each), each recursion rounding within
    # recursion_bound; the integrator (|λ| = 1) carries every step's error to the end.
    bound_ad, bound_bd = zoh_bounds(a, b, h)
    bound = recursion_bound(*discrete[:4], errors, rel_ad=2 * bound_ad, rel_bd=2 * bound_bd)
    assert np.all(np.abs(np.array(ours) - reference[:, 0]) <= 2 * bound)


def test_pid_anti_windup_bounds_the_integrator():
    """kp = 1, ki = 10, u ≤ 2 with e = 1: integration stops once u = 1 + 10 x_i exceeds 2 (x_i ≈ 0.1)."""
    h = 1e-3
    limited = PidChannel(1.0, 10.0, 0.0, 1.0, u_min=-2.0, u_max=2.0)
    free = PidChannel(1.0, 10.0, 0.0, 1.0)
    for channel in (limited, free):
        channel.set_step(h)
    for _ in range(3000):
        assert limited.step(1.0) <= 2.0
        free.step(1.0)
    assert limited.integral <= 0.1 + h + 1e-12
    assert free.integral == pytest.approx(3.0, rel=1e-9)
    # Error reversed: the limited PID leaves saturation immediately, the wound-up one after ~0.3 s.
    assert limited.step(-1.0) < 2.0
    assert all(free.step(-1.0) > 2.0 for _ in range(250))


@pytest.mark.parametrize(
    ("gains", "pattern"),
    [
        ((-1.0, 0.0, 0.0, 1.0), r"PID gain kp is -1.0; expected a finite number ≥ 0"),
        ((1.0, math.nan, 0.0, 1.0), r"PID gain ki is nan"),
        ((1.0, 0.0, 0.1, 0.0), r"filter time constant tf is 0.0; expected a finite number > 0"),
    ],
)
def test_pid_rejects_bad_gains(gains, pattern):
    with pytest.raises(ControllerError, match=pattern):
        PidChannel(*gains)


def test_pid_controller_from_spec_kind_check():
    from controller_fmu.runtime.spec import ChannelSpec, ControllerSpec

    spec = ControllerSpec(name="X", kind="lti", method="", preset="", channels=(
        ChannelSpec("phi", (), (), ((),), ((1.0,),)),))
    with pytest.raises(ControllerError, match=r"kind is 'lti'; expected 'pid'"):
        PidController.from_spec(spec)


# ------------------------------------------------------------------------------------------ saturation

@pytest.mark.parametrize(("value", "expected"), [(-5.0, -1.0), (-1.0, -1.0), (0.3, 0.3), (2.0, 2.0), (9.0, 2.0)])
def test_saturation_clamps(value, expected):
    block = Saturation(-1.0, 2.0)
    block.set_step(0.1)
    assert block.step(value) == expected
    assert saturate(value, -1.0, 2.0) == expected


def test_saturation_rate_limit_ramps_and_stays_in_bounds():
    block = Saturation(-1.0, 1.0, rate_limit=2.0)  # at most 2 units/s, 0.02 per 10 ms step
    block.set_step(0.01)
    block.reset(initial=0.0)
    outputs = [block.step(10.0) for _ in range(60)]
    assert outputs[:50] == pytest.approx([0.02 * (k + 1) for k in range(50)], rel=1e-12)
    assert outputs[50:] == [1.0] * 10
    assert block.output(-10.0) == pytest.approx(0.98, rel=1e-12)  # pure: previous stays 1.0
    assert block.previous == 1.0 and block.state == (1.0,)
    block.set_state((0.5,))
    assert block.step(10.0) == pytest.approx(0.52, rel=1e-12)
    block.reset()
    assert block.state == () and block.step(-10.0) == -1.0


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"lower": 1.0, "upper": -1.0}, r"limits lower = 1(\.0)? > upper = -1(\.0)?; expected lower ≤ upper"),
        ({"lower": math.nan}, r"limit lower is nan"),
        ({"rate_limit": 0.0}, r"rate_limit is 0.0; expected a number > 0"),
        ({"lower": math.inf}, r"admit no value"),
    ],
)
def test_saturation_rejects_bad_limits(kwargs, pattern):
    with pytest.raises(ControllerError, match=pattern):
        Saturation(**kwargs)


# ------------------------------------------------------------------------------------- shipping rules

RUNTIME_DIR = Path(lti_module.__file__).resolve().parent


@pytest.mark.parametrize("module", sorted(p.name for p in RUNTIME_DIR.glob("*.py")))
def test_runtime_module_imports_only_stdlib_and_relatives(module):
    """The runtime ships inside FMUs under another package name: stdlib + relative imports only."""
    tree = ast.parse((RUNTIME_DIR / module).read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots = [alias.name.split(".")[0] for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            roots = [node.module.split(".")[0]]
        else:
            continue
        for root in roots:
            assert root in sys.stdlib_module_names or root == "__future__", f"{module} imports {root}"
    assert "__all__" in {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets
                         if isinstance(t, ast.Name)} | {n.target.id for n in tree.body
                                                         if isinstance(n, ast.AnnAssign)}


def test_runtime_runs_under_another_package_name(tmp_path):
    """Copied as `eyecosim_Test_0123/model` (as fmibuild ships it), run by a Python without site-packages."""
    package = tmp_path / "eyecosim_Test_0123"
    shutil.copytree(RUNTIME_DIR, package / "model", ignore=shutil.ignore_patterns("__pycache__"))
    (package / "__init__.py").write_text("")
    spec = {"format": "eyecosim-controller", "format_version": 1, "name": "K", "kind": "lti", "method": "",
            "preset": "", "design": {}, "package_version": "", "created": "",
            "channels": [{"name": "phi", "A": [[-1.0]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]]},
                         {"name": "gamma", "A": [], "B": [], "C": [], "D": [[2.0]]}]}
    (tmp_path / "K.json").write_text(json.dumps(spec))
    script = (
        "import sys; sys.path.insert(0, sys.argv[2]); sys.modules['numpy'] = None\n"
        "from eyecosim_Test_0123.model.controller import load_controller\n"
        "c = load_controller(sys.argv[1], 0.5)\n"
        "c.step([1.0, 1.0]); print(repr(c.output([1.0, 1.0])))\n"
        "assert not [m for m in sys.modules if m.startswith('controller_fmu')]\n"
    )
    # -I -S: no site-packages (so neither numpy nor our installed package), no environment, no cwd.
    result = subprocess.run([sys.executable, "-I", "-S", "-c", script, str(tmp_path / "K.json"), str(tmp_path)],
                            cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert eval(result.stdout) == [-math.expm1(-0.5), 2.0]
