"""Reference signals that drive FMU inputs, their kinds and parameters: each kind is validated once.

`validate_params(kind, params)` checks and normalizes a reference's parameters (defaults filled, a CSV
table read once into `FloatTable` columns); `orchestrator.cosim.signals.make_signal(reference)` turns
the normalized reference into its signal r(t) (`reference_formulas`, the code Reference.fmu runs).
Kinds and their parameters (angles in rad unless the name ends in ``_deg``):

========== ====================================================================================
constant   ``value`` (default 0)
step       ``amplitude`` (required), ``time`` (default 0), ``initial`` (default 0):
           r = initial for t < time, initial + amplitude for t >= time (a switch time s counts
           as reached at t >= s - 1e-9 max(1, |s|), `reference_formulas.reached`, so a step on
           the grid t0 + k h fires at its sample)
multistep  ``times`` (strictly increasing), ``values`` (same length), ``initial`` (default 0):
           r = initial before times[0], values[i] on [times[i], times[i+1])
sine       ``amplitude`` (required), ``frequency_hz`` (> 0, required), ``phase_deg`` (0),
           ``offset`` (0): r = offset + amplitude sin(2 pi f t + phase)
ramp       ``slope`` (required), ``start_time`` (0), ``stop_time`` (optional, > start_time),
           ``initial`` (0): r = initial + slope (min(t, stop_time) - start_time) after start_time
cone       ``channel`` ("phi" or "gamma"), ``half_angle_deg`` (> 0), ``period`` (> 0),
           ``phi0_deg`` (90), ``gamma0_deg`` (50), ``phase_deg`` (0), ``ramp_time`` (0),
           ``deviation`` (true): the tool axis sweeps a cone of the given half-angle about the
           operating direction d0 = d(phi0, gamma0), one turn per period; the half-angle grows
           linearly from 0 over ``ramp_time`` (0 = start on the cone). The output is phi or gamma
           of the tool axis, minus phi0/gamma0 when ``deviation`` (the plant's u/y convention).
csv        ``file`` (path), ``column`` (name), ``time_column`` ("time"); linear interpolation
           between rows, the first/last value held outside the table's time range. The table is
           read once at validation (streamed: only the two columns are kept, as float64) and kept
           in ``times``/``values`` as `FloatTable` columns.
========== ====================================================================================

"""
from __future__ import annotations

import csv
import difflib
import math
import tomllib
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from fmibuild.paths import datasheet_file

__all__ = [
    "SignalError",
    "CsvTableError",
    "KINDS",
    "validate_params",
    "read_csv_table",
    "FloatTable",
    "workspace_gamma_limit_deg",
]


class SignalError(ValueError):
    """A reference signal's parameters are invalid; the message names the parameter."""


class CsvTableError(SignalError):
    """A CSV trajectory cannot be used; the message names the file, row and column."""


_DATASHEET = datasheet_file()  # plant_fmu/data/diamond.toml as package data


def workspace_gamma_limit_deg() -> float:
    """alpha + beta of the data sheet: the tool's polar angle must stay below it (singular there)."""
    with _DATASHEET.open("rb") as handle:
        geometry = tomllib.load(handle)["geometry"]
    return float(geometry["proximal_arc_deg"]) + float(geometry["distal_arc_deg"])


# --------------------------------------------------------------------------------------------
# parameter checking


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _number(kind: str, params: Mapping[str, object], name: str, default: object = None,
            *, positive: bool = False) -> float:
    if name not in params:
        if default is None:
            raise SignalError(f"reference kind '{kind}': parameter '{name}' is required")
        return float(default)  # type: ignore[arg-type]
    value = params[name]
    if not _is_number(value):
        raise SignalError(
            f"reference kind '{kind}': parameter '{name}' must be a finite number; "
            f"got {value!r} ({type(value).__name__})")
    number = float(value)  # type: ignore[arg-type]  # _is_number: an int or float, not a bool
    if positive and number <= 0:
        raise SignalError(f"reference kind '{kind}': parameter '{name}' must be > 0; got {value!r}")
    return number


