"""Building every FMU of the product into one FMU folder (the library behind `eyecosim build`).

`build_fmus(BuildOptions(...))` builds DiamondRobot.fmu, Saturation.fmu and Reference.fmu (the SSP
export's reference signal), and the controller FMUs (Hinf, MuFull, MuReduced, MuPaper, PID) from the
specs in ``designs/<preset>/``, in two flavours: the native C FMUs (`fmibuild.native`) into
``out/<Name>.fmu`` and the pythonfmu reference into ``out/python/<Name>.fmu``, with the same model
description. Without a C compiler only the python flavour is built (said in one line). Each native FMU
carries a binary for linux64, win64 and aarch64-linux (`fmibuild.native.platforms`); a platform whose
cross compiler is missing is skipped, said in one line per platform with the reason. Missing specs
are first produced by ``design`` (`eyecosim build` gives `orchestrator.study.presets.design_preset`; once,
with the freshly built robot FMU); without it the build fails naming them. The FMUs are built into a staging folder
beside ``out`` (holding hard links of what ``out`` has and this build does not remake) that replaces
``out`` in one rename when every FMU is built (`orchestrator.results.output_folder`). A controller spec
with a pole in the open right half-plane is refused unless ``allow_unstable``. Problems are raised as
`BuildError` (one line per problem).
"""
from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, TextIO

import numpy as np

from controller_fmu.names import CONTROLLER_NAMES
from controller_fmu.runtime.spec import load_spec
from fmibuild.native import c_compiler
from orchestrator.results.output_folder import OutputFolder

__all__ = ["ALL_FMUS", "FLAVOURS", "PYTHON_SUBDIR", "BuildError", "BuildOptions",
           "build_fmus", "build_default_flavour", "missing_specs", "unstable_poles"]

ALL_FMUS: tuple[str, ...] = ("DiamondRobot", "Saturation", "Reference") + CONTROLLER_NAMES
FLAVOURS: tuple[str, ...] = ("native", "python")
#: Where each flavour goes inside the FMU folder: native FMUs at the top, the pythonfmu reference in python/.
PYTHON_SUBDIR = "python"


class BuildError(RuntimeError):
    """A build that cannot be done; ``problems`` holds one line per problem (spec, FMU, file named)."""

    def __init__(self, problems: list[str] | str):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        super().__init__("; ".join(self.problems))


@dataclass(frozen=True)
class BuildOptions:
    """What to build: ``out`` the FMU folder, ``designs`` the root of the specs (``designs/<preset>/``)."""

    out: Path
    designs: Path
    preset: str = "paper"
    only: tuple[str, ...] | None = None  # None: every FMU of ALL_FMUS
    flavours: tuple[str, ...] = FLAVOURS
    # design(preset, designs root, plant FMU or None) writes the missing specs; None: they are an error
    design: Callable[[str, Path, Path | None], object] | None = None
    allow_unstable: bool = False


def missing_specs(designs_dir: Path, names) -> list[Path]:
    """The spec files ``designs_dir/<Name>.json`` that do not exist."""
    return [designs_dir / f"{name}.json" for name in names if not (designs_dir / f"{name}.json").is_file()]


def unstable_poles(spec_path: Path) -> str | None:
    """Why the controller of ``spec_path`` is unstable (its right half-plane poles), or None.

    A pole counts as unstable when its real part exceeds 10·n·ε·‖A‖_F, the round-off to which an
    eigenvalue solver computes the poles (an integrator, Re = 0, stays marginal, as PID's is).
    """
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


def _carry_over(out: Path, stage: Path, rebuilt: set[str]) -> None:
    """Hard links (copies across file systems) of what ``out`` holds and this build does not make."""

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
    try:
        os.link(source, target)
    except OSError:
        shutil.copy2(source, target)


def build_default_flavour(python_builder, native_builder, out_dir: Path) -> Path:
    """One FMU as `eyecosim build` makes it: the pythonfmu flavour into ``out_dir/python``, then
    (with a C compiler) the native flavour into ``out_dir``; returns the path runs use by default
    (the native one, or the python one without a compiler). For commands that build their own FMUs
    (`eyecosim reproduce`)."""
    python_fmu = python_builder(Path(out_dir) / PYTHON_SUBDIR)
    if c_compiler() is None:
        return python_fmu
    return native_builder(python_fmu, Path(out_dir))


def build_fmus(options: BuildOptions, *, stdout: TextIO | None = None, stderr: TextIO | None = None) -> None:
    """Build the FMUs of ``options`` into ``options.out`` as a whole (staging folder, one rename).

    Prints one line per built FMU and per platform skipped to ``stdout`` (and the no-compiler note to
    ``stderr``). Raises
    `BuildError`, or `OutputFolderError` when ``out`` is not a folder we may replace or is busy.
    """
    stdout = stdout or sys.stdout
    selected = list(ALL_FMUS if not options.only else dict.fromkeys(options.only))
    with OutputFolder(options.out, "build") as folder:
        _carry_over(folder.out, folder.stage, {f"{name}.fmu" for name in selected})
        _build(options, selected, folder.stage, folder.out, stdout, stderr or sys.stderr)
        folder.commit()


