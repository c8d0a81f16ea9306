"""Wall and CPU time of `eyecosim design --tune-alpha` per preset, with the ladder it measured.

Run: .venv/bin/python benchmarks/alpha_tuning.py [--presets paper identified] [--out DIR]

Needs the plant FMU (`eyecosim build`). Per preset: `presets.tune_alpha_preset` (identification, the
ladder's channel designs in parallel worker processes, the rung FMUs built and co-simulated on the 16
robots, the chosen rungs' PID, the summary), then the stage times of summary.json, the wall time and
the CPU time of this process and its children (the design workers, the C compiler), and the ladder.
Budget: <= 60 s per preset (issue 17).
"""
from __future__ import annotations

import argparse
import resource
import tempfile
import time

__all__ = ["main"]


def _cpu() -> float:
    own, children = (resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["paper", "identified"])
    parser.add_argument("--out", default=None, help="output root (default: a temporary folder)")
    args = parser.parse_args(argv)
    from orchestrator.study.alpha import ladder_table
    from orchestrator.study.presets import tune_alpha_preset

    out = args.out or tempfile.mkdtemp(prefix="eyecosim-alpha-bench-")
    for preset in args.presets:
        wall0, cpu0 = time.perf_counter(), _cpu()
        summary = tune_alpha_preset(preset, out)
        wall, cpu = time.perf_counter() - wall0, _cpu() - cpu0
        stages = summary["created"]["stage_seconds"]
        print(f"{preset}: wall {wall:.1f} s, CPU {cpu:.1f} s (this process and its children)")
        print("  stages: " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(stages.items())))
        print(ladder_table(summary["alpha_tuning"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