def _numbers(kind: str, params: Mapping[str, object], name: str) -> tuple[float, ...]:
    if name not in params:
        raise SignalError(f"reference kind '{kind}': parameter '{name}' is required")
    value = params[name]
    if not isinstance(value, (list, tuple)) or not value:
        raise SignalError(
            f"reference kind '{kind}': parameter '{name}' must be a non-empty list of numbers; "
            f"got {value!r}")
    for index, item in enumerate(value):
        if not _is_number(item):
            raise SignalError(
                f"reference kind '{kind}': parameter '{name}[{index}]' must be a finite number; "
                f"got {item!r} ({type(item).__name__})")
    return tuple(float(item) for item in value)


# Parameters each kind accepts (name -> description); used for validation and for documentation.
KINDS: dict[str, dict[str, str]] = {
    "constant": {"value": "the constant value (default 0)"},
    "step": {
        "amplitude": "height of the step (required)",
        "time": "time of the step [s] (default 0)",
        "initial": "value before the step (default 0)",
    },
    "multistep": {
        "times": "strictly increasing switching times [s] (required)",
        "values": "value from each switching time on, same length as times (required)",
        "initial": "value before the first switching time (default 0)",
    },
    "sine": {
        "amplitude": "amplitude (required)",
        "frequency_hz": "frequency [Hz] > 0 (required)",
        "phase_deg": "phase at t = 0 [deg] (default 0)",
        "offset": "constant added (default 0)",
    },
    "ramp": {
        "slope": "rate [unit/s] (required)",
        "start_time": "time the ramp starts [s] (default 0)",
        "stop_time": "time the ramp stops and holds [s] (optional, > start_time)",
        "initial": "value before the ramp (default 0)",
    },
    "cone": {
        "channel": "which coordinate of the tool axis: \"phi\" or \"gamma\" (required)",
        "half_angle_deg": "half-angle of the cone [deg] > 0 (required)",
        "period": "time of one turn [s] > 0 (required)",
        "phi0_deg": "azimuth of the cone's axis [deg] (default 90)",
        "gamma0_deg": "polar angle of the cone's axis [deg] (default 50)",
        "phase_deg": "angle on the cone at t = 0 [deg] (default 0: toward larger gamma)",
        "ramp_time": "half-angle grows linearly from 0 over this time [s] (default 0)",
        "deviation": "subtract phi0/gamma0 (the plant's u/y convention) (default true)",
    },
    "csv": {
        "file": "path of the CSV table (required; relative to the scenario file in a scenario)",
        "column": "name of the column to follow (required)",
        "time_column": "name of the time column (default \"time\")",
        "times": "filled in from the file when read",
        "values": "filled in from the file when read",
    },
}


