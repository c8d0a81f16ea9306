"""Error bounds for the numerical tests, derived from the conditioning of each problem.

A tolerance measured on one machine fails on another CPU or BLAS kernel (issue 11 item 1): the
inputs themselves (a controller from LAPACK, a balanced realization) differ by round-off between
machines, and so does every library result computed from them. Each helper here returns a
first-order bound of the form  (number of operations) · ε · (condition of the problem)  for a
backward-stable computation, so it holds on any IEEE machine, while a real regression (a wrong
formula, a missing term, a truncated series) is off by many orders of magnitude more.

Tolerances elsewhere in the suite that stay numbers, and why they may:
- method tolerances: they bound a truncation or approximation error (an ODE solver at rtol 1e-13
  compared at 1e-9, RK4 against an exact solution, a least-squares fit, an optimizer's xatol, a
  frequency grid), orders of magnitude above round-off, so no CPU or BLAS moves them;
- exact by construction: both sides are the same floating-point computation (a spec read back from
  JSON, whose repr round-trips exactly, analysed again; mu of one full block against the same
  LAPACK norm), or a few roundings on inputs exact in binary (closed forms in small integers,
  statistics of integers, a clamp): there tolerances of 1e-12 .. 1e-15 are ≥ 10 × those roundings,
  and pure-Python or element-wise numpy arithmetic is IEEE-reproducible on every machine.
Whatever goes through BLAS/LAPACK (products, solves, eigen- and Schur decompositions, python-control,
slycot) or compares two algorithms uses a bound from here. Checked by running the numeric test files
with the OpenBLAS kernel another CPU would pick: OPENBLAS_CORETYPE=Haswell (or Zen) reproduces the AMD
EPYC numbers of issue 11 exactly (1.2360363612820149e-11); also Sandybridge and Prescott.

References: Higham, "Accuracy and Stability of Numerical Algorithms" (2002), §2-§3 (sums and
products), §7 (linear systems); Higham, "Functions of Matrices" (2008), §3.1 and §10.2 (the
condition number of the matrix exponential).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = [
    "EPS",
    "SAFETY",
    "rel_fro",
    "balance",
    "expm_bound",
    "expm_condition",
    "zoh_bounds",
    "recursion_bound",
    "solve_bound",
    "sum_bound",
    "freqresp_error",
    "tf_error",
    "evalfr_error",
    "hsv_error",
]

EPS = float(np.finfo(float).eps)  # 2.2e-16, the spacing of doubles at 1 (twice the unit round-off)

# The first-order bounds drop constants of order 1 (norm equivalences √n, the 2 in γ_n ≈ n·u/(1-n·u),
# second-order terms); one decimal order of safety covers them. Not a fudge factor for a machine:
# every bound below is already a worst case over rounding errors.
SAFETY = 10.0


def rel_fro(actual, expected) -> float:
    """‖actual − expected‖_F / ‖expected‖_F (the norm the condition numbers below are stated in)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    return float(np.linalg.norm(actual - expected) / np.linalg.norm(expected))


def balance(a) -> tuple[np.ndarray, np.ndarray]:
    """(D⁻¹ A D, diag D) with D a diagonal of powers of two (LAPACK gebal, no permutations).

    Exact in floating point, so exp(A) = D exp(D⁻¹ A D) D⁻¹ exactly: an algorithm that balances
    (ours does) makes its round-off in the balanced coordinates, where the problem is better
    conditioned; compare there.
    """
    balanced, (scale, _) = scipy.linalg.matrix_balance(np.asarray(a, dtype=float), permute=False,
                                                       separate=True)
    return balanced, scale


def expm_bound(a) -> float:
    """Relative (Frobenius) forward error bound of exp(A) computed by a backward-stable method.

    n·ε·κ_exp(A), with κ_exp(A) = ‖L(A, ·)‖ ‖A‖ / ‖exp(A)‖ the relative condition number of the
    exponential (Higham 2008, Eq. 3.2 and Thm. 10.13; scipy.linalg.expm_cond computes it exactly
    from the Kronecker form of the Fréchet derivative). The Padé stage of scaling and squaring has
    a backward error below the unit round-off by construction (Al-Mohy & Higham 2009); the n
    accounts for the matrix products of the squaring phase.
    """
    a = np.asarray(a, dtype=float)
    return SAFETY * a.shape[0] * EPS * max(expm_condition(a), 1.0)


