"""Saturation with an optional rate limit, as a step object (lifecycle of ``channels``).

y_k = clamp(v_k, lower, upper), then, with a rate limit r > 0 [units/s] and step h, the change from
the previous output is limited: y_k = y_{k−1} + clamp(y_k − y_{k−1}, −r h, r h). Because y_{k−1}
already lies in [lower, upper], so does y_k. The first output after reset() is only clamped
(unless reset was given an initial previous output).
"""
from __future__ import annotations

import math

from .channels import ControllerError, check_limits, check_step
from .numbers import number

__all__ = ["saturate", "Saturation"]


def saturate(value: float, lower: float, upper: float) -> float:
    """value clamped to [lower, upper] (lower ≤ upper is the caller's promise; see Saturation)."""
    if value > upper:
        return upper
    if value < lower:
        return lower
    return value


class Saturation:
    """Clamp to [lower, upper] (lower ≤ upper, validated), then limit the rate of change."""

    def __init__(self, lower: float | None = None, upper: float | None = None,
                 rate_limit: float | None = None, name: str = "saturation") -> None:
        self.name = name
        self.lower, self.upper = check_limits(lower, upper, name)
        if rate_limit is not None and (isinstance(rate_limit, bool) or not isinstance(rate_limit, (int, float))
                                       or math.isnan(rate_limit) or rate_limit <= 0):
            raise ControllerError(f"{name}: rate_limit is {rate_limit!r}; expected a number > 0 (units/s) or None")
        self.rate_limit = None if rate_limit is None or rate_limit == math.inf else float(rate_limit)
        self._h: float | None = None
        self._max_change = math.inf
        self._previous: float | None = None

    @property
    def previous(self) -> float | None:
        """The last committed output y_{k−1} (None right after reset without an initial value)."""
        return self._previous

    @property
    def state(self) -> tuple[float, ...]:
        """() right after reset, else (y_{k−1},): plain floats for FMU get/set state."""
        return () if self._previous is None else (self._previous,)

    def set_state(self, state: tuple[float, ...]) -> None:
        """Restore a state saved from ``state``."""
        if len(state) > 1:
            raise ControllerError(f"{self.name}: state {list(state)!r}; expected () or (previous output,)")
        self.reset(state[0] if state else None)

    def reset(self, initial: float | None = None) -> None:
        """Forget the previous output, or start from ``initial`` (must lie in [lower, upper])."""
        if initial is not None and not (self.lower <= initial <= self.upper):
            raise ControllerError(f"{self.name}: initial output {initial!r} outside [{self.lower!r}, "
                                  f"{self.upper!r}]; expected a value within the limits")
        self._previous = None if initial is None else float(initial)

    def set_step(self, h: float) -> None:
        """Use step h for the rate limit (largest change per step r·h)."""
        h = check_step(h, self.name)
        self._h = h
        self._max_change = math.inf if self.rate_limit is None else self.rate_limit * h

    def check_input(self, value: float, label: str = "v") -> float:
        """value, or ControllerError naming the block and `label` when it is NaN or ±inf (the FMU
        discards such a step, as the controllers and the robot do)."""
        if not math.isfinite(value):
            raise ControllerError(f"{self.name}: input {label} = {number(value)}; expected a finite number")
        return value

    def output(self, value: float) -> float:
        """y_k from v_k and the previous output; does not change the state. NaN stays NaN."""
        y = saturate(value, self.lower, self.upper)
        if self.rate_limit is not None and self._previous is not None:
            if self._h is None:
                raise ControllerError(f"{self.name}: output() with a rate limit called before set_step(h)")
            change = y - self._previous
            if change > self._max_change:
                y = self._previous + self._max_change
            elif change < -self._max_change:
                y = self._previous - self._max_change
        return y

    def advance(self, value: float) -> None:
        """Commit y_k (from v_k) as the previous output of the next step."""
        y = self.output(value)
        if not math.isnan(y):
            self._previous = y

    def step(self, value: float) -> float:
        """output(value), then advance(value); returns y_k."""
        y = self.output(value)
        if not math.isnan(y):
            self._previous = y
        return y
