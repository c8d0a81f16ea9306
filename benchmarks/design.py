"""Wall time of every stage of the design pipeline, for both presets (`eyecosim design`).

Run: .venv/bin/python benchmarks/design.py [--out DIR]

Runs `run_design` + `write_design` for "paper" then "identified" in one process (as two
`eyecosim design` calls would, except that the robot identification, which both presets use, is done
once and shared) and prints a Markdown table of the stage times recorded in summary.json
(`created.stage_seconds`), plus the total and the process CPU time. Budget: both presets <= 60 s.
With --parallel it then times `run_designs` (both presets in parallel worker processes, what
`eyecosim reproduce` uses) and checks that it gives the same summaries as the serial run.
"""
from __future__ import annotations

import argparse
import tempfile
import time

__all__ = ["main"]

STAGES = ("problem", "hinf", "dk", "reduction", "printed", "pid", "analysis", "write", "total")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="output root (default: a temporary folder)")
    parser.add_argument("--parallel", action="store_true", help="also time run_designs (presets in parallel)")
    args = parser.parse_args(argv)
    from controller_fmu.design import write_design
    from orchestrator.study.presets import run_design, run_designs

    out = args.out or tempfile.mkdtemp(prefix="eyecosim-design-bench-")
    table: dict[str, dict[str, float]] = {}
    results = {}
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for preset in ("paper", "identified"):
        summary = write_design(run_design(preset), out)
        table[preset] = summary["created"]["stage_seconds"]
        results[preset] = summary
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    print("| stage | paper [s] | identified [s] |")
    print("|---|---|---|")
    for stage in STAGES:
        if stage in ("problem", "analysis", "write", "total"):
            cells = [table[p].get(stage, 0.0) for p in ("paper", "identified")]
            print(f"| {stage} | {cells[0]:.2f} | {cells[1]:.2f} |")
            continue
        for channel in ("phi", "gamma"):
            cells = [table[p].get(f"{channel}.{stage}", 0.0) for p in ("paper", "identified")]
            print(f"| {stage} ({channel}) | {cells[0]:.2f} | {cells[1]:.2f} |")
    print(f"\nboth presets: {wall:.1f} s wall, {cpu:.1f} s CPU of this process")
    for preset, summary in results.items():
        for name, ch in summary["channels"].items():
            print(f"{preset} {name}: gamma {ch['hinf']['gamma']:.4f}, mu history "
                  f"{[round(v, 4) for v in ch['mu']['history']]}, reduced {ch['mu']['peak_reduced']:.4f}")
    if args.parallel:
        wall0 = time.perf_counter()
        parallel = run_designs(("paper", "identified"))
        wall = time.perf_counter() - wall0
        same = all(parallel[p].summaries == results[p]["channels"] for p in parallel)
        print(f"\nrun_designs (presets in parallel processes): {wall:.1f} s wall; "
              f"{'same' if same else 'DIFFERENT'} summaries as the serial run")
        if not same:
            return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
