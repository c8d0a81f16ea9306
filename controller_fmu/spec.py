"""Write and read controller specs on the design side (numpy / python-control allowed).

`write_spec` turns per-channel SISO `control.StateSpace` / `control.TransferFunction` objects (kind
``lti``) or PID gains (kind ``pid``) into the JSON of docs/interfaces.md. The output is deterministic:
sorted keys, floats written by Python's ``repr`` (shortest round-trip text), so two identical
designs give byte-identical files except for ``created``. The data is validated by the runtime
validator (`controller_fmu.runtime.spec`, the code the FMUs run) before it is written, and written
atomically (temporary file in the same folder, then rename), so a spec on disk is always complete
and loadable. `read_spec` returns the validated JSON and one `control.StateSpace` per channel.
"""
from __future__ import annotations

import json
import math
import os
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping, Sequence, Union

import control
import numpy as np

from .runtime.pid import pid_state_space
from .runtime.spec import CHANNEL_NAMES, FORMAT, FORMAT_VERSION, KINDS, PID_GAINS, PidGains, SpecError, validate_spec

__all__ = ["SpecError", "PidGains", "write_spec", "read_spec", "spec_to_json"]

System = Union[control.StateSpace, control.TransferFunction]


def _prefix(name: str, path: str | None, channel: str | None = None) -> str:
    text = f"controller spec {name!r}" + (f" ({path})" if path else "")
    return text + (f", channel {channel}" if channel else "")


def _float(value: Any) -> float:
    """A Python float (numpy scalars included), so json writes it with float.__repr__."""
    return float(value)


def _matrix_rows(mat: Any) -> list[list[float]]:
    return [[_float(x) for x in row] for row in np.asarray(mat, dtype=float)]


def _lti_channel(system: Any, where: str) -> dict[str, Any]:
    """A, B, C, D of one continuous-time SISO system as JSON rows."""
    if isinstance(system, control.TransferFunction):
        system_ss = control.tf2ss(system)
    elif isinstance(system, control.StateSpace):
        system_ss = system
    else:
        raise SpecError(f"{where}: system is {type(system).__name__}; expected a control.StateSpace or "
                        f"control.TransferFunction (kind 'lti')")
    if system.ninputs != 1 or system.noutputs != 1:
        raise SpecError(f"{where}: system has {system.ninputs} inputs and {system.noutputs} outputs; "
                        f"expected 1 and 1 (each channel is SISO)")
    if system.dt not in (0, None):
        raise SpecError(f"{where}: system is discrete-time (dt = {system.dt!r}); expected continuous-time "
                        f"(dt = 0)")
    n = system_ss.nstates
    a = _matrix_rows(system_ss.A) if n else []
    b = _matrix_rows(system_ss.B) if n else []
    c = _matrix_rows(system_ss.C) if n else []
    d = _matrix_rows(np.asarray(system_ss.D).reshape(1, 1))
    return {"A": a, "B": b, "C": c, "D": d}


def _pid_channel(gains: Any, where: str) -> dict[str, Any]:
    """Gains, limits and the equivalent minimal state space of one PID channel."""
    if isinstance(gains, Mapping):
        unknown = sorted(set(gains) - {*PID_GAINS, "u_min", "u_max"})
        if unknown:
            raise SpecError(f"{where}: unknown PID fields {unknown}; expected kp, ki, kd, tf, u_min, u_max")
        missing = [key for key in PID_GAINS if key not in gains]
        if missing:
            raise SpecError(f"{where}: missing PID gains {missing}")
        gains = PidGains(**gains)
    if not isinstance(gains, PidGains):
        raise SpecError(f"{where}: PID channel is {type(gains).__name__}; expected PidGains or a mapping "
                        f"with kp, ki, kd, tf (kind 'pid')")
    values = {key: _float(getattr(gains, key)) for key in PID_GAINS}
    try:
        a, b, c, d = pid_state_space(**values)
    except ValueError as exc:
        raise SpecError(f"{where}: {exc}") from exc
    channel: dict[str, Any] = {"A": a, "B": b, "C": c, "D": d, **values}
    for key in ("u_min", "u_max"):
        if getattr(gains, key) is not None:
            channel[key] = _float(getattr(gains, key))
    return channel


def _channel_items(channels: Any) -> list[tuple[str, Any]]:
    if isinstance(channels, Mapping):
        return list(channels.items())
    items = list(channels)
    for item in items:
        if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)):
            raise SpecError(f"channels: item {item!r}; expected (name, system) pairs or a mapping name -> system")
    return items


