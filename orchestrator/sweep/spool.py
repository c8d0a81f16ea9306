"""What a sweep keeps of each run, on disk instead of in memory: a sweep's memory does not grow with
its run count (issue 20 item 4).

Why: a 10⁷-run sweep kept a `RunResult`, its metric rows and its store entry name per run in memory
(about 1.9 KB a run: 19 GB at the end). With a `RunSpool`, each run that comes back is appended as
one line to ``<staging folder>/.eyecosim-runs.jsonl`` (``<sweep index>\\t<JSON>``: data only, never
pickle; read back only by this sweep) and forgotten: its id, labels, status, error, timings, loop,
store entry and metric rows. At the end the manifest, ``metrics.csv``, ``aggregate.csv`` and
``results.h5`` are made from the spool, in sweep order (`ordered`: the indexes and byte offsets of
the lines as two numpy int64 arrays, 16 bytes a run, argsorted; every other pass streams), so the
Python objects alive at any time do not depend on the number of runs. Kept in memory: the failed
runs (named in the summary) and the rare successful run the store could not write (a full disk:
its signals have nowhere else to be).

`SpooledResults` is the sequence of `RunResult`s (without signals) the sweep's writers iterate;
`StreamedMetrics` is the metrics table they write (``to_csv``, ``worst``, `aggregate_streamed`).
"""
from __future__ import annotations

import array
import csv
import json
import math
import os
import shutil
import threading
import weakref
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from orchestrator.cosim.config import RunResult
from orchestrator.results.aggregate import GROUP_COLUMNS, AggregateTable, aggregate_groups
from orchestrator.results.export import atomic_open
from orchestrator.results.metrics import COLUMNS, METRICS, MetricsError, MetricsTable, _cell

__all__ = ["SPOOL_NAME", "RunSpool", "SpooledResults", "StreamedMetrics", "aggregate_streamed"]

SPOOL_NAME = ".eyecosim-runs.jsonl"


class RunSpool:
    """The append-only file of a sweep's finished runs (see the module docstring); thread-safe."""

    def __init__(self, folder: str | os.PathLike):
        self.path = Path(folder) / SPOOL_NAME
        self._handle = open(self.path, "wb")  # noqa: SIM115 -- open for the sweep, closed by `close`
        self._lock = threading.Lock()
        self.count = 0
        self.fmu_time_s = 0.0
        self.master_time_s = 0.0
        self.failed: list[tuple[int, RunResult]] = []
        self.unstored: dict[str, RunResult] = {}  # successful runs the store could not write

    def append(self, index: int, result: RunResult, stored: str | None, rows: list | None,
               skipped: bool = False) -> None:
        """One finished run (``stored``: its store entry's file name; ``rows``: its metric rows)."""
        record = {"run_id": result.run_id, "labels": dict(result.labels), "status": result.status,
                  "error": result.error, "wall_time_s": result.wall_time_s, "fmu_time_s": result.fmu_time_s,
                  "loop": result.loop, "start": result.start, "stored": stored, "rows": rows, "skipped": skipped}
        line = f"{int(index)}\t{json.dumps(record, ensure_ascii=True, allow_nan=True, default=str)}\n"
        with self._lock:
            self._handle.write(line.encode("ascii"))
            self.count += 1
            self.fmu_time_s += result.fmu_time_s
            if result.status == "ok":
                self.master_time_s += result.wall_time_s - result.fmu_time_s
                if stored is None:
                    self.unstored[result.run_id] = result
            else:
                self.failed.append((index, result))

    def close(self) -> None:
        """Flush the spool for reading (appending is over)."""
        with self._lock:
            if not self._handle.closed:
                self._handle.close()

    def remove(self) -> None:
        """Delete the spool file (the sweep failed or is interrupted)."""
        self.close()
        self.path.unlink(missing_ok=True)

    def detach(self, folder: str | os.PathLike) -> None:
        """Move the spool into a new ``folder`` (out of the result set, which is then swapped in),
        removed with it when this spool is garbage (the report that reads it is gone) or at exit."""
        self.close()
        folder = Path(folder)
        os.mkdir(folder)
        target = folder / self.path.name
        os.replace(self.path, target)
        self.path = target
        weakref.finalize(self, shutil.rmtree, str(folder), True)

    def records(self) -> Iterator[dict]:
        """Every record in sweep order (index order), one at a time."""
        self.close()
        indexes, offsets = array.array("q"), array.array("q")
        with open(self.path, "rb") as handle:
            offset = 0
            for line in handle:
                indexes.append(int(line[:line.index(b"\t")]))
                offsets.append(offset)
                offset += len(line)
        order = np.argsort(np.frombuffer(indexes, dtype=np.int64), kind="stable")
        positions = np.frombuffer(offsets, dtype=np.int64)[order]
        del indexes, order
        with open(self.path, "rb") as handle:
            for position in positions:
                handle.seek(int(position))
                line = handle.readline()
                yield json.loads(line[line.index(b"\t") + 1:])


