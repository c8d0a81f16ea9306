"""``eyecosim sweep SCENARIO [--out DIR] [-j N] [--fmu-dir DIR]``: every run of a scenario's sweep.

Loads and validates the scenario, checks its connections against the FMUs' model descriptions,
runs everything on a local process pool, then writes into ``--out`` (default ``results/<name>``):
``runs/<run_id>.csv`` per successful run, ``results.h5``, ``results.mat``, ``metrics.csv``,
``manifest.json`` and ``plots/``; prints the metrics table. With more than one plant it also writes
``aggregate.csv`` (worst / mean / p50 / p95 / p99 of each metric over the plants, per controller,
saturation, reference and channel; `orchestrator.results.aggregate`) and prints it. ``sweep`` stores each
finished run in ``OUT/store/`` and a rerun of the same command skips the stored runs
(`orchestrator.sweep.resume`; ``--fresh`` ignores them); ``--scheduler ADDRESS`` runs on a Dask cluster
(`orchestrator.sweep.dask_executor`). Exit code 0 when every run succeeded,
1 when any run failed (each named on stderr with its error), 2 when the scenario or an FMU is
invalid, ``--out`` cannot be used (an existing file, not writable, a folder of other files, in use by
another command) or the Dask scheduler cannot be reached (nothing is run then), 130 when interrupted
(Ctrl-C; nothing written). Every output goes into a staging folder beside ``--out`` that replaces it
in one rename at the end (`orchestrator.results.output_folder`), so ``--out`` always holds one complete
result set, the previous or the new one, whose ``manifest.json`` lists every file of it.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_arguments", "run", "add_common_arguments", "run_pipeline", "default_out", "SWEEP_OUTPUTS"]


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments ``run`` and ``sweep`` share."""
    parser.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/paper.toml")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output folder (default: results/<scenario name>)")
    parser.add_argument("--fmu-dir", metavar="DIR", default=None,
                        help="folder with the built FMUs (default: the project's fmus/)")
    parser.add_argument("--no-csv", action="store_true", help="do not write a CSV per run")
    parser.add_argument("--no-plots", action="store_true", help="do not draw plots")
    parser.add_argument("--max-fmu-bytes", metavar="SIZE", default=None,
                        help="refuse an FMU whose members expand to more than SIZE bytes (e.g. 300M, 1G; "
                             "default $EYECOSIM_FMU_MAX_BYTES or 256M)")
    parser.add_argument("--run-timeout", metavar="SECONDS", type=float, default=None,
                        help="time limit of each run; a run over it fails and the others go on (default: "
                             "the scenario's simulation.run_timeout, else 60 s + 0.05 s per step)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``eyecosim sweep``."""
    add_common_arguments(parser)
    parser.add_argument("-j", "--jobs", type=int, default=None, metavar="N",
                        help="worker processes (default: the number of cores)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run on a Dask cluster (distributed scheduler address, e.g. tcp://host:8786)")
    parser.add_argument("--fresh", action="store_true",
                        help="run everything again, ignoring (and replacing) the runs stored in OUT/store (default: resume from them)")


def _plots(sweep, out_dir: Path, table) -> list[Path]:
    """Draw the sweep's plots with orchestrator.results.plots (the plotting module owns what is drawn)."""
    from orchestrator.results import plots

    return list(plots.plot_sweep(sweep.results, sweep.configs, out_dir / "plots", metrics=table) or [])


def _aggregate(sweep, table, out_dir: Path, err, command: str) -> int:
    """With more than one plant: worst / mean / percentiles per controller -> aggregate.csv, printed."""
    from orchestrator.results.aggregate import aggregate_metrics, plant_count

    if plant_count(c.labels for c in sweep.configs) <= 1:
        return 0
    try:
        aggregate = aggregate_metrics(table, failed_labels=[r.labels for r in sweep.failed])
    except ValueError as exc:
        print(f"eyecosim {command}: aggregate: {exc}", file=err)
        return 1
    aggregate.to_csv(out_dir / "aggregate.csv")
    print(aggregate.format_table())
    return 0


SWEEP_OUTPUTS = ("runs", "plots", "results.h5", "results.mat", "metrics.csv", "aggregate.csv", "manifest.json",
                 "store")


def default_out(scenario_name: str) -> Path:
    """``results/<scenario name>``, the name made a plain, short file name."""
    import re

    from orchestrator.results.output_folder import file_name

    return Path("results") / file_name(re.sub(r"[^A-Za-z0-9_.=+,-]", "_", scenario_name).lstrip(".") or "scenario")


def run_pipeline(args: argparse.Namespace, select=None, executor=None) -> int:
    """Prepare, execute, export, metrics, plots; ``select(runs, parser)`` picks the runs to execute.

    Everything is written into a staging folder that replaces ``--out`` in one rename at the end
    (`orchestrator.results.output_folder`): ``--out`` holds the previous result set or the new one, never a
    mix, whatever stops the command; a second command on the same ``--out`` is refused at once.
    """
    from orchestrator.cosim.fmu_files import FmuFileError
    from orchestrator.cosim.master import RunConfigError
    from orchestrator.results.output_folder import OutputFolder, OutputFolderError, check_output_folder
    from orchestrator.scenario import ScenarioError
    from orchestrator.sweep.pipeline import prepare

    err = sys.stderr
    jobs = getattr(args, "jobs", None)
    if jobs is not None and jobs < 1:
        args.parser.error(f"-j/--jobs {jobs}; expected an integer >= 1")
    if getattr(args, "run_timeout", None) is not None:
        from orchestrator.sweep.executors import check_run_timeout

        try:
            check_run_timeout(args.run_timeout, "--run-timeout")
        except ValueError as exc:
            args.parser.error(str(exc))
    if getattr(args, "max_fmu_bytes", None):
        from fmibuild.archive import set_max_fmu_bytes

        try:
            set_max_fmu_bytes(args.max_fmu_bytes)  # through the environment: worker processes see it too
        except ValueError as exc:
            args.parser.error(str(exc))
    resuming = hasattr(args, "fresh")  # only commands that offer --fresh keep a run store
    try:
        if args.out:
            check_output_folder(args.out, SWEEP_OUTPUTS)  # before any work
        prepared = prepare(args.scenario, args.fmu_dir)
    except (ScenarioError, FmuFileError, RunConfigError, OutputFolderError) as exc:
        print(f"eyecosim {args.command}: {exc}", file=err)
        return 2
    runs = prepared.runs if select is None else select(prepared.runs, args.parser)  # lazy for a huge sweep
    out_dir = Path(args.out) if args.out else default_out(prepared.scenario.name)
    try:
        with OutputFolder(out_dir, args.command, SWEEP_OUTPUTS, store=resuming) as folder:
            return _execute_and_write(args, prepared, runs, executor, folder, resuming)
    except OutputFolderError as exc:
        print(f"eyecosim {args.command}: {exc}", file=err)
        return 2
    except KeyboardInterrupt:
        kept = f"; the finished runs are kept in '{out_dir / 'store'}': rerun to resume" if resuming else ""
        print(f"\neyecosim {args.command}: interrupted; nothing was written{kept}", file=err)
        return 130


def _execute_and_write(args, prepared, runs, executor, folder, resuming: bool) -> int:
    """Run ``runs`` (stored in ``--out``/store when resuming), write every output into the stage,
    the manifest last, and swap the stage in."""
    from orchestrator.sweep.executors import InProcessExecutor, LocalExecutor, Progress, default_jobs
    from orchestrator.sweep.pipeline import execute

    err = sys.stderr
    jobs = getattr(args, "jobs", None)
    out_dir, stage = folder.out, folder.stage
    cluster_errors: tuple[type[Exception], ...] = ()
    run_timeout = args.run_timeout if getattr(args, "run_timeout", None) is not None else \
        prepared.scenario.run_timeout
    if executor is None and getattr(args, "scheduler", None):
        from orchestrator.sweep.dask_executor import DaskExecutor, DaskExecutorError

        executor = DaskExecutor(args.scheduler, run_timeout=run_timeout)
        cluster_errors = (DaskExecutorError,)
    if executor is None:  # even one run goes to a worker process: a crash or hang is a failed record
        executor = LocalExecutor(min(jobs or default_jobs(), max(1, len(runs))), run_timeout=run_timeout)
    jobs_used = 1 if isinstance(executor, InProcessExecutor) else getattr(executor, "jobs", None)
    if resuming:
        from orchestrator.sweep.resume import ResumingExecutor, RunStore

        executor = ResumingExecutor(executor, RunStore(out_dir / "store", prepared.fmu_hashes), stream=err,
                                    reuse=not args.fresh)
    print(f"eyecosim {args.command}: {len(runs)} run(s) of '{prepared.scenario_path}' -> {out_dir}", file=err)
    try:
        sweep = execute(prepared, runs, executor, Progress(len(runs), stream=err), jobs=jobs_used)
    except cluster_errors as exc:
        print(f"eyecosim {args.command}: {exc}", file=err)
        return 2
    if getattr(executor, "jobs", None) is not None and sweep.jobs is None:
        sweep.jobs = executor.jobs  # a Dask cluster's thread count is known once connected
    status = 0
    for failed in sweep.failed:
        print(f"FAILED {failed.error}", file=err)
        status = 1
    if not args.no_csv:
        sweep.to_csv_dir(stage / "runs")
    sweep.to_hdf5(stage / "results.h5")
    sweep.to_mat(stage / "results.mat")
    table = None
    try:
        table = sweep.metrics()
    except (ValueError, KeyError) as exc:  # MetricsError is a ValueError
        print(f"eyecosim {args.command}: metrics: {exc}", file=err)
        status = 1
    else:
        table.to_csv(stage / "metrics.csv")
        print(table.format_table())
        status = max(status, _aggregate(sweep, table, stage, err, args.command))
    if not args.no_plots and len(sweep.failed) < len(sweep.results):
        try:
            _plots(sweep, stage, table)
        except ImportError as exc:
            print(f"eyecosim {args.command}: plots skipped: {exc}", file=err)
        except (ValueError, KeyError) as exc:
            print(f"eyecosim {args.command}: plots: {exc}", file=err)
            status = 1
    sweep.write_manifest(stage / "manifest.json", files=[*folder.files(), "manifest.json"])
    folder.commit()
    ok = len(sweep.results) - len(sweep.failed)
    print(f"eyecosim {args.command}: {ok} ok, {len(sweep.failed)} failed, {sweep.wall_time_s:.1f} s "
          f"(FMU {sweep.fmu_time_s():.1f} s, master {sweep.master_time_s():.1f} s summed over runs)", file=err)
    return status


def run(args: argparse.Namespace) -> int:
    """Execute ``eyecosim sweep``."""
    return run_pipeline(args)
