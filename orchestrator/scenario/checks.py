"""Checks that need the FMUs' model descriptions: `check_against_model_descriptions(runs, describe)`
(variable names, causalities, types and declared ranges), still naming the scenario field at fault."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Mapping, Sequence

from orchestrator.cosim.config import RunConfig

from .schema import MAX_PROBLEMS, LineFinder, ScenarioError, did_you_mean, field_path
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


class _Problems:
    """The problems found, each once (by ``key``); the first `MAX_PROBLEMS` in full, the rest counted."""

    def __init__(self, scenario_file: str | Path | None):
        self.file = scenario_file
        self.finder = None
        if scenario_file is not None:
            try:
                self.finder = LineFinder(Path(scenario_file).read_text(encoding="utf-8-sig"))
            except (OSError, UnicodeDecodeError):
                self.finder = None
        self.listed: list[tuple[str, int | None, str]] = []
        self.more = 0
        self.seen: set[object] = set()

    def add(self, key: object, path: str, message: str | Callable[[], str]) -> None:
        if key in self.seen:
            return
        self.seen.add(key)
        if len(self.listed) >= MAX_PROBLEMS:
            self.more += 1
            return
        text = message() if callable(message) else message
        self.listed.append((path, self.finder.line_of(path) if self.finder else None, text))

    def raise_if_any(self) -> None:
        if self.listed:
            raise ScenarioError(self.file, self.listed, self.more)


class _RunChecker:
    """The checks of one run against the model descriptions, into the shared `_Problems`."""

    def __init__(self, run: RunConfig, variables: Callable[[str], Mapping[str, tuple[str, str]]],
                 problems: _Problems):
        self.run, self.variables, self.problems = run, variables, problems
        self.by_name = {fmu.name: fmu for fmu in run.fmus}

    def lookup(self, instance: str, variable: str, where: str, causalities: tuple[str, ...],
               role: str) -> tuple[str, str] | None:
        """(causality, type) of ``instance.variable`` when it exists with one of ``causalities``."""
        fmu = self.by_name[instance]
        known = self.variables(fmu.path)
        found = known.get(variable)
        if found is not None and (not causalities or found[0] in causalities):
            return found
        fmu_text = f"instance '{instance}' (FMU '{Path(fmu.path).name}', run '{self.run.run_id}')"
        if found is None:
            def missing() -> str:
                listed = sorted(v for v, (c, _) in known.items() if not causalities or c in causalities)
                return (f"{fmu_text} has no variable {variable!r}{did_you_mean(variable, known)}; "
                        f"its {role}s are {', '.join(listed)}")
            self.problems.add((where, fmu.path, variable), where, missing)
        else:
            self.problems.add((where, fmu.path, variable), where,
                              f"{fmu_text}: variable {variable!r} has causality {found[0]!r}; "
                              f"expected {' or '.join(causalities)} (a {role})")
        return None

    def parameters(self, variant: Mapping[str, object],
                   ranges: Callable[[str], Mapping[str, tuple[object, object]]] | None) -> None:
        """Every start value: a settable variable of the right type, in its range."""
        run = self.run
        for fmu in run.fmus:
            for parameter, value in fmu.parameters.items():
                axis = f"{fmu.name}.{parameter}"
                if axis in run.labels:
                    where = field_path("sweep", axis)
                elif parameter in variant and variant[parameter] == value:
                    where = "sweep.plant"
                else:
                    where = field_path(field_path(field_path("fmus", fmu.name), "parameters"), parameter)
                found = self.lookup(fmu.name, parameter, where, ("parameter", "input"), "parameter")
                if found is None:
                    continue
                allowed = _FMI_TYPES.get(found[1], ())
                if allowed and (not isinstance(value, allowed) or (isinstance(value, bool) and bool not in allowed)):
                    message = (f"instance '{fmu.name}': parameter {parameter!r} is of type "
                               f"{found[1]}; got {value!r} ({type(value).__name__})")
                    self.problems.add((where, message), where, message)
                    continue
                declared = ranges(fmu.path).get(parameter, (None, None)) if ranges is not None else (None, None)
                problem = _range_problem(found[1], value, declared)
                if problem:
                    message = (f"instance '{fmu.name}' (FMU '{Path(fmu.path).name}'): parameter "
                               f"{parameter!r} = {value!r} is {problem}")
                    self.problems.add((where, message), where, message)

    def wiring(self) -> None:
        """Connections (output -> input) and recorded variables."""
        for index, connection in enumerate(self.run.connections):
            where = f"connections[{index}]"
            self.lookup(*connection.source, f"{where}.from", ("output",), "output")
            self.lookup(*connection.target, f"{where}.to", ("input",), "input")
        for index, variable in enumerate(self.run.record):
            self.lookup(*variable, f"simulation.record[{index}]", (), "variable")

    def references(self) -> None:
        """Each reference drives an input."""
        run = self.run
        for reference in run.references:
            where = field_path(field_path("references", run.labels.get("reference", "")),
                               ".".join(reference.target))
            self.lookup(*reference.target, where, ("input",), "input")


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
    `ScenarioError` listing the problems, each once and naming the scenario field (the first
    `MAX_PROBLEMS` in full, the rest counted). Connections and record are checked once per
    distinct set of FMUs (not once per run) and references once per set of FMUs and reference set,
    so the check takes time linear in their lengths.
    """
    cache: dict[str, Mapping[str, tuple[str, str]]] = {}
    problems = _Problems(scenario_file)

    def variables(fmu_path: str) -> Mapping[str, tuple[str, str]]:
        if fmu_path not in cache:
            cache[fmu_path] = describe(fmu_path)
        return cache[fmu_path]

    known_variants = dict(plant_axis_variants()) if any("plant" in r.labels for r in runs) else {}
    wired: dict[tuple, tuple[object, ...]] = {}  # FMUs -> the wiring checked with them
    referenced: set[tuple] = set()
    for run in runs:
        checker = _RunChecker(run, variables, problems)
        checker.parameters(known_variants.get(run.labels.get("plant", ""), {}), ranges)
        fmus = tuple((fmu.name, fmu.path) for fmu in run.fmus)
        wiring = (run.record, tuple((c.source, c.target) for c in run.connections))
        if wired.get(fmus) != wiring:  # the runs of one scenario share it: compared, not checked again
            wired[fmus] = wiring
            checker.wiring()
        references = (fmus, run.labels.get("reference", ""), tuple(r.target for r in run.references))
        if references not in referenced:
            referenced.add(references)
            checker.references()
    problems.raise_if_any()
