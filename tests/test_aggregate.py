"""Monte Carlo aggregation (orchestrator.aggregate) on tables with hand-computable statistics."""
from __future__ import annotations

import csv
import math

import pytest

from orchestrator.aggregate import (
    AGGREGATE_COLUMNS, AggregateError, aggregate_metrics, plant_count,
)
from orchestrator.metrics import METRICS, MetricsTable


def _row(controller: str, plant: str, channel: str, **metrics: float) -> dict:
    row = {"run": f"{controller}_{plant}", "controller": controller, "plant": plant, "saturation": "none",
           "reference": "step_phi", "channel": channel}
    row.update({m: metrics.get(m, math.nan) for m in METRICS})
    return row


def _table() -> MetricsTable:
    # controller A: iae = 1..100 over 100 plants; steady_state_error = -(1..100)/100 (signed)
    rows = [_row("A", f"mc{k:04d}", "phi", iae=float(k), steady_state_error=-k / 100) for k in range(1, 101)]
    # controller B: 4 plants, overshoot 1, 2, 3, 10 and one NaN (not defined) on a fifth plant
    rows += [_row("B", f"mc{k:04d}", "phi", overshoot_pct=v) for k, v in enumerate((1.0, 2.0, 3.0, 10.0, math.nan))]
    return MetricsTable(rows)


def test_worst_mean_and_percentiles_equal_the_hand_computed_values():
    table = aggregate_metrics(_table())
    iae = table.get("iae", controller="A")
    # sorted 1..100, linear rule: p-th percentile at position p/100 * 99 -> value 1 + that position
    assert (iae["n"], iae["worst"], iae["mean"]) == (100, 100.0, 50.5)
    assert iae["p50"] == pytest.approx(50.5, abs=1e-12)
    assert iae["p95"] == pytest.approx(1 + 0.95 * 99, abs=1e-12)  # 95.05
    assert iae["p99"] == pytest.approx(1 + 0.99 * 99, abs=1e-12)  # 99.01
    sse = table.get("steady_state_error", controller="A")  # statistics of |sse|: 0.01 .. 1.00
    assert sse["worst"] == 1.0 and sse["mean"] == pytest.approx(0.505, abs=1e-15)
    overshoot = table.get("overshoot_pct", controller="B")  # NaN left out: values 1, 2, 3, 10
    assert overshoot["n"] == 4 and overshoot["worst"] == 10.0 and overshoot["mean"] == 4.0
    assert overshoot["p50"] == 2.5  # between 2 and 3
    assert overshoot["p95"] == pytest.approx(3 + (0.95 * 3 - 2) * 7, abs=1e-12)  # position 2.85
    assert overshoot["p99"] == pytest.approx(3 + (0.99 * 3 - 2) * 7, abs=1e-12)
    empty = table.get("rise_time_s", controller="B")  # only NaN in the group
    assert empty["n"] == 0 and all(math.isnan(empty[s]) for s in ("worst", "mean", "p50", "p95", "p99"))
    assert len(table) == 2 * len(METRICS)  # one row per group and metric


def test_failed_runs_are_counted_in_their_group_and_the_csv_round_trips(tmp_path):
    failed = [{"controller": "B", "plant": "mc0007", "saturation": "none", "reference": "step_phi"}] * 2
    table = aggregate_metrics(_table(), failed_labels=failed)
    assert table.get("iae", controller="B")["failed"] == 2 and table.get("iae", controller="A")["failed"] == 0
    path = table.to_csv(tmp_path / "aggregate.csv")
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == AGGREGATE_COLUMNS
    iae_a = next(r for r in rows if r["controller"] == "A" and r["metric"] == "iae")
    assert float(iae_a["p95"]) == table.get("iae", controller="A")["p95"]  # repr: bit-exact
    assert next(r for r in rows if r["controller"] == "B" and r["metric"] == "rise_time_s")["worst"] == ""
    printed = table.format_table()
    assert printed.splitlines()[0].split() == list(AGGREGATE_COLUMNS) and " 95.05 " in printed


def test_plant_count_decides_whether_a_sweep_is_a_monte_carlo():
    assert plant_count([{"plant": "nominal"}, {"plant": "nominal"}]) == 1
    assert plant_count([{"plant": "mc0001"}, {"plant": "mc0002"}, {"controller": "A"}]) == 2


@pytest.mark.parametrize("kwargs, message", [
    ({"metrics": ("iae", "bogus")}, r"unknown column\(s\) bogus"),
    ({"by": ("plant",)}, r"by = \['plant'\]; expected a leading part of"),
    ({"by": ()}, r"by = \[\]; expected a leading part of"),
])
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(AggregateError, match=message):
        aggregate_metrics(_table(), **kwargs)
