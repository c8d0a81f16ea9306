"""``eyecosim validate [FMU ...]``: FMPy's `validate_fmu` plus our rules (`fmibuild.checks`).

Without arguments every ``*.fmu`` in ``fmus/`` at the project root is checked. Prints each FMU with
"ok" or its problems; the exit code is 0 only if every FMU passed (1 otherwise, also when there is
no FMU to check).
"""
from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_arguments", "run", "DEFAULT_FMU_DIR"]

DEFAULT_FMU_DIR = Path(__file__).resolve().parent.parent / "fmus"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of the `validate` subcommand."""
    parser.add_argument("fmus", nargs="*", metavar="FMU",
                        help="FMU archives to check (default: every *.fmu in fmus/)")


def run(args: argparse.Namespace) -> int:
    """Check each FMU; returns 0 if all pass, 1 otherwise."""
    import sys

    from fmibuild import check_fmu

    paths = [Path(p) for p in args.fmus] or sorted(DEFAULT_FMU_DIR.glob("*.fmu"))
    if not paths:
        print(f"eyecosim validate: no FMU given and none in {DEFAULT_FMU_DIR}; run `eyecosim build`",
              file=sys.stderr)
        return 1
    failed = 0
    for path in paths:
        problems = [f"no such file {path}"] if not path.is_file() else check_fmu(path)
        if problems:
            failed += 1
            print(f"{path}: {len(problems)} problem(s)")
            for problem in problems:
                print(f"  - {problem}")
        else:
            print(f"{path}: ok")
    if failed:
        print(f"{failed} of {len(paths)} FMU(s) failed validation", file=sys.stderr)
    return 1 if failed else 0
