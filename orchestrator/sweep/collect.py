"""What a sweep keeps of each run as it comes back: its metrics, where the store wrote it, and its
signals only when an export or the plots still need them.

Why: a sweep's memory should not grow with the signals of its runs. The metrics of a run are computed
when it arrives (in the main process, while the workers run the next ones); once the run store has
written its signals (`orchestrator.sweep.resume`), they are dropped from memory unless ``keep_signals``
(``--csv``, ``--mat`` or ``--plots``, which read them at the end). `metrics_table` then gives the
same table `compute_metrics` computes from every result at once.

With a ``spool`` (`orchestrator.sweep.spool`; a sweep that keeps no signals), each run is appended
to the spool once it is stored (`finish`) and nothing of it stays here: the collector's memory does
not grow with the run count.
"""
from __future__ import annotations

import threading

from orchestrator.cosim.config import RunConfig, RunResult
from orchestrator.results.metrics import MetricsError, MetricsTable, has_plant, run_metrics

from .spool import RunSpool

__all__ = ["Collector"]


class Collector:
    """Metric rows per run, the run files the store wrote (run id -> file name in the store)."""

    def __init__(self, keep_signals: bool = True, spool: RunSpool | None = None):
        self.keep_signals = keep_signals
        self.spool = spool
        self.rows: dict[str, list[dict[str, object]]] = {}
        self.skipped: set[str] = set()
        self.errors: list[str] = []
        self.stored: dict[str, str] = {}
        self._lock = threading.Lock()

    def accept(self, config: RunConfig, result: RunResult) -> None:
        """A finished run: its metrics (a run that cannot be measured is named in `errors`)."""
        if result.status != "ok":
            return
        if not has_plant(config):
            self.skipped.add(result.run_id)
            return
        try:
            self.rows[result.run_id] = run_metrics(result, config)
        except (MetricsError, ValueError, KeyError) as exc:
            self.errors.append(f"run '{result.run_id}': {exc}")

    def written(self, result: RunResult, name: str) -> None:
        """The store wrote ``result`` as ``name``: its signals may go (unless kept for an export)."""
        if self.spool is None:
            with self._lock:
                self.stored[result.run_id] = name
        if not self.keep_signals:
            result.time = None
            result.signals = {}

    def finish(self, index: int, result: RunResult, stored: str | None) -> None:
        """``result`` (run ``index`` of the sweep) is done with: to the spool, if there is one
        (``stored``: its store entry, None when failed or not written)."""
        if self.spool is None:
            return
        with self._lock:
            rows = self.rows.pop(result.run_id, None)
            skipped = result.run_id in self.skipped
            self.skipped.discard(result.run_id)
        self.spool.append(index, result, stored, rows, skipped)

    def metrics_table(self, results) -> MetricsTable:
        """The metrics of ``results`` in their order (as `compute_metrics` gives them)."""
        if self.errors:
            raise MetricsError("; ".join(self.errors[:3]) + (f" and {len(self.errors) - 3} more"
                                                             if len(self.errors) > 3 else ""))
        rows, failed, skipped = [], [], []
        for result in results:
            if result.status != "ok":
                failed.append(result.run_id)
            elif result.run_id in self.skipped:
                skipped.append(result.run_id)
            else:
                rows.extend(self.rows.get(result.run_id, ()))
        return MetricsTable(rows, failed, skipped)
