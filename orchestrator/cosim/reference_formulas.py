"""r(t) of every reference kind from its typed parameters: the one implementation of the reference semantics.

The master's references (`orchestrator.cosim.signals.make_signal`) and the pythonfmu flavour of Reference.fmu
(which ships this file) both evaluate a reference with `compile_signal`; the native flavour
(`orchestrator/reference_fmu/native/c/ec_signal.c`) performs the same IEEE-754 operations in the same order, so
the three give the same double at every sample. Standard library only: it runs inside the FMU.

Typed parameters (Reference.fmu's variables, `typed_parameters` builds them from validated params):
``kind`` (Integer, `KINDS` index + 1), the Real parameters of `REALS`, ``channel`` (Integer, 1 = phi,
2 = gamma), ``deviation`` (Boolean) and the tables ``times`` and ``values`` (lists of floats; in the FMU
Strings, see `orchestrator.reference_fmu.tables`). A ramp without a stop holds ``stop_time`` = `NO_STOP`,
the largest double (the same value as an infinite stop at every finite t).

**When a switch time is reached** (a step's ``time``, a multistep's ``times``): at every t with
``t >= s - 1e-9 * max(1.0, abs(s))`` (`reached`). A switch placed on the communication grid t0 + k h
therefore fires at its sample although t0 + k h is rounded (0.1 + 240 * 0.001 = 0.33999999999999997
reaches 0.34); it fires a sample early only if h <= 1e-9 |s| (h = 1 ms: |s| >= 10^6 s).
"""
from __future__ import annotations

import bisect
import math

__all__ = ["KINDS", "TABULATED", "CHANNELS", "REALS", "KIND_REALS", "NO_STOP", "ReferenceParameterError", "reached",
           "typed_parameters", "check_parameters", "compile_signal", "PiecewiseConstant", "number_text"]

KINDS = ("constant", "step", "multistep", "sine", "ramp", "cone", "csv")
TABULATED = ("multistep", "csv")
CHANNELS = ("phi", "gamma")
NO_STOP = 1.7976931348623157e308
_SWITCH_TOLERANCE = 1e-9

#: The Real parameters: (name, start value, unit, what it is).
REALS = (
    ("value", 0.0, "rad", "constant: the value"),
    ("time", 0.0, "s", "step: time of the step"),
    ("initial", 0.0, "rad", "step, multistep, ramp: value before the step / first switch / ramp"),
    ("amplitude", 0.0, "rad", "step: height of the step; sine: amplitude"),
    ("offset", 0.0, "rad", "sine: constant added"),
    ("frequency_hz", 1.0, "1/s", "sine: frequency [Hz] (> 0)"),
    ("phase_deg", 0.0, "1", "sine, cone: phase at t = 0 [deg]"),
    ("start_time", 0.0, "s", "ramp: time the ramp starts"),
    ("stop_time", NO_STOP, "s", "ramp: time the ramp stops and holds (> start_time; the largest double: never)"),
    ("slope", 0.0, "rad/s", "ramp: rate"),
    ("half_angle_deg", 1.0, "1", "cone: half-angle of the cone [deg] (> 0)"),
    ("period", 1.0, "s", "cone: time of one turn (> 0)"),
    ("phi0_deg", 90.0, "1", "cone: azimuth of the cone's axis [deg]"),
    ("gamma0_deg", 50.0, "1", "cone: polar angle of the cone's axis [deg]"),
    ("ramp_time", 0.0, "s", "cone: the half-angle grows linearly from 0 over this time (>= 0)"),
)
KIND_REALS = {  # the Real parameters each kind reads
    "constant": ("value",), "step": ("time", "initial", "amplitude"), "multistep": ("initial",),
    "sine": ("offset", "amplitude", "frequency_hz", "phase_deg"),
    "ramp": ("start_time", "initial", "slope", "stop_time"),
    "cone": ("phi0_deg", "gamma0_deg", "half_angle_deg", "period", "phase_deg", "ramp_time"), "csv": (),
}


class ReferenceParameterError(ValueError):
    """A typed reference parameter cannot be evaluated; the message names the parameter."""


def number_text(x: float) -> str:
    """A number in a message: ``%.17g`` (the native flavour's format, every double exactly)."""
    return "%.17g" % x


