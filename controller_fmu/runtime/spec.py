"""Load and validate a controller spec (the JSON of docs/interfaces.md), standard library only.

A spec is continuous-time, SISO per channel, u = K(s) e with e = r − y. Validation is complete and
strict, so a controller FMU either starts with a well-formed controller or refuses with a message
that names the spec (its name and file), the channel, the field or matrix, and what was expected
against what was found — in the manner of python-control's ``_ssmatrix``.
"""
from __future__ import annotations

import cmath
import json
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from .linalg import LinalgError, solve

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MAX_MAGNITUDE",
    "KINDS",
    "CHANNEL_NAMES",
    "PID_GAINS",
    "SpecError",
    "PidGains",
    "ChannelSpec",
    "ControllerSpec",
    "validate_spec",
    "parse_spec",
    "load_spec",
    "pid_frequency_response",
    "state_space_frequency_response",
]

FORMAT = "eyecosim-controller"
FORMAT_VERSION = 1
KINDS = ("lti", "pid")
# Channel 1 is φ, channel 2 is γ (docs/interfaces.md); the controller FMUs expect exactly these.
CHANNEL_NAMES = ("phi", "gamma")

_TOP_FIELDS = ("format", "format_version", "name", "kind", "method", "preset", "channels", "design",
               "package_version", "created")
_TEXT_FIELDS = ("method", "preset", "package_version", "created")
# Optional top-level fields: the sample time [s] the controller was designed for (every mode of an
# LTI channel below the Nyquist frequency pi/sample_time; the FMU still runs at the host's step).
_OPTIONAL_FIELDS = ("sample_time",)
_MATRICES = ("A", "B", "C", "D")
PID_GAINS = ("kp", "ki", "kd", "tf")  # the fields of `PidGains` a kind-pid channel must have
_LIMITS = ("u_min", "u_max")
# Frequencies [rad/s] at which a PID channel's A, B, C, D must reproduce its gains, and the tolerance.
_PID_CHECK_FREQUENCIES = (1e-3, 0.37, 3.7, 37.0, 370.0, 3.7e3, 3.7e4, 1e6)
_PID_CHECK_RTOL = 1e-8

# The largest magnitude of a spec number: 1e90 above the largest entry a synthesis gives here (~1e10, a
# balanced realization with a pole near 6e8 rad/s), and small enough that the runtime's products of two
# or three entries (matrix powers in the exponential, C (jωI − A)⁻¹ B) cannot overflow a double (1.8e308).
MAX_MAGNITUDE = 1e100

Matrix = tuple[tuple[float, ...], ...]


class SpecError(ValueError):
    """A controller spec is malformed; the message names the spec, the field and expected vs actual."""


@dataclass(frozen=True)
class PidGains:
    """A parallel PID K(s) = kp + ki/s + kd s/(tf s + 1) with optional output limits (anti-windup):
    the fields of a kind-pid channel (docs/interfaces.md), and the one PID-gains type of controller_fmu
    (specs, runtime, FMUs, design, tuning)."""

    kp: float
    ki: float
    kd: float
    tf: float
    u_min: float | None = None
    u_max: float | None = None

    def frequency_response(self, omega: float) -> complex:
        """K(jω) (ω > 0)."""
        return pid_frequency_response(self.kp, self.ki, self.kd, self.tf, omega)


@dataclass(frozen=True)
class ChannelSpec:
    """One validated SISO channel: continuous-time (A, B, C, D), the PID if kind is pid, limits.

    Shapes: A n×n, B n×1, C 1×n, D 1×1 (n = 0 for a static gain: A = B = (), C = ((),)). ``pid`` holds
    the channel's gains and the same limits as ``u_min``/``u_max`` (which apply to both kinds).
    """

    name: str
    a: Matrix
    b: Matrix
    c: Matrix
    d: Matrix
    pid: PidGains | None = None
    u_min: float | None = None
    u_max: float | None = None

    @property
    def order(self) -> int:
        """The number of states n."""
        return len(self.a)


@dataclass(frozen=True)
class ControllerSpec:
    """A validated controller spec. ``source`` is the file it came from (None if from memory)."""

    name: str
    kind: str
    method: str
    preset: str
    channels: tuple[ChannelSpec, ...]
    design: Mapping[str, Any] = field(default_factory=dict)
    package_version: str = ""
    created: str = ""
    source: str | None = None
    sample_time: float | None = None


