"""``eyecosim sweep SCENARIO [--out DIR] [-j N] [--fmu-dir DIR]``: every run of a scenario's sweep.

Arguments -> `orchestrator.sweep.run.SweepOptions` -> `orchestrator.sweep.run.run_sweep`, which says
what is written (``store/`` — one run file per run — ``results.h5`` over it, ``metrics.csv``,
``aggregate.csv``, ``manifest.json``; on request ``--csv`` ``runs/``, ``--mat`` ``results.mat``,
``--plots`` ``plots/``; ``--signals none`` stores the numbers only; a rerun resumes from ``OUT/store/``,
``--fresh`` ignores it; ``--scheduler ADDRESS`` runs on a Dask cluster). Prints a one-screen summary
(the worst case per controller and channel; ``--verbose``: the full metrics and aggregate tables).
Exit code 0 when every run succeeded, 1 when any run failed (each named on stderr with its error),
2 when the scenario or an FMU is invalid, ``--out`` cannot be used (an existing file, not writable,
a folder of other files, in use by another command), an output cannot be written (a full disk: the
previous results stay whole) or the Dask scheduler cannot be reached (nothing is run then), 130 when
interrupted (Ctrl-C; nothing written).
"""
from __future__ import annotations

import argparse
import sys

__all__ = ["add_arguments", "run", "add_common_arguments", "options_from", "run_command"]


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments ``run`` and ``sweep`` share."""
    parser.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/paper.toml")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output folder (default: results/<scenario name>)")
    parser.add_argument("--fmu-dir", metavar="DIR", default=None,
                        help="folder with the built FMUs (default: the project's fmus/)")
    parser.add_argument("--csv", action="store_true", default=None,
                        help="also export a CSV per run into DIR/runs/ (default: on for run, off for sweep)")
    parser.add_argument("--mat", action="store_true", default=None,
                        help="also export DIR/results.mat (default: on for run, off for sweep; later: "
                             "eyecosim export DIR --mat)")
    parser.add_argument("--plots", action="store_true", default=None,
                        help="also draw the plots into DIR/plots/ (default: on for run, off for sweep)")
    parser.add_argument("--no-csv", action="store_true", help="do not write a CSV per run")
    parser.add_argument("--no-plots", action="store_true", help="do not draw plots")
    parser.add_argument("--signals", choices=("all", "none"), default="all",
                        help="'none': store no signals, only what the metrics and aggregates need "
                             "(studies where only the numbers matter); default all")
    parser.add_argument("--verbose", action="store_true",
                        help="print the full metrics (and aggregate) tables instead of the summary")
    parser.add_argument("--max-fmu-bytes", metavar="SIZE", default=None,
                        help="refuse an FMU whose members expand to more than SIZE bytes (e.g. 300M, 1G; "
                             "default $EYECOSIM_FMU_MAX_BYTES or 256M)")
    parser.add_argument("--memory-limit", metavar="SIZE", default=None,
                        help="address-space limit of each worker process (e.g. 4G, 512M, none): a run whose FMU "
                             "allocates past it fails with that reason and the others go on (default: the "
                             "scenario's simulation.memory_limit, else $EYECOSIM_MEMORY_LIMIT, else 8G or the "
                             "machine's memory shared among the workers)")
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


def options_from(args: argparse.Namespace, **overrides):
    """The `SweepOptions` of the arguments `add_common_arguments` adds, and ``overrides`` (a bad value
    is a usage error, exit code 2)."""
    from fmibuild.archive import set_max_fmu_bytes
    from orchestrator.sweep.memory_limit import memory_limit, parse_memory_limit
    from orchestrator.sweep.run import SweepOptions

    try:
        if args.max_fmu_bytes:
            set_max_fmu_bytes(args.max_fmu_bytes)  # through the environment: worker processes see it too
        memory = None if args.memory_limit is None else parse_memory_limit(args.memory_limit, "--memory-limit")
        memory_limit(memory)  # a bad $EYECOSIM_MEMORY_LIMIT is a usage error too
        one_run = args.command == "run"  # one run: its CSV, MAT and plots are cheap, written by default
        exports = {name: (not getattr(args, f"no_{name}", False)) and (getattr(args, name) if getattr(args, name)
                                                                       is not None else one_run)
                   for name in ("csv", "mat", "plots")}
        return SweepOptions(scenario=args.scenario, out=args.out, fmu_dir=args.fmu_dir,
                            run_timeout=args.run_timeout, memory_limit=memory, signals=args.signals,
                            command=args.command, **exports, **overrides)
    except ValueError as exc:
        args.parser.error(str(exc))


def _verbose(args: argparse.Namespace) -> bool:
    """The full tables: asked for, or ``eyecosim run`` (one run's two rows are its summary)."""
    return bool(args.verbose) or args.command == "run"


def run_command(args: argparse.Namespace, options) -> int:
    """`run_sweep(options)` with the messages and exit codes of ``eyecosim run`` / ``eyecosim sweep``."""
    from orchestrator.cosim.fmu_files import FmuFileError
    from orchestrator.cosim.master import RunConfigError
    from orchestrator.results.output_folder import OutputFolderError
    from orchestrator.results.write_errors import ResultWriteError
    from orchestrator.scenario import ScenarioError
    from orchestrator.sweep.dask_executor import DaskExecutorError
    from orchestrator.sweep.run import RunSelectionError, SweepInterrupted, run_sweep

    err = sys.stderr
    for stream in (sys.stdout, sys.stderr):  # any text of a message or label prints, in any locale
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    try:
        report = run_sweep(options, stream=err, tables=sys.stdout if _verbose(args) else None)
    except RunSelectionError as exc:
        args.parser.error(str(exc))
    except (ScenarioError, FmuFileError, RunConfigError, OutputFolderError, DaskExecutorError,
            ResultWriteError) as exc:
        print(f"eyecosim {args.command}: {exc}", file=err)
        return 2
    except SweepInterrupted as exc:
        kept = f"; the finished runs are kept in '{exc.store}': rerun to resume" if exc.store else ""
        print(f"\neyecosim {args.command}: interrupted; nothing was written{kept}", file=err)
        return 130
    sweep = report.sweep
    if report.table is not None and not _verbose(args):
        from orchestrator.results.summary import summary_text

        print(summary_text(report.table, len(sweep.results), [r.run_id for r in sweep.failed], report.out,
                           aggregate=report.aggregate is not None), end="")
    ok = len(sweep.results) - len(sweep.failed)
    print(f"eyecosim {args.command}: {ok} ok, {len(sweep.failed)} failed, {sweep.wall_time_s:.1f} s "
          f"(FMU {sweep.fmu_time_s():.1f} s, master {sweep.master_time_s():.1f} s summed over runs)", file=err)
    return report.exit_code


def run(args: argparse.Namespace) -> int:
    """Execute ``eyecosim sweep``."""
    return run_command(args, options_from(args, jobs=args.jobs, scheduler=args.scheduler, fresh=args.fresh))