def reached(switch_time: float) -> float:
    """The earliest t at which ``switch_time`` counts as reached (see the module docstring)."""
    return switch_time - _SWITCH_TOLERANCE * max(1.0, abs(switch_time))


def _floats(values) -> list[float]:
    listed = values.tolist() if hasattr(values, "tolist") else values
    return [float(v) for v in listed]


def typed_parameters(kind: str, params) -> dict:
    """Reference.fmu's parameters of a reference ``kind`` with normalized ``params``
    (`orchestrator.cosim.references.validate_params`): every variable, defaults where the kind has none."""
    if kind not in KINDS:
        raise ReferenceParameterError(f"unknown reference kind {kind!r}; expected one of {', '.join(KINDS)}")
    typed: dict = {"kind": KINDS.index(kind) + 1}
    typed.update((name, float(start)) for name, start, _unit, _what in REALS)
    typed.update(channel=1, deviation=True, times=[], values=[])
    for name in KIND_REALS[kind]:
        if name in params:
            typed[name] = float(params[name])
    if kind == "cone":
        typed["channel"] = CHANNELS.index(params["channel"]) + 1
        typed["deviation"] = bool(params["deviation"])
    if kind in TABULATED:
        typed["times"], typed["values"] = _floats(params["times"]), _floats(params["values"])
    return typed


def _fail(message: str):
    raise ReferenceParameterError(message)


def _check_table(times: list[float], values: list[float]) -> None:
    if not times:
        _fail("parameter 'times' is empty; expected at least one number")
    if len(values) != len(times):
        _fail(f"parameter 'values' has length {len(values)}; expected {len(times)} (the length of 'times')")
    for name, table in (("times", times), ("values", values)):
        for index, x in enumerate(table):
            if not math.isfinite(x):
                _fail(f"parameter '{name}': {name}[{index}] = {number_text(x)}; expected a finite number")
    for index in range(1, len(times)):
        if not times[index] > times[index - 1]:
            _fail(f"parameter 'times': times[{index}] = {number_text(times[index])} after times[{index - 1}] = "
                  f"{number_text(times[index - 1])}; expected strictly increasing times")


def _positive(p: dict, name: str) -> None:
    if not p[name] > 0.0:
        _fail(f"parameter '{name}' = {number_text(p[name])}; expected > 0")


def check_parameters(p: dict) -> str:
    """The kind's name if the typed parameters ``p`` can be evaluated, else `ReferenceParameterError`
    naming the first bad parameter (the native flavour checks in the same order with the same words)."""
    kind_code = p["kind"]
    if not 1 <= kind_code <= len(KINDS):
        _fail(f"parameter 'kind' = {kind_code}; expected "
              + ", ".join(f"{i} ({name})" for i, name in enumerate(KINDS, start=1)))
    for name, _start, _unit, _what in REALS:
        if not math.isfinite(p[name]):
            _fail(f"parameter '{name}' = {number_text(p[name])}; expected a finite number")
    kind = KINDS[kind_code - 1]
    if kind in TABULATED:
        _check_table(p["times"], p["values"])
    elif kind == "sine":
        _positive(p, "frequency_hz")
    elif kind == "ramp" and not p["stop_time"] > p["start_time"]:
        _fail(f"parameter 'stop_time' = {number_text(p['stop_time'])}; expected > start_time = "
              f"{number_text(p['start_time'])}")
    elif kind == "cone":
        if p["channel"] not in (1, 2):
            _fail(f"parameter 'channel' = {p['channel']}; expected 1 (phi) or 2 (gamma)")
        _positive(p, "half_angle_deg")
        _positive(p, "period")
        if not p["ramp_time"] >= 0.0:
            _fail(f"parameter 'ramp_time' = {number_text(p['ramp_time'])}; expected >= 0")
    return kind


# ------------------------------------------------------------------------------------------------------
# the formulas (ec_signal.c: the same operations in the same order)


class PiecewiseConstant:
    """levels[bisect_right(thresholds, t)]: the constant (no threshold), step and multistep kinds.

    `thresholds` (switch times moved by `reached`) and `levels` let a caller evaluate many samples at
    once with the same rule (``numpy.searchsorted(thresholds, t, "right")`` is bisect_right)."""

    __slots__ = ("thresholds", "levels")

    def __init__(self, thresholds: list[float], levels: list[float]):
        self.thresholds, self.levels = thresholds, levels

    def __call__(self, t: float) -> float:
        return self.levels[bisect.bisect_right(self.thresholds, t)]


