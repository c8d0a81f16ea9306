"""Small dense linear algebra on lists of floats, standard library only.

Matrices are sequences of rows (lists or tuples of floats); results are new lists of lists. The
sizes met inside a controller FMU are small (order ≤ ~30 plus one input), so plain Python loops are
fast enough and keep the FMU free of numpy (see docs/ARCHITECTURE.md).

The matrix exponential is scaling and squaring with diagonal Padé approximants of degree 3, 5, 7, 9
or 13 (Higham 2005, "The scaling and squaring method for the matrix exponential revisited", SIAM J.
Matrix Anal. Appl. 26(4)), with the degree and the number of squarings chosen as in Al-Mohy & Higham
(2009), "A new scaling and squaring algorithm for the matrix exponential", SIAM J. Matrix Anal. Appl.
31(3) — the algorithm of scipy.linalg.expm, here with exact 1-norms of the matrix powers, the
exact squaring phase for triangular matrices (their Code Fragment 2.1, as scipy), and a balancing
step (diagonal similarity by powers of two) for badly scaled matrices, which scipy does not do.
"""
from __future__ import annotations

import math
from operator import mul as _mul
from typing import Sequence

from .numbers import number

__all__ = [
    "LinalgError",
    "Matrix",
    "identity",
    "zeros",
    "matmul",
    "matadd",
    "matscale",
    "norm1",
    "solve",
    "expm",
]

Matrix = list[list[float]]


class LinalgError(ValueError):
    """A matrix argument has the wrong shape, or a linear system is singular."""


def _shape(a: Sequence[Sequence[float]], what: str) -> tuple[int, int]:
    rows = len(a)
    cols = len(a[0]) if rows else 0
    for i, row in enumerate(a):
        if len(row) != cols:
            raise LinalgError(f"{what}: row {i} has {len(row)} entries; expected {cols} (as row 0)")
    return rows, cols


def identity(n: int) -> Matrix:
    """The n×n identity matrix."""
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


def zeros(rows: int, cols: int) -> Matrix:
    """A rows×cols matrix of zeros."""
    return [[0.0] * cols for _ in range(rows)]


def matmul(a: Sequence[Sequence[float]], b: Sequence[Sequence[float]]) -> Matrix:
    """The product a·b of an m×k and a k×n matrix."""
    m, k = _shape(a, "matmul left factor")
    k2, n = _shape(b, "matmul right factor")
    if k != k2:
        raise LinalgError(f"matmul: left factor has {k} columns but right factor has {k2} rows")
    columns = list(zip(*b, strict=False)) if n else []
    return [[sum(map(_mul, row, col)) for col in columns] for row in a]


def matadd(a: Sequence[Sequence[float]], b: Sequence[Sequence[float]], scale_b: float = 1.0) -> Matrix:
    """a + scale_b·b for two matrices of the same shape."""
    if _shape(a, "matadd left term") != _shape(b, "matadd right term"):
        raise LinalgError(f"matadd: shapes {_shape(a, 'a')} and {_shape(b, 'b')} differ")
    return [[x + scale_b * y for x, y in zip(ra, rb, strict=False)] for ra, rb in zip(a, b, strict=False)]


def matscale(a: Sequence[Sequence[float]], factor: float) -> Matrix:
    """factor·a."""
    return [[factor * x for x in row] for row in a]


def norm1(a: Sequence[Sequence[float]]) -> float:
    """The induced 1-norm (largest absolute column sum)."""
    rows, cols = _shape(a, "norm1 argument")
    if not rows or not cols:
        return 0.0
    return max(sum(abs(a[i][j]) for i in range(rows)) for j in range(cols))


