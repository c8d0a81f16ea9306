"""``eyecosim build [--preset paper|identified] [--out DIR] [--only NAME ...] [--flavour F]``: build the FMUs.

Builds DiamondRobot.fmu, Saturation.fmu and Reference.fmu (the SSP export's reference signal), and the controller FMUs (Hinf, MuFull, MuReduced, MuPaper,
PID) from the specs in ``designs/<preset>/``, in two flavours (``--flavour native|python|both``,
default both): the native C FMUs (`fmibuild.native`) into ``DIR/<Name>.fmu`` and the pythonfmu
reference into ``DIR/python/<Name>.fmu``, with the same model description. Without a C compiler
the command says so in one line and builds the python flavour only. Missing specs are first produced by the design pipeline
(`controller_fmu.design.design_preset`, once, with the freshly built robot FMU), unless
``--no-design`` is given, in which case the command fails naming the missing files. Every FMU is
validated by `fmibuild`; the default output folder is the FMU folder of `fmibuild.paths`
($EYECOSIM_FMU_DIR, ./fmus or the checkout's fmus/). The FMUs are
built into a staging folder beside ``--out`` (holding hard links of what ``--out`` has and this
build does not remake) that replaces ``--out`` in one rename when every FMU is built
(`orchestrator.results.output_folder`): a failed or killed build leaves ``--out`` as it was; a second
command on the same ``--out`` is refused at once. A controller spec with a pole in the open right
half-plane is refused (naming spec, channel and poles) unless ``--allow-unstable`` is given.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from fmibuild.paths import designs_dir, fmu_dir

__all__ = ["add_arguments", "run", "ALL_FMUS", "CONTROLLER_FMUS", "missing_specs", "FLAVOURS",
           "PYTHON_SUBDIR", "unstable_poles"]

CONTROLLER_FMUS: tuple[str, ...] = ("Hinf", "MuFull", "MuReduced", "MuPaper", "PID")
ALL_FMUS: tuple[str, ...] = ("DiamondRobot", "Saturation", "Reference") + CONTROLLER_FMUS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the `build` subcommand."""
    parser.add_argument("--preset", choices=("paper", "identified"), default="paper",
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


def missing_specs(designs_dir: Path, names) -> list[Path]:
    """The spec files ``designs_dir/<Name>.json`` that do not exist."""
    return [designs_dir / f"{name}.json" for name in names if not (designs_dir / f"{name}.json").is_file()]


def unstable_poles(spec_path: Path) -> str | None:
    """Why the controller of ``spec_path`` is unstable (its right half-plane poles), or None.

    A pole counts as unstable when its real part exceeds 10·n·ε·‖A‖_F, the round-off to which an
    eigenvalue solver computes the poles (an integrator, Re = 0, stays marginal, as PID's is).
    """
    import numpy as np

    from controller_fmu.runtime.spec import load_spec

    spec = load_spec(str(spec_path))
    for index, channel in enumerate(spec.channels, start=1):
        if not channel.order:
            continue
        a = np.array(channel.a, dtype=float)
        poles = np.linalg.eigvals(a)
        bad = poles[poles.real > 10 * a.shape[0] * np.finfo(float).eps * np.linalg.norm(a)]
        if bad.size:
            listed = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in sorted(bad, key=lambda p: -p.real))
            return (f"controller spec {spec.name!r} ({spec_path}), channel {index} {channel.name!r}: unstable, "
                    f"pole(s) {listed} rad/s in the right half-plane; pass --allow-unstable to build it anyway")
    return None


def run(args: argparse.Namespace) -> int:
    """Build the selected FMUs; 0 on success, 1 on a build or design error (printed to stderr)."""
    import sys

    from orchestrator.results.output_folder import OutputFolder, OutputFolderError

    selected = list(ALL_FMUS if not args.only else dict.fromkeys(args.only))
    designs_dir = Path(args.designs) / args.preset
    try:
        with OutputFolder(args.out, "build") as folder:
            _carry_over(folder.out, folder.stage, {f"{name}.fmu" for name in selected})
            status = _build(args, selected, folder.stage, designs_dir, folder.out)
            if status == 0:
                folder.commit()
            return status
    except OutputFolderError as exc:
        print(f"eyecosim build: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\neyecosim build: interrupted; '{args.out}' is unchanged", file=sys.stderr)
        return 130


def _carry_over(out: Path, stage: Path, rebuilt: set[str]) -> None:
    """Hard links (copies across file systems) of what ``out`` holds and this build does not make."""
    import os
    import shutil

    if not out.is_dir():
        return
    for entry in out.iterdir():
        if entry.name in rebuilt:
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.copytree(entry, stage / entry.name, symlinks=True, copy_function=_link_or_copy)
        elif entry.is_symlink():
            os.symlink(os.readlink(entry), stage / entry.name)
        else:
            _link_or_copy(entry, stage / entry.name)


