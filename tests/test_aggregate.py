"""Monte Carlo aggregation (orchestrator.results.aggregate) on tables with hand-computable statistics."""
from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import pytest

from orchestrator.results.aggregate import (
    AGGREGATE_COLUMNS,
    AggregateError,
    aggregate_metrics,
    plant_count,
)
from orchestrator.results.metrics import METRICS, MetricsTable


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


# ------------------------------------------------------------------------------------------
# written by `eyecosim sweep` for a Monte Carlo over plants (the real robot FMU, a hand-set PID)

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def built_fmus(tmp_path_factory):
    from controller_fmu.fmu_build import build_controller_fmu
    from controller_fmu.spec import write_spec
    from plant_fmu.build import build_plant_fmu

    folder = tmp_path_factory.mktemp("mc-fmus")
    gains = {"kp": 1.5, "ki": 3.0, "kd": 0.05, "tf": 0.01}
    spec = write_spec(folder / "PID.json", "PID", "pid", {"phi": gains, "gamma": gains},
                      "hand-set PID for the Monte Carlo aggregation test", "test")
    build_controller_fmu(spec, folder)
    build_plant_fmu(folder)
    return folder


def test_eyecosim_sweep_over_monte_carlo_plants_writes_the_aggregate_of_its_metrics(built_fmus, tmp_path, capsys):
    from orchestrator.cli.main import main

    text = (ROOT / "scenarios" / "paper.toml").read_text()
    text = re.sub(r"(?m)^controller = \[.*\]$", 'controller = ["PID"]', text)
    text = re.sub(r"(?m)^plant = .*$", 'plant = "monte_carlo:3:7"', text)
    text = re.sub(r"(?m)^saturation = \[.*\].*$", 'saturation = ["none"]', text)
    text = re.sub(r"(?m)^reference = \[.*\].*$", 'reference = ["step_phi"]', text)
    text = text.replace("stop_time = 3.0", "stop_time = 0.3")
    scenario = tmp_path / "mc.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    assert main(["sweep", str(scenario), "--out", str(out), "--fmu-dir", str(built_fmus), "-j", "2",
                 "--no-plots", "--no-csv", "--verbose"]) == 0
    assert "p95" in capsys.readouterr().out  # the aggregate table is printed
    metrics = MetricsTable.from_csv(out / "metrics.csv")
    assert sorted(set(metrics.column("plant"))) == ["mc0001", "mc0002", "mc0003"]
    with open(out / "aggregate.csv", newline="") as handle:
        rows = {(r["channel"], r["metric"]): r for r in csv.DictReader(handle)}
    assert len(rows) == 2 * len(METRICS)
    for channel in ("phi", "gamma"):
        iae = sorted(metrics.select(channel=channel).column("iae"))
        assert len(iae) == 3 and iae[0] < iae[2]  # the robots differ
        row = rows[(channel, "iae")]
        assert (row["controller"], row["n"], row["failed"]) == ("PID", "3", "0")
        assert float(row["worst"]) == iae[2] and float(row["p50"]) == iae[1]  # median of 3: the middle one
        assert float(row["mean"]) == pytest.approx(sum(iae) / 3, rel=1e-15)
        assert float(row["p95"]) == pytest.approx(iae[1] + 0.9 * (iae[2] - iae[1]), rel=1e-14)  # position 1.9
