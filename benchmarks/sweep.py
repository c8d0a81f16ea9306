"""Wall time of the paper sweep (480 runs x 3000 steps) with the default executor, and the split
between time inside FMU calls and the master's own overhead.

Run: .venv/bin/python benchmarks/sweep.py [--scenario scenarios/paper.toml] [--fmu-dir fmus] [-j N]
     .venv/bin/python benchmarks/sweep.py --toy      # the same size on the test fixtures' toy FMUs
     add --export DIR to also time writing HDF5 + MAT (apart and together) and the metrics of the whole
     sweep, and with --csv the run CSVs and the figures too (wall and CPU time of each, load after).

With --toy (or when the scenario's FMUs are not built) each run is the toy two-channel robot and
controller of tests/toy_fmus.py (pythonfmu, trivial models) with the paper's structure: two
saturated command connections (master blocks), two feedback connections, two references, 12
recorded variables, 5 x 16 x 3 x 2 = 480 runs of 3 s at h = 1 ms. That isolates the orchestrator's
cost; the paper figure adds the real plant and controller models.
Budget (issue): <= 60 s wall on 2 cores, goal 10 s.
"""
from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

__all__ = ["toy_runs", "main"]


def toy_runs(fmu_dir: Path, stop_time: float = 3.0, step_size: float = 1e-3):
    """480 RunConfigs of the paper's shape on the toy FMUs."""
    from toy_fmus import build_toy_controller, build_toy_robot

    from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig, SaturationConfig

    plant = str(build_toy_robot(fmu_dir, "Bench"))
    controller = str(build_toy_controller(fmu_dir, "Bench"))
    references = {
        "step_phi": (ReferenceConfig(("controller", "r1"), "step", {"amplitude": 0.1}),
                     ReferenceConfig(("controller", "r2"), "constant", {"value": 0.0})),
        "step_gamma": (ReferenceConfig(("controller", "r1"), "constant", {"value": 0.0}),
                       ReferenceConfig(("controller", "r2"), "step", {"amplitude": 0.1})),
    }
    runs = []
    for gain in (1.0, 2.0, 3.0, 4.0, 5.0):
        for variant in range(16):
            for level in (None, 2.5, 1.5):
                block = None if level is None else SaturationConfig(-level, level)
                for ref_name, refs in references.items():
                    runs.append(RunConfig(
                        run_id=f"g{gain:g}__p{variant:02d}__sat{level}__{ref_name}",
                        fmus=(FmuInstance("plant", plant, {"a": 0.99 - 0.001 * variant, "b": 0.01}),
                              FmuInstance("controller", controller, {"g": gain})),
                        connections=(Connection(("controller", "u1"), ("plant", "u1"), block),
                                     Connection(("controller", "u2"), ("plant", "u2"), block),
                                     Connection(("plant", "y1"), ("controller", "y1")),
                                     Connection(("plant", "y2"), ("controller", "y2"))),
                        references=refs, start_time=0.0, stop_time=stop_time, step_size=step_size,
                        record=tuple(("plant", v) for v in ("y1", "y2", "u1", "u2"))
                        + tuple(("controller", v) for v in ("r1", "r2", "u1", "u2", "y1", "y2")),
                        order=("plant", "controller"),
                        labels={"controller": f"g{gain:g}", "plant": f"p{variant:02d}",
                                "saturation": str(level), "reference": ref_name}))
    return runs


