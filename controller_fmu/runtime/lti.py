"""LTI controller channels stepped at a fixed communication step, exact by zero-order hold.

Semantics (input held constant over each step, as a co-simulation master does):

    u_k     = C x_k + D e_k                      (output(e_k): reads the state only)
    x_{k+1} = Ad x_k + Bd e_k                    (advance(e_k))

with (Ad, Bd) the exact ZOH discretization of the continuous (A, B) at step h (see ``zoh``). The
output at t_k uses the input at t_k, so with a Gauss-Seidel master that sets the controller's
inputs before reading its outputs, a controller with D ≠ 0 feeds through in the same step.

``set_step(h)`` discretizes once per distinct h (kept in a small cache); calling it with another h
re-discretizes (or reuses the cached matrices) and keeps the state x, which is the same continuous
state at the sampling instants whatever h is.

Output limits (off by default): u_k is clamped to [u_min, u_max], and the state update uses
conditional integration — when u_k is clamped at a limit and the candidate update Ad x_k + Bd e_k
would move the unclamped output C x further beyond that limit, the state is held (x_{k+1} = x_k).
The state therefore cannot wind up while the output is saturated, for any realization and any D
(back-calculation ē = (u_k − C x_k)/D is not used: in discrete time its loop Ad − Bd C/D can be
unstable when |D| is small or the controller has right-half-plane zeros).
"""
from __future__ import annotations

import math
from operator import mul
from typing import Callable, Sequence

from .channels import ChannelBank, ControllerError, SteppingChannel, check_limits, check_step
from .numbers import number
from .spec import ControllerSpec
from .zoh import zoh_discretize

__all__ = ["LtiChannel", "LtiController"]

_CACHE_SIZE = 8


def _compile_update(adb: tuple[tuple[float, ...], ...]) -> "Callable[[Sequence[float], float], list[float]]":
    """A function (x, e) -> Ad x + Bd e with the entries inlined as exact float literals.

    The hot path of a controller FMU: generated straight-line code is ~3× faster than looping over
    rows with sum(map(mul, ...)) and sums in the same left-to-right order (so the same rounding).
    ``repr`` of a float round-trips exactly, so no precision is lost.
    """
    n = len(adb)
    names = [f"x{j}" for j in range(n)]
    rows = []
    for row in adb:
        terms = [f"{row[j]!r} * {names[j]}" for j in range(n) if row[j] != 0.0]
        if row[n] != 0.0:
            terms.append(f"{row[n]!r} * e")
        rows.append(" + ".join(terms) if terms else "0.0")
    unpack = f"    {', '.join(names)}, = x\n" if n else ""
    source = f"def update(x, e):\n{unpack}    return [{', '.join(rows)}]\n"
    namespace: dict[str, object] = {}
    exec(compile(source, "<lti update>", "exec"), {"__builtins__": {}}, namespace)  # noqa: S102
    return namespace["update"]  # type: ignore[return-value]


def _as_matrix(value: Sequence[Sequence[float]], label: str, owner: str) -> tuple[tuple[float, ...], ...]:
    rows = []
    for i, row in enumerate(value):
        entries = tuple(float(x) for x in row)
        for j, x in enumerate(entries):
            if not math.isfinite(x):
                raise ControllerError(f"{owner}: matrix {label} entry [{i}][{j}] is {x}; expected a finite number")
        rows.append(entries)
    return tuple(rows)


