"""What a person reads after a sweep: per controller and channel the worst case, in one screen.

`summary_text(table, failed, out)`: one row per (controller, channel) with the worst value over
every plant, saturation and reference of the key metrics (overshoot, settling time, IAE, peak
command, tool-tip error), the runs counted, and where the full tables are (``metrics.csv``,
``aggregate.csv``). The scenarios have no performance targets yet, so there is no pass/fail column.
``eyecosim sweep --verbose`` prints the full tables instead (`MetricsTable.format_table`).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from .metrics import MetricsTable, text_table

__all__ = ["SUMMARY_METRICS", "summary_text"]

SUMMARY_METRICS = ("overshoot_pct", "settling_time_s", "iae", "peak_u", "tip_error_um")
_MAX_ROWS = 16  # one screen


def _cell(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.4g}"


def summary_text(table: MetricsTable, n_runs: int, failed: Sequence[str], out: Path,
                 aggregate: bool = False) -> str:
    """The worst case per controller and channel, the counts and where the full tables are."""
    worst = table.worst(by=("controller", "channel"), metrics=SUMMARY_METRICS)
    body = [[*key, *(_cell(values[m]) for m in SUMMARY_METRICS)] for key, values in sorted(worst.items())]
    lines = [f"{n_runs - len(failed)} of {n_runs} run(s) ok; worst case over every plant, saturation and "
             f"reference, per controller and channel:"]
    shown = body[:_MAX_ROWS]
    if shown:
        lines.append(text_table(("controller", "channel", *SUMMARY_METRICS), shown,
                                [False, False, *([True] * len(SUMMARY_METRICS))]).rstrip("\n"))
    if len(body) > len(shown):
        lines.append(f"... and {len(body) - len(shown)} more controller/channel rows")
    if failed:
        lines.append(f"failed: {', '.join(failed[:3])}" + (f" and {len(failed) - 3} more" if len(failed) > 3 else ""))
    tables = [str(out / "metrics.csv"), *([str(out / "aggregate.csv")] if aggregate else [])]
    lines.append(f"full tables: {' and '.join(tables)} (or --verbose)")
    return "\n".join(lines) + "\n"
