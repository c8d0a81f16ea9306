"""``eyecosim export DIR [--mat] [--csv]``: a finished sweep's MAT file and per-run CSVs, from its store.

`orchestrator.results.folder_export.export_folder`. Exit code 0 when written, 2 when DIR is not a
sweep folder, was written by another eyecosim version (both named), or a file cannot be written.
"""
from __future__ import annotations

import argparse
import sys

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``eyecosim export``."""
    parser.add_argument("folder", metavar="DIR", help="the output folder of an eyecosim sweep or run")
    parser.add_argument("--mat", action="store_true", help="write DIR/results.mat (one struct per run)")
    parser.add_argument("--csv", action="store_true", help="write DIR/runs/<run_id>.csv per successful run")


def run(args: argparse.Namespace) -> int:
    """Execute ``eyecosim export``."""
    from orchestrator.results.folder_export import ResultFileError, export_folder
    from orchestrator.results.write_errors import ResultWriteError

    if not (args.mat or args.csv):
        args.parser.error("nothing to export: give --mat and/or --csv")
    try:
        written = export_folder(args.folder, mat=args.mat, csv=args.csv)
    except (ResultFileError, ResultWriteError) as exc:
        print(f"eyecosim export: {exc}", file=sys.stderr)
        return 2
    print(f"eyecosim export: {len(written)} file(s) written into '{args.folder}'", file=sys.stderr)
    return 0
