"""Parallel PID K(s) = kp + ki/s + kd s/(tf s + 1), discretized exactly (ZOH), with anti-windup.

State space (x_i the integral of e, x_f the derivative filter's low-passed copy of e):

    x_i' = e,   x_f' = (e − x_f)/tf,   u = kp e + ki x_i + (kd/tf)(e − x_f)

since kd s/(tf s + 1) = (kd/tf)(1 − 1/(tf s + 1)). Its ZOH discretization at step h is exact in
closed form: x_i ← x_i + h e, x_f ← a x_f + (1 − a) e with a = exp(−h/tf) (1 − a by expm1, so small
h/tf keeps full precision). Output and step semantics are those of ``channels``: u_k uses e_k.

Anti-windup (when u_min and/or u_max are given): u_k is clamped to [u_min, u_max] and the integrator
is clamped by conditional integration — it is not updated in a step whose output is saturated at
a limit while ki·e_k pushes further beyond that limit. The filter state always updates.
"""
from __future__ import annotations

import math

from .channels import ChannelBank, ControllerError, SteppingChannel, check_limits, check_step
from .numbers import number
from .spec import ControllerSpec, PidGains

__all__ = ["pid_state_space", "PidChannel", "PidController"]


def _check_gains(kp: float, ki: float, kd: float, tf: float, owner: str) -> tuple[float, float, float, float]:
    gains = []
    for label, value in (("kp", kp), ("ki", ki), ("kd", kd)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ControllerError(f"{owner}: PID gain {label} is {value!r}; expected a finite number ≥ 0")
        gains.append(float(value))
    if isinstance(tf, bool) or not isinstance(tf, (int, float)) or not math.isfinite(tf) or tf <= 0:
        raise ControllerError(f"{owner}: PID filter time constant tf is {tf!r}; expected a finite number > 0")
    gains.append(float(tf))
    return gains[0], gains[1], gains[2], gains[3]


def pid_state_space(kp: float, ki: float, kd: float, tf: float
                    ) -> tuple[list[list[float]], list[list[float]], list[list[float]], list[list[float]]]:
    """A minimal (A, B, C, D) of kp + ki/s + kd s/(tf s + 1): states x_i if ki ≠ 0, x_f if kd ≠ 0."""
    kp, ki, kd, tf = _check_gains(kp, ki, kd, tf, "pid_state_space")
    poles, inputs, outputs = [], [], []
    if ki != 0:
        poles.append(0.0)
        inputs.append(1.0)
        outputs.append(ki)
    if kd != 0:
        poles.append(-1.0 / tf)
        inputs.append(1.0 / tf)
        outputs.append(-kd / tf)
    n = len(poles)
    a = [[poles[i] if i == j else 0.0 for j in range(n)] for i in range(n)]
    b = [[value] for value in inputs]
    c = [outputs] if n else []
    d = [[kp + kd / tf]]
    return a, b, c, d


class PidChannel(SteppingChannel):
    """One SISO parallel PID channel (see the module docstring for the discretization and anti-windup)."""

    def __init__(self, kp: float, ki: float, kd: float, tf: float, *,
                 u_min: float | None = None, u_max: float | None = None, name: str = "pid") -> None:
        self.name = name
        self.kp, self.ki, self.kd, self.tf = _check_gains(kp, ki, kd, tf, name)
        self._lower, self._upper = check_limits(u_min, u_max, name, ("u_min", "u_max"))
        self._limited = self._lower > -math.inf or self._upper < math.inf
        self._kd_over_tf = self.kd / self.tf
        self._feedthrough = self.kp + self._kd_over_tf
        self._h: float | None = None
        self._filter_decay = 0.0  # a = exp(-h/tf)
        self._filter_gain = 0.0  # 1 - a
        self.integral = 0.0
        self.filtered = 0.0

    @classmethod
    def from_gains(cls, gains: PidGains, name: str = "pid") -> "PidChannel":
        """The channel of ``gains`` (its limits included)."""
        return cls(gains.kp, gains.ki, gains.kd, gains.tf, u_min=gains.u_min, u_max=gains.u_max, name=name)

    @property
    def step_size(self) -> float | None:
        """The step h in use (None before set_step)."""
        return self._h

    @property
    def state(self) -> tuple[float, float]:
        """(x_i, x_f): the integral of e and the derivative filter's state."""
        return self.integral, self.filtered

    def reset(self) -> None:
        """Integrator and filter state to zero."""
        self.integral = 0.0
        self.filtered = 0.0

    def set_state(self, state: tuple[float, float]) -> None:
        """Restore (x_i, x_f) saved from ``state``."""
        values = [float(v) for v in state]
        if len(values) != 2 or not all(math.isfinite(v) for v in values):
            raise ControllerError(f"{self.name}: state {list(state)!r}; expected 2 finite numbers (x_i, x_f)")
        self.integral, self.filtered = values

    def set_step(self, h: float) -> None:
        """Use step h: the filter's exact ZOH factors exp(−h/tf) and 1 − exp(−h/tf)."""
        h = check_step(h, self.name)
        if h != self._h:
            self._filter_gain = -math.expm1(-h / self.tf)
            self._filter_decay = math.exp(-h / self.tf)
            self._h = h

    def _unclamped(self, e: float) -> float:
        return self._feedthrough * e + self.ki * self.integral - self._kd_over_tf * self.filtered

    def output(self, e: float) -> float:
        """u_k = kp e_k + ki x_i + (kd/tf)(e_k − x_f), clamped to the limits if set."""
        u = self._unclamped(e)
        if self._limited:
            if u > self._upper:
                return self._upper
            if u < self._lower:
                return self._lower
        return u

    def advance(self, e: float) -> None:
        """Integrate e over [t_k, t_k + h] (unless winding up) and update the filter state exactly."""
        if self._h is None:
            raise ControllerError(f"{self.name}: advance() called before set_step(h)")
        if not math.isfinite(e):
            raise ControllerError(f"{self.name}: input e = {number(e)}; expected a finite number")
        integrate = True
        if self._limited:
            u = self._unclamped(e)
            push = self.ki * e
            integrate = not ((u > self._upper and push > 0) or (u < self._lower and push < 0))
        if integrate:
            self.integral += self._h * e
        self.filtered = self._filter_decay * self.filtered + self._filter_gain * e

class PidController(ChannelBank):
    """Independent PID channels (channel 1 φ, channel 2 γ), built from a validated kind-pid spec."""

    @classmethod
    def from_spec(cls, spec: ControllerSpec) -> "PidController":
        """One PidChannel per spec channel, from its gains and output limits."""
        if spec.kind != "pid":
            raise ControllerError(f"controller {spec.name!r}: kind is {spec.kind!r}; expected 'pid'")
        return cls([PidChannel.from_gains(ch.pid, name=f"controller {spec.name!r} channel {ch.name!r}")
                    for ch in spec.channels], name=f"controller {spec.name!r}")
