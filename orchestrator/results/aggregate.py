"""Monte Carlo aggregation: statistics of each metric over the plants, per controller and condition.

A sweep over many plants (``plant = "monte_carlo:N:seed"``, or ``"all"``) gives one metrics row per
run and channel. `aggregate_metrics` groups the rows by (controller, saturation, reference, channel)
and reduces each metric over the plants of the group to: ``worst`` (the maximum), ``mean``, and the
percentiles ``p50``, ``p95``, ``p99`` (numpy's default linear interpolation between order
statistics: the p-th percentile of n sorted values x_0..x_{n-1} is x at position p/100 (n - 1)).
Every metric is a cost (larger is worse); ``steady_state_error`` is signed, so its statistics are
those of |steady_state_error|, as in `MetricsTable.worst`. NaN values (a metric not defined on that
channel, e.g. overshoot of the channel not stepped) are left out: ``n`` counts the values used, and a
group with none gets NaN statistics. ``failed`` counts the group's runs that did not finish (they
have no metrics, and their absence would otherwise flatter the statistics).

`AggregateTable` is long-format, one row per group and metric: columns `AGGREGATE_COLUMNS`,
``.to_csv(path)`` (atomic, NaN as an empty cell) and ``.format_table()`` for printing.
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from .export import atomic_open
from .metrics import COLUMNS, METRICS, MetricsError, MetricsTable, text_table

__all__ = ["GROUP_COLUMNS", "STATISTICS", "AGGREGATE_COLUMNS", "AggregateError", "AggregateTable",
           "aggregate_metrics", "aggregate_groups", "plant_count"]

GROUP_COLUMNS: tuple[str, ...] = ("controller", "saturation", "reference", "channel")
STATISTICS: tuple[str, ...] = ("worst", "mean", "p50", "p95", "p99")
AGGREGATE_COLUMNS: tuple[str, ...] = GROUP_COLUMNS + ("metric", "n", "failed") + STATISTICS
_PERCENTILES = {"p50": 50.0, "p95": 95.0, "p99": 99.0}


class AggregateError(MetricsError):
    """A column that does not exist, or a metrics row without a needed label."""


def plant_count(labels: Iterable[Mapping[str, str]]) -> int:
    """The number of distinct ``plant`` labels among runs (what decides whether to aggregate)."""
    return len({str(label.get("plant")) for label in labels if "plant" in label})


def _statistics(values: np.ndarray) -> dict[str, float]:
    finite = values[~np.isnan(values)]
    if finite.size == 0:
        return {name: math.nan for name in STATISTICS}
    out = {"worst": float(np.max(finite)), "mean": float(np.mean(finite))}
    for name, q in _PERCENTILES.items():
        out[name] = float(np.percentile(finite, q))
    return out


class AggregateTable:
    """Rows of `AGGREGATE_COLUMNS`: labels and ``metric`` as str, ``n``/``failed`` int, statistics float."""

    def __init__(self, rows: Sequence[Mapping[str, object]]):
        for index, row in enumerate(rows):
            missing = [c for c in AGGREGATE_COLUMNS if c not in row]
            if missing:
                raise AggregateError(f"aggregate row {index}: missing column(s) {', '.join(missing)}")
        self.rows = [dict(row) for row in rows]

    def __len__(self) -> int:
        return len(self.rows)

    def get(self, metric: str, **labels: str) -> dict[str, object]:
        """The one row of ``metric`` in the group given by ``labels`` (e.g. controller="Hinf")."""
        matches = [r for r in self.rows if r["metric"] == metric
                   and all(str(r[k]) == str(v) for k, v in labels.items())]
        if len(matches) != 1:
            raise AggregateError(f"aggregate: {len(matches)} row(s) for metric {metric!r} and "
                                 f"{labels}; expected exactly 1")
        return matches[0]

    def to_csv_text(self) -> str:
        """CSV text: header `AGGREGATE_COLUMNS`, floats by repr, NaN as an empty cell."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(AGGREGATE_COLUMNS)
        for row in self.rows:
            writer.writerow([("" if math.isnan(row[c]) else repr(row[c])) if isinstance(row[c], float)
                             else str(row[c]) for c in AGGREGATE_COLUMNS])
        return buffer.getvalue()

    def to_csv(self, path: str | Path) -> Path:
        """Write the CSV atomically."""
        with atomic_open(path, "w") as handle:
            handle.write(self.to_csv_text())
        return Path(path)

    def format_table(self, digits: int = 4) -> str:
        """A fixed-width text table (NaN shown as '-')."""
        body = [[(("-" if math.isnan(row[c]) else f"{row[c]:.{digits}g}") if isinstance(row[c], float)
                  else str(row[c])) for c in AGGREGATE_COLUMNS] for row in self.rows]
        numeric = [c in STATISTICS or c in ("n", "failed") for c in AGGREGATE_COLUMNS]
        return text_table(AGGREGATE_COLUMNS, body, numeric)


def aggregate_metrics(table: MetricsTable, *, by: Sequence[str] = GROUP_COLUMNS,
                      metrics: Sequence[str] = METRICS,
                      failed_labels: Iterable[Mapping[str, str]] = ()) -> AggregateTable:
    """Worst, mean, p50, p95, p99 of each metric over the rows of each group (see module docstring).

    ``failed_labels`` are the labels of the runs that failed; each is counted in every group whose
    labels it matches (all of ``by`` except ``channel``, which a run does not have).
    """
    unknown = [c for c in (*by, *metrics) if c not in COLUMNS]
    if unknown:
        raise AggregateError(f"aggregate: unknown column(s) {', '.join(unknown)}; columns are "
                             f"{', '.join(COLUMNS)}")
    if tuple(by) != GROUP_COLUMNS[:len(by)] or not by:
        raise AggregateError(f"aggregate: by = {list(by)}; expected a leading part of {list(GROUP_COLUMNS)}")
    groups: dict[tuple[str, ...], list[Mapping[str, object]]] = {}
    for row in table.rows:
        groups.setdefault(tuple(str(row[c]) for c in by), []).append(row)
    values = {key: {m: np.asarray([float(r[m]) for r in group_rows], dtype=float) for m in metrics}
              for key, group_rows in groups.items()}
    return aggregate_groups(values, by, metrics, failed_labels)


def aggregate_groups(values: Mapping[tuple[str, ...], Mapping[str, np.ndarray]], by: Sequence[str],
                     metrics: Sequence[str], failed_labels: Iterable[Mapping[str, str]] = ()) -> AggregateTable:
    """The statistics of each group's values of each metric (group key: the labels of ``by``, in
    the order of the sweep), the failed runs counted per group (see `aggregate_metrics`)."""
    run_columns = [c for c in by if c != "channel"]
    failed_keys = [tuple(str(labels.get(c, "")) for c in run_columns) for labels in failed_labels]
    rows = []
    for key, columns in values.items():  # in the order of the sweep
        labels = dict(zip(by, key, strict=True))
        run_key = tuple(labels[c] for c in run_columns)
        failed = sum(1 for k in failed_keys if k == run_key)
        for metric in metrics:
            column = np.asarray(columns[metric], dtype=float)
            if metric == "steady_state_error":
                column = np.abs(column)
            stats = _statistics(column)
            row = {c: labels.get(c, "") for c in GROUP_COLUMNS}
            row.update(metric=metric, n=int(np.count_nonzero(~np.isnan(column))), failed=failed, **stats)
            rows.append(row)
    return AggregateTable(rows)
