"""Resident memory of a sweep's result path against its run count (issue 20 item 4): does it grow
with the signals of the runs, or stay flat once each run is stored?

A stand-in executor hands the run store (`ResumingExecutor` + `Collector`, what `run_sweep` uses)
N results shaped like the paper's (11 signals x 3001 float64, 265 KB each); it prints the process's
resident memory after every N/5 runs. ``--signals none`` stores attributes only (as ``eyecosim sweep
--signals none``); ``--keep`` keeps the signals in memory (what ``--csv``/``--mat``/``--plots`` need,
and what every sweep did before). The FMUs and metrics are left out: this measures what the result
path holds, not the runs. Without ``--keep`` the runs are spooled (`orchestrator.sweep.spool`,
what ``eyecosim sweep`` does when no export needs the signals) and, at the end, results.h5 and the
manifest are written from the spool; ``--no-spool`` keeps each run's record in memory (before issue
20 item 4).

    python benchmarks/store_memory.py -n 100000 --signals none
"""
from __future__ import annotations

import argparse
import io
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from orchestrator.cosim.config import FmuInstance, RunConfig, RunResult
from orchestrator.results.export import write_manifest, write_manifest_streamed
from orchestrator.results.result_file import write_results_h5
from orchestrator.sweep.collect import Collector
from orchestrator.sweep.resume import ResumingExecutor, RunStore
from orchestrator.sweep.spool import RunSpool


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _peak_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


class _Configs(Sequence):
    """N configurations made when asked (a lazy sweep: the inputs take no memory per run)."""

    def __init__(self, n: int):
        self.n = n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, index):
        if not 0 <= index < self.n:
            raise IndexError(index)
        return RunConfig(run_id=f"r{index:07d}", fmus=(FmuInstance("x", "X.fmu", {}),), connections=(), references=(),
                         start_time=0.0, stop_time=3.0, step_size=1e-3)


class _Synthetic:
    """Results of the paper's shape, one per configuration, through the progress hook."""

    def __init__(self, n: int, signals: bool = True):
        self.n = n
        self.signals = signals  # False: no signals made (a --signals none store writes none)
        self.time = np.arange(3001) * 1e-3

    def run(self, configs, progress=None, keep_results=True):
        results = []
        for index, config in enumerate(configs):
            rng = np.random.default_rng(index)
            result = RunResult(run_id=config.run_id, labels={"controller": "K", "plant": f"p{index}"}, status="ok",
                               time=self.time.copy() if self.signals else None,
                               signals={f"x.s{k}": np.cumsum(rng.standard_normal(3001)) for k in range(11)}
                               if self.signals else {},
                               units={f"x.s{k}": "rad" for k in range(11)})
            if progress is not None:
                progress.update(result)
            if keep_results:
                results.append(result)
            if (index + 1) % max(1, self.n // 5) == 0:
                print(f"{index + 1:7d} runs: resident {_rss_mb():7.1f} MB", flush=True)
        return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=5000)
    parser.add_argument("--signals", choices=("all", "none"), default="none")
    parser.add_argument("--keep", action="store_true", help="keep the signals in memory")
    parser.add_argument("--no-spool", action="store_true", help="keep each run's record in memory (the old way)")
    args = parser.parse_args()
    configs = _Configs(args.n)
    with tempfile.TemporaryDirectory(prefix="store-memory-") as folder:
        store = RunStore(Path(folder) / "store", {"X.fmu": "0" * 64}, signals=args.signals != "none")
        spool = None if args.keep or args.no_spool else RunSpool(folder)
        collector = Collector(keep_signals=args.keep, spool=spool)
        print(f"start: resident {_rss_mb():.1f} MB; {args.n} runs, signals {args.signals}, keep {args.keep}, "
              f"spool {spool is not None}")
        start = time.perf_counter()
        results = ResumingExecutor(_Synthetic(args.n, signals=args.signals != "none"), store, stream=io.StringIO(), reuse=False,
                                   collector=collector).run(configs)
        ran = time.perf_counter() - start
        stored = {run_id: f"store/{name}" for run_id, name in collector.stored.items()}
        write_results_h5(Path(folder) / "results.h5", results, stored, signals=args.signals != "none",
                         store_prefix="store/")
        manifest = {"format": "benchmark"}
        if spool is not None:
            write_manifest_streamed(Path(folder) / "manifest.json", manifest, results)
        else:
            write_manifest(Path(folder) / "manifest.json", {**manifest, "runs": [r.run_id for r in results]})
        disk = sum(p.stat().st_size for p in (Path(folder) / "store").iterdir()) / 1e6
        print(f"runs done in {ran:.1f} s; results.h5 + manifest in {time.perf_counter() - start - ran:.1f} s; "
              f"resident {_rss_mb():.1f} MB (peak {_peak_mb():.1f} MB); store {disk:.0f} MB")


if __name__ == "__main__":
    main()
