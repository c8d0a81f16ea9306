"""Stdlib-only evaluation of the reference kinds of `orchestrator.cosim.references` (shipped in Reference.fmu).

Takes the *normalized* parameters (`orchestrator.cosim.references.validate_params` output: defaults filled
in, csv tables read into ``times``/``values``) and returns ``signal(t) -> float`` computing the same
formula as `orchestrator.cosim.signals.make_signal` with `math` instead of numpy. Runs inside the FMU,
so it imports nothing but the standard library.
"""
import bisect
import math

__all__ = ["RuntimeSignalError", "RUNTIME_KINDS", "runtime_signal"]


class RuntimeSignalError(ValueError):
    """The signal description handed to the FMU cannot be evaluated; names the kind and parameter."""


def _constant(p):
    value = float(p["value"])
    return lambda t: value


def _step(p):
    time, initial, after = float(p["time"]), float(p["initial"]), float(p["initial"]) + float(p["amplitude"])
    return lambda t: after if t >= time else initial


def _multistep(p):
    times = [float(v) for v in p["times"]]
    levels = [float(p["initial"])] + [float(v) for v in p["values"]]
    return lambda t: levels[bisect.bisect_right(times, t)]


def _sine(p):
    offset, amplitude = float(p["offset"]), float(p["amplitude"])
    omega, phase = 2.0 * math.pi * float(p["frequency_hz"]), math.radians(float(p["phase_deg"]))
    return lambda t: offset + amplitude * math.sin(omega * t + phase)


def _ramp(p):
    start, initial, slope = float(p["start_time"]), float(p["initial"]), float(p["slope"])
    end = float(p["stop_time"]) if "stop_time" in p else math.inf
    return lambda t: initial + slope * (min(max(t, start), end) - start)


def _tool_axis(phi, gamma):
    return (math.sin(gamma) * math.cos(phi), math.sin(gamma) * math.sin(phi), math.cos(gamma))


def _cone(p):
    phi0, gamma0 = math.radians(float(p["phi0_deg"])), math.radians(float(p["gamma0_deg"]))
    half, period = math.radians(float(p["half_angle_deg"])), float(p["period"])
    phase, ramp = math.radians(float(p["phase_deg"])), float(p["ramp_time"])
    channel, deviation = p["channel"], bool(p["deviation"])
    d0 = _tool_axis(phi0, gamma0)
    e_gamma = (math.cos(gamma0) * math.cos(phi0), math.cos(gamma0) * math.sin(phi0), -math.sin(gamma0))
    e_phi = (-math.sin(phi0), math.cos(phi0), 0.0)

    def signal(t):
        psi = half * min(max(t / ramp, 0.0), 1.0) if ramp > 0 else half
        theta = 2.0 * math.pi * t / period + phase
        c, s = math.cos(theta), math.sin(theta)
        radial = [c * e_gamma[i] + s * e_phi[i] for i in range(3)]
        d = [math.cos(psi) * d0[i] + math.sin(psi) * radial[i] for i in range(3)]
        if channel == "gamma":
            gamma = math.acos(min(max(d[2], -1.0), 1.0))
            return gamma - gamma0 if deviation else gamma
        phi = math.atan2(d[1], d[0])
        phi = phi0 + (phi - phi0 + math.pi) % (2.0 * math.pi) - math.pi  # the branch nearest phi0
        return phi - phi0 if deviation else phi

    return signal


def _table(p):
    times = [float(v) for v in p["times"]]
    values = [float(v) for v in p["values"]]
    if len(times) != len(values) or not times:
        raise RuntimeSignalError(f"reference kind 'csv': {len(times)} times but {len(values)} values")

    def signal(t):
        if t <= times[0]:
            return values[0]
        if t >= times[-1]:
            return values[-1]
        i = bisect.bisect_right(times, t) - 1
        weight = (t - times[i]) / (times[i + 1] - times[i])
        return values[i] + weight * (values[i + 1] - values[i])

    return signal


RUNTIME_KINDS = {
    "constant": _constant, "step": _step, "multistep": _multistep, "sine": _sine,
    "ramp": _ramp, "cone": _cone, "csv": _table,
}


def runtime_signal(kind, params):
    """``signal(t) -> float`` of a reference ``kind`` with normalized ``params``."""
    if kind not in RUNTIME_KINDS:
        raise RuntimeSignalError(f"unknown reference kind {kind!r}; expected one of {', '.join(RUNTIME_KINDS)}")
    try:
        return RUNTIME_KINDS[kind](params)
    except KeyError as exc:
        raise RuntimeSignalError(f"reference kind {kind!r}: parameter {exc.args[0]!r} is missing") from None
    except (TypeError, ValueError) as exc:
        raise RuntimeSignalError(f"reference kind {kind!r}: {exc}") from None