def solve(a: Sequence[Sequence[float]], b: Sequence[Sequence[float]]) -> Matrix:
    """X with a·X = b, by Gaussian elimination with partial (row) pivoting.

    ``a`` is n×n, ``b`` is n×m (several right-hand sides at once). Works for complex entries too.
    Raises LinalgError if a pivot is exactly zero (a is singular to working precision).
    """
    n, n2 = _shape(a, "solve matrix")
    if n != n2:
        raise LinalgError(f"solve: matrix is {n}×{n2}; expected a square matrix")
    nb, m = _shape(b, "solve right-hand side")
    if nb != n:
        raise LinalgError(f"solve: right-hand side has {nb} rows; expected {n} (the order of the matrix)")
    # Augmented working copy [a | b].
    work = [list(a[i]) + list(b[i]) for i in range(n)]
    for col in range(n):
        pivot_row = max(range(col, n), key=lambda r: abs(work[r][col]))
        pivot = work[pivot_row][col]
        if pivot == 0:
            raise LinalgError(f"solve: matrix is singular (no nonzero pivot in column {col})")
        if pivot_row != col:
            work[col], work[pivot_row] = work[pivot_row], work[col]
        pivot_values = work[col]
        for r in range(col + 1, n):
            row = work[r]
            factor = row[col] / pivot
            if factor != 0:
                for j in range(col, n + m):
                    row[j] -= factor * pivot_values[j]
    # Back substitution, one right-hand side column at a time.
    x = zeros(n, m)
    for j in range(m):
        for i in range(n - 1, -1, -1):
            row = work[i]
            acc = row[n + j]
            for k in range(i + 1, n):
                acc -= row[k] * x[k][j]
            x[i][j] = acc / row[i]
    return x


# Higham (2005), Table 2.3: largest 1-norm for which the degree-m Padé approximant is accurate to
# unit round-off in double precision, and the Padé numerator coefficients b_0 .. b_m.
_THETA = {3: 1.495585217958292e-2, 5: 2.539398330063230e-1, 7: 9.504178996162932e-1,
          9: 2.097847961257068e0, 13: 5.371920351148152e0}
# Al-Mohy & Higham (2009) use a smaller θ₁₃ together with the ell() correction below.
_THETA_13_2009 = 4.25
_PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0, 110880.0,
        3960.0, 90.0, 1.0),
    13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
         129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
         40840800.0, 960960.0, 16380.0, 182.0, 1.0),
}


def _combine(terms: Sequence[tuple[float, Matrix]], n: int) -> Matrix:
    """Σ coefficient·matrix over (coefficient, matrix) pairs."""
    out = zeros(n, n)
    for coefficient, mat in terms:
        for i in range(n):
            out_row, mat_row = out[i], mat[i]
            for j in range(n):
                out_row[j] += coefficient * mat_row[j]
    return out


