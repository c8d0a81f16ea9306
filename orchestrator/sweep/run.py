"""A whole sweep in one call: `run_sweep(SweepOptions(scenario, ...)) -> SweepReport`.

Prepares the scenario (validated, checked against the FMUs' model descriptions before anything runs),
executes its runs (a local process pool, a Dask cluster or a given executor; with ``store`` every
finished run is kept in ``OUT/store/`` and a rerun skips the stored ones, `orchestrator.sweep.resume`),
then writes into ``out`` (default ``results/<scenario name>``): ``runs/<run_id>.csv`` per successful
run, ``results.h5``, ``results.mat``, ``metrics.csv``, with more than one plant ``aggregate.csv``
(`orchestrator.results.aggregate`), ``plots/`` and ``manifest.json`` listing every file. With
``atomic`` every output goes into a staging folder beside ``out`` that replaces it in one rename at
the end (`orchestrator.results.output_folder`), so ``out`` holds the previous result set or the new
one, never a mix, and a second sweep on the same ``out`` is refused at once. `eyecosim run` and
`eyecosim sweep` are this call; `eyecosim reproduce` calls it for each of its sweeps.

Raises, before anything runs: `ScenarioError`, `FmuFileError`, `RunConfigError`, `OutputFolderError`,
`RunSelectionError`, `DaskExecutorError`; `SweepInterrupted` (a KeyboardInterrupt) when interrupted.
A run that fails does not stop the others: it is in ``report.sweep.failed`` and makes ``status`` 1.
"""
from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence, TextIO

from orchestrator.cosim.config import RunConfig
from orchestrator.results.aggregate import aggregate_metrics, plant_count
from orchestrator.results.output_folder import OutputFolder, check_output_folder, file_name, list_files
from orchestrator.scenario.prepared import Prepared

from .dask_executor import DaskExecutor, check_scheduler
from .executors import Executor, InProcessExecutor, LocalExecutor, Progress, check_run_timeout, default_jobs
from .pipeline import SweepResult, execute, prepare
from .resume import ResumingExecutor, RunStore

__all__ = ["SweepOptions", "SweepReport", "SweepInterrupted", "RunSelectionError", "run_sweep", "default_out",
           "SWEEP_OUTPUTS"]

#: What a sweep writes into its output folder (the folder may hold nothing else).
SWEEP_OUTPUTS = ("runs", "plots", "results.h5", "results.mat", "metrics.csv", "aggregate.csv", "manifest.json",
                 "store")


class RunSelectionError(ValueError):
    """``SweepOptions.select`` refused the scenario's runs (e.g. an unknown run id)."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: nothing was written; ``store`` is the run store that keeps the finished runs."""

    def __init__(self, out: Path, store: Path | None):
        super().__init__(str(out))
        self.out, self.store = out, store


@dataclass(frozen=True)
class SweepOptions:
    """What to sweep and how.

    ``select(runs) -> runs`` picks the runs to execute (raise `RunSelectionError` to refuse);
    ``executor`` overrides the local pool / ``scheduler``; ``run_timeout`` overrides the scenario's
    ``simulation.run_timeout`` and ``memory_limit`` its ``simulation.memory_limit`` (`memory_limit`); ``command`` names the caller in the messages (``eyecosim <command>:``).
    """

    scenario: str | Path
    out: str | Path | None = None  # None: results/<scenario name>
    fmu_dir: str | Path | None = None  # None: the FMU folder of fmibuild.paths
    jobs: int | None = None  # worker processes; None: one per core
    run_timeout: float | None = None  # [s] per run
    memory_limit: int | None = None  # [bytes] per worker, 0 = none; None: the scenario's, $EYECOSIM_MEMORY_LIMIT, default
    scheduler: str | None = None  # a Dask scheduler address
    store: bool = True  # keep OUT/store/ and resume from it
    fresh: bool = False  # with store: run everything again, replacing the stored runs
    csv: bool = True  # runs/<run_id>.csv
    plots: bool = True
    aggregate: bool = True  # aggregate.csv when the sweep has more than one plant
    atomic: bool = True  # False: write straight into ``out`` (a caller's own staging folder)
    select: Callable[[Sequence[RunConfig]], Sequence[RunConfig]] | None = None
    executor: Executor | None = None
    command: str = "sweep"

    def __post_init__(self):
        if self.jobs is not None and (not isinstance(self.jobs, int) or self.jobs < 1):
            raise ValueError(f"-j/--jobs {self.jobs}; expected an integer >= 1")
        if self.run_timeout is not None:
            check_run_timeout(self.run_timeout, "--run-timeout")


@dataclass
class SweepReport:
    """What a sweep produced: its folder, the runs' results, the metrics (None if they failed)."""

    out: Path
    sweep: SweepResult
    table: object | None = None  # orchestrator.results.metrics.MetricsTable
    aggregate: object | None = None  # orchestrator.results.aggregate.AggregateTable
    problems: list[str] = field(default_factory=list)  # metrics / aggregate / plots steps that failed

    @property
    def status(self) -> int:
        """0 when every run and every output succeeded, else 1 (the exit code of `eyecosim sweep`)."""
        return 1 if self.sweep.failed or self.problems else 0


def default_out(scenario_name: str) -> Path:
    """``results/<scenario name>``, the name made a plain, short file name."""
    return Path("results") / file_name(re.sub(r"[^A-Za-z0-9_.=+,-]", "_", scenario_name).lstrip(".") or "scenario")