class LtiChannel(SteppingChannel):
    """One SISO channel u = K(s) e given by continuous-time (A, B, C, D); see the module docstring.

    A is n×n, B n×1, C 1×n, D 1×1 (n = 0 for a static gain, with A = B = [] and C = [] or [[]]).
    """

    def __init__(self, a: Sequence[Sequence[float]], b: Sequence[Sequence[float]],
                 c: Sequence[Sequence[float]], d: Sequence[Sequence[float]], *,
                 u_min: float | None = None, u_max: float | None = None, name: str = "lti") -> None:
        self.name = name
        self._a = _as_matrix(a, "A", name)
        self._b = _as_matrix(b, "B", name)
        c_matrix = _as_matrix(c, "C", name)
        d_matrix = _as_matrix(d, "D", name)
        n = len(self._a)
        if n == 0 and c_matrix in ((), ((),)):
            c_matrix = ((),)
        shapes = (("A", self._a, n, n), ("B", self._b, n, 1), ("C", c_matrix, 1, n), ("D", d_matrix, 1, 1))
        for label, mat, rows, cols in shapes:
            actual_cols = {len(row) for row in mat}
            if len(mat) != rows or (rows and actual_cols != {cols}):
                shown = "×".join((str(len(mat)), "/".join(map(str, sorted(actual_cols))) or "0"))
                raise ControllerError(f"{name}: matrix {label} is {shown}; expected {rows}×{cols} "
                                      f"(n = {n} states from A, one input, one output)")
        self._c_matrix = c_matrix
        self._d_matrix = d_matrix
        self._c = c_matrix[0]
        self._d = d_matrix[0][0]
        self._lower, self._upper = check_limits(u_min, u_max, name, ("u_min", "u_max"))
        self._limited = self._lower > -math.inf or self._upper < math.inf
        self._discretizations: dict[float, tuple[tuple[tuple[float, ...], ...], Callable]] = {}
        self._h: float | None = None
        self._adb: tuple[tuple[float, ...], ...] | None = None  # rows [Ad_i | Bd_i]
        self._update: Callable[[Sequence[float], float], list[float]] | None = None
        self._x: list[float] = [0.0] * n

    @property
    def order(self) -> int:
        """The number of states n."""
        return len(self._a)

    @property
    def step_size(self) -> float | None:
        """The step h of the current discretization (None before set_step)."""
        return self._h

    @property
    def state(self) -> tuple[float, ...]:
        """The state x_k."""
        return tuple(self._x)

    @property
    def discrete(self) -> tuple[tuple[tuple[float, ...], ...], tuple[float, ...]]:
        """(Ad, Bd column) of the current step (ControllerError before set_step)."""
        adb = self._require_step("discrete")
        return tuple(row[:-1] for row in adb), tuple(row[-1] for row in adb)

    def reset(self) -> None:
        """State to zero."""
        self._x = [0.0] * self.order

    def set_state(self, state: Sequence[float]) -> None:
        """Restore a state x_k saved from ``state`` (n finite numbers), e.g. for FMU get/set state."""
        values = [float(v) for v in state]
        if len(values) != self.order or not all(math.isfinite(v) for v in values):
            raise ControllerError(f"{self.name}: state {list(state)!r}; expected {self.order} finite numbers")
        self._x = values

    def set_step(self, h: float) -> None:
        """Discretize for step h (once per distinct h; the state is kept)."""
        h = check_step(h, self.name)
        if h == self._h:
            return
        cached = self._discretizations.get(h)
        if cached is None:
            ad, bd, _, _ = zoh_discretize(self._a, self._b, self._c_matrix, self._d_matrix, h)
            adb = tuple(tuple(ad[i]) + (bd[i][0],) for i in range(self.order))
            if not all(math.isfinite(v) for row in adb for v in row):
                raise ControllerError(f"{self.name}: the ZOH discretization at h = {number(h)} overflows "
                                      f"(not finite); expected a controller whose exp(A h) is representable")
            cached = (adb, _compile_update(adb))
            if len(self._discretizations) >= _CACHE_SIZE:
                del self._discretizations[next(iter(self._discretizations))]
            self._discretizations[h] = cached
        self._adb, self._update = cached
        self._h = h

    def _require_step(self, caller: str) -> tuple[tuple[float, ...], ...]:
        if self._adb is None:
            raise ControllerError(f"{self.name}: {caller}() called before set_step(h)")
        return self._adb

    def output(self, e: float) -> float:
        """u_k = C x_k + D e_k, clamped to the limits if set. Does not change the state."""
        u = self._d * e + sum(map(mul, self._c, self._x))
        if self._limited:
            if u > self._upper:
                return self._upper
            if u < self._lower:
                return self._lower
        return u

    def advance(self, e: float) -> None:
        """x_{k+1} = Ad x_k + Bd e_k (held instead when saturated and winding up; see module doc)."""
        update = self._update
        if update is None:
            raise ControllerError(f"{self.name}: advance() called before set_step(h)")
        if not -math.inf < e < math.inf:
            raise ControllerError(f"{self.name}: input e = {number(e)}; expected a finite number")
        x = self._x
        candidate = update(x, e)
        if self._limited:
            cx = sum(map(mul, self._c, x))
            unclamped = self._d * e + cx
            if unclamped > self._upper or unclamped < self._lower:
                moved = sum(map(mul, self._c, candidate)) - cx
                if (unclamped > self._upper and moved > 0) or (unclamped < self._lower and moved < 0):
                    return
        self._x = candidate

class LtiController(ChannelBank):
    """Independent LTI channels (channel 1 φ, channel 2 γ), built from a validated kind-lti spec."""

    @classmethod
    def from_spec(cls, spec: ControllerSpec) -> "LtiController":
        """One LtiChannel per spec channel, with its output limits."""
        return cls([LtiChannel(ch.a, ch.b, ch.c, ch.d, u_min=ch.u_min, u_max=ch.u_max,
                               name=f"controller {spec.name!r} channel {ch.name!r}")
                    for ch in spec.channels], name=f"controller {spec.name!r}")
