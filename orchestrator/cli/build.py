"""``eyecosim build [--preset paper|identified] [--out DIR] [--only NAME ...] [--flavour F]``: build the FMUs.

Arguments -> `orchestrator.fmu_build.BuildOptions` -> `orchestrator.fmu_build.build_fmus` (which says
what is built, in which flavours and how). The default output folder is the FMU folder of
`fmibuild.paths` ($EYECOSIM_FMU_DIR, ./fmus or the checkout's fmus/); a failed or killed build leaves
``--out`` as it was. Exit code 0 on success, 1 on a build or design error (printed to stderr).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from controller_fmu.names import PRESETS
from fmibuild.paths import designs_dir, fmu_dir
from orchestrator.fmu_build import ALL_FMUS, FLAVOURS

__all__ = ["add_arguments", "run", "options_from"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the `build` subcommand."""
    parser.add_argument("--preset", choices=PRESETS, default=PRESETS[0],
                        help="which designs/<preset>/ the controller FMUs come from (default: paper)")
    parser.add_argument("--out", default=str(fmu_dir()), metavar="DIR",
                        help="output folder (default: $EYECOSIM_FMU_DIR, else ./fmus, else the checkout's fmus/; "
                             "now %(default)s)")
    parser.add_argument("--only", nargs="+", metavar="NAME", choices=ALL_FMUS, default=None,
                        help=f"build only these FMUs (of {', '.join(ALL_FMUS)})")
    parser.add_argument("--designs", default=str(designs_dir()), metavar="DIR",
                        help="root of the controller specs, DIR/<preset>/<Name>.json (default: $EYECOSIM_DESIGNS_DIR, "
                             "else ./designs, else the checkout's designs/; now %(default)s)")
    parser.add_argument("--flavour", choices=("native", "python", "both"), default="both",
                        help="native: C FMUs into DIR/; python: the pythonfmu reference into DIR/python/; "
                             "both (default). Without a C compiler only the python flavour is built")
    parser.add_argument("--no-design", action="store_true",
                        help="fail instead of running the design pipeline when specs are missing")
    parser.add_argument("--allow-unstable", action="store_true",
                        help="build a controller with a pole in the open right half-plane (refused otherwise)")


def options_from(args: argparse.Namespace):
    """The `BuildOptions` of the parsed arguments."""
    from orchestrator.fmu_build import BuildOptions

    return BuildOptions(out=Path(args.out), designs=Path(args.designs), preset=args.preset,
                        only=tuple(args.only) if args.only else None,
                        flavours=FLAVOURS if args.flavour == "both" else (args.flavour,),
                        design=None if args.no_design else _design, allow_unstable=args.allow_unstable)


def _design(preset: str, designs: Path, plant_fmu: Path | None):
    """The design pipeline for missing specs (`orchestrator.study.presets.design_preset`; control and scipy
    are imported only then)."""
    from orchestrator.study import presets

    return presets.design_preset(preset, designs, plant_fmu=plant_fmu)


def run(args: argparse.Namespace) -> int:
    """Build the selected FMUs; 0 on success, 1 on a build or design error (printed to stderr)."""
    from orchestrator.fmu_build import BuildError, build_fmus
    from orchestrator.results.output_folder import OutputFolderError

    try:
        build_fmus(options_from(args))
    except OutputFolderError as exc:
        print(f"eyecosim build: {exc}", file=sys.stderr)
        return 1
    except BuildError as exc:
        for problem in exc.problems:
            print(f"eyecosim build: {problem}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\neyecosim build: interrupted; '{args.out}' is unchanged", file=sys.stderr)
        return 130
    return 0