class _Context:
    """Builds the message prefix: controller spec 'Name' (file), channel i 'phi': ..."""

    def __init__(self, source: str | None) -> None:
        self.source = source
        self.name: str | None = None
        self.channel: str | None = None

    def error(self, message: str) -> SpecError:
        parts = "controller spec"
        if self.name is not None:
            parts += f" {self.name!r}"
        if self.source is not None:
            parts += f" ({self.source})"
        if self.channel is not None:
            parts += f", {self.channel}"
        return SpecError(f"{parts}: {message}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _describe(value: Any) -> str:
    """A short description of a JSON value for messages: its type and, if short, its text."""
    kind = {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null",
            int: "an integer", float: "a number"}.get(type(value), type(value).__name__)
    text = repr(value)
    return f"{kind} {text}" if len(text) <= 40 else kind


def _number(value: Any, what: str, ctx: _Context) -> float:
    if not _is_number(value):
        raise ctx.error(f"{what} is {_describe(value)}; expected a number")
    number = float(value)
    if not math.isfinite(number):
        raise ctx.error(f"{what} is {number}; expected a finite number")
    if abs(number) > MAX_MAGNITUDE:
        raise ctx.error(f"{what} is {number:g}; expected a magnitude ≤ {MAX_MAGNITUDE:g}")
    return number


def _matrix(value: Any, label: str, ctx: _Context) -> Matrix:
    """A JSON list of rows of finite numbers as a tuple of tuples; ragged rows are rejected."""
    if not isinstance(value, list):
        raise ctx.error(f"matrix {label} is {_describe(value)}; expected a list of rows")
    rows = []
    for i, row in enumerate(value):
        if not isinstance(row, list):
            raise ctx.error(f"matrix {label} row {i} is {_describe(row)}; expected a list of numbers")
        if len(row) != len(value[0]):
            raise ctx.error(f"matrix {label} row {i} has {len(row)} entries; expected {len(value[0])} "
                            f"(as row 0)")
        entries = []
        for j, entry in enumerate(row):
            if not _is_number(entry):
                raise ctx.error(f"matrix {label} entry [{i}][{j}] is {_describe(entry)}; expected a number")
            number = float(entry)
            if not math.isfinite(number):
                raise ctx.error(f"matrix {label} entry [{i}][{j}] is {number}; expected a finite number")
            if abs(number) > MAX_MAGNITUDE:
                raise ctx.error(f"matrix {label} entry [{i}][{j}] is {number:g}; expected a magnitude ≤ "
                                f"{MAX_MAGNITUDE:g} (products of entries would overflow)")
            entries.append(number)
        rows.append(tuple(entries))
    return tuple(rows)


def _columns(mat: Matrix) -> int:
    return len(mat[0]) if mat else 0


def _state_space(channel: Mapping[str, Any], ctx: _Context) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """A, B, C, D of one channel with their SISO shapes checked against the order n of A."""
    a, b, c, d = (_matrix(channel[label], label, ctx) for label in _MATRICES)
    n = len(a)
    if _columns(a) != n:
        raise ctx.error(f"matrix A is {n}×{_columns(a)}; expected a square matrix (n×n)")
    if len(b) != n:
        raise ctx.error(f"matrix B has {len(b)} rows; expected {n} (the order of A)")
    if n and _columns(b) != 1:
        raise ctx.error(f"matrix B has {_columns(b)} columns; expected 1 (SISO: one input e)")
    if n == 0 and c in ((), ((),)):
        c = ((),)
    if len(c) != 1:
        raise ctx.error(f"matrix C has {len(c)} rows; expected 1 (SISO: one output u)")
    if _columns(c) != n:
        raise ctx.error(f"matrix C has {_columns(c)} columns; expected {n} (the order of A)")
    if len(d) != 1 or _columns(d) != 1:
        raise ctx.error(f"matrix D is {len(d)}×{_columns(d)}; expected 1×1 (SISO: one input, one output)")
    return a, b, c, d


def state_space_frequency_response(a: Matrix, b: Matrix, c: Matrix, d: Matrix, omega: float) -> complex:
    """C (jω I − A)⁻¹ B + D of a SISO state space, in plain Python (complex Gaussian elimination)."""
    n = len(a)
    value = complex(d[0][0])
    if n == 0:
        return value
    s = 1j * omega
    resolvent = [[(s if i == j else 0.0) - a[i][j] for j in range(n)] for i in range(n)]
    x = solve(resolvent, [[b[i][0]] for i in range(n)])
    return value + sum(c[0][i] * x[i][0] for i in range(n))


def pid_frequency_response(kp: float, ki: float, kd: float, tf: float, omega: float) -> complex:
    """kp + ki/s + kd s/(tf s + 1) at s = jω (ω > 0)."""
    s = 1j * omega
    return kp + ki / s + kd * s / (tf * s + 1.0)


def _pid(channel: Mapping[str, Any], ctx: _Context) -> dict[str, float]:
    """The four gains of a kind-pid channel, checked (kp, ki, kd >= 0, tf > 0)."""
    gains = {}
    for gain in ("kp", "ki", "kd"):
        value = _number(channel[gain], f"PID gain {gain}", ctx)
        if value < 0:
            raise ctx.error(f"PID gain {gain} is {value!r}; expected a finite number ≥ 0")
        gains[gain] = value
    tf = _number(channel["tf"], "PID derivative filter time constant tf", ctx)
    if tf <= 0:
        raise ctx.error(f"PID derivative filter time constant tf is {tf!r}; expected a finite number > 0")
    gains["tf"] = tf
    return gains


def _check_pid_matches(abcd: tuple[Matrix, Matrix, Matrix, Matrix], gains: Mapping[str, float],
                       ctx: _Context) -> None:
    """The A, B, C, D of a PID channel must be the same controller as its gains."""
    for omega in _PID_CHECK_FREQUENCIES:
        expected = pid_frequency_response(gains["kp"], gains["ki"], gains["kd"], gains["tf"], omega)
        try:
            actual = state_space_frequency_response(*abcd, omega)
        except LinalgError:
            actual = complex("inf")  # a pole exactly at jω: cannot be the PID (its only pole there is 0)
        if not cmath.isfinite(actual) or abs(actual - expected) > _PID_CHECK_RTOL * abs(expected) + 1e-300:
            raise ctx.error(
                "A, B, C, D are not the controller kp + ki/s + kd s/(tf s + 1) of the channel's gains: "
                f"at ω = {omega:g} rad/s the state space gives {actual:.6g}, the gains give {expected:.6g}")


def _limits(channel: Mapping[str, Any], ctx: _Context) -> tuple[float | None, float | None]:
    u_min = _number(channel["u_min"], "output limit u_min", ctx) if "u_min" in channel else None
    u_max = _number(channel["u_max"], "output limit u_max", ctx) if "u_max" in channel else None
    if u_min is not None and u_max is not None and not u_min <= u_max:
        raise ctx.error(f"output limits u_min = {u_min!r} > u_max = {u_max!r}; expected u_min ≤ u_max")
    return u_min, u_max


def _channel(value: Any, index: int, kind: str, ctx: _Context) -> ChannelSpec:
    ctx.channel = f"channel {index}"
    if not isinstance(value, dict):
        raise ctx.error(f"is {_describe(value)}; expected an object with fields name, A, B, C, D")
    name = value.get("name")
    if not isinstance(name, str) or not name:
        raise ctx.error(f"field 'name' is {_describe(name)}; expected a non-empty string")
    ctx.channel = f"channel {index} {name!r}"
    allowed = ("name",) + _MATRICES + _LIMITS + (PID_GAINS if kind == "pid" else ())
    required = ("name",) + _MATRICES + (PID_GAINS if kind == "pid" else ())
    for key in value:
        if key not in allowed:
            hint = " (PID gains belong to kind 'pid')" if key in PID_GAINS else ""
            raise ctx.error(f"unknown field {key!r}{hint}; expected fields {', '.join(allowed)}")
    for key in required:
        if key not in value:
            raise ctx.error(f"missing field {key!r}")
    abcd = _state_space(value, ctx)
    u_min, u_max = _limits(value, ctx)
    pid = None
    if kind == "pid":
        gains = _pid(value, ctx)
        _check_pid_matches(abcd, gains, ctx)
        pid = PidGains(**gains, u_min=u_min, u_max=u_max)
    ctx.channel = None
    return ChannelSpec(name, *abcd, pid=pid, u_min=u_min, u_max=u_max)


def _sample_time(data: Mapping[str, Any], ctx: _Context) -> float | None:
    """The optional design sample time [s]: a finite number > 0, or None when the field is absent."""
    if "sample_time" not in data:
        return None
    value = _number(data["sample_time"], "field 'sample_time'", ctx)
    if value <= 0:
        raise ctx.error(f"field 'sample_time' is {value!r}; expected a finite number > 0 (seconds)")
    return value


def _channel_list(names: Sequence[str]) -> str:
    return ", ".join(repr(name) for name in names) if names else "none"


def validate_spec(data: Any, source: str | None = None,
                  channel_names: Sequence[str] | None = CHANNEL_NAMES) -> ControllerSpec:
    """Check a parsed spec (the JSON object as Python data) and return it as a ControllerSpec.

    ``source`` names the file in messages. ``channel_names`` are the channel names required, in
    order (default φ then γ, what the controller FMUs need); None accepts any non-empty set of
    uniquely named channels. Raises SpecError on the first problem found.
    """
    ctx = _Context(source)
    if not isinstance(data, dict):
        raise ctx.error(f"top level is {_describe(data)}; expected a JSON object")
    name = data.get("name")
    if isinstance(name, str) and name:
        ctx.name = name
    if data.get("format") != FORMAT:
        raise ctx.error(f"field 'format' is {_describe(data.get('format'))}; expected {FORMAT!r}")
    version = data.get("format_version")
    if not (isinstance(version, int) and not isinstance(version, bool)) or version != FORMAT_VERSION:
        raise ctx.error(f"unsupported format_version {version!r}; expected {FORMAT_VERSION} "
                        f"(this reader knows version {FORMAT_VERSION} only)")
    for key in data:
        if key not in _TOP_FIELDS + _OPTIONAL_FIELDS:
            raise ctx.error(f"unknown field {key!r}; expected fields {', '.join(_TOP_FIELDS + _OPTIONAL_FIELDS)}")
    for key in _TOP_FIELDS:
        if key not in data:
            raise ctx.error(f"missing field {key!r}")
    if ctx.name is None:
        raise ctx.error(f"field 'name' is {_describe(name)}; expected a non-empty string")
    kind = data["kind"]
    if kind not in KINDS:
        raise ctx.error(f"field 'kind' is {_describe(kind)}; expected one of {', '.join(map(repr, KINDS))}")
    for key in _TEXT_FIELDS:
        if not isinstance(data[key], str):
            raise ctx.error(f"field {key!r} is {_describe(data[key])}; expected a string")
    if not isinstance(data["design"], dict):
        raise ctx.error(f"field 'design' is {_describe(data['design'])}; expected an object")
    raw_channels = data["channels"]
    if not isinstance(raw_channels, list) or not raw_channels:
        raise ctx.error(f"field 'channels' is {_describe(raw_channels)}; expected a non-empty list of channels")
    channels = tuple(_channel(raw, index, kind, ctx) for index, raw in enumerate(raw_channels, start=1))
    found = [channel.name for channel in channels]
    duplicates = sorted({n for n in found if found.count(n) > 1})
    if duplicates:
        raise ctx.error(f"channel names {_channel_list(duplicates)} occur more than once; expected unique names")
    if channel_names is not None and tuple(found) != tuple(channel_names):
        missing = [n for n in channel_names if n not in found]
        if missing:
            index = list(channel_names).index(missing[0]) + 1
            raise ctx.error(f"channel {index} {missing[0]!r} is missing; expected channels "
                            f"{_channel_list(channel_names)} in this order, found {_channel_list(found)}")
        raise ctx.error(f"channels are {_channel_list(found)}; expected {_channel_list(channel_names)} "
                        f"in this order")
    return ControllerSpec(name=name, kind=kind, method=data["method"], preset=data["preset"],
                          channels=channels, design=data["design"], package_version=data["package_version"],
                          created=data["created"], source=source, sample_time=_sample_time(data, ctx))


def parse_spec(text: str, source: str | None = None,
               channel_names: Sequence[str] | None = CHANNEL_NAMES) -> ControllerSpec:
    """Parse JSON text and validate it (see validate_spec)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        where = f" ({source})" if source else ""
        raise SpecError(f"controller spec{where}: not valid JSON: {exc.msg} at line {exc.lineno} "
                        f"column {exc.colno}") from exc
    return validate_spec(data, source=source, channel_names=channel_names)


def load_spec(path: str, channel_names: Sequence[str] | None = CHANNEL_NAMES) -> ControllerSpec:
    """Read, parse and validate the spec file at ``path`` (see validate_spec)."""
    source = str(path)
    try:
        with open(source, encoding="utf-8") as handle:
            text = handle.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"controller spec ({source}): cannot read the file: {exc}") from exc
    return parse_spec(text, source=source, channel_names=channel_names)