def _constant(p):
    return PiecewiseConstant([], [p["value"]])


def _step(p):
    return PiecewiseConstant([reached(p["time"])], [p["initial"], p["initial"] + p["amplitude"]])


def _multistep(p):
    return PiecewiseConstant([reached(s) for s in p["times"]], [p["initial"], *p["values"]])


def _sine(p):
    offset, amplitude = p["offset"], p["amplitude"]
    omega, phase = 2.0 * math.pi * p["frequency_hz"], math.radians(p["phase_deg"])
    return lambda t: offset + amplitude * math.sin(omega * t + phase)


def _ramp(p):
    start, stop, initial, slope = p["start_time"], p["stop_time"], p["initial"], p["slope"]

    def signal(t):
        held = start if start > t else t  # max(t, start), min(., stop) as Python's max/min (ties: the first)
        held = stop if stop < held else held
        return initial + slope * (held - start)

    return signal


def _cone(p):
    phi0, gamma0 = math.radians(p["phi0_deg"]), math.radians(p["gamma0_deg"])
    half, period, phase, ramp = math.radians(p["half_angle_deg"]), p["period"], math.radians(p["phase_deg"]), \
        p["ramp_time"]
    gamma_channel, deviation = p["channel"] == 2, bool(p["deviation"])
    d0 = (math.sin(gamma0) * math.cos(phi0), math.sin(gamma0) * math.sin(phi0), math.cos(gamma0))
    e_gamma = (math.cos(gamma0) * math.cos(phi0), math.cos(gamma0) * math.sin(phi0), -math.sin(gamma0))
    e_phi = (-math.sin(phi0), math.cos(phi0), 0.0)

    cos, sin, atan2, acos, pi = math.cos, math.sin, math.atan2, math.acos, math.pi
    cos_half, sin_half = cos(half), sin(half)  # cos(psi), sin(psi) once psi = half: the same doubles

    def signal(t):
        if ramp > 0.0:
            psi = t / ramp
            psi = 0.0 if 0.0 > psi else psi  # min(max(t / ramp, 0), 1) as Python's max/min
            psi = half * (1.0 if 1.0 < psi else psi)
        else:
            psi = half
        if psi == half:
            cos_psi, sin_psi = cos_half, sin_half
        else:
            cos_psi, sin_psi = cos(psi), sin(psi)
        theta = 2.0 * pi * t / period + phase
        c, s = cos(theta), sin(theta)
        if gamma_channel:
            dz = cos_psi * d0[2] + sin_psi * (c * e_gamma[2] + s * e_phi[2])
            gamma = acos(-1.0 if -1.0 > dz else 1.0 if 1.0 < dz else dz)
            return gamma - gamma0 if deviation else gamma
        dx = cos_psi * d0[0] + sin_psi * (c * e_gamma[0] + s * e_phi[0])
        dy = cos_psi * d0[1] + sin_psi * (c * e_gamma[1] + s * e_phi[1])
        phi = atan2(dy, dx)
        phi = phi0 + (phi - phi0 + pi) % (2.0 * pi) - pi  # the branch nearest phi0
        return phi - phi0 if deviation else phi

    return signal


def _csv(p):
    """Linear interpolation as numpy.interp computes it (the first/last value held outside)."""
    times, values = p["times"], p["values"]
    slopes = [(values[i + 1] - values[i]) / (times[i + 1] - times[i]) for i in range(len(times) - 1)]
    first, last = times[0], times[-1]

    def signal(t):
        if t <= first:
            return values[0]
        if not t < last:  # also a NaN t, as in C
            return values[-1]
        j = bisect.bisect_right(times, t) - 1
        if times[j] == t:
            return values[j]
        return slopes[j] * (t - times[j]) + values[j]

    return signal


_FORMULAS = {"constant": _constant, "step": _step, "multistep": _multistep, "sine": _sine, "ramp": _ramp, "cone": _cone, "csv": _csv}


def compile_signal(p: dict):
    """``signal(t) -> float`` of the typed parameters ``p`` (checked first: `check_parameters`)."""
    return _FORMULAS[check_parameters(p)](p)
