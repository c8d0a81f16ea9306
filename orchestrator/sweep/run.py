"""A whole sweep in one call: `run_sweep(SweepOptions(scenario, ...)) -> SweepReport`.

Prepares the scenario (validated, checked against the FMUs' model descriptions before anything runs),
executes its runs (a local process pool, a Dask cluster or a given executor), writing every
successful run as it comes back into the run store ``OUT/store/`` (`orchestrator.sweep.resume`; with
``store`` a rerun skips the runs stored there) and computing its metrics then, so that a run's
signals leave memory once written (unless an export needs them); without an export (no ``csv``, ``mat``
or ``plots``) nothing of a run stays in memory: it is spooled to a file in the staging folder
(`orchestrator.sweep.spool`), so the sweep's memory does not grow with its run count. Then, into ``out`` (default
``results/<scenario name>``): ``results.h5`` — the store's runs, linked, not copied
(`orchestrator.results.result_file`) — ``metrics.csv``, with more than one plant ``aggregate.csv``
(`orchestrator.results.aggregate`), and only when asked ``runs/<run_id>.csv`` (``csv``),
``results.mat`` (``mat``) and ``plots/`` (``plots``); ``manifest.json`` last, listing every file. With
``atomic`` every output goes into a staging folder beside ``out`` that replaces it in one rename at
the end (`orchestrator.results.output_folder`), so ``out`` holds the previous result set or the new
one, never a mix, and a second sweep on the same ``out`` is refused at once; a write that fails
(a full disk) raises `ResultWriteError` naming the file. `eyecosim run` and `eyecosim sweep` are
this call; `eyecosim reproduce` calls it for each of its sweeps.

Raises, before anything runs: `ScenarioError`, `FmuFileError`, `RunConfigError`, `OutputFolderError`,
`RunSelectionError`, `DaskExecutorError`; `SweepInterrupted` (a KeyboardInterrupt) when interrupted.
A run that fails does not stop the others: it is in ``report.sweep.failed`` and makes ``status``
``"failed"`` (``exit_code`` 1).
`ResultWriteError` when an output cannot be written (the previous results stay whole).
"""
from __future__ import annotations

import logging
import os
import re
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence, TextIO

from orchestrator.cosim.config import RunConfig, Status
from orchestrator.results.aggregate import aggregate_metrics, plant_count
from orchestrator.results.output_folder import STORE, OutputFolder, check_output_folder, file_name, list_files
from orchestrator.results.result_file import write_results_h5
from orchestrator.results.write_errors import write_or_name
from orchestrator.scenario import Scenario
from orchestrator.scenario.prepared import Prepared

from .collect import Collector
from .dask_executor import DaskExecutor, check_scheduler
from .executors import Executor, InProcessExecutor, LocalExecutor, Progress, check_run_timeout, default_jobs
from .grouping import GroupingExecutor
from .pipeline import SweepResult, execute, prepare
from .resume import ResumingExecutor, RunStore
from .spool import SPOOL_NAME, RunSpool, StreamedMetrics, aggregate_streamed

logger = logging.getLogger(__name__)

__all__ = ["SIGNALS", "SweepOptions", "SweepReport", "SweepInterrupted", "RunSelectionError", "run_sweep", "default_out",
           "SWEEP_OUTPUTS"]

#: What ``--signals`` takes: every recorded signal in the store, or none (metrics and aggregates only).
SIGNALS = ("all", "none")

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

    scenario: str | Path | Scenario  # a .toml / .ssp file, or a loaded (and maybe modified) Scenario
    out: str | Path | None = None  # None: results/<scenario name>
    fmu_dir: str | Path | None = None  # None: the FMU folder of fmibuild.paths
    jobs: int | None = None  # worker processes; None: one per core
    run_timeout: float | None = None  # [s] per run
    memory_limit: int | None = None  # [bytes] per worker, 0 = none; None: the scenario's, $EYECOSIM_MEMORY_LIMIT, default
    scheduler: str | None = None  # a Dask scheduler address
    store: bool = True  # keep OUT/store/ and resume from it
    fresh: bool = False  # with store: run everything again, replacing the stored runs
    csv: bool = False  # export runs/<run_id>.csv
    mat: bool = False  # export results.mat
    plots: bool = False  # draw plots/ (seconds for a large sweep: on request)
    signals: str = "all"  # "none": run files hold metrics' inputs only, no signals (the numbers only)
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
        if self.signals not in SIGNALS:
            raise ValueError(f"--signals {self.signals!r}; expected one of {', '.join(SIGNALS)}")
        if self.signals == "none" and (self.csv or self.mat or self.plots):
            raise ValueError("--signals none records no signals: it cannot be combined with --csv, --mat or --plots")