def validate_params(kind: str, params: Mapping[str, object],
                    base_dir: str | Path | None = None) -> dict[str, object]:
    """Check ``params`` for ``kind`` and return them normalized (defaults filled in, floats).

    For ``csv`` the table is read here (relative paths against ``base_dir``), so a run carries its
    data and never reads the file again.
    """
    if kind not in KINDS:
        raise SignalError(f"unknown reference kind {kind!r}; expected one of {', '.join(KINDS)}")
    unknown = [name for name in params if name not in KINDS[kind]]
    if unknown:
        close = difflib.get_close_matches(unknown[0], list(KINDS[kind]), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise SignalError(
            f"reference kind '{kind}': unknown parameter '{unknown[0]}'{hint}; "
            f"expected one of {', '.join(KINDS[kind])}")
    p = params
    if kind == "constant":
        return {"value": _number(kind, p, "value", 0.0)}
    if kind == "step":
        return {"amplitude": _number(kind, p, "amplitude"), "time": _number(kind, p, "time", 0.0),
                "initial": _number(kind, p, "initial", 0.0)}
    if kind == "multistep":
        times, values = _numbers(kind, p, "times"), _numbers(kind, p, "values")
        if len(times) != len(values):
            raise SignalError(
                f"reference kind 'multistep': 'values' has {len(values)} entries; expected "
                f"{len(times)} (the length of 'times')")
        for index in range(1, len(times)):
            if not times[index] > times[index - 1]:
                raise SignalError(
                    f"reference kind 'multistep': 'times' must be strictly increasing; "
                    f"times[{index}] = {times[index]!r} after times[{index - 1}] = {times[index - 1]!r}")
        return {"times": times, "values": values, "initial": _number(kind, p, "initial", 0.0)}
    if kind == "sine":
        return {"amplitude": _number(kind, p, "amplitude"),
                "frequency_hz": _number(kind, p, "frequency_hz", positive=True),
                "phase_deg": _number(kind, p, "phase_deg", 0.0),
                "offset": _number(kind, p, "offset", 0.0)}
    if kind == "ramp":
        start = _number(kind, p, "start_time", 0.0)
        out: dict[str, object] = {"slope": _number(kind, p, "slope"), "start_time": start,
                                  "initial": _number(kind, p, "initial", 0.0)}
        if "stop_time" in p:
            stop = _number(kind, p, "stop_time")
            if not stop > start:
                raise SignalError(
                    f"reference kind 'ramp': 'stop_time' must be > start_time ({start!r}); got {stop!r}")
            out["stop_time"] = stop
        return out
    if kind == "cone":
        return _validate_cone(p)
    return _validate_csv(p, base_dir)


def _validate_cone(p: Mapping[str, object]) -> dict[str, object]:
    kind = "cone"
    channel = p.get("channel")
    if channel not in ("phi", "gamma"):
        raise SignalError(
            f"reference kind 'cone': parameter 'channel' must be \"phi\" or \"gamma\"; got {channel!r}")
    half = _number(kind, p, "half_angle_deg", positive=True)
    gamma0 = _number(kind, p, "gamma0_deg", 50.0)
    limit = workspace_gamma_limit_deg()
    if not 0.0 < gamma0 < limit:
        raise SignalError(
            f"reference kind 'cone': 'gamma0_deg' must lie in (0, {limit:g}) (the workspace, "
            f"alpha + beta); got {gamma0!r}")
    if not (gamma0 - half > 0.0 and gamma0 + half < limit):
        raise SignalError(
            f"reference kind 'cone': 'half_angle_deg' = {half!r} takes the tool axis out of the "
            f"workspace: gamma0_deg +- half_angle_deg must stay in (0, {limit:g}); "
            f"got [{gamma0 - half:g}, {gamma0 + half:g}]")
    deviation = p.get("deviation", True)
    if not isinstance(deviation, bool):
        raise SignalError(
            f"reference kind 'cone': parameter 'deviation' must be true or false; got {deviation!r}")
    ramp = _number(kind, p, "ramp_time", 0.0)
    if ramp < 0:
        raise SignalError(f"reference kind 'cone': 'ramp_time' must be >= 0; got {ramp!r}")
    return {"channel": channel, "half_angle_deg": half,
            "period": _number(kind, p, "period", positive=True),
            "phi0_deg": _number(kind, p, "phi0_deg", 90.0), "gamma0_deg": gamma0,
            "phase_deg": _number(kind, p, "phase_deg", 0.0), "ramp_time": ramp,
            "deviation": deviation}


def _validate_csv(p: Mapping[str, object], base_dir: str | Path | None) -> dict[str, object]:
    column = p.get("column")
    if not isinstance(column, str) or not column:
        raise SignalError(f"reference kind 'csv': parameter 'column' must be a non-empty string; "
                          f"got {column!r}")
    time_column = p.get("time_column", "time")
    if not isinstance(time_column, str) or not time_column:
        raise SignalError(f"reference kind 'csv': parameter 'time_column' must be a non-empty "
                          f"string; got {time_column!r}")
    if "times" in p and "values" in p:  # already read (a RunConfig carries its table)
        if isinstance(p["times"], FloatTable) and isinstance(p["values"], FloatTable):  # checked vectorized
            times, values = p["times"], p["values"]
            _finite_increasing("csv", "times", times)
            _finite_increasing("csv", "values", values)
            if len(times) != len(values):
                raise SignalError(f"reference kind 'csv': 'values' has {len(values)} entries; "
                                  f"expected {len(times)} (the length of 'times')")
            checked: dict[str, object] = {"column": column, "time_column": time_column, "times": times,
                                          "values": values}
            if isinstance(p.get("file"), str):
                checked["file"] = p["file"]
            return checked
        times, values = _numbers("csv", p, "times"), _numbers("csv", p, "values")  # type: ignore[assignment]
        if len(times) != len(values):
            raise SignalError(f"reference kind 'csv': 'values' has {len(values)} entries; "
                              f"expected {len(times)} (the length of 'times')")
        for index in range(1, len(times)):
            if not times[index] > times[index - 1]:
                raise SignalError(f"reference kind 'csv': 'times' must be strictly increasing; "
                                  f"times[{index}] = {times[index]!r} after {times[index - 1]!r}")
        out: dict[str, object] = {"column": column, "time_column": time_column, "times": times, "values": values}
        if isinstance(p.get("file"), str):
            out["file"] = p["file"]
        return out
    file = p.get("file")
    if not isinstance(file, str) or not file:
        raise SignalError(f"reference kind 'csv': parameter 'file' must be a non-empty string; "
                          f"got {file!r}")
    path = Path(file)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    header = _csv_header(path)
    if header is not None and time_column not in header:
        raise CsvTableError(f"CSV file '{path}': no time column '{time_column}'; "
                            f"columns are {', '.join(header)}")
    if header is not None and column not in header:
        raise CsvTableError(f"CSV file '{path}': no column '{column}'; columns are {', '.join(header)}")
    table = read_csv_table(path, columns=(time_column, column), increasing=time_column)
    return {"file": str(path.resolve()), "column": column, "time_column": time_column,
            "times": table[time_column], "values": table[column]}


def _csv_header(path: Path) -> list[str] | None:
    """The column names of a CSV file's header row (None when the file has none or cannot be read:
    `read_csv_table` then names the problem)."""
    try:
        with open(path, encoding="utf-8", newline="") as handle:
            for row in csv.reader(handle):
                if row and any(cell.strip() for cell in row) and not row[0].lstrip().startswith("#"):
                    return [cell.strip() for cell in row]
    except (OSError, UnicodeDecodeError, csv.Error):
        return None
    return None


class FloatTable(Sequence):
    """A read-only column of float64 numbers (a CSV reference's ``times`` or ``values``).

    8 bytes a number (a tuple of Python floats takes 32), pickled as one buffer; compares equal to
    any sequence of the same numbers; its repr is short and unique (length and SHA-256 of the
    bytes), so a run's configuration prints, hashes (`orchestrator.sweep.resume.run_key`) and goes into
    JSON without spelling out millions of numbers."""

    __slots__ = ("_array", "_digest")

    def __init__(self, values, *, copy: bool = True):
        """``copy=False`` adopts a float64 array as it is (the caller gives it up)."""
        array = np.array(values, dtype=np.float64) if copy else np.asarray(values, dtype=np.float64).view()
        if array.ndim != 1:
            raise SignalError(f"a table column must be one-dimensional; got shape {array.shape}")
        array.setflags(write=False)
        self._array = array
        self._digest: str | None = None

    @property
    def array(self) -> np.ndarray:
        """The numbers as a read-only float64 array (no copy)."""
        return self._array

    @property
    def sha256(self) -> str:
        """SHA-256 of the numbers' little-endian float64 bytes."""
        if self._digest is None:
            import hashlib

            self._digest = hashlib.sha256(self._array.astype("<f8", copy=False).tobytes()).hexdigest()
        return self._digest

    def __len__(self) -> int:
        return len(self._array)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return FloatTable(self._array[index], copy=False)
        return float(self._array[index])

    def __iter__(self):
        return (float(value) for value in self._array)

    def __array__(self, dtype=None, copy=None):
        if dtype is not None and np.dtype(dtype) != self._array.dtype:
            return self._array.astype(dtype)
        return self._array.copy() if copy else self._array

    def tolist(self) -> list[float]:
        """The numbers as a list (for JSON)."""
        return self._array.tolist()

    def __eq__(self, other) -> bool:
        if isinstance(other, FloatTable):
            return self is other or bool(np.array_equal(self._array, other._array))
        if isinstance(other, (list, tuple, np.ndarray)):
            return len(other) == len(self) and bool(np.array_equal(self._array, np.asarray(other, dtype=float)))
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.sha256)

    def __repr__(self) -> str:
        return f"FloatTable(n={len(self)}, sha256={self.sha256})"

    def __reduce__(self):
        return (_adopt, (self._array,))

    def __copy__(self) -> "FloatTable":
        return self  # immutable: dataclasses.asdict and copy.deepcopy need not copy the numbers

    def __deepcopy__(self, memo) -> "FloatTable":
        return self