def _flavours(options: BuildOptions, stdout: TextIO, stderr: TextIO) -> tuple[str, ...]:
    """The flavours to build: ``options.flavours``, minus native (said in one line on ``stderr``) without
    a C compiler; a platform the native FMUs will lack is said in one line each on ``stdout``, beside
    the "built" lines (a note, not an error: the FMUs are complete for the other platforms)."""
    wanted = tuple(options.flavours)
    if "native" in wanted and c_compiler() is None:
        print("eyecosim build: no C compiler found (cc, gcc, clang or $CC): building the python flavour "
              f"only (into {Path(options.out) / PYTHON_SUBDIR}); scripts/setup.sh installs gcc", file=stderr)
        return ("python",)
    if "native" in wanted:
        from fmibuild.errors import FmuBuildError
        from fmibuild.native.platforms import PLATFORMS, PLATFORMS_ENV, missing_platforms, wanted_platforms

        try:
            skipped = [p.name for p in PLATFORMS if p not in wanted_platforms()]
        except FmuBuildError as exc:
            raise BuildError(str(exc)) from exc
        if skipped:
            print(f"eyecosim build: the native FMUs get no {', '.join(skipped)} binary: not in ${PLATFORMS_ENV}",
                  file=stdout)
        for platform, why in missing_platforms():
            print(f"eyecosim build: the native FMUs get no {platform} binary: {why}", file=stdout)
    return wanted


def _controller_specs(options: BuildOptions, controllers: list[str], plant: Path | None, stdout: TextIO) -> Path:
    """The preset's spec folder with a spec for every controller of ``controllers`` (the design
    pipeline run for missing ones, with ``plant``), each stable unless ``allow_unstable``."""
    designs_dir = Path(options.designs) / options.preset
    missing = missing_specs(designs_dir, controllers)
    if missing and options.design is not None:
        print(f"designs missing ({', '.join(p.name for p in missing)}): running the "
              f"{options.preset!r} design pipeline into {designs_dir}", file=stdout)
        options.design(options.preset, Path(options.designs), plant)
        missing = missing_specs(designs_dir, controllers)
    if missing:
        raise BuildError(f"missing controller design file(s) {', '.join(str(p) for p in missing)}; run "
                         f"`eyecosim design --preset {options.preset}` first")
    unstable = [] if options.allow_unstable else \
        [why for why in (unstable_poles(designs_dir / f"{name}.json") for name in controllers) if why]
    if unstable:
        raise BuildError(unstable)
    return designs_dir


def _build(options: BuildOptions, selected: list[str], out: Path, final: Path, stdout: TextIO,
           stderr: TextIO) -> None:
    """Build ``selected`` into ``out`` (the staging folder of ``final``): native FMUs in ``out``,
    the pythonfmu flavour in ``out/python`` (or a scratch folder if only native is wanted: the
    native flavour reuses the python flavour's model description)."""
    from controller_fmu.fmu_build import (
        build_controller_fmu,
        build_native_controller_fmu,
        build_native_saturation_fmu,
        build_saturation_fmu,
    )
    from fmibuild import FmuBuildError
    from orchestrator.reference_fmu.build import build_native_reference_fmu, build_reference_fmu
    from plant_fmu.build import build_native_plant_fmu, build_plant_fmu

    flavours = _flavours(options, stdout, stderr)
    controllers = [name for name in selected if name in CONTROLLER_NAMES]

    def report(path: Path, started: float) -> None:
        print(f"built {final / path.relative_to(out)} ({path.stat().st_size / 1024:.0f} KiB, "
              f"{time.perf_counter() - started:.2f} s)", file=stdout)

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
            elif controllers and missing_specs(Path(options.designs) / options.preset, controllers):
                plant = build_plant_fmu(python_dir)  # for the design pipeline only
            if "Saturation" in selected:
                both(build_saturation_fmu, build_native_saturation_fmu)
            if "Reference" in selected:  # the reference-signal FMU of the SSP export
                both(build_reference_fmu, build_native_reference_fmu)
            designs_dir = _controller_specs(options, controllers, plant, stdout)
            for name in controllers:
                spec = designs_dir / f"{name}.json"
                both(lambda folder: build_controller_fmu(spec, folder, name),
                     lambda python_fmu, folder: build_native_controller_fmu(spec, python_fmu, folder, name))
        except (FmuBuildError, ValueError) as exc:
            if isinstance(exc, BuildError):
                raise
            raise BuildError(str(exc)) from exc
