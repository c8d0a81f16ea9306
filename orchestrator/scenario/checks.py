"""Checks that need the FMUs' model descriptions: `check_against_model_descriptions(runs, describe)`
(variable names, causalities, types and declared ranges), still naming the scenario field at fault."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Mapping, Sequence

from orchestrator.cosim.config import RunConfig
from .schema import LineFinder, ScenarioError, did_you_mean, field_path
from .variants import plant_axis_variants

# --------------------------------------------------------------------------------------------
# checks that need the FMUs' model descriptions

_FMI_TYPES = {"Real": (float, int), "Integer": (int,), "Boolean": (bool,), "String": (str,),
              "Enumeration": (int,)}


_FMI_INTEGER_RANGE = (-2 ** 31, 2 ** 31 - 1)  # fmi2Integer is a C int (32 bits)


def _range_problem(kind: str, value: object, declared: tuple[object, object]) -> str | None:
    """Why a type-correct parameter value is out of range ("outside ..."), or None."""
    if isinstance(value, bool) or kind not in ("Real", "Integer", "Enumeration"):
        return None
    if kind == "Real" and not math.isfinite(value):
        return "not finite; expected a finite Real"
    if kind in ("Integer", "Enumeration") and not _FMI_INTEGER_RANGE[0] <= value <= _FMI_INTEGER_RANGE[1]:
        return (f"outside the FMI Integer range [{_FMI_INTEGER_RANGE[0]}, {_FMI_INTEGER_RANGE[1]}] "
                f"(it would wrap at 32 bits)")
    low, high = declared
    if (low is not None and value < low) or (high is not None and value > high):
        low_text = "-inf" if low is None else f"{low:g}"
        high_text = "inf" if high is None else f"{high:g}"
        return f"outside its declared range [{low_text}, {high_text}] (the model description's min/max)"
    return None


def check_against_model_descriptions(
        runs: Sequence[RunConfig],
        describe: Callable[[str], Mapping[str, tuple[str, str]]],
        scenario_file: str | Path | None = None,
        ranges: Callable[[str], Mapping[str, tuple[object, object]]] | None = None) -> None:
    """Check variable names, causalities and start-value types of ``runs`` against the FMUs.

    Parameter values must also fit their type: an Integer within the FMI range [-2³¹, 2³¹ − 1] (a
    larger one would wrap at 32 bits), a Real finite; and ``ranges(fmu_path)`` ({variable: (min,
    max)}, None where not declared), when given, bounds them by the model description's min/max.

    ``describe(fmu_path)`` returns {variable: (causality, type)} (causality as in FMI 2.0:
    parameter, calculatedParameter, input, output, local, independent; type Real, Integer,
    Boolean, String or Enumeration); it is called once per distinct FMU path. Raises one
    `ScenarioError` listing every problem, each naming the scenario field.
    """
    cache: dict[str, Mapping[str, tuple[str, str]]] = {}
    problems: list[tuple[str, int | None, str]] = []
    seen: set[tuple[str, str]] = set()
    finder = None
    if scenario_file is not None:
        try:
            finder = LineFinder(Path(scenario_file).read_text(encoding="utf-8-sig"))
        except (OSError, UnicodeDecodeError):
            finder = None

    def add(path: str, message: str) -> None:
        if (path, message) not in seen:
            seen.add((path, message))
            problems.append((path, finder.line_of(path) if finder else None, message))

    def variables(fmu_path: str) -> Mapping[str, tuple[str, str]]:
        if fmu_path not in cache:
            cache[fmu_path] = describe(fmu_path)
        return cache[fmu_path]

    known_variants = dict(plant_axis_variants()) if any("plant" in r.labels for r in runs) else {}
    for run in runs:
        by_name = {fmu.name: fmu for fmu in run.fmus}
        variant = known_variants.get(run.labels.get("plant", ""), {})

        def lookup(instance: str, variable: str, where: str, causalities: tuple[str, ...],
                   role: str) -> tuple[str, str] | None:
            fmu = by_name[instance]
            known = variables(fmu.path)
            fmu_text = f"instance '{instance}' (FMU '{Path(fmu.path).name}', run '{run.run_id}')"
            if variable not in known:
                listed = sorted(v for v, (c, _) in known.items() if not causalities or c in causalities)
                add(where, f"{fmu_text} has no variable {variable!r}"
                           f"{did_you_mean(variable, known)}; its {role}s are {', '.join(listed)}")
                return None
            causality, kind = known[variable]
            if causalities and causality not in causalities:
                add(where, f"{fmu_text}: variable {variable!r} has causality {causality!r}; "
                           f"expected {' or '.join(causalities)} (a {role})")
                return None
            return causality, kind

        for fmu in run.fmus:
            for parameter, value in fmu.parameters.items():
                axis = f"{fmu.name}.{parameter}"
                if axis in run.labels:
                    where = field_path("sweep", axis)
                elif parameter in variant and variant[parameter] == value:
                    where = "sweep.plant"
                else:
                    where = field_path(field_path(field_path("fmus", fmu.name), "parameters"), parameter)
                found = lookup(fmu.name, parameter, where, ("parameter", "input"), "parameter")
                if found is not None:
                    allowed = _FMI_TYPES.get(found[1], ())
                    if allowed and (not isinstance(value, allowed) or
                                    (isinstance(value, bool) and bool not in allowed)):
                        add(where, f"instance '{fmu.name}': parameter {parameter!r} is of type "
                                   f"{found[1]}; got {value!r} ({type(value).__name__})")
                    else:
                        problem = _range_problem(found[1], value, ranges(fmu.path).get(parameter, (None, None))
                                                 if ranges is not None else (None, None))
                        if problem:
                            add(where, f"instance '{fmu.name}' (FMU '{Path(fmu.path).name}'): parameter "
                                       f"{parameter!r} = {value!r} is {problem}")
        for index, connection in enumerate(run.connections):
            where = field_path("connections", index)
            lookup(*connection.source, field_path(where, "from"), ("output",), "output")
            lookup(*connection.target, field_path(where, "to"), ("input",), "input")
        for reference in run.references:
            where = field_path(field_path("references", run.labels.get("reference", "")),
                          ".".join(reference.target))
            lookup(*reference.target, where, ("input",), "input")
        for index, variable in enumerate(run.record):
            lookup(*variable, field_path("simulation.record", index), (), "variable")
    if problems:
        raise ScenarioError(scenario_file, problems)
