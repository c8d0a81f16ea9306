"""Exact zero-order-hold discretization of a continuous-time state space, standard library only.

For an input held constant over each step, x((k+1)h) = Ad x(kh) + Bd u(kh) holds exactly with

    exp([[A, B], [0, 0]] · h) = [[Ad, Bd], [0, I]],

so Ad = exp(A h) and Bd = ∫₀ʰ exp(A τ) dτ · B without inverting A (A may be singular: integrators).
C and D are unchanged. This is what scipy.signal.cont2discrete(..., method="zoh") computes.
"""
from __future__ import annotations

import math
from typing import Sequence

from .linalg import LinalgError, Matrix, expm

__all__ = ["DiscretizationError", "zoh_discretize"]


class DiscretizationError(ValueError):
    """The system or the step given to the discretization is not valid."""


def zoh_discretize(
    a: Sequence[Sequence[float]],
    b: Sequence[Sequence[float]],
    c: Sequence[Sequence[float]],
    d: Sequence[Sequence[float]],
    h: float,
) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """(Ad, Bd, C, D) of (A, B, C, D) sampled with a zero-order hold at step h > 0.

    A is n×n, B n×m, C p×n, D p×m (n may be 0: a static gain). Returns new lists of lists.
    """
    if isinstance(h, bool) or not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise DiscretizationError(f"zoh_discretize: step h is {h!r}; expected a finite number > 0")
    n = len(a)
    for i, row in enumerate(a):
        if len(row) != n:
            raise DiscretizationError(
                f"zoh_discretize: row {i} of A has {len(row)} entries; expected {n} (A must be square)")
    if len(b) != n:
        raise DiscretizationError(f"zoh_discretize: B has {len(b)} rows; expected {n} (the order of A)")
    inputs = len(d[0]) if d else (len(b[0]) if n else 0)
    for i, row in enumerate(b):
        if len(row) != inputs:
            raise DiscretizationError(
                f"zoh_discretize: row {i} of B has {len(row)} entries; expected {inputs} (the inputs of D)")
    for i, row in enumerate(c):
        if len(row) != n:
            raise DiscretizationError(
                f"zoh_discretize: row {i} of C has {len(row)} entries; expected {n} (the order of A)")
    c_out = [[float(x) for x in row] for row in c]
    d_out = [[float(x) for x in row] for row in d]
    if n == 0:
        return [], [], c_out, d_out
    size = n + inputs
    augmented = [[0.0] * size for _ in range(size)]
    for i in range(n):
        row = augmented[i]
        for j in range(n):
            row[j] = float(a[i][j]) * h
        for j in range(inputs):
            row[n + j] = float(b[i][j]) * h
    try:
        exponential = expm(augmented)
    except LinalgError as exc:
        raise DiscretizationError(f"zoh_discretize: {exc}") from exc
    ad = [exponential[i][:n] for i in range(n)]
    bd = [exponential[i][n:] for i in range(n)]
    return ad, bd, c_out, d_out