def run_sweep(options: SweepOptions, *, stream: TextIO | None = None, tables: TextIO | None = None) -> SweepReport:
    """Prepare, execute and write the sweep of ``options``; progress and failures go to ``stream``
    (default stderr), the metrics and aggregate tables to ``tables`` (default: not printed)."""
    stream = stream or sys.stderr
    if options.scheduler and options.executor is None:
        check_scheduler(options.scheduler)  # first: a bad address is one line in seconds, not a wait or a traceback
    if options.out and options.atomic:
        check_output_folder(options.out, SWEEP_OUTPUTS)  # before any work
    prepared = prepare(options.scenario, options.fmu_dir)
    runs = prepared.runs if options.select is None else options.select(prepared.runs)  # lazy for a huge sweep
    out_dir = Path(options.out) if options.out else default_out(prepared.scenario.name)
    store = out_dir / "store" if options.store else None
    if not options.atomic:
        out_dir.mkdir(parents=True, exist_ok=True)
        return _execute_and_write(options, prepared, runs, out_dir, out_dir, None, stream, tables)
    try:
        with OutputFolder(out_dir, options.command, SWEEP_OUTPUTS, store=options.store) as folder:
            return _execute_and_write(options, prepared, runs, folder.out, folder.stage, folder, stream, tables)
    except SweepInterrupted:
        raise
    except KeyboardInterrupt as exc:
        raise SweepInterrupted(out_dir, store) from exc


def _executor(options: SweepOptions, prepared: Prepared, n_runs: int, out_dir: Path, stream: TextIO):
    """The executor of ``options`` (given, Dask or a local pool; wrapped by the run store) and its job count."""
    run_timeout = options.run_timeout if options.run_timeout is not None else prepared.scenario.run_timeout
    executor = options.executor
    if executor is None and options.scheduler:
        executor = DaskExecutor(options.scheduler, run_timeout=run_timeout)
    if executor is None:  # even one run goes to a worker process: a crash or hang is a failed record
        memory = options.memory_limit if options.memory_limit is not None else prepared.scenario.memory_limit
        executor = LocalExecutor(min(options.jobs or default_jobs(), max(1, n_runs)), run_timeout=run_timeout,
                                 memory_limit=memory)
    jobs = 1 if isinstance(executor, InProcessExecutor) else getattr(executor, "jobs", None)
    if options.store:
        executor = ResumingExecutor(executor, RunStore(out_dir / "store", prepared.fmu_hashes), stream=stream,
                                    reuse=not options.fresh)
    return executor, jobs


def _execute_and_write(options: SweepOptions, prepared: Prepared, runs, out_dir: Path, stage: Path,
                       folder: OutputFolder | None, stream: TextIO, tables: TextIO | None) -> SweepReport:
    """Run ``runs``, write every output into ``stage`` (the manifest last) and swap it in."""
    executor, jobs = _executor(options, prepared, len(runs), out_dir, stream)
    print(f"eyecosim {options.command}: {len(runs)} run(s) of '{prepared.scenario_path}' -> {out_dir}",
          file=stream)
    sweep = execute(prepared, runs, executor, Progress(len(runs), stream=stream), jobs=jobs)
    if getattr(executor, "jobs", None) is not None and sweep.jobs is None:
        sweep.jobs = executor.jobs  # a Dask cluster's thread count is known once connected
    report = SweepReport(out_dir, sweep)
    for failed in sweep.failed:
        print(f"FAILED {failed.error}", file=stream)
    if options.csv:
        sweep.to_csv_dir(stage / "runs")
    sweep.to_hdf5_and_mat(stage / "results.h5", stage / "results.mat")
    _metrics(options, report, stage, stream, tables)
    if options.plots and len(sweep.failed) < len(sweep.results):
        _plots(options, report, stage, stream)
    files = folder.files() if folder is not None else list_files(stage)
    sweep.write_manifest(stage / "manifest.json", files=[*files, "manifest.json"])
    if folder is not None:
        folder.commit()
    return report


def _problem(options: SweepOptions, report: SweepReport, text: str, stream: TextIO) -> None:
    report.problems.append(text)
    print(f"eyecosim {options.command}: {text}", file=stream)


def _metrics(options: SweepOptions, report: SweepReport, stage: Path, stream: TextIO, tables: TextIO | None) -> None:
    """metrics.csv and, with more than one plant, aggregate.csv (worst / mean / percentiles per controller)."""
    try:
        report.table = report.sweep.metrics()
    except (ValueError, KeyError) as exc:  # MetricsError is a ValueError
        _problem(options, report, f"metrics: {exc}", stream)
        return
    report.table.to_csv(stage / "metrics.csv")
    if tables is not None:
        print(report.table.format_table(), file=tables)
    configs = report.sweep.configs
    if not options.aggregate or plant_count(c.labels for c in configs) <= 1:
        return
    try:
        report.aggregate = aggregate_metrics(report.table, failed_labels=[r.labels for r in report.sweep.failed])
    except ValueError as exc:
        _problem(options, report, f"aggregate: {exc}", stream)
        return
    report.aggregate.to_csv(stage / "aggregate.csv")
    if tables is not None:
        print(report.aggregate.format_table(), file=tables)


def _plots(options: SweepOptions, report: SweepReport, stage: Path, stream: TextIO) -> None:
    """The sweep's plots (`orchestrator.results.plots` owns what is drawn) into ``stage/plots``."""
    from orchestrator.results import plots  # matplotlib: imported only when plots are drawn

    sweep = report.sweep
    try:
        plots.plot_sweep(sweep.results, sweep.configs, stage / "plots", metrics=report.table)
    except (ValueError, KeyError) as exc:
        _problem(options, report, f"plots: {exc}", stream)