def _pade_solve(a: Matrix, degree: int, even_powers: Sequence[Matrix]) -> Matrix:
    """r_m(a) = (V−U)⁻¹(V+U), the degree-m Padé approximant of exp(a).

    ``even_powers`` are I, a², a⁴, ... (as many as the degree needs: m//2 + 1 of them, or I, a², a⁴,
    a⁶ for m = 13). U collects the odd terms, V the even ones (Higham 2005, Eqs. (2.3)-(2.4)).
    """
    n = len(a)
    b = _PADE[degree]
    if degree == 13:
        eye, a2, a4, a6 = even_powers[:4]
        u_inner = matmul(a6, _combine([(b[13], a6), (b[11], a4), (b[9], a2)], n))
        u = matmul(a, _combine([(1.0, u_inner), (b[7], a6), (b[5], a4), (b[3], a2), (b[1], eye)], n))
        v_inner = matmul(a6, _combine([(b[12], a6), (b[10], a4), (b[8], a2)], n))
        v = _combine([(1.0, v_inner), (b[6], a6), (b[4], a4), (b[2], a2), (b[0], eye)], n)
    else:
        terms = range(degree // 2 + 1)
        u = matmul(a, _combine([(b[2 * k + 1], even_powers[k]) for k in terms], n))
        v = _combine([(b[2 * k], even_powers[k]) for k in terms], n)
    return solve(matadd(v, u, -1.0), matadd(v, u))


def _onenorm_abs_power(a: Matrix, power: int) -> float:
    """‖|a|^power‖₁ exactly, by propagating the row vector of ones: cheap for small n."""
    n = len(a)
    row = [1.0] * n
    abs_a = [[abs(x) for x in r] for r in a]
    for _ in range(power):
        row = [sum(row[i] * abs_a[i][j] for i in range(n)) for j in range(n)]
    return max(row)


# Al-Mohy & Higham (2009), Eq. (2.2)/(2.6) of Higham (2005): 1/|c_{2m+1}| of the Padé error series.
_ELL_RECIPROCAL = {3: 100800.0, 5: 10059033600.0, 7: 4487938430976000.0,
                   9: 5914384781877411840000.0, 13: 113250775606021113483283660800000000.0}
_UNIT_ROUNDOFF = 2.0 ** -53


def _ell(a: Matrix, degree: int, norm_a: float) -> int:
    """Extra squarings needed so the degree-``degree`` Padé error stays at unit round-off.

    Al-Mohy & Higham (2009), Eq. (5.1): guards against the overflow of the Padé error bound for
    very non-normal matrices, where ‖A^k‖^(1/k) underestimates the relevant size of A.
    """
    abs_power_norm = _onenorm_abs_power(a, 2 * degree + 1)
    if not abs_power_norm or not norm_a:
        return 0
    alpha = abs_power_norm / (norm_a * _ELL_RECIPROCAL[degree])
    return max(int(math.ceil(math.log2(alpha / _UNIT_ROUNDOFF) / (2 * degree))), 0)


def _balance(a: Matrix) -> tuple[Matrix, list[float]]:
    """(D⁻¹ A D, diag D) with D a diagonal of powers of two that evens out row and column norms.

    The scaling step of LAPACK's gebal (Parlett & Reinsch 1969), without permutations: rows or
    columns whose off-diagonal part is zero are left alone. Powers of two make D⁻¹ A D and the
    back-transformation exact. A controller realization with entries from 1e-2 to 1e10 has a
    1-norm far above its spectral radius; balancing removes most of that gap, so the
    exponential needs fewer squarings and loses less to round-off.
    """
    n = len(a)
    work = [list(row) for row in a]
    scale = [1.0] * n
    converged = False
    while not converged:
        converged = True
        for i in range(n):
            col = sum(abs(work[j][i]) for j in range(n) if j != i)
            row = sum(abs(work[i][j]) for j in range(n) if j != i)
            if col == 0.0 or row == 0.0:
                continue
            total = col + row
            factor = 1.0  # column i is multiplied, row i divided by it; col tracks col·factor²
            while col < row / 2.0:
                factor *= 2.0
                col *= 4.0
            while col > row * 2.0:
                factor /= 2.0
                col /= 4.0
            if (col + row) / factor < 0.95 * total:
                converged = False
                scale[i] *= factor
                work[i] = [x / factor for x in work[i]]
                for j in range(n):
                    work[j][i] *= factor
    return work, scale


def _root_norm(a: Matrix, power: int) -> float:
    return norm1(a) ** (1.0 / power)


def expm(a: Sequence[Sequence[float]]) -> Matrix:
    """The matrix exponential exp(a) of a square real matrix.

    Scaling and squaring with a Padé approximant of degree 3, 5, 7, 9 or 13 (Higham 2005); the
    degree and the number of squarings s are chosen from exact 1-norms of powers, d_k = ‖A^k‖₁^(1/k),
    as in Al-Mohy & Higham (2009) and scipy.linalg.expm, so stiff or non-normal matrices (a
    controller with poles at 1e6 rad/s sampled at 1 ms has ‖A h‖ ~ 1e3) are not over-scaled. A
    badly scaled matrix is first balanced by a diagonal similarity of powers of two (when that at
    least halves its 1-norm), which scipy does not do; an upper triangular matrix (the ZOH matrix
    of a modal realization) keeps an exact diagonal and superdiagonal through the squarings.
    Raises LinalgError for a non-square matrix or non-finite entries.
    """
    n, n2 = _shape(a, "expm argument")
    if n != n2:
        raise LinalgError(f"expm: matrix is {n}×{n2}; expected a square matrix")
    mat = [[float(x) for x in row] for row in a]
    for i, row in enumerate(mat):
        for j, x in enumerate(row):
            if not math.isfinite(x):
                raise LinalgError(f"expm: entry [{i}][{j}] is {number(x)}; expected a finite number")
    if all(mat[i][j] == 0.0 for i in range(n) for j in range(n) if i != j):
        return [[math.exp(mat[i][i]) if i == j else 0.0 for j in range(n)] for i in range(n)]
    balanced, scale = _balance(mat)
    if norm1(balanced) < 0.5 * norm1(mat):
        # exp(D⁻¹ A D) = D⁻¹ exp(A) D, exactly (D holds powers of two).
        result = _expm_unbalanced(balanced)
        return [[result[i][j] * scale[i] / scale[j] for j in range(n)] for i in range(n)]
    return _expm_unbalanced(mat)


def _expm_unbalanced(mat: Matrix) -> Matrix:
    """exp of a square finite non-diagonal matrix, without balancing (see expm)."""
    n = len(mat)
    norm_a = norm1(mat)
    a2 = matmul(mat, mat)
    a4 = matmul(a2, a2)
    a6 = matmul(a4, a2)
    d4, d6 = _root_norm(a4, 4), _root_norm(a6, 6)
    eta_1 = max(d4, d6)
    for degree in (3, 5):
        if eta_1 < _THETA[degree] and _ell(mat, degree, norm_a) == 0:
            return _pade_solve(mat, degree, [identity(n), a2, a4])
    a8 = matmul(a4, a4)
    d8 = _root_norm(a8, 8)
    eta_3 = max(d6, d8)
    for degree in (7, 9):
        if eta_3 < _THETA[degree] and _ell(mat, degree, norm_a) == 0:
            return _pade_solve(mat, degree, [identity(n), a2, a4, a6, a8])
    d10 = _root_norm(matmul(a4, a6), 10)
    eta_5 = min(eta_3, max(d8, d10))
    squarings = 0 if eta_5 == 0 else max(int(math.ceil(math.log2(eta_5 / _THETA_13_2009))), 0)
    squarings += _ell(matscale(mat, math.ldexp(1.0, -squarings)), 13, norm_a * math.ldexp(1.0, -squarings))
    scale = math.ldexp(1.0, -squarings)
    result = _pade_solve(
        matscale(mat, scale), 13,
        [identity(n), matscale(a2, scale ** 2), matscale(a4, scale ** 4), matscale(a6, scale ** 6)])
    if _is_upper_triangular(mat):
        return _squarings_triangular(result, mat, squarings)
    for _ in range(squarings):
        result = matmul(result, result)
    return result


def _is_upper_triangular(a: Matrix) -> bool:
    return all(a[i][j] == 0.0 for i in range(len(a)) for j in range(i))


def _exp_divided_difference(lam_1: float, lam_2: float) -> float:
    """(e^λ₁ − e^λ₂)/(λ₁ − λ₂) (e^λ if equal), without cancellation or overflow of parts.

    With hi ≥ lo: e^hi · (1 − e^(lo−hi))/(hi − lo) = e^hi · (−expm1(lo − hi))/(hi − lo).
    """
    hi, lo = (lam_1, lam_2) if lam_1 >= lam_2 else (lam_2, lam_1)
    gap = hi - lo
    if gap == 0.0:
        return math.exp(hi)
    return math.exp(hi) * (-math.expm1(-gap) / gap)


def _squarings_triangular(result: Matrix, t: Matrix, squarings: int) -> Matrix:
    """Squaring phase for upper triangular T: Al-Mohy & Higham (2009), Code Fragment 2.1.

    After each squaring the diagonal is replaced by exp(2^-i t_jj) and the first superdiagonal by
    the exact t_j,j+1 (e^λ₁ − e^λ₂)/(λ₁ − λ₂) of the 2×2 blocks (Higham 2008, Eq. 10.42), so the
    stiff diagonal of a modal realization ([[Λh, Bh], [0, 0]] for a ZOH) stays exact.
    """
    n = len(t)

    def correct(mat: Matrix, level: int) -> None:
        factor = math.ldexp(1.0, -level)
        for j in range(n):
            mat[j][j] = math.exp(factor * t[j][j])
        for j in range(n - 1):
            mat[j][j + 1] = factor * t[j][j + 1] * _exp_divided_difference(factor * t[j][j],
                                                                         factor * t[j + 1][j + 1])

    correct(result, squarings)
    for level in range(squarings - 1, -1, -1):
        result = matmul(result, result)
        correct(result, level)
    return result