@dataclass
class SweepReport:
    """What a sweep produced: its folder, the runs' results, the metrics (None if they failed)."""

    out: Path
    sweep: SweepResult
    table: object | None = None  # orchestrator.results.metrics.MetricsTable
    aggregate: object | None = None  # orchestrator.results.aggregate.AggregateTable
    problems: list[str] = field(default_factory=list)  # metrics / aggregate / plots steps that failed

    @property
    def status(self) -> Status:
        """``"ok"`` when every run and every output succeeded, else ``"failed"`` (a `Status`, the type of
        `RunResult.status`)."""
        return "failed" if self.sweep.failed or self.problems else "ok"

    @property
    def exit_code(self) -> int:
        """The exit code of `eyecosim sweep`: 0 for ``"ok"``, 1 for ``"failed"``."""
        return 0 if self.status == "ok" else 1


class _LogStream:
    """A text stream whose lines go to this module's logger (INFO), for library calls."""

    def __init__(self):
        self._pending = ""

    def write(self, text: str) -> int:
        lines = (self._pending + text).split("\n")
        self._pending = lines.pop()
        for line in lines:
            if line.strip():
                logger.info("%s", line.strip("\r"))
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False


def default_out(scenario_name: str) -> Path:
    """``results/<scenario name>``, the name made a plain, short file name."""
    return Path("results") / file_name(re.sub(r"[^A-Za-z0-9_.=+,-]", "_", scenario_name).lstrip(".") or "scenario")


def run_sweep(options: SweepOptions, *, stream: TextIO | None = None, tables: TextIO | None = None) -> SweepReport:
    """Prepare, execute and write the sweep of ``options``; progress and failures go to ``stream``
    (default: the ``orchestrator.sweep.run`` logger, a library call prints nothing), the metrics and
    aggregate tables to ``tables`` (default: not printed)."""
    stream = stream or _LogStream()  # a library call prints nothing: its lines go to logging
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
        with OutputFolder(out_dir, options.command, SWEEP_OUTPUTS, store=True) as folder:  # results.h5 links into it
            return _execute_and_write(options, prepared, runs, folder.out, folder.stage, folder, stream, tables)
    except SweepInterrupted:
        raise
    except KeyboardInterrupt as exc:
        raise SweepInterrupted(out_dir, store) from exc


def _executor(options: SweepOptions, prepared: Prepared, n_runs: int, out_dir: Path, stream: TextIO,
              collector: Collector):
    """The executor of ``options`` (given, Dask or a local pool; wrapped by the run store, which every
    run is written to and, with ``options.store``, resumed from) and its job count."""
    run_timeout = options.run_timeout if options.run_timeout is not None else prepared.scenario.run_timeout
    executor = options.executor
    if executor is None and options.scheduler:
        executor = DaskExecutor(options.scheduler, run_timeout=run_timeout)
    if executor is None:  # even one run goes to a worker process: a crash or hang is a failed record
        memory = options.memory_limit if options.memory_limit is not None else prepared.scenario.memory_limit
        executor = LocalExecutor(min(options.jobs or default_jobs(), max(1, n_runs)), run_timeout=run_timeout,
                                 memory_limit=memory)
    jobs = 1 if isinstance(executor, InProcessExecutor) else getattr(executor, "jobs", None)
    executor = GroupingExecutor(executor)  # runs that share their start simulate it once (cosim.checkpoint)
    store = RunStore(out_dir / "store", prepared.fmu_hashes, signals=options.signals != "none")
    executor = ResumingExecutor(executor, store, stream=stream, reuse=options.store and not options.fresh,
                                collector=collector)
    return executor, jobs


def _execute_and_write(options: SweepOptions, prepared: Prepared, runs, out_dir: Path, stage: Path,
                       folder: OutputFolder | None, stream: TextIO, tables: TextIO | None) -> SweepReport:
    """Run ``runs`` (each written to the store as it comes back), write ``results.h5`` over the store,
    the metrics, the exports asked for, the manifest last, and swap the stage in."""
    keep = options.csv or options.mat or options.plots  # exports read the signals from memory at the end
    spool = None if keep else RunSpool(stage)  # nothing of a run stays in memory (orchestrator.sweep.spool)
    try:
        return _execute_collected(options, prepared, runs, out_dir, stage, folder, stream, tables,
                                  Collector(keep_signals=keep, spool=spool))
    except BaseException:
        if spool is not None:
            spool.remove()
        raise