def _plain(value: Any, where: str) -> Any:
    """Design metadata as plain JSON data: numpy arrays/scalars to lists/floats, tuples to lists."""
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise SpecError(f"{where}: key {key!r} is {type(key).__name__}; expected a string")
            out[key] = _plain(item, f"{where}[{key!r}]")
        return out
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), where)
    if isinstance(value, (list, tuple)):
        return [_plain(item, f"{where}[{i}]") for i, item in enumerate(value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        if not math.isfinite(number):
            raise SpecError(f"{where} is {number}; expected a finite number (JSON has no inf/NaN: store "
                            f"it as a string or null)")
        return number
    if isinstance(value, complex):
        raise SpecError(f"{where} is complex {value!r}; expected a real number (store real and imag)")
    if value is None or isinstance(value, str):
        return value
    raise SpecError(f"{where} is {type(value).__name__}; expected JSON data (dict, list, str, number, "
                    f"bool, None)")


def _dumps(value: Any, indent: str = "") -> str:
    """Deterministic JSON: sorted keys, one key per line, a list of numbers (a matrix row) on one line.

    Numbers are written by json (float.__repr__: shortest text that reads back to the same float).
    """
    inner = indent + "  "
    if isinstance(value, dict):
        if not value:
            return "{}"
        items = [f"{inner}{json.dumps(key, ensure_ascii=False)}: {_dumps(value[key], inner)}"
                 for key in sorted(value)]
        return "{\n" + ",\n".join(items) + "\n" + indent + "}"
    if isinstance(value, list):
        if all(not isinstance(item, (dict, list)) for item in value):
            return "[" + ", ".join(json.dumps(item, allow_nan=False, ensure_ascii=False) for item in value) + "]"
        return "[\n" + ",\n".join(inner + _dumps(item, inner) for item in value) + "\n" + indent + "]"
    return json.dumps(value, allow_nan=False, ensure_ascii=False)


def _package_version() -> str:
    try:
        return metadata.version("eyecosim")
    except metadata.PackageNotFoundError:
        return "unknown"


def spec_to_json(name: str, kind: str, channels: Any, method: str, preset: str,
                 design: Mapping[str, Any] | None = None, *, created: str | None = None,
                 limits: Mapping[str, tuple[float | None, float | None]] | None = None,
                 channel_names: Sequence[str] | None = CHANNEL_NAMES, path: str | None = None,
                 sample_time: float | None = None) -> str:
    """The JSON text write_spec would write (validated by the runtime validator); see write_spec."""
    if kind not in KINDS:
        raise SpecError(f"{_prefix(name, path)}: kind is {kind!r}; expected one of {', '.join(map(repr, KINDS))}")
    entries = []
    items = _channel_items(channels)
    for index, (channel_name, system) in enumerate(items, start=1):
        where = _prefix(name, path, f"{index} {channel_name!r}")
        body = _lti_channel(system, where) if kind == "lti" else _pid_channel(system, where)
        if limits and channel_name in limits:
            if kind == "pid" and ("u_min" in body or "u_max" in body):
                raise SpecError(f"{where}: limits given both in the PID gains and in `limits`; expected one")
            u_min, u_max = limits[channel_name]
            if u_min is not None:
                body["u_min"] = _float(u_min)
            if u_max is not None:
                body["u_max"] = _float(u_max)
        entries.append({"name": channel_name, **body})
    if limits:
        unknown = sorted(set(limits) - {channel_name for channel_name, _ in items})
        if unknown:
            raise SpecError(f"{_prefix(name, path)}: limits for unknown channels {unknown}")
    if created is None:
        created = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    data = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "name": name,
        "kind": kind,
        "method": method,
        "preset": preset,
        "channels": entries,
        "design": _plain(design if design is not None else {}, "design"),
        "package_version": _package_version(),
        "created": created,
    }
    if sample_time is not None:
        data["sample_time"] = _float(sample_time)
    text = _dumps(data) + "\n"
    # Validate exactly what will be on disk, with the code the FMUs run.
    validate_spec(json.loads(text), source=path, channel_names=channel_names)
    return text


def write_spec(path: str | os.PathLike[str], name: str, kind: str, channels: Any, method: str, preset: str,
               design: Mapping[str, Any] | None = None, *, created: str | None = None,
               limits: Mapping[str, tuple[float | None, float | None]] | None = None,
               channel_names: Sequence[str] | None = CHANNEL_NAMES, sample_time: float | None = None) -> Path:
    """Validate and atomically write a controller spec; returns the path written.

    ``channels``: a mapping (or sequence of pairs) channel name -> SISO continuous-time
    `control.StateSpace` / `control.TransferFunction` (kind ``lti``; a TransferFunction is
    realized with `control.tf2ss`), or -> `PidGains` / mapping with kp, ki, kd, tf[, u_min, u_max]
    (kind ``pid``; A, B, C, D are then its minimal state space). ``limits`` optionally maps a
    channel name to (u_min, u_max) output limits (anti-windup). ``design`` is free JSON metadata
    (numpy values are converted; non-finite numbers are refused). ``created`` defaults to now (UTC,
    to the second); it is the only field that changes between identical runs. ``sample_time`` [s], if
    given, is written as the top-level field ``sample_time``: the sample time the controller was
    designed for (its modes all below pi/sample_time).
    """
    target = Path(path)
    text = spec_to_json(name, kind, channels, method, preset, design, created=created, limits=limits,
                        channel_names=channel_names, path=str(target), sample_time=sample_time)
    from fmibuild.atomic import write_text

    return write_text(target, text)  # atomically, with the user's umask


def read_spec(path: str | os.PathLike[str], channel_names: Sequence[str] | None = CHANNEL_NAMES
              ) -> tuple[dict[str, Any], list[control.StateSpace]]:
    """(the validated spec as a dict, one continuous-time `control.StateSpace` per channel)."""
    source = str(path)
    try:
        text = Path(source).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"controller spec ({source}): cannot read the file: {exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SpecError(f"controller spec ({source}): not valid JSON: {exc.msg} at line {exc.lineno} "
                        f"column {exc.colno}") from exc
    spec = validate_spec(data, source=source, channel_names=channel_names)
    systems = []
    for channel in spec.channels:
        n = channel.order
        a = np.array(channel.a, dtype=float).reshape(n, n)
        b = np.array(channel.b, dtype=float).reshape(n, 1)
        c = np.array(channel.c, dtype=float).reshape(1, n)
        d = np.array(channel.d, dtype=float).reshape(1, 1)
        systems.append(control.ss(a, b, c, d, dt=0))
    return data, systems
