"""The step-object protocol shared by LTI, PID and saturation channels, and a bank of channels.

Lifecycle of a channel (and of a bank, channel by channel), with a communication step h and the
input e_k sampled at t_k = t0 + k·h:

    reset()            state to its initial value (zero)
    state, set_state() the state as plain floats, and its restoration (FMU get/set state)
    set_step(h)        before the first advance() and whenever h changes
    output(e_k) -> u_k pure: reads the state, changes nothing; may be called any number of times
    advance(e_k)       state k -> k+1 using e_k (and the output u_k it implies)
    step(e_k) -> u_k   output(e_k) then advance(e_k)

With a Gauss-Seidel master the controller's output at t_k therefore uses the input at t_k (direct
feedthrough through D), and the state moves on only when the master steps the FMU from t_k to t_{k+1}.
"""
from __future__ import annotations

import math
from typing import Protocol, Sequence

from .numbers import number

__all__ = ["ControllerError", "Channel", "ChannelBank", "check_step", "check_limits", "SteppingChannel"]


class ControllerError(ValueError):
    """A runtime controller object was given a bad argument (step, limits, input, state)."""


class Channel(Protocol):
    """What a SISO channel offers (see the module docstring for the lifecycle)."""

    name: str

    def reset(self) -> None: ...

    @property
    def state(self) -> tuple[float, ...]: ...

    def set_state(self, state: Sequence[float]) -> None: ...

    def set_step(self, h: float) -> None: ...

    def output(self, e: float) -> float: ...

    def advance(self, e: float) -> None: ...

    def step(self, e: float) -> float: ...


class SteppingChannel:
    """Base of the concrete channels: ``step`` is output then advance, the same for every kind."""

    def step(self, e: float) -> float:
        """output(e), then advance(e); returns u_k."""
        u = self.output(e)
        self.advance(e)
        return u


def check_step(h: float, owner: str) -> float:
    """h as a float if it is a finite number > 0, else ControllerError naming ``owner``."""
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not math.isfinite(h) or h <= 0:
        raise ControllerError(f"{owner}: step size h is {number(h)}; expected a finite number > 0")
    return float(h)


def check_limits(lower: float | None, upper: float | None, owner: str,
                 names: tuple[str, str] = ("lower", "upper")) -> tuple[float, float]:
    """(lower, upper) as floats with None meaning ∓∞; ControllerError unless lower ≤ upper, no NaN."""
    values = []
    for value, label, default in ((lower, names[0], -math.inf), (upper, names[1], math.inf)):
        if value is None:
            values.append(default)
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise ControllerError(f"{owner}: limit {label} is {number(value)}; expected a number or None")
        values.append(float(value))
    if not values[0] <= values[1]:
        raise ControllerError(f"{owner}: limits {names[0]} = {number(values[0])} > {names[1]} = {number(values[1])}; "
                              f"expected {names[0]} ≤ {names[1]}")
    if values[0] == math.inf or values[1] == -math.inf:
        raise ControllerError(f"{owner}: limits [{number(values[0])}, {number(values[1])}] admit no value; "
                              f"expected {names[0]} < +inf and {names[1]} > -inf")
    return values[0], values[1]


class ChannelBank:
    """Several independent SISO channels stepped together: channel i maps e[i] to u[i]."""

    def __init__(self, channels: Sequence[Channel], name: str = "controller") -> None:
        if not channels:
            raise ControllerError(f"{name}: no channels; expected at least one")
        self.name = name
        self.channels = tuple(channels)

    def __len__(self) -> int:
        return len(self.channels)

    def _check(self, errors: Sequence[float]) -> None:
        if len(errors) != len(self.channels):
            raise ControllerError(f"{self.name}: got {len(errors)} inputs; expected {len(self.channels)} "
                                  f"(one per channel: {', '.join(c.name for c in self.channels)})")

    def reset(self) -> None:
        """Every channel's state to its initial value."""
        for channel in self.channels:
            channel.reset()

    @property
    def state(self) -> tuple[tuple[float, ...], ...]:
        """Every channel's state, in channel order (plain floats: JSON-serializable for FMU state)."""
        return tuple(tuple(channel.state) for channel in self.channels)

    def set_state(self, states: Sequence[Sequence[float]]) -> None:
        """Restore the channel states saved from ``state``."""
        if len(states) != len(self.channels):
            raise ControllerError(f"{self.name}: got {len(states)} channel states; expected {len(self.channels)}")
        for channel, state in zip(self.channels, states, strict=False):
            channel.set_state(state)

    def set_step(self, h: float) -> None:
        """Use communication step h (each channel discretizes once per distinct h)."""
        for channel in self.channels:
            channel.set_step(h)

    def output(self, errors: Sequence[float]) -> list[float]:
        """u_k per channel from e_k per channel; the state is unchanged."""
        self._check(errors)
        return [channel.output(e) for channel, e in zip(self.channels, errors, strict=False)]

    def advance(self, errors: Sequence[float]) -> None:
        """Move every channel's state from k to k+1 with its input e_k."""
        self._check(errors)
        for channel, e in zip(self.channels, errors, strict=False):
            channel.advance(e)

    def step(self, errors: Sequence[float]) -> list[float]:
        """output(errors), then advance(errors); returns u_k."""
        self._check(errors)
        return [channel.step(e) for channel, e in zip(self.channels, errors, strict=False)]