def _execute_collected(options: SweepOptions, prepared: Prepared, runs, out_dir: Path, stage: Path,
                       folder: OutputFolder | None, stream: TextIO, tables: TextIO | None,
                       collector: Collector) -> SweepReport:
    """`_execute_and_write` with its collector (spooling or not)."""
    executor, jobs = _executor(options, prepared, len(runs), out_dir, stream, collector)
    stale_possible = executor.store.has_entries()  # an empty store before the sweep has no stale entry
    print(f"eyecosim {options.command}: {len(runs)} run(s) of '{prepared.scenario_path}' -> {out_dir}",
          file=stream)
    sweep = execute(prepared, runs, executor, Progress(len(runs), stream=stream), jobs=jobs)
    if getattr(executor, "jobs", None) is not None and sweep.jobs is None:
        sweep.jobs = executor.jobs  # a Dask cluster's thread count is known once connected
    report = SweepReport(out_dir, sweep)
    for failed in sweep.failed:
        print(f"FAILED {failed.error}", file=stream)
    stored = {run_id: f"{STORE}/{name}" for run_id, name in collector.stored.items()}
    _write(stage, out_dir, "results.h5", lambda path: write_results_h5(
        path, sweep.results, stored, configs=sweep.configs, signals=options.signals != "none",
        attributes={"scenario": prepared.scenario_path}, store_prefix=f"{STORE}/"))
    sweep.files.append(stage / "results.h5")
    if options.csv:
        _write(stage, out_dir, "runs", sweep.to_csv_dir)
    if options.mat:
        _write(stage, out_dir, "results.mat", sweep.to_mat)
    _metrics(options, report, stage, stream, tables, collector)
    if options.plots and len(sweep.failed) < len(sweep.results):
        _plots(options, report, stage, stream)
    files = [f for f in (folder.files() if folder is not None else list_files(stage)) if f != SPOOL_NAME]
    _write(stage, out_dir, "manifest.json", lambda path: sweep.write_manifest(path, files=[*files, "manifest.json"]))
    if collector.spool is not None:
        keep = ({record["stored"] for record in collector.spool.records() if record["stored"]} if stale_possible
                else set())
        # before the swap, out of the result set; beside it while the report lives (a leftover of a killed
        # command is a staging folder of --out: the next command on it removes it)
        collector.spool.detach(out_dir.parent / f".{out_dir.name}.staging-{os.getpid()}-{secrets.token_hex(4)}-runs")
    else:
        keep = set(collector.stored.values())
    if folder is not None:
        folder.commit()
    if options.select is None and (stale_possible or collector.spool is None):  # entries no result links to
        executor.store.prune(keep)
    return report


def _write(stage: Path, out_dir: Path, name: str, write):
    """``write(stage / name)``; a failing write names ``out_dir / name`` (`write_or_name`)."""
    return write_or_name(stage / name, write, shown=out_dir / name)


def _problem(options: SweepOptions, report: SweepReport, text: str, stream: TextIO) -> None:
    report.problems.append(text)
    print(f"eyecosim {options.command}: {text}", file=stream)


def _metrics(options: SweepOptions, report: SweepReport, stage: Path, stream: TextIO, tables: TextIO | None,
             collector: Collector) -> None:
    """metrics.csv and, with more than one plant, aggregate.csv (worst / mean / percentiles per controller)."""
    try:
        report.table = report.sweep.table = (
            StreamedMetrics(collector.spool, collector.errors) if collector.spool is not None
            else collector.metrics_table(report.sweep.results))
    except (ValueError, KeyError) as exc:  # MetricsError is a ValueError
        _problem(options, report, f"metrics: {exc}", stream)
        return
    _write(stage, report.out, "metrics.csv", report.table.to_csv)
    if tables is not None:
        print(report.table.format_table(), file=tables)
    configs = report.sweep.configs
    if not options.aggregate or plant_count(c.labels for c in configs) <= 1:
        return
    try:
        failed_labels = [r.labels for r in report.sweep.failed]
        report.aggregate = (aggregate_streamed(report.table, failed_labels) if isinstance(report.table, StreamedMetrics)
                            else aggregate_metrics(report.table, failed_labels=failed_labels))
    except ValueError as exc:
        _problem(options, report, f"aggregate: {exc}", stream)
        return
    _write(stage, report.out, "aggregate.csv", report.aggregate.to_csv)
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
