"""Second-order truncated Taylor arithmetic ("jets") for exact derivatives in the reference dynamics.

A `Jet` is x(t) = c0 + c1 t + c2 t^2 truncated after t^2. Evaluating a formula on jets along a path
X(t) = X + Xdot t gives its value, its time derivative (c1) and half its second time derivative (c2)
with no truncation error, only rounding: unlike finite differences this lets the general
(rotation-matrix) formulation be compared with the fast one to ~1e-12. The functions `sin`, `cos`,
`sqrt` and `acos` accept floats or jets.
"""
from __future__ import annotations

import math

__all__ = ["Jet", "sin", "cos", "sqrt", "acos", "value", "first", "second"]


class Jet:
    """A truncated Taylor series c0 + c1 t + c2 t^2."""

    __slots__ = ("c0", "c1", "c2")

    def __init__(self, c0: float, c1: float = 0.0, c2: float = 0.0) -> None:
        self.c0 = c0
        self.c1 = c1
        self.c2 = c2

    def __repr__(self) -> str:
        return f"Jet({self.c0!r}, {self.c1!r}, {self.c2!r})"

    @staticmethod
    def _lift(other: object) -> "Jet":
        if isinstance(other, Jet):
            return other
        if isinstance(other, (int, float)):
            return Jet(float(other))
        return NotImplemented

    def __add__(self, other):
        o = Jet._lift(other)
        if o is NotImplemented:
            return o
        return Jet(self.c0 + o.c0, self.c1 + o.c1, self.c2 + o.c2)

    __radd__ = __add__

    def __sub__(self, other):
        o = Jet._lift(other)
        if o is NotImplemented:
            return o
        return Jet(self.c0 - o.c0, self.c1 - o.c1, self.c2 - o.c2)

    def __rsub__(self, other):
        o = Jet._lift(other)
        if o is NotImplemented:
            return o
        return o - self

    def __neg__(self):
        return Jet(-self.c0, -self.c1, -self.c2)

    def __mul__(self, other):
        o = Jet._lift(other)
        if o is NotImplemented:
            return o
        return Jet(self.c0 * o.c0, self.c0 * o.c1 + self.c1 * o.c0,
                   self.c0 * o.c2 + self.c1 * o.c1 + self.c2 * o.c0)

    __rmul__ = __mul__

    def __truediv__(self, other):
        o = Jet._lift(other)
        if o is NotImplemented:
            return o
        q0 = self.c0 / o.c0
        q1 = (self.c1 - q0 * o.c1) / o.c0
        q2 = (self.c2 - q0 * o.c2 - q1 * o.c1) / o.c0
        return Jet(q0, q1, q2)

    def __rtruediv__(self, other):
        o = Jet._lift(other)
        if o is NotImplemented:
            return o
        return o / self

    def compose(self, f0: float, f1: float, f2: float) -> "Jet":
        """f(self) for a scalar function with f(c0) = f0, f'(c0) = f1, f''(c0) = f2."""
        return Jet(f0, f1 * self.c1, f1 * self.c2 + 0.5 * f2 * self.c1 * self.c1)


def sin(x):
    """Sine of a float or a jet."""
    if isinstance(x, Jet):
        s, c = math.sin(x.c0), math.cos(x.c0)
        return x.compose(s, c, -s)
    return math.sin(x)


def cos(x):
    """Cosine of a float or a jet."""
    if isinstance(x, Jet):
        s, c = math.sin(x.c0), math.cos(x.c0)
        return x.compose(c, -s, -c)
    return math.cos(x)


def sqrt(x):
    """Square root of a float or a jet (positive argument)."""
    if isinstance(x, Jet):
        r = math.sqrt(x.c0)
        return x.compose(r, 0.5 / r, -0.25 / (r * x.c0))
    return math.sqrt(x)


def acos(x):
    """Arc cosine of a float or a jet (argument strictly inside (-1, 1) for a jet)."""
    if isinstance(x, Jet):
        one_minus = 1.0 - x.c0 * x.c0
        root = math.sqrt(one_minus)
        return x.compose(math.acos(x.c0), -1.0 / root, -x.c0 / (root * one_minus))
    return math.acos(x)


def value(x) -> float:
    """The value c0 of a jet (a float is returned as is)."""
    return x.c0 if isinstance(x, Jet) else float(x)


def first(x) -> float:
    """The first derivative c1 of a jet (0 for a float)."""
    return x.c1 if isinstance(x, Jet) else 0.0


def second(x) -> float:
    """The second derivative 2 c2 of a jet (0 for a float)."""
    return 2.0 * x.c2 if isinstance(x, Jet) else 0.0