def _link_or_copy(source, target) -> None:
    import os
    import shutil

    try:
        os.link(source, target)
    except OSError:
        shutil.copy2(source, target)


FLAVOURS: tuple[str, ...] = ("native", "python")
#: Where each flavour goes inside --out: native FMUs at the top, the pythonfmu reference in python/.
PYTHON_SUBDIR = "python"


def build_default_flavour(python_builder, native_builder, out_dir: Path) -> Path:
    """One FMU as `eyecosim build` makes it: the pythonfmu flavour into ``out_dir/python``, then
    (with a C compiler) the native flavour into ``out_dir``; returns the path runs use by default
    (the native one, or the python one without a compiler). For commands that build their own FMUs
    (`eyecosim reproduce`)."""
    from fmibuild.native import c_compiler

    python_fmu = python_builder(Path(out_dir) / PYTHON_SUBDIR)
    if c_compiler() is None:
        return python_fmu
    return native_builder(python_fmu, Path(out_dir))


def _flavours(args: argparse.Namespace) -> tuple[str, ...]:
    """The flavours to build: --flavour, minus native (said in one line) without a C compiler."""
    import sys

    from fmibuild.native import c_compiler

    wanted = FLAVOURS if args.flavour == "both" else (args.flavour,)
    if "native" in wanted and c_compiler() is None:
        print("eyecosim build: no C compiler found (cc, gcc, clang or $CC): building the python flavour "
              f"only (into {Path(args.out) / PYTHON_SUBDIR}); scripts/setup.sh installs gcc", file=sys.stderr)
        return ("python",)
    return wanted


def _build(args: argparse.Namespace, selected: list[str], out: Path, designs_dir: Path, final: Path) -> int:
    """Build ``selected`` into ``out`` (the staging folder of ``final``): native FMUs in ``out``,
    the pythonfmu flavour in ``out/python`` (or a scratch folder if only native is wanted: the
    native flavour reuses the python flavour's model description)."""
    import sys
    import tempfile
    import time

    from controller_fmu.fmu_build import (build_controller_fmu, build_native_controller_fmu,
                                          build_native_saturation_fmu, build_saturation_fmu)
    from fmibuild import FmuBuildError
    from orchestrator.reference_fmu.build import build_native_reference_fmu, build_reference_fmu
    from plant_fmu.build import build_native_plant_fmu, build_plant_fmu

    flavours = _flavours(args)
    controllers = [name for name in selected if name in CONTROLLER_FMUS]

    def report(path: Path, started: float) -> None:
        print(f"built {final / path.relative_to(out)} ({path.stat().st_size / 1024:.0f} KiB, "
              f"{time.perf_counter() - started:.2f} s)")

    with tempfile.TemporaryDirectory(prefix="eyecosim-build-python-") as scratch:
        python_dir = out / PYTHON_SUBDIR if "python" in flavours else Path(scratch)

        def both(python_builder, native_builder) -> Path:
            started = time.perf_counter()
            python_fmu = python_builder(python_dir)
            if "python" in flavours:
                report(python_fmu, started)
            if "native" in flavours:
                started = time.perf_counter()
                report(native_builder(python_fmu, out), started)
            return python_fmu

        try:
            plant = None
            if "DiamondRobot" in selected:
                plant = both(build_plant_fmu, build_native_plant_fmu)
            elif controllers and missing_specs(designs_dir, controllers):
                plant = build_plant_fmu(python_dir)  # for the design pipeline only
            if "Saturation" in selected:
                both(build_saturation_fmu, build_native_saturation_fmu)
            if "Reference" in selected:  # the reference-signal FMU of the SSP export
                both(build_reference_fmu, build_native_reference_fmu)
            missing = missing_specs(designs_dir, controllers)
            if missing and not args.no_design:
                from controller_fmu.design import design_preset

                print(f"designs missing ({', '.join(p.name for p in missing)}): running the "
                      f"{args.preset!r} design pipeline into {designs_dir}")
                design_preset(args.preset, Path(args.designs), plant_fmu=plant)
                missing = missing_specs(designs_dir, controllers)
            if missing:
                print(f"eyecosim build: missing controller design file(s) "
                      f"{', '.join(str(p) for p in missing)}; run `eyecosim design --preset "
                      f"{args.preset}` first", file=sys.stderr)
                return 1
            unstable = [] if getattr(args, "allow_unstable", False) else \
                [why for why in (unstable_poles(designs_dir / f"{name}.json") for name in controllers) if why]
            if unstable:
                for why in unstable:
                    print(f"eyecosim build: {why}", file=sys.stderr)
                return 1
            for name in controllers:
                spec = designs_dir / f"{name}.json"
                both(lambda folder: build_controller_fmu(spec, folder, name),
                     lambda python_fmu, folder: build_native_controller_fmu(spec, python_fmu, folder, name))
        except (FmuBuildError, ValueError) as exc:
            print(f"eyecosim build: {exc}", file=sys.stderr)
            return 1
    return 0
