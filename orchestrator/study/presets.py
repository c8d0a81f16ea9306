"""The study's design presets: which `DesignProblem` each preset is, and designing them.

"identified" is our robot identified on the plant FMU (`orchestrator.study.identified`); "paper" is
the paper's printed models, whose 15 perturbed models (the paper does not print them) are the ones
identified from our perturbed robots; they serve the stability checks. The design itself is
`controller_fmu.design` on that problem: the controller package never looks up a robot or an FMU
(packages import only downward), the study hands the problem down.
"""
from __future__ import annotations

import functools
import os
import time
from pathlib import Path
from typing import Any

from controller_fmu.design import DesignSettings, PresetDesign, write_design
from controller_fmu.design import run_design as _design
from controller_fmu.design import run_designs as _designs
from controller_fmu.names import PRESETS
from controller_fmu.problem import DesignProblem, SynthesisError, paper_problem
from fmibuild.paths import fmu_dir

from .identified import identified_problem, identify_robot

__all__ = ["PRESETS", "load_problem", "run_design", "run_designs", "design_preset", "tune_alpha_preset"]


@functools.lru_cache(maxsize=4)
def _identification(plant_fmu: str | None):
    return identify_robot(plant_fmu)


def _plant_fmu_path(plant_fmu: str | os.PathLike[str] | None) -> str | None:
    """``plant_fmu`` checked, else DiamondRobot.fmu of the FMU folder (`fmibuild.paths.fmu_dir`) if built,
    else None (the pure robot model)."""
    if plant_fmu is not None:
        path = Path(plant_fmu)
        if not path.is_file():
            raise SynthesisError(f"design: plant FMU {str(path)!r} does not exist")
        return str(path.resolve())
    default = fmu_dir() / "DiamondRobot.fmu"
    return str(default.resolve()) if default.is_file() else None


def load_problem(preset: str, plant_fmu: str | os.PathLike[str] | None = None) -> DesignProblem:
    """The DesignProblem of ``preset``: the paper's printed one, or the one identified from our robot.

    Identification runs ``plant_fmu`` (default fmus/DiamondRobot.fmu if built, else the pure robot
    model), once per process and FMU.
    """
    if preset not in PRESETS:
        raise SynthesisError(f"design preset {preset!r} is unknown; expected one of {PRESETS}")
    ident = identified_problem(_identification(_plant_fmu_path(plant_fmu)))
    if preset == "identified":
        return ident
    perturbed = {ch.name: ch.perturbed for ch in ident.channels}
    base = paper_problem(perturbed)
    source = dict(base.source)
    source["perturbed"] = "identified from our 15 perturbed robots (orchestrator.study.identified)"
    source["identification"] = ident.source
    return DesignProblem(preset="paper", channels=base.channels, source=source)


def run_design(preset: str, settings: DesignSettings | None = None, *,
               plant_fmu: str | os.PathLike[str] | None = None) -> PresetDesign:
    """Every design stage of ``preset`` in memory (`controller_fmu.design.run_design` on its problem)."""
    started = time.perf_counter()
    problem = load_problem(preset, plant_fmu)
    return _design(problem, settings, problem_seconds=time.perf_counter() - started)


def run_designs(presets=PRESETS, settings: DesignSettings | None = None, *,
                plant_fmu: str | os.PathLike[str] | None = None, jobs: int | None = None) -> dict[str, PresetDesign]:
    """`run_design` of every preset: the problems here (one identification for all), the designs in
    parallel processes (`controller_fmu.design.run_designs`)."""
    return _designs([load_problem(preset, plant_fmu) for preset in presets], settings, jobs=jobs)


def design_preset(preset: str, out_dir: str | os.PathLike[str] = "designs",
                  settings: DesignSettings | None = None, *,
                  plant_fmu: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Design every controller of ``preset`` and write ``out_dir/<preset>/``; returns the summary."""
    return write_design(run_design(preset, settings, plant_fmu=plant_fmu), out_dir)


def tune_alpha_preset(preset: str, out_dir: str | os.PathLike[str] = "designs", *, factors=None,
                      max_clipped: float = 0.0, settings: DesignSettings | None = None,
                      plant_fmu: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Design ``preset`` with alpha per channel chosen by co-simulating the 16 robots
    (`orchestrator.study.alpha.tune_alpha`) and write ``out_dir/<preset>/``; returns the summary."""
    from .alpha import DEFAULT_FACTORS, tune_alpha

    started = time.perf_counter()
    problem = load_problem(preset, plant_fmu)
    return write_design(tune_alpha(problem, factors=DEFAULT_FACTORS if factors is None else factors,
                                   max_clipped=max_clipped, settings=settings, plant_fmu=_plant_fmu_path(plant_fmu),
                                   problem_seconds=time.perf_counter() - started), out_dir)
