"""``eyecosim run SCENARIO [--out DIR] [--fmu-dir DIR] [--run RUN_ID]``: co-simulate one run.

Without ``--run`` it is the run with every sweep axis at its first value; with it, the run of that
id (``eyecosim sweep`` prints and writes the ids). Same outputs and exit codes as ``eyecosim sweep``
(`orchestrator.cli.sweep`; `orchestrator.sweep.run.run_sweep` without a run store), for this one run,
executed in a worker process with a time limit (``--run-timeout``), like every run of a sweep.
"""
from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run", "select_run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``eyecosim run``."""
    from .sweep import add_common_arguments

    add_common_arguments(parser)
    parser.add_argument("--run", metavar="RUN_ID", default=None,
                        help="the run to execute (default: every sweep axis at its first value); ids are "
                             "the sweep axes' values joined by '__', e.g. MuReduced__nominal__sat1.5__step_phi: "
                             "`eyecosim sweep` prints them (column run), its metrics.csv (column run) and manifest.json "
                             "list every one, and an unknown id prints the closest ones")


def select_run(run_id: str | None):
    """A `SweepOptions.select`: the first run, or the one called ``run_id`` (`RunSelectionError` naming
    the closest ids if there is none)."""
    from orchestrator.sweep.run import RunSelectionError

    def select(runs):
        if run_id is None:
            return runs[:1]
        chosen = [r for r in runs if r.run_id == run_id]
        if not chosen:
            import difflib

            close = difflib.get_close_matches(run_id, [r.run_id for r in runs], n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise RunSelectionError(f"--run {run_id!r}: no such run among the scenario's {len(runs)} runs "
                                    f"(first: {runs[0].run_id}){hint}")
        return chosen
    return select


def run(args: argparse.Namespace) -> int:
    """Execute ``eyecosim run``: the run goes to one worker process (`executors.LocalExecutor`), as in
    a sweep, so an FMU that crashes or hangs gives a failed record and exit 1, not a dead command."""
    from .sweep import options_from, run_command

    return run_command(args, options_from(args, select=select_run(args.run), store=False))