def expm_condition(a) -> float:
    """κ_exp(A) = ‖L(A)‖ ‖A‖_F / ‖exp(A)‖_F, the relative condition number of the exponential.

    Exact (scipy.linalg.expm_cond, O(n⁵)) up to order 8; above, the upper bound from
    L(A, E) = ∫₀¹ exp(A(1−s)) E exp(A s) ds, so ‖L(A)‖ ≤ ∫₀¹ ‖exp(A(1−s))‖₂ ‖exp(A s)‖₂ ds
    (Higham 2008, Eq. 10.15), integrated on 65 points (a few exponentials instead of n² of them).
    """
    a = np.asarray(a, dtype=float)
    if a.shape[0] <= 8:
        return float(scipy.linalg.expm_cond(a))
    s = np.linspace(0.0, 1.0, 65)
    norms = np.array([np.linalg.norm(scipy.linalg.expm(a * t), 2) for t in s])
    frechet = float(np.trapezoid(norms * norms[::-1], s)) if hasattr(np, "trapezoid") else \
        float(np.trapz(norms * norms[::-1], s))
    return frechet * float(np.linalg.norm(a)) / float(np.linalg.norm(scipy.linalg.expm(a)))


def zoh_bounds(a, b, h) -> tuple[float, float]:
    """Relative (Frobenius) error bounds of Ad and Bd of the ZOH discretization at step h.

    Both come from one exponential exp([[A h, B h], [0, 0]]) (expm_bound); a block's relative error
    is at most the whole matrix's times ‖exp‖ / ‖block‖ (a small block, such as Bd = O(h), inherits
    the absolute error of the large ones).
    """
    a, b = np.atleast_2d(np.asarray(a, dtype=float)), np.asarray(b, dtype=float).reshape(len(a), -1)
    n, m = a.shape[0], b.shape[1]
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n], augmented[:n, n:] = a * h, b * h
    exponential = scipy.linalg.expm(augmented)
    whole = expm_bound(augmented) * np.linalg.norm(exponential)
    return (whole / np.linalg.norm(exponential[:n, :n]), whole / np.linalg.norm(exponential[:n, n:]))


def recursion_bound(ad, bd, c, d, inputs, rel_ad: float = 0.0, rel_bd: float = 0.0) -> np.ndarray:
    """Absolute error bound, per step, of y_k from x_{k+1} = Ad x_k + Bd e_k, y_k = C x_k + D e_k, x_0 = 0.

    Each step rounds to n·ε(‖Ad‖‖x_k‖ + ‖Bd‖|e_k|) (plus rel_ad, rel_bd: Ad and Bd themselves only
    known to that relative accuracy, e.g. another discretization's); an error made at step j reaches
    step k through Ad^(k−j), bounded by G = max_j ‖Ad^j‖ (computed, so non-normal growth counts), then C.
    Uses the exact-arithmetic states (float64 here; first order) for ‖x_k‖.
    """
    ad, c = np.atleast_2d(np.asarray(ad, dtype=float)), np.atleast_2d(np.asarray(c, dtype=float))
    bd, d = np.asarray(bd, dtype=float).reshape(len(ad), -1), np.atleast_2d(np.asarray(d, dtype=float))
    e = np.asarray(inputs, dtype=float).reshape(len(inputs), -1)
    n, steps = ad.shape[0], len(e)
    x = np.zeros(n)
    states = np.empty((steps, n))
    for k in range(steps):
        states[k] = x
        x = ad @ x + bd @ e[k]
    growth, power = 1.0, np.eye(n)
    for _ in range(steps):
        power = power @ ad
        growth = max(growth, float(np.linalg.norm(power, 2)))
    round_off = SAFETY * max(n, 1) * EPS
    norm_x, norm_e = np.linalg.norm(states, axis=1), np.linalg.norm(e, axis=1)
    per_step = (round_off + rel_ad) * np.linalg.norm(ad) * norm_x + (round_off + rel_bd) * np.linalg.norm(bd) * norm_e
    carried = growth * np.concatenate([[0.0], np.cumsum(per_step)[:-1]])  # errors of steps j < k
    norm_c, norm_d = np.linalg.norm(c), np.linalg.norm(d)
    return norm_c * carried + round_off * (norm_c * norm_x + norm_d * norm_e)


