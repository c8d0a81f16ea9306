"""``eyecosim validate [FMU ...]``: the checks `run` refuses on, FMPy's `validate_fmu` and our rules (`fmibuild.checks`).

Without arguments every ``*.fmu`` in the FMU folder (`fmibuild.paths.fmu_dir`: $EYECOSIM_FMU_DIR, ./fmus or the
checkout's fmus/; the native flavour) and its ``python/`` (the pythonfmu flavour) is checked. Prints each FMU with
"ok" (and its warnings: a pythonfmu binary cannot check its GUID) or its problems; an FMU that cannot be read at all (no such file, not a zip, ill-formed XML, a
DTD or entity bomb) is one line, and the next FMU is checked. Nothing is extracted and nothing is
written outside a private temporary folder, whatever the archive holds. The exit code is 0 only if
every FMU passed (1 otherwise, also when there is no FMU to check; 2 for a bad size limit).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from fmibuild.paths import fmu_dir

__all__ = ["add_arguments", "run", "DEFAULT_FMU_DIR"]

DEFAULT_FMU_DIR = fmu_dir()  # the FMU folder of fmibuild.paths: $EYECOSIM_FMU_DIR, ./fmus, the checkout's fmus/


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of the `validate` subcommand."""
    parser.add_argument("fmus", nargs="*", metavar="FMU",
                        help="FMU archives to check (default: every *.fmu in fmus/ and fmus/python/)")
    parser.add_argument("--max-fmu-bytes", metavar="SIZE", default=None,
                        help="refuse an FMU whose members expand to more than SIZE bytes (e.g. 300M, 1G; "
                             "default $EYECOSIM_FMU_MAX_BYTES or 256M)")


def _problems(path: Path, max_bytes: int) -> list[str]:
    from fmibuild import check_fmu

    try:
        return check_fmu(path, max_bytes=max_bytes)
    except Exception as exc:  # one FMU's unexpected failure is its finding; the next FMU is still checked
        return [f"cannot be checked: {type(exc).__name__}: {exc}"]


def _warnings(path: Path, max_bytes: int) -> list[str]:
    from fmibuild.checks import check_fmu_warnings

    try:
        return check_fmu_warnings(path, max_bytes=max_bytes)
    except Exception:  # noqa: BLE001 - a warning that cannot be computed is not a finding
        return []


def run(args: argparse.Namespace) -> int:
    """Check each FMU; returns 0 if all pass, 1 otherwise."""
    import sys

    from fmibuild.archive import max_fmu_bytes, parse_byte_size

    try:
        max_bytes = (parse_byte_size(args.max_fmu_bytes, "--max-fmu-bytes") if args.max_fmu_bytes
                     else max_fmu_bytes())
    except ValueError as exc:
        print(f"eyecosim validate: {exc}", file=sys.stderr)
        return 2
    paths = [Path(p) for p in args.fmus] or [*sorted(DEFAULT_FMU_DIR.glob("*.fmu")),
                                              *sorted((DEFAULT_FMU_DIR / "python").glob("*.fmu"))]
    if not paths:
        print(f"eyecosim validate: no FMU given and none in {DEFAULT_FMU_DIR}; run `eyecosim build`",
              file=sys.stderr)
        return 1
    failed = 0
    for path in paths:
        problems = [f"no such file {path}"] if not path.is_file() else _problems(path, max_bytes)
        if len(problems) == 1:
            failed += 1
            print(f"{path}: {problems[0]}")
        elif problems:
            failed += 1
            print(f"{path}: {len(problems)} problem(s)")
            for problem in problems:
                print(f"  - {problem}")
        else:
            warnings = _warnings(path, max_bytes)
            print(f"{path}: ok" + (f" ({len(warnings)} warning(s))" if warnings else ""))
            for warning in warnings:
                print(f"  warning: {warning}")
    if failed:
        print(f"{failed} of {len(paths)} FMU(s) failed validation", file=sys.stderr)
    return 1 if failed else 0