def _cpu() -> float:
    """CPU seconds of this process and its waited-for children (forked writers, workers)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _timed(label: str, work) -> None:
    wall, cpu = time.perf_counter(), _cpu()
    work()
    print(f"{label:<34} {time.perf_counter() - wall:7.2f} s wall, {_cpu() - cpu:7.2f} s CPU")


def _time_export(sweep, out: Path, csv: bool) -> None:
    """The files of a sweep stage: the run store and results.h5 over it (what a sweep writes), HDF5
    and MAT one after the other and together (the MAT in a forked process), metrics, and with ``csv`` the run CSVs and the figures (both over forked processes)."""
    from orchestrator.results import export, plots, run_file
    from orchestrator.results.result_file import write_results_h5

    out.mkdir(parents=True, exist_ok=True)
    (out / "store").mkdir(exist_ok=True)
    ok = [r for r in sweep.results if r.status == "ok"]
    _timed("run store (a run file per run)", lambda: [run_file.write_run_file(out / "store" / f"{i}.h5", r)
                                                      for i, r in enumerate(ok)])
    _timed("results.h5 over the store (links)", lambda: write_results_h5(
        out / "linked.h5", ok, {r.run_id: f"store/{i}.h5" for i, r in enumerate(ok)}))
    _timed("HDF5 (one file, a copy)", lambda: sweep.to_hdf5(out / "results.h5"))
    _timed("MAT", lambda: sweep.to_mat(out / "results.mat"))
    _timed("HDF5 + MAT together", lambda: export.write_hdf5_and_mat(
        sweep.results, out / "results.h5", out / "results.mat", configs=sweep.configs))
    table = []
    _timed("metrics", lambda: table.append(sweep.metrics()))
    if csv:
        _timed("CSV per run", lambda: export.write_run_csvs(
            [(r, out / "runs" / export.run_csv_name(r.run_id)) for r in sweep.results if r.status == "ok"]))
        _timed("plots (plot_sweep)", lambda: plots.plot_sweep(sweep.results, sweep.configs, out / "plots",
                                                             metrics=table[0]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper.toml"))
    parser.add_argument("--fmu-dir", default=None)
    parser.add_argument("-j", "--jobs", type=int, default=None)
    parser.add_argument("--toy", action="store_true", help="use the toy fixture FMUs")
    parser.add_argument("--export", metavar="DIR", default=None, help="also time the export into DIR")
    parser.add_argument("--csv", action="store_true", help="with --export: also one CSV per run")
    args = parser.parse_args(argv)

    from orchestrator.scenario.prepared import Prepared
    from orchestrator.sweep.executors import LocalExecutor, Progress
    from orchestrator.sweep.pipeline import SweepResult, execute, prepare

    if args.toy:
        scratch = tempfile.TemporaryDirectory(prefix="eyecosim-bench-")  # removed at exit
        runs = toy_runs(Path(scratch.name))
        prepared = Prepared(None, "toy", "", tuple(runs), {})
        what = "toy fixture sweep"
    else:
        try:
            prepared = prepare(args.scenario, args.fmu_dir)
        except Exception as exc:  # FMUs not built yet, etc.: say so instead of timing nothing
            print(f"cannot prepare {args.scenario}: {exc}\nbuild the FMUs (eyecosim build) or use --toy")
            return 2
        runs = list(prepared.runs)
        what = f"scenario {args.scenario}"
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    executor = LocalExecutor(args.jobs)
    n_steps = round((runs[0].stop_time - runs[0].start_time) / runs[0].step_size)
    print(f"{what}: {len(runs)} runs x {n_steps} steps, {executor.jobs} worker(s)")
    cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    sweep: SweepResult = execute(prepared, runs, executor, Progress(len(runs)), jobs=executor.jobs)
    cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the workers have been joined
    worker_cpu = (cpu_after.ru_utime - cpu_before.ru_utime) + (cpu_after.ru_stime - cpu_before.ru_stime)
    ok = [r for r in sweep.results if r.status == "ok"]
    fmu = sum(r.fmu_time_s for r in ok)
    run_wall = sum(r.wall_time_s for r in ok)
    print(f"wall time            {sweep.wall_time_s:8.2f} s  ({len(ok)} ok, {len(sweep.failed)} failed)")
    print(f"worker CPU time      {worker_cpu:8.2f} s  (/{executor.jobs} = {worker_cpu / executor.jobs:.2f} s: "
          "the wall time on otherwise idle cores)")
    print(f"run time, summed     {run_wall:8.2f} s  (over all workers)")
    print(f"  inside FMU calls   {fmu:8.2f} s  ({100 * fmu / run_wall:.0f} %)")
    print(f"  master overhead    {run_wall - fmu:8.2f} s  "
          f"({1e6 * (run_wall - fmu) / max(1, len(ok) * n_steps):.2f} us per step)")
    for failed in sweep.failed[:5]:
        print("FAILED", failed.error)
    if args.export:
        _time_export(sweep, Path(args.export), args.csv)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0 if not sweep.failed else 1


if __name__ == "__main__":
    sys.exit(main())
