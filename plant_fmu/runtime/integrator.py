"""Fixed-step classical Runge–Kutta (RK4) integration, with a number of substeps per step.

Two forms: `rk4` for any first-order system y' = f(t, y) with y a sequence of floats, and
`rk4_second_order` for the plant's q'' = a(q, q') with two coordinates, written out on plain floats
(no lists, no allocation beyond the returned tuple) because it runs four times per millisecond of
robot time. Both are fourth-order accurate: the global error over a fixed interval falls as h⁴.

`substeps_for` is the substep rule (docs/model.md, "Substep rule"): the number of RK4 steps per
communication step h such that every RK4 step dt satisfies ρ·dt ≤ `MAX_RATE_TIMES_STEP`, ρ being
a bound on the fastest rate |λ| of the linearised dynamics (`inner_loop.closed_loop_rate`). At
z = ρ·dt ≤ 0.1 the RK4 amplification factor R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 differs from e^z by at
most `rk4_local_error(z)` ≈ z⁵/120 ≤ 8.5e-8 of the mode per step, far inside RK4's stability region
(which reaches |z| ≈ 2.8): a large h gives as many substeps as it needs instead of a diverged state.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

__all__ = ["IntegratorError", "MAX_RATE_TIMES_STEP", "MAX_SUBSTEPS", "rk4", "rk4_second_order",
           "rk4_local_error", "substeps_for"]

#: Largest rate × RK4 step ρ·dt the substep rule allows (|e^z − R(z)| ≤ 8.5e-8 per step at z = 0.1).
MAX_RATE_TIMES_STEP = 0.1
#: Most RK4 substeps one communication step may take (a larger need is refused, not truncated).
MAX_SUBSTEPS = 1_000_000


class IntegratorError(ValueError):
    """A step size or a substep count outside its allowed range."""


def _check(h: float, substeps: int) -> None:
    if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
        raise IntegratorError(f"substeps = {substeps!r}; expected an integer >= 1")
    if not h > 0.0:
        raise IntegratorError(f"step size h = {h!r}; expected a positive number of seconds")


def rk4(f: Callable[[float, Sequence[float]], Sequence[float]], t: float, y: Sequence[float], h: float,
        substeps: int = 1) -> tuple[float, ...]:
    """y(t + h) from y(t) by `substeps` RK4 steps of h/substeps for y' = f(t, y)."""
    _check(h, substeps)
    dt = h / substeps
    state = tuple(float(v) for v in y)
    for index in range(substeps):
        t0 = t + index * dt
        k1 = f(t0, state)
        k2 = f(t0 + 0.5 * dt, tuple(s + 0.5 * dt * k for s, k in zip(state, k1, strict=False)))
        k3 = f(t0 + 0.5 * dt, tuple(s + 0.5 * dt * k for s, k in zip(state, k2, strict=False)))
        k4 = f(t0 + dt, tuple(s + dt * k for s, k in zip(state, k3, strict=False)))
        state = tuple(s + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
                      for s, a, b, c, d in zip(state, k1, k2, k3, k4, strict=False))
    return state


def rk4_second_order(acceleration: Callable[[float, float, float, float], tuple[float, float]],
                     q1: float, q2: float, v1: float, v2: float,
                     dt: float) -> tuple[float, float, float, float]:
    """One RK4 step of dt for q'' = acceleration(q1, q2, v1, v2), q = (q1, q2), v = q'.

    The same scheme as `rk4` on y = (q, v), y' = (v, a); returns (q1, q2, v1, v2) at t + dt. The
    caller loops over substeps (the plant checks its workspace after each one).
    """
    half = 0.5 * dt
    a11, a12 = acceleration(q1, q2, v1, v2)
    p1, p2 = v1 + half * a11, v2 + half * a12
    a21, a22 = acceleration(q1 + half * v1, q2 + half * v2, p1, p2)
    r1, r2 = v1 + half * a21, v2 + half * a22
    a31, a32 = acceleration(q1 + half * p1, q2 + half * p2, r1, r2)
    s1, s2 = v1 + dt * a31, v2 + dt * a32
    a41, a42 = acceleration(q1 + dt * r1, q2 + dt * r2, s1, s2)
    sixth = dt / 6.0
    return (q1 + sixth * (v1 + 2.0 * p1 + 2.0 * r1 + s1),
            q2 + sixth * (v2 + 2.0 * p2 + 2.0 * r2 + s2),
            v1 + sixth * (a11 + 2.0 * a21 + 2.0 * a31 + a41),
            v2 + sixth * (a12 + 2.0 * a22 + 2.0 * a32 + a42))


def rk4_local_error(z: float) -> float:
    """Bound on |e^z − R(z)| for |z| ≤ z (R the RK4 amplification factor): the tail of e^z after the
    z⁴ term, Σ_{k≥5} |z|^k/k! ≤ |z|⁵/120 · 1/(1 − |z|/6) (a geometric series, valid for |z| < 6)."""
    z = abs(z)
    if not z < 6.0:
        raise IntegratorError(f"rk4_local_error: |z| = {z!r}; the bound holds for |z| < 6")
    return z ** 5 / 120.0 / (1.0 - z / 6.0)


def substeps_for(h: float, minimum: int, rate: float) -> int:
    """RK4 substeps for a communication step h [s]: the smallest n >= `minimum` with
    rate · h / n <= `MAX_RATE_TIMES_STEP`, `rate` [1/s] bounding the fastest |λ| of the dynamics.

    Raises `IntegratorError` for h <= 0 or not finite, a bad `minimum` or `rate`, and when n would
    exceed `MAX_SUBSTEPS` (naming h, the rate and the largest step that is allowed; "needs inf RK4
    substeps" when h · rate overflows, as the C flavour words it).
    """
    if not isinstance(minimum, int) or isinstance(minimum, bool) or minimum < 1:
        raise IntegratorError(f"substeps = {minimum!r}; expected an integer >= 1")
    if not (h > 0.0 and math.isfinite(h)):
        raise IntegratorError(f"step size h = {h:.17g}; expected a finite positive number of seconds")
    if not (rate >= 0.0 and math.isfinite(rate)):
        raise IntegratorError(f"rate = {rate:.17g}; expected a finite rate >= 0 [1/s]")
    need = h * rate / MAX_RATE_TIMES_STEP  # inf when h · rate overflows (math.ceil(inf) would raise)
    need = math.ceil(need) if math.isfinite(need) else need
    if need > MAX_SUBSTEPS:
        raise IntegratorError(
            f"step size h = {h:.17g} s needs {need} RK4 substeps (rate bound {rate:.6g} 1/s, at most "
            f"{MAX_RATE_TIMES_STEP:g}/rate = {MAX_RATE_TIMES_STEP / rate:.6g} s each); expected at "
            f"most {MAX_SUBSTEPS} substeps, i.e. h <= {MAX_SUBSTEPS * MAX_RATE_TIMES_STEP / rate:.6g} s")
    return max(minimum, need)
