"""``eyecosim build [--preset paper|identified] [--out DIR] [--only NAME ...]``: build the FMUs.

Builds DiamondRobot.fmu and Saturation.fmu, and the controller FMUs (Hinf, MuFull, MuReduced, MuPaper,
PID) from the specs in ``designs/<preset>/``. Missing specs are first produced by the design pipeline
(`controller_fmu.design.design_preset`, once, with the freshly built robot FMU), unless
``--no-design`` is given, in which case the command fails naming the missing files. Every FMU is
validated and written atomically by `fmibuild`; the default output folder is ``fmus/`` at the
project root.
"""
from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_arguments", "run", "ALL_FMUS", "CONTROLLER_FMUS", "PROJECT_ROOT", "missing_specs"]

PROJECT_ROOT = Path(__file__).resolve().parent.parent
CONTROLLER_FMUS: tuple[str, ...] = ("Hinf", "MuFull", "MuReduced", "MuPaper", "PID")
ALL_FMUS: tuple[str, ...] = ("DiamondRobot", "Saturation") + CONTROLLER_FMUS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the `build` subcommand."""
    parser.add_argument("--preset", choices=("paper", "identified"), default="paper",
                        help="which designs/<preset>/ the controller FMUs come from (default: paper)")
    parser.add_argument("--out", default=str(PROJECT_ROOT / "fmus"), metavar="DIR",
                        help="output folder (default: fmus/ at the project root)")
    parser.add_argument("--only", nargs="+", metavar="NAME", choices=ALL_FMUS, default=None,
                        help=f"build only these FMUs (of {', '.join(ALL_FMUS)})")
    parser.add_argument("--designs", default=str(PROJECT_ROOT / "designs"), metavar="DIR",
                        help="root of the controller specs, DIR/<preset>/<Name>.json (default: designs/)")
    parser.add_argument("--no-design", action="store_true",
                        help="fail instead of running the design pipeline when specs are missing")


def missing_specs(designs_dir: Path, names) -> list[Path]:
    """The spec files ``designs_dir/<Name>.json`` that do not exist."""
    return [designs_dir / f"{name}.json" for name in names if not (designs_dir / f"{name}.json").is_file()]


def run(args: argparse.Namespace) -> int:
    """Build the selected FMUs; 0 on success, 1 on a build or design error (printed to stderr)."""
    import sys
    import time

    from controller_fmu.fmu_build import build_controller_fmu, build_saturation_fmu
    from fmibuild import FmuBuildError
    from plant_fmu.build import build_plant_fmu

    selected = list(ALL_FMUS if not args.only else dict.fromkeys(args.only))
    out = Path(args.out)
    designs_dir = Path(args.designs) / args.preset
    controllers = [name for name in selected if name in CONTROLLER_FMUS]

    def report(path: Path, started: float) -> None:
        print(f"built {path} ({path.stat().st_size / 1024:.0f} KiB, {time.perf_counter() - started:.2f} s)")

    try:
        if "DiamondRobot" in selected or (controllers and missing_specs(designs_dir, controllers)):
            started = time.perf_counter()
            plant = build_plant_fmu(out)
            report(plant, started)
        if "Saturation" in selected:
            started = time.perf_counter()
            report(build_saturation_fmu(out), started)
        missing = missing_specs(designs_dir, controllers)
        if missing and not args.no_design:
            from controller_fmu.design import design_preset

            print(f"designs missing ({', '.join(p.name for p in missing)}): running the "
                  f"{args.preset!r} design pipeline into {designs_dir}")
            design_preset(args.preset, Path(args.designs), plant_fmu=out / "DiamondRobot.fmu")
            missing = missing_specs(designs_dir, controllers)
        if missing:
            print(f"eyecosim build: missing controller design file(s) "
                  f"{', '.join(str(p) for p in missing)}; run `eyecosim design --preset "
                  f"{args.preset}` first", file=sys.stderr)
            return 1
        for name in controllers:
            started = time.perf_counter()
            report(build_controller_fmu(designs_dir / f"{name}.json", out, name), started)
    except (FmuBuildError, ValueError) as exc:
        print(f"eyecosim build: {exc}", file=sys.stderr)
        return 1
    return 0
