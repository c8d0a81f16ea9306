"""Resident memory of a sweep's result path against its run count (issue 20 item 4): does it grow
with the signals of the runs, or stay flat once each run is stored?

A stand-in executor hands the run store (`ResumingExecutor` + `Collector`, what `run_sweep` uses)
N results shaped like the paper's (11 signals x 3001 float64, 265 KB each); it prints the process's
resident memory after every N/5 runs. ``--signals none`` stores attributes only (as ``eyecosim sweep
--signals none``); ``--keep`` keeps the signals in memory (what ``--csv``/``--mat``/``--plots`` need,
and what every sweep did before). The FMUs and metrics are left out: this measures what the result
path holds, not the runs.

    python benchmarks/store_memory.py -n 20000 --signals none
"""
from __future__ import annotations

import argparse
import io
import tempfile
import time
from pathlib import Path

import numpy as np

from orchestrator.cosim.config import FmuInstance, RunConfig, RunResult
from orchestrator.sweep.collect import Collector
from orchestrator.sweep.resume import ResumingExecutor, RunStore


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


class _Synthetic:
    """Results of the paper's shape, one per configuration, through the progress hook."""

    def __init__(self, n: int):
        self.n = n
        self.time = np.arange(3001) * 1e-3

    def run(self, configs, progress=None):
        results = []
        for index, config in enumerate(configs):
            rng = np.random.default_rng(index)
            result = RunResult(run_id=config.run_id, labels={"controller": "K"}, status="ok", time=self.time.copy(),
                               signals={f"x.s{k}": np.cumsum(rng.standard_normal(3001)) for k in range(11)},
                               units={f"x.s{k}": "rad" for k in range(11)})
            if progress is not None:
                progress.update(result)
            results.append(result)
            if (index + 1) % max(1, self.n // 5) == 0:
                print(f"{index + 1:7d} runs: resident {_rss_mb():7.1f} MB", flush=True)
        return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=5000)
    parser.add_argument("--signals", choices=("all", "none"), default="none")
    parser.add_argument("--keep", action="store_true", help="keep the signals in memory")
    args = parser.parse_args()
    configs = [RunConfig(run_id=f"r{i:07d}", fmus=(FmuInstance("x", "X.fmu", {}),), connections=(), references=(),
                         start_time=0.0, stop_time=3.0, step_size=1e-3) for i in range(args.n)]
    with tempfile.TemporaryDirectory(prefix="store-memory-") as folder:
        store = RunStore(Path(folder) / "store", {"X.fmu": "0" * 64}, signals=args.signals != "none")
        collector = Collector(keep_signals=args.keep)
        print(f"start: resident {_rss_mb():.1f} MB; {args.n} runs, signals {args.signals}, keep {args.keep}")
        start = time.perf_counter()
        ResumingExecutor(_Synthetic(args.n), store, stream=io.StringIO(), reuse=False, collector=collector).run(configs)
        disk = sum(p.stat().st_size for p in (Path(folder) / "store").iterdir()) / 1e6
        print(f"done in {time.perf_counter() - start:.1f} s; resident {_rss_mb():.1f} MB; store {disk:.0f} MB")


if __name__ == "__main__":
    main()
