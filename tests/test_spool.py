"""The spool of a sweep (`orchestrator.sweep.spool`) gives the files the in-memory path gives: the
same metrics.csv bytes, the same aggregate and worst cases, the same manifest JSON text, in sweep
order whatever order the runs came back in."""
from __future__ import annotations

import json
import math

import numpy as np

from orchestrator.cosim.config import RunResult
from orchestrator.results.aggregate import aggregate_metrics
from orchestrator.results.export import write_manifest, write_manifest_streamed
from orchestrator.results.metrics import COLUMNS, METRICS, MetricsTable
from orchestrator.sweep.spool import RunSpool, SpooledResults, StreamedMetrics, aggregate_streamed


def _runs(n: int):
    """n runs (every 7th failed), two channels each, metrics with NaN, negatives and ties."""
    rng = np.random.default_rng(5)
    for index in range(n):
        labels = {"controller": ("Hinf", "PID")[index % 2], "plant": f"mc{index // 2}", "saturation": "none",
                  "reference": "step_phi"}
        if index % 7 == 3:
            yield index, RunResult(run_id=f"r{index}", labels=labels, status="failed", error="run 'r': ≤ bad\x00"), None
            continue
        rows = []
        for channel in ("phi", "gamma"):
            row = {"run": f"r{index}", **labels, "channel": channel}
            for metric in METRICS:
                value = float(rng.standard_normal())
                row[metric] = math.nan if (index + len(metric)) % 5 == 0 else round(value, 1 if index % 3 else 12)
            rows.append(row)
        yield index, RunResult(run_id=f"r{index}", labels=labels, status="ok", wall_time_s=0.5, fmu_time_s=0.25,
                               loop="C kernel"), rows


def test_the_spool_gives_what_the_in_memory_path_gives(tmp_path):
    runs = list(_runs(60))
    spool = RunSpool(tmp_path)
    for index, result, rows in reversed(runs):  # arrival order need not be sweep order
        spool.append(index, result, None if rows is None else f"{result.run_id}~key.h5", rows)
    in_order = [result for _, result, _ in runs]
    table = MetricsTable([row for _, _, rows in runs for row in rows or ()],
                         failed=[r.run_id for r in in_order if r.status != "ok"])
    streamed = StreamedMetrics(spool)

    assert [r.run_id for r in SpooledResults(spool)] == [r.run_id for r in in_order]
    assert [r.run_id for r in SpooledResults(spool).failed] == table.failed
    assert [name for _, name in SpooledResults(spool).with_stored()] == [
        None if r.status != "ok" else f"{r.run_id}~key.h5" for r in in_order]
    assert len(streamed) == len(table) and tuple(streamed.rows[0]) == COLUMNS
    streamed.to_csv(tmp_path / "streamed.csv")
    table.to_csv(tmp_path / "table.csv")
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "table.csv").read_bytes()
    worst, expected = streamed.worst(), table.worst()
    assert list(worst) == list(expected)
    for key in expected:  # max is exact; NaN where a group has only NaN
        assert all(worst[key][m] == expected[key][m] or (math.isnan(worst[key][m]) and math.isnan(expected[key][m]))
                   for m in METRICS)
    failed_labels = [r.labels for r in in_order if r.status != "ok"]
    assert (aggregate_streamed(streamed, failed_labels).to_csv_text()
            == aggregate_metrics(table, failed_labels=failed_labels).to_csv_text())

    manifest = {"format": "m", "scenario": {"text": "a\nb ≤"}, "runs": [], "summary": {"runs": 60}}
    write_manifest_streamed(tmp_path / "streamed.json", manifest, SpooledResults(spool))
    entries = [{"run_id": r.run_id, "labels": dict(r.labels), "status": r.status, "error": r.error,
                "wall_time_s": r.wall_time_s, "fmu_time_s": r.fmu_time_s, "loop": r.loop} for r in in_order]
    write_manifest(tmp_path / "whole.json", {**manifest, "runs": entries})
    assert (tmp_path / "streamed.json").read_text() == (tmp_path / "whole.json").read_text()
    write_manifest_streamed(tmp_path / "empty.json", manifest, [])
    assert (tmp_path / "empty.json").read_text() == json.dumps(manifest, indent=2) + "\n"