def solve_bound(a) -> float:
    """Relative forward error bound of x = A⁻¹ b by Gaussian elimination with partial pivoting.

    n·ε·κ₂(A) (Higham 2002, Thm. 7.2 with the backward error of Thm. 9.5, growth factor ~1 in
    practice for the small systems here).
    """
    a = np.asarray(a)
    return SAFETY * a.shape[0] * EPS * float(np.linalg.cond(a))


def sum_bound(terms, axis=None) -> np.ndarray:
    """Absolute error bound of a floating-point sum (or dot product) of `terms`: n·ε·Σ|term|.

    Recursive summation (Higham 2002, Eq. 4.4); the order of the additions (pairwise in numpy,
    blocked in a BLAS) only makes it smaller.
    """
    terms = np.abs(np.asarray(terms))
    n = terms.size if axis is None else terms.shape[axis]
    return SAFETY * max(n, 1) * EPS * np.sum(terms, axis=axis)


def freqresp_error(sys, omega) -> np.ndarray:
    """Absolute error bound of G(jω) = C (jωI − A)⁻¹ B + D in floating point, per ω and entry.

    Shape (len(omega), outputs, inputs). The componentwise condition of the evaluation: with
    R = (jωI − A)⁻¹, ∂G/∂A_ij = (C R)_{·i} (R B)_{j·}, so relative changes of ε in every entry of
    A, B, C, D move G by at most ε·(|CR| |A| |RB| + |CR| |B| + |C| |RB| + |D|). Invariant under a
    diagonal change of state coordinates (balancing), so a stiff, badly scaled realization is not
    penalized for its scaling. The n covers the round-off of the evaluation itself (a balanced
    solve or eigendecomposition, then n-term dot products), and the fact that a realization from
    LAPACK is only known to round-off anyway (another machine computes a slightly different one).
    """
    from controller_fmu.loops import as_ss  # the data class only; the evaluation is done here

    data = as_ss(sys)
    omega = np.asarray(omega, dtype=float)
    n = data.order
    abs_d = np.abs(data.D)[None]
    if n == 0:
        return SAFETY * EPS * np.broadcast_to(abs_d, (omega.size,) + data.D.shape).copy()
    shifted = 1j * omega[:, None, None] * np.eye(n)[None] - data.A[None]
    rb = np.abs(np.linalg.solve(shifted, np.broadcast_to(data.B, (omega.size,) + data.B.shape)))
    cr = np.abs(np.linalg.solve(np.swapaxes(shifted, 1, 2),
                                np.broadcast_to(data.C.T, (omega.size,) + data.C.T.shape)))
    cr = np.swapaxes(cr, 1, 2)  # |C R|, (N, p, n)
    sensitivity = (cr @ np.abs(data.A)[None] @ rb + cr @ np.abs(data.B)[None]
                   + np.abs(data.C)[None] @ rb + abs_d)
    # The modal route (controller_fmu.loops.freqresp diagonalizes A = V Λ V⁻¹ when κ(V) < 1e8) sums
    # the partial fractions (C V)_i (V⁻¹ B)_i / (jω − λ_i), whose sizes can far exceed |G| (they
    # cancel). C V rounds to n·ε·|C||V| entrywise, the solve V⁻¹ B to n·ε·κ(V)·‖(V⁻¹ B)_j‖ normwise per
    # column (first order: each error times the other factor), and an eigenvalue moves by
    # ~κ(V)·ε·‖A‖ (Bauer-Fike; ‖A‖ of the balanced A: LAPACK's geev balances first), changing its
    # fraction by κ(V)·ε·‖A‖ / |jω − λ_i| relative.
    eigvals, vecs = np.linalg.eig(data.A)
    cm, bm = np.abs(data.C @ vecs), np.abs(np.linalg.solve(vecs, data.B))  # (p, n), (n, m)
    cm_abs = np.abs(data.C) @ np.abs(vecs)
    bm_abs = float(np.linalg.cond(vecs)) * np.broadcast_to(np.linalg.norm(bm, axis=0)[None, :], bm.shape)
    distance = np.abs(1j * omega[:, None] - eigvals[None, :])  # (N, n)
    shift = float(np.linalg.cond(vecs)) * float(np.linalg.norm(balance(data.A)[0], 2)) / distance
    products = (np.einsum("pn,kn,nm->kpm", cm_abs, 1.0 / distance, bm)
                + np.einsum("pn,kn,nm->kpm", cm, 1.0 / distance, bm_abs))
    moved = float(np.linalg.cond(vecs)) * np.einsum("pn,kn,nm->kpm", cm, (1.0 + shift) / distance, bm)
    sensitivity = sensitivity + products + moved
    return SAFETY * n * EPS * sensitivity