def _result(record: Mapping, unstored: Mapping[str, RunResult]) -> RunResult:
    if record["run_id"] in unstored:
        return unstored[record["run_id"]]
    return RunResult(run_id=record["run_id"], labels=record["labels"], status=record["status"],
                     error=record["error"], wall_time_s=record["wall_time_s"], fmu_time_s=record["fmu_time_s"],
                     loop=record["loop"], start=str(record.get("start", "")))


class SpooledResults(Sequence):
    """The results of a spooled sweep in sweep order, as `RunResult`s without signals (read from the
    spool at each pass; indexing is not supported: iterate)."""

    def __init__(self, spool: RunSpool):
        self.spool = spool

    def __len__(self) -> int:
        return self.spool.count

    def __getitem__(self, index):
        raise TypeError("the results of a spooled sweep are iterated, not indexed")

    def __iter__(self) -> Iterator[RunResult]:
        for record in self.spool.records():
            yield _result(record, self.spool.unstored)

    def with_stored(self) -> Iterator[tuple[RunResult, str | None]]:
        """(result, its store entry's file name or None), in sweep order."""
        for record in self.spool.records():
            yield _result(record, self.spool.unstored), record["stored"]

    @property
    def failed(self) -> list[RunResult]:
        """The failed runs in sweep order (kept in memory)."""
        return [result for _, result in sorted(self.spool.failed, key=lambda item: item[0])]


class StreamedMetrics:
    """The metrics table of a spooled sweep: written and reduced by streaming over the spool. Any
    other `MetricsTable` method loads the whole table first (``rows``: every row in memory)."""

    def __init__(self, spool: RunSpool, errors: Sequence[str] = ()):
        if errors:
            raise MetricsError("; ".join(errors[:3]) + (f" and {len(errors) - 3} more" if len(errors) > 3 else ""))
        self.spool = spool
        self.failed = [result.run_id for result in SpooledResults(spool).failed]
        self.skipped = [r["run_id"] for r in spool.records() if r["skipped"]]
        self._length = sum(len(r["rows"] or ()) for r in spool.records())

    def __len__(self) -> int:
        return self._length

    def iter_rows(self) -> Iterator[dict]:
        """Every metric row in sweep order."""
        for record in self.spool.records():
            if record["status"] == "ok" and not record["skipped"]:
                yield from record["rows"] or ()

    @property
    def rows(self) -> list[dict]:
        return list(self.iter_rows())

    def table(self) -> MetricsTable:
        """The whole table in memory (for ``--verbose`` and callers that select or index)."""
        return MetricsTable(self.rows, self.failed, self.skipped)

    def __getattr__(self, name: str):
        if name.startswith("_") or name in ("spool", "failed", "skipped"):
            raise AttributeError(name)
        return getattr(self.table(), name)

    def to_csv(self, path: str | os.PathLike) -> Path:
        """``metrics.csv``, byte for byte what `MetricsTable.to_csv` writes, row by row; atomically."""
        with atomic_open(path, "w") as handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(COLUMNS)
            for row in self.iter_rows():
                writer.writerow([_cell(row[c]) for c in COLUMNS])
        return Path(path)

    def worst(self, by: Sequence[str] = GROUP_COLUMNS, metrics: Sequence[str] = METRICS):
        """`MetricsTable.worst`, one row at a time (memory: one float per group and metric)."""
        unknown = [c for c in (*by, *metrics) if c not in COLUMNS]
        if unknown:
            raise MetricsError(f"unknown column(s) {', '.join(unknown)}; columns are {', '.join(COLUMNS)}")
        out: dict[tuple[str, ...], dict[str, float]] = {}
        for row in self.iter_rows():
            worst = out.setdefault(tuple(str(row[c]) for c in by), dict.fromkeys(metrics, math.nan))
            for metric in metrics:
                value = float(row[metric])
                value = abs(value) if metric == "steady_state_error" else value
                if not math.isnan(value) and (math.isnan(worst[metric]) or value > worst[metric]):
                    worst[metric] = value
        return out


def aggregate_streamed(table: StreamedMetrics, failed_labels=()) -> AggregateTable:
    """`aggregate.aggregate_metrics` over a spooled sweep: each group's values of each metric gathered
    as float64 (8 bytes a value; exact quantiles need them), the rows never held."""
    groups: dict[tuple[str, ...], list[array.array]] = {}
    for row in table.iter_rows():
        columns = groups.setdefault(tuple(str(row[c]) for c in GROUP_COLUMNS),
                                    [array.array("d") for _ in METRICS])
        for column, metric in zip(columns, METRICS, strict=True):
            column.append(float(row[metric]))
    values = {key: {m: np.frombuffer(c, dtype=np.float64) for m, c in zip(METRICS, cols, strict=True)}
              for key, cols in groups.items()}
    return aggregate_groups(values, GROUP_COLUMNS, METRICS, failed_labels)
