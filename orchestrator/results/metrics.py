"""Performance metrics of co-simulation runs, per run and channel, and the table they go into.

Each metric is a plain function of sampled signals (tested on closed forms); `run_metrics` applies
them to one `RunResult` with its `RunConfig`, `compute_metrics` to a whole sweep, giving a
`MetricsTable` (``.to_csv(path)`` written atomically, ``.format_table()`` for printing).

Definitions (channel i: output y = plant.y<i>, reference r, error e = r - y, command u = the output
of the instance driving plant.u<i>, i.e. the controller's output *before* the saturation block):

- A channel is **stepped** when its reference is a ``step`` of non-zero amplitude A at time t_s
  from r0 to r1 = r0 + A. Only then are ``overshoot_pct``, ``rise_time_s`` and ``settling_time_s``
  defined; for a channel that is not stepped (the other channel of a one-channel step, a sine, a
  cone, a CSV trajectory) they are NaN, written as empty cells. All other metrics are computed for
  every channel; on the channel that is not stepped they measure the coupling.
- With x(t) = (y(t) - r0) / A for t >= t_s: ``overshoot_pct`` = 100 max(0, max x - 1) (relative to
  the commanded step, not to the final value reached); ``rise_time_s`` = t(x first reaches 0.9) -
  t(x first reaches 0.1); ``settling_time_s`` = time after t_s at which |x - 1| last leaves the
  2 % band (0 if always inside, NaN if still outside at the end of the run). Crossing times are
  interpolated linearly between samples.
- ``steady_state_error`` = mean of e over the last 10 % of the recorded time span (signed).
- ``iae`` = int |e| dt, ``ise`` = int e^2 dt, ``itae`` = int (t - t_0) |e| dt over the run
  (trapezoidal rule), t_0 = t_s for a stepped channel and the start time otherwise.
- ``peak_u`` = max |u|; ``u_total_variation`` = sum |u[k+1] - u[k]|;
  ``saturated_fraction`` = fraction of samples where the command differs from what the plant
  receives: if the plant input is recorded, where |applied - u| > 1e-12 (1 + |u|); otherwise where
  u lies outside [lower, upper] of the block on the connection (0 with no block).
- ``tip_error_um`` (the same on both channel rows: the tool tip is one point): max over the run of
  |p(phi, gamma) - p(phi0 + r1, gamma0 + r2)| in micrometres, p the tool-tip position at the plant's
  insertion depth (plant_fmu.runtime.kinematics conventions). phi, gamma are the plant's outputs when
  recorded, else phi0 + y1, gamma0 + y2.

The reference is the recorded input (e.g. controller.r1) when recorded, else the run's `ReferenceConfig`
evaluated on the recorded time grid (0 when the channel has none). ``peak_u``,
``u_total_variation`` and ``saturated_fraction`` are NaN when the command was not recorded.
Failed runs have no rows (`MetricsTable.failed`), nor do runs without a plant instance
(`MetricsTable.skipped`).
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from orchestrator.cosim.config import ReferenceConfig, RunConfig, RunResult
from orchestrator.cosim.signals import make_signal, step_info, tool_axis
from plant_fmu.runtime.robot import PlantConfig

__all__ = [
    "METRICS",
    "COLUMNS",
    "MetricsError",
    "ChannelSignals",
    "overshoot_pct",
    "crossing_time",
    "rise_time_s",
    "settling_time_s",
    "steady_state_error",
    "error_integrals",
    "total_variation",
    "saturated_fraction",
    "tip_positions",
    "tip_error_um",
    "channel_signals",
    "text_table",
    "has_plant",
    "run_metrics",
    "compute_metrics",
    "MetricsTable",
]

METRICS: tuple[str, ...] = (
    "overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error", "iae", "ise", "itae",
    "peak_u", "saturated_fraction", "u_total_variation", "tip_error_um")
LABEL_COLUMNS: tuple[str, ...] = ("run", "controller", "plant", "saturation", "reference", "channel")
COLUMNS: tuple[str, ...] = LABEL_COLUMNS + METRICS
_CHANNEL_NAMES = ("phi", "gamma")
_DEFAULT_OPERATING_POINT = (math.radians(90.0), math.radians(50.0))


_trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy >= 2 renamed it


class MetricsError(ValueError):
    """Signals or a table cannot be used for metrics; the message names the run and signal."""


# --------------------------------------------------------------------------------------------
# metrics of sampled signals


def _arrays(t, *signals):
    t = np.asarray(t, dtype=float)
    out = [np.asarray(s, dtype=float) for s in signals]
    for s in out:
        if s.shape != t.shape:
            raise MetricsError(f"signal has shape {s.shape}; expected {t.shape} (the time grid)")
    return (t, *out)


def _normalized(t, y, step_time, initial, final):
    if final == initial:
        raise MetricsError("a step of zero amplitude has no step-response metrics")
    t, y = _arrays(t, y)
    keep = t >= step_time - 1e-9 * max(1.0, abs(step_time))  # as references.step fires
    return t[keep], (y[keep] - initial) / (final - initial)


def crossing_time(t, x, level: float) -> float:
    """First time x reaches ``level`` from below, interpolated linearly; NaN if it never does."""
    t, x = _arrays(t, x)
    above = np.nonzero(x >= level)[0]
    if above.size == 0:
        return math.nan
    k = int(above[0])
    if k == 0:
        return float(t[0])
    x0, x1 = x[k - 1], x[k]
    return float(t[k - 1] + (level - x0) / (x1 - x0) * (t[k] - t[k - 1]))


def overshoot_pct(t, y, step_time: float, initial: float, final: float) -> float:
    """Peak overshoot beyond the commanded step, in percent of the step (0 if none)."""
    _, x = _normalized(t, y, step_time, initial, final)
    return float(100.0 * max(0.0, float(np.max(x)) - 1.0)) if x.size else math.nan


def rise_time_s(t, y, step_time: float, initial: float, final: float,
                low: float = 0.1, high: float = 0.9) -> float:
    """Time from first reaching 10 % to first reaching 90 % of the step (NaN if never)."""
    ts, x = _normalized(t, y, step_time, initial, final)
    return crossing_time(ts, x, high) - crossing_time(ts, x, low)


def settling_time_s(t, y, step_time: float, initial: float, final: float,
                    band: float = 0.02) -> float:
    """Time after the step at which the response last leaves the +-band around the step's end
    value (0 if never outside; NaN if outside at the last sample)."""
    ts, x = _normalized(t, y, step_time, initial, final)
    deviation = np.abs(x - 1.0)
    outside = np.nonzero(deviation > band)[0]
    if outside.size == 0:
        return 0.0
    k = int(outside[-1])
    if k == deviation.size - 1:
        return math.nan
    d0, d1 = deviation[k], deviation[k + 1]
    crossing = ts[k] + (d0 - band) / (d0 - d1) * (ts[k + 1] - ts[k])
    return float(crossing - step_time)


def steady_state_error(t, e, fraction: float = 0.1) -> float:
    """Mean of the error over the last ``fraction`` of the time span (at least the last sample)."""
    t, e = _arrays(t, e)
    keep = t >= t[-1] - fraction * (t[-1] - t[0])
    tail = e[keep]
    scale = float(np.max(np.abs(tail))) if np.all(np.isfinite(tail)) else 0.0
    if scale > 0:  # the sum of huge values must not overflow where their mean does not
        return float(np.mean(tail / scale)) * scale
    return float(np.mean(tail))


def error_integrals(t, e, t0: float | None = None) -> tuple[float, float, float]:
    """(IAE, ISE, ITAE) = integrals of |e|, e^2 and (t - t0)|e| by the trapezoidal rule;
    the ITAE counts only t >= t0 (t0 defaults to the first sample)."""
    t, e = _arrays(t, e)
    t0 = float(t[0]) if t0 is None else float(t0)
    weight = np.clip(t - t0, 0.0, None)
    # Scaled by the largest |e|, so e² cannot overflow (|e| > 1.3e154, e.g. a CSV reference of 1e200)
    # while the integral itself is representable; one that is not is an error, not inf.
    finite = np.abs(e[np.isfinite(e)])
    scale = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
    unit = e / scale
    integrals = (scale * float(_trapezoid(np.abs(unit), t)),
                 scale * (scale * float(_trapezoid(unit * unit, t))),
                 scale * float(_trapezoid(weight * np.abs(unit), t)))
    for name, value in zip(("IAE", "ISE", "ITAE"), integrals, strict=False):
        if math.isinf(value):
            peak = "inf" if not np.all(np.isfinite(e) | np.isnan(e)) else f"{scale:.3g}"
            raise MetricsError(f"{name} overflows a double: the error reaches |e| = {peak}")
    return integrals


def total_variation(u) -> float:
    """Sum of |u[k+1] - u[k]|: how much the command moves."""
    u = np.asarray(u, dtype=float)
    return float(np.sum(np.abs(np.diff(u)))) if u.size > 1 else 0.0


def saturated_fraction(u, lower: float = -math.inf, upper: float = math.inf, applied=None) -> float:
    """Fraction of samples where the block changes the command (see the module docstring)."""
    u = np.asarray(u, dtype=float)
    if u.size == 0:
        return math.nan
    if applied is not None:
        applied = np.asarray(applied, dtype=float)
        changed = np.abs(applied - u) > 1e-12 * (1.0 + np.abs(u))
    else:
        changed = (u < lower) | (u > upper)
    return float(np.mean(changed))


def tip_positions(phi, gamma, depth: float):
    """Tool-tip positions [m], shape (..., 3): -depth d(phi, gamma), the convention of
    `plant_fmu.runtime.kinematics.tool_tip` (the point at ``depth`` from the remote centre of motion,
    into the eye), vectorised over samples (tests check it against tool_tip)."""
    phi, gamma = np.broadcast_arrays(np.asarray(phi, dtype=float), np.asarray(gamma, dtype=float))
    return -depth * tool_axis(phi, gamma)


def tip_error_um(phi, gamma, phi_ref, gamma_ref, depth: float) -> float:
    """Largest distance between actual and reference tool-tip positions, in micrometres."""
    actual = tip_positions(phi, gamma, depth)
    wanted = tip_positions(phi_ref, gamma_ref, depth)
    return float(1e6 * np.max(np.linalg.norm(actual - wanted, axis=-1)))


# --------------------------------------------------------------------------------------------
# one run


@dataclass(frozen=True)
class ChannelSignals:
    """Where one channel's signals are in a run: output and command signal keys, its reference, its limits
    (the locations the metrics read; not a controller's `controller_fmu.runtime.spec.ChannelSpec`)."""

    name: str
    output: str  # e.g. "plant.y1"
    command: str | None  # e.g. "controller.u1" (before the block)
    applied: str  # the plant input, e.g. "plant.u1"
    reference: ReferenceConfig | None
    lower: float = -math.inf
    upper: float = math.inf


def _plant_instance(config: RunConfig) -> str:
    for fmu in config.fmus:
        if Path(fmu.path).stem == "DiamondRobot":
            return fmu.name
    names = [fmu.name for fmu in config.fmus]
    if "plant" in names:
        return "plant"
    raise MetricsError(f"run '{config.run_id}': no plant instance (a DiamondRobot FMU or an "
                       f"instance named 'plant'); instances are {', '.join(names)}")


def channel_signals(config: RunConfig) -> tuple[ChannelSignals, ...]:
    """The two channels (phi, gamma) of a run: plant.y<i>, the command into plant.u<i> and the
    reference driving the controller input r<i> (or plant.u<i> itself, open loop)."""
    plant = _plant_instance(config)
    specs = []
    for index, name in enumerate(_CHANNEL_NAMES, start=1):
        applied = (plant, f"u{index}")
        connection = next((c for c in config.connections if c.target == applied), None)
        command = None if connection is None else ".".join(connection.source)
        candidates = [applied] + ([(connection.source[0], f"r{index}")] if connection else [])
        reference = next((r for r in config.references if r.target in candidates), None)
        block = connection.block if connection is not None else None
        specs.append(ChannelSignals(
            name=name, output=f"{plant}.y{index}", command=command, applied=".".join(applied),
            reference=reference,
            lower=block.lower if block is not None else -math.inf,
            upper=block.upper if block is not None else math.inf))
    return tuple(specs)


def _parameter(config: RunConfig, instance: str, name: str, default: float) -> float:
    fmu = next(f for f in config.fmus if f.name == instance)
    return float(fmu.parameters.get(name, default))


def _default_insertion_depth() -> float:
    return float(PlantConfig().insertion_depth)


def run_metrics(result: RunResult, config: RunConfig) -> list[dict[str, object]]:
    """One row per channel (phi, gamma) of a successful run: labels then `METRICS`."""
    if result.status != "ok" or result.time is None:
        raise MetricsError(f"run '{result.run_id}' has status '{result.status}'; no metrics")
    t = np.asarray(result.time, dtype=float)
    signals = result.signals
    specs = channel_signals(config)
    plant = _plant_instance(config)
    references: list[np.ndarray] = []
    outputs: list[np.ndarray] = []
    rows: list[dict[str, object]] = []
    for spec in specs:
        if spec.output not in signals:
            raise MetricsError(f"run '{result.run_id}': output '{spec.output}' was not recorded; "
                               f"recorded: {', '.join(sorted(signals))}")
        y = np.asarray(signals[spec.output], dtype=float)
        if spec.reference is None:
            r = np.zeros_like(t)
        else:
            target = ".".join(spec.reference.target)
            r = np.asarray(signals[target], dtype=float) if target in signals else \
                np.asarray(make_signal(spec.reference)(t), dtype=float)
        with np.errstate(over="ignore"):  # an overflowing error is reported by error_integrals
            e = r - y
        references.append(r)
        outputs.append(y)
        stepped = step_info(spec.reference) if spec.reference is not None else None
        row: dict[str, object] = {
            "run": result.run_id,
            **{k: str(result.labels.get(k, config.labels.get(k, "")))
               for k in ("controller", "plant", "saturation", "reference")},
            "channel": spec.name,
        }
        if stepped is not None:
            step_time, initial, final = stepped
            row["overshoot_pct"] = overshoot_pct(t, y, step_time, initial, final)
            row["rise_time_s"] = rise_time_s(t, y, step_time, initial, final)
            row["settling_time_s"] = settling_time_s(t, y, step_time, initial, final)
            t0 = step_time
        else:
            row["overshoot_pct"] = row["rise_time_s"] = row["settling_time_s"] = math.nan
            t0 = float(t[0])
        row["steady_state_error"] = steady_state_error(t, e)
        try:
            row["iae"], row["ise"], row["itae"] = error_integrals(t, e, t0)
        except MetricsError as exc:
            raise MetricsError(f"run '{result.run_id}', channel {spec.name} (output '{spec.output}'): "
                               f"{exc}") from None
        if spec.command is not None and spec.command in signals:
            u = np.asarray(signals[spec.command], dtype=float)
            applied = signals.get(spec.applied)
            row["peak_u"] = float(np.max(np.abs(u)))
            row["u_total_variation"] = total_variation(u)
            row["saturated_fraction"] = saturated_fraction(u, spec.lower, spec.upper, applied)
        else:
            row["peak_u"] = row["u_total_variation"] = row["saturated_fraction"] = math.nan
        rows.append(row)
    phi0 = _parameter(config, plant, "phi0", _DEFAULT_OPERATING_POINT[0])
    gamma0 = _parameter(config, plant, "gamma0", _DEFAULT_OPERATING_POINT[1])
    fmu = next(f for f in config.fmus if f.name == plant)
    depth = float(fmu.parameters["insertion_depth"]) if "insertion_depth" in fmu.parameters \
        else _default_insertion_depth()
    phi = np.asarray(signals.get(f"{plant}.phi", phi0 + outputs[0]), dtype=float)
    gamma = np.asarray(signals.get(f"{plant}.gamma", gamma0 + outputs[1]), dtype=float)
    tip = tip_error_um(phi, gamma, phi0 + references[0], gamma0 + references[1], depth)
    for row in rows:
        row["tip_error_um"] = tip
    return [{column: row[column] for column in COLUMNS} for row in rows]


def has_plant(config: RunConfig) -> bool:
    """Whether the run has a plant instance (a DiamondRobot FMU or an instance named plant)."""
    return any(Path(f.path).stem == "DiamondRobot" or f.name == "plant" for f in config.fmus)


def compute_metrics(results: Iterable[RunResult], configs: Iterable[RunConfig]) -> "MetricsTable":
    """Metrics of every successful run (matched to its config by run id). Failed runs are listed
    in ``MetricsTable.failed``, runs without a plant instance (no channels to measure) in
    ``MetricsTable.skipped``; neither has rows."""
    by_id = {config.run_id: config for config in configs}
    rows: list[dict[str, object]] = []
    failed: list[str] = []
    skipped: list[str] = []
    for result in results:
        if result.status != "ok":
            failed.append(result.run_id)
            continue
        if result.run_id not in by_id:
            raise MetricsError(f"result '{result.run_id}' has no RunConfig among the "
                               f"{len(by_id)} given")
        if not has_plant(by_id[result.run_id]):
            skipped.append(result.run_id)
            continue
        rows.extend(run_metrics(result, by_id[result.run_id]))
    return MetricsTable(rows, failed, skipped)


# --------------------------------------------------------------------------------------------
# the table


def _cell(value: object) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


class MetricsTable:
    """Rows of `COLUMNS` (labels as str, metrics as float, NaN = not defined)."""

    def __init__(self, rows: Sequence[Mapping[str, object]], failed: Sequence[str] = (),
                 skipped: Sequence[str] = ()):
        for index, row in enumerate(rows):
            missing = [c for c in COLUMNS if c not in row]
            if missing:
                raise MetricsError(f"metrics row {index}: missing column(s) {', '.join(missing)}")
        self.rows = [dict(row) for row in rows]
        self.failed = list(failed)
        self.skipped = list(skipped)

    def __len__(self) -> int:
        return len(self.rows)

    def select(self, **labels: str) -> "MetricsTable":
        """The rows whose label columns equal the given values (e.g. controller="Hinf")."""
        return MetricsTable([r for r in self.rows
                             if all(str(r[k]) == str(v) for k, v in labels.items())])

    def column(self, name: str) -> np.ndarray | list[str]:
        """One column: a float array for a metric, a list of str for a label."""
        if name not in COLUMNS:
            raise MetricsError(f"unknown column {name!r}; columns are {', '.join(COLUMNS)}")
        values = [row[name] for row in self.rows]
        return np.asarray(values, dtype=float) if name in METRICS else [str(v) for v in values]

    def worst(self, by: Sequence[str] = ("controller", "saturation", "reference", "channel"),
              metrics: Sequence[str] = METRICS) -> dict[tuple[str, ...], dict[str, float]]:
        """The largest value of each metric over the rows of each group (e.g. over the plant
        variants), ignoring NaN (NaN when a group has only NaN); |x| for steady_state_error."""
        unknown = [c for c in (*by, *metrics) if c not in COLUMNS]
        if unknown:
            raise MetricsError(f"unknown column(s) {', '.join(unknown)}; columns are {', '.join(COLUMNS)}")
        groups: dict[tuple[str, ...], list[Mapping[str, object]]] = {}
        for row in self.rows:
            groups.setdefault(tuple(str(row[c]) for c in by), []).append(row)
        out: dict[tuple[str, ...], dict[str, float]] = {}
        for key, rows in groups.items():
            out[key] = {}
            for metric in metrics:
                values = np.asarray([float(r[metric]) for r in rows], dtype=float)
                if metric == "steady_state_error":
                    values = np.abs(values)
                finite = values[~np.isnan(values)]
                out[key][metric] = float(np.max(finite)) if finite.size else math.nan
        return out

    def to_csv_text(self) -> str:
        """The table as CSV text: header `COLUMNS`, NaN as an empty cell."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(COLUMNS)
        for row in self.rows:
            writer.writerow([_cell(row[c]) for c in COLUMNS])
        return buffer.getvalue()

    def to_csv(self, path: str | Path) -> Path:
        """Write the CSV atomically (a temporary file in the same folder, then renamed)."""
        from fmibuild.atomic import write_text

        return write_text(Path(path), self.to_csv_text())

    @classmethod
    def from_csv(cls, path: str | Path) -> "MetricsTable":
        """Read a table written by `to_csv` (empty cells back to NaN)."""
        path = Path(path)
        with open(path, newline="", encoding="utf-8") as stream:
            reader = csv.DictReader(stream)
            if tuple(reader.fieldnames or ()) != COLUMNS:
                raise MetricsError(f"metrics file '{path}': columns {reader.fieldnames}; "
                                   f"expected {list(COLUMNS)}")
            rows = []
            for row in reader:
                rows.append({c: (float(row[c]) if row[c] != "" else math.nan) if c in METRICS
                             else row[c] for c in COLUMNS})
        return cls(rows)

    def format_table(self, columns: Sequence[str] = COLUMNS, digits: int = 4) -> str:
        """A fixed-width text table for the terminal (NaN shown as '-')."""
        unknown = [c for c in columns if c not in COLUMNS]
        if unknown:
            raise MetricsError(f"unknown column(s) {', '.join(unknown)}; columns are {', '.join(COLUMNS)}")
        body = [[(("-" if math.isnan(row[c]) else f"{row[c]:.{digits}g}")
                  if isinstance(row[c], float) else str(row[c])) for c in columns]
                for row in self.rows]
        return text_table(columns, body, [c in METRICS for c in columns])


def text_table(header: Sequence[str], body: Sequence[Sequence[str]], numeric: Sequence[bool]) -> str:
    """A fixed-width text table: the header, a rule, the rows; ``numeric`` columns right-aligned."""
    widths = [max([len(c)] + [len(line[i]) for line in body]) for i, c in enumerate(header)]

    def render(cells: Sequence[str]) -> str:
        return "  ".join(cell.rjust(w) if num else cell.ljust(w)
                         for cell, w, num in zip(cells, widths, numeric, strict=False)).rstrip()

    lines = [render(list(header)), "  ".join("-" * w for w in widths)]
    lines += [render(line) for line in body]
    return "\n".join(lines) + "\n"