def _adopt(array) -> FloatTable:
    return FloatTable(array, copy=False)


def _finite_increasing(kind: str, name: str, table: FloatTable) -> None:
    values = table.array
    if not len(values):
        raise SignalError(f"reference kind '{kind}': parameter '{name}' must be a non-empty list of numbers")
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise SignalError(f"reference kind '{kind}': parameter '{name}[{bad[0]}]' must be a finite number; "
                          f"got {values[bad[0]]!r}")
    if name == "times":
        steps = np.flatnonzero(np.diff(values) <= 0)
        if steps.size:
            index = int(steps[0]) + 1
            raise SignalError(f"reference kind '{kind}': 'times' must be strictly increasing; "
                              f"times[{index}] = {values[index]!r} after {values[index - 1]!r}")


def read_csv_table(path: str | Path, columns: Sequence[str] | None = None,
                   increasing: str | None = None) -> dict[str, FloatTable]:
    """Read a CSV table with one header row and numeric cells into {column: FloatTable}.

    Rows are numbered as a spreadsheet shows them (the header is row 1). Blank lines and lines
    starting with ``#`` are skipped. The file is streamed: memory holds only the kept columns as
    float64 (``columns``: the ones to keep, default all; every cell is checked either way).
    ``increasing``: a column whose values must be strictly increasing (checked row by row, so the
    error names the row).
    """
    from array import array

    path = Path(path)
    try:
        handle = open(path, encoding="utf-8", newline="")
    except OSError as exc:
        raise CsvTableError(f"CSV file '{path}' cannot be read: {exc}") from exc
    with handle:
        reader = csv.reader(handle)
        names: list[str] | None = None
        header_row = 0
        kept: dict[str, array] = {}
        slots: list[tuple[int, str, array | None]] = []
        previous = -math.inf
        watch = None
        rows = 0
        try:
            for row in reader:
                if not row or not any(cell.strip() for cell in row) or row[0].lstrip().startswith("#"):
                    continue
                number = reader.line_num
                if names is None:
                    header_row, names = number, [cell.strip() for cell in row]
                    for index, name in enumerate(names):
                        if not name:
                            raise CsvTableError(f"CSV file '{path}', row {header_row}, column {index + 1}: "
                                                f"empty column name in the header")
                        if names.index(name) != index:
                            raise CsvTableError(f"CSV file '{path}', row {header_row}: duplicate column '{name}'")
                    wanted = set(names if columns is None else columns)
                    kept = {name: array("d") for name in names if name in wanted}
                    slots = [(index, name, kept.get(name)) for index, name in enumerate(names)]
                    watch = names.index(increasing) if increasing in names else None
                    continue
                rows += 1
                if len(row) != len(names):
                    raise CsvTableError(f"CSV file '{path}', row {number}: {len(row)} cells; expected "
                                        f"{len(names)} (the header's columns)")
                for index, name, column in slots:
                    cell = row[index]
                    try:
                        value = float(cell)
                    except ValueError:
                        raise CsvTableError(f"CSV file '{path}', row {number}, column '{name}': "
                                            f"not a number: {cell.strip()!r}") from None
                    if not math.isfinite(value):
                        raise CsvTableError(f"CSV file '{path}', row {number}, column '{name}': "
                                            f"not a finite number: {cell.strip()!r}")
                    if index == watch:
                        if not value > previous:
                            raise CsvTableError(
                                f"CSV file '{path}', row {number}, column '{name}': time must be strictly "
                                f"increasing; got {value!r} after {previous!r}")
                        previous = value
                    if column is not None:
                        column.append(value)
        except UnicodeDecodeError as exc:
            raise CsvTableError(f"CSV file '{path}' cannot be read: {exc}") from exc
        except csv.Error as exc:
            raise CsvTableError(f"CSV file '{path}', row {reader.line_num}: {exc}") from exc
    if names is None:
        raise CsvTableError(f"CSV file '{path}' is empty; expected a header row and data rows")
    if not rows:
        raise CsvTableError(f"CSV file '{path}' has a header but no data rows")
    return {name: FloatTable(np.frombuffer(column, dtype=np.float64), copy=False) for name, column in kept.items()}