def tf_error(sys, omega) -> np.ndarray:
    """Absolute error bound of a SISO transfer function N(jω)/D(jω) evaluated by Horner's rule, per ω.

    Horner's rule on a degree-k polynomial errs by at most 2k·ε·Σ|c_i||s|^i (Higham 2002, Eq. 5.3),
    relative to the value that is |N|, |D|; the quotient adds both relative errors (and one rounding).
    What python-control's TransferFunction.__call__ does (numpy.polyval).
    """
    s = 1j * np.asarray(omega, dtype=float)
    num, den = (np.asarray(p, dtype=float) for p in (sys.num[0][0], sys.den[0][0]))

    def relative(coefficients):
        degree = len(coefficients) - 1
        size = sum(abs(c) * np.abs(s) ** (degree - i) for i, c in enumerate(coefficients))
        return 2 * max(degree, 1) * EPS * size / np.abs(np.polyval(coefficients, s))

    return SAFETY * (relative(num) + relative(den) + EPS) * np.abs(np.polyval(num, s) / np.polyval(den, s))


def evalfr_error(sys, omega) -> np.ndarray:
    """Absolute error bound of python-control's own evaluation sys(jω) (SISO), per ω.

    A TransferFunction is Horner's rule (tf_error). A StateSpace is solved at each frequency (LAPACK
    or slycot's Hessenberg tb05ad), normwise backward stable: the resolvent is known to n·ε·κ(jωI − A)
    relative, so G to n·ε·(κ + 1)·‖C‖‖(jωI − A)⁻¹‖‖B‖ + ε|D| (2-norms).
    """
    import control

    if isinstance(sys, control.TransferFunction):
        return tf_error(sys, omega)
    a, b, c, d = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (sys.A, sys.B, sys.C, sys.D))
    omega = np.asarray(omega, dtype=float)
    n = a.shape[0]
    if n == 0:
        return SAFETY * EPS * np.abs(d[0, 0]) * np.ones(omega.size)
    singular = np.linalg.svd(1j * omega[:, None, None] * np.eye(n)[None] - a[None], compute_uv=False)
    norm_r, kappa = 1.0 / singular[:, -1], singular[:, 0] / singular[:, -1]
    gain = np.linalg.norm(c, 2) * norm_r * np.linalg.norm(b, 2)
    return SAFETY * EPS * (n * (kappa + 1.0) * gain + abs(d[0, 0]))


def hsv_error(sys, largest: float) -> float:
    """Absolute error bound of every Hankel singular value computed from modal Gramians.

    P_ij = −b_i b̄_j / (λ_i + λ̄_j) (and Q alike) with b = V⁻¹B, c = CV: the modal data are known to
    κ(V)·ε, and an eigenvalue to κ(V)·ε·‖A‖ (‖A‖ balanced), which moves a Gramian entry by that over
    |λ_i + λ̄_j| ≥ 2 min|Re λ|. The singular values of the Gramians' factor product are perfectly
    conditioned in absolute terms (Weyl), so every σ_i is known to that relative Gramian error times
    the largest, σ_1 (``largest``): small Hankel singular values of a stiff realization are
    determined only that far.
    """
    from controller_fmu.loops import as_ss

    data = as_ss(sys)
    eigvals, vecs = np.linalg.eig(data.A)
    kappa = float(np.linalg.cond(vecs))
    spread = float(np.linalg.norm(balance(data.A)[0], 2)) / (2.0 * float(np.min(np.abs(eigvals.real))))
    return SAFETY * data.order * EPS * kappa * (1.0 + spread) * float(largest)
