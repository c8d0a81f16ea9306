"""Reading a scenario file: `load_scenario(path)` / `parse_scenario(text, path)` check it completely
(structure against `schema.SCHEMA`, then meaning: times (`time_grid`), saturation bounds, connections,
references, CSV tables, sweep axes (`sweep_axes`)) and return a `Scenario` (`parsed`). Every problem is
reported as a `ScenarioError` naming the file, the field path (``sweep.saturation[2].lower``), the line,
the allowed values and the actual value; the problems found are reported together, the first
`schema.MAX_PROBLEMS` of them in full and the rest as a count. Every list is checked in linear time."""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

from fmibuild import paths as _paths
from fmibuild.archive import parse_byte_size
from orchestrator.cosim import references as _references
from orchestrator.cosim.config import FmuInstance, ReferenceConfig

from .parsed import SaturationLevel, Scenario, ScenarioConnection, SweepAxis, id_part, saturation_label
from .schema import (
    BUILTIN_FMUS,
    SCHEMA_TREE,
    STEP_TOLERANCE,
    VARIABLE_PATTERN,
    Checker,
    ScenarioError,
    check_structure,
    did_you_mean,
    field_path,
    toml_key,
)
from .sweep_axes import SweepAxesMixin, saturation_block
from .time_grid import check_time_grid

__all__ = ["load_scenario", "parse_scenario", "Scenario", "ScenarioConnection", "SweepAxis", "SaturationLevel",
           "saturation_label", "id_part"]

# --------------------------------------------------------------------------------------------
# loading


def load_scenario(path: str | Path, fmu_dir: str | Path | None = None,
                  check_files: bool = True) -> Scenario:
    """Read and fully validate a scenario file.

    ``fmu_dir`` is where built-in FMU names are found (default: the project's ``fmus/``);
    ``check_files`` False skips the existence check of FMU archives (not of CSV tables), for
    checking a scenario before the FMUs are built.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a UTF-8 BOM (Windows editors) is accepted
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(path, [("", None, f"cannot be read: {exc}")]) from exc
    return parse_scenario(text, path, fmu_dir=fmu_dir, check_files=check_files)


def parse_scenario(text: str, path: str | Path, fmu_dir: str | Path | None = None,
                   check_files: bool = True) -> Scenario:
    """Validate scenario ``text`` as if read from ``path`` (relative paths resolve beside it)."""
    path = Path(path)
    text = text.removeprefix("\ufeff")  # a UTF-8 byte-order mark, as load_scenario
    check = Checker(str(path), text)
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        match = re.search(r"\(at line (\d+), column \d+\)", message)
        line = int(match.group(1)) if match else None
        twice = re.match(r"Cannot declare \((.*)\) twice", message)
        where = ""
        if twice:
            keys = [k.strip().strip("'\"") for k in twice.group(1).split(",") if k.strip()]
            where = ".".join(toml_key(k) for k in keys)
            hint = " (duplicate instance name)" if keys and keys[0] == "fmus" else ""
            raise ScenarioError(path, [(where, line, f"declared twice{hint}")]) from None
        raise ScenarioError(path, [(where, line, f"not valid TOML: {message}")]) from None
    check_structure(document, SCHEMA_TREE, "", check)
    check.raise_if_any()
    scenario = _Builder(document, path, _paths.fmu_dir(fmu_dir), check_files,
                        check).build()
    check.raise_if_any()
    assert scenario is not None
    return scenario


def _resolve_fmu(value: str, where: str, base: Path, fmu_dir: Path, check_files: bool,
                 check: Checker) -> str | None:
    if value in BUILTIN_FMUS or ("/" not in value and not value.endswith(".fmu")):
        candidate = fmu_dir / f"{value}.fmu"
        if value not in BUILTIN_FMUS and not candidate.is_file():
            check.error(where, f"unknown FMU {value!r}{did_you_mean(value, BUILTIN_FMUS)}; expected "
                               f"a built-in name ({', '.join(BUILTIN_FMUS)}) or a path to a .fmu file")
            return None
        if check_files and not candidate.is_file():
            check.error(where, f"FMU {value!r} not found: no file '{candidate}' (build the FMUs "
                               f"with `eyecosim build`, or give --fmu-dir)")
            return None
        return str(candidate.resolve())
    candidate = Path(value)
    if not candidate.is_absolute():
        candidate = base / candidate
    if not value.endswith(".fmu"):
        check.error(where, f"expected a path ending in .fmu or a built-in name; got {value!r}")
        return None
    if check_files and not candidate.is_file():
        check.error(where, f"FMU file not found: '{candidate}' (relative paths are relative to the "
                           f"scenario file's folder)")
        return None
    return str(candidate.resolve())


def _variable(value: str, where: str, names: dict[str, None], check: Checker
              ) -> tuple[str, str] | None:
    """(instance, variable) of "instance.variable"; ``names``: the instances (a dict: O(1) lookups)."""
    match = VARIABLE_PATTERN.match(value)
    if not match:
        check.error(where, lambda: f"expected \"instance.variable\" (e.g. \"plant.y1\"); got {value!r}")
        return None
    instance, variable = match.group(1), match.group(2)
    if instance not in names:
        check.error(where, lambda: f"unknown instance {instance!r} in {value!r}{did_you_mean(instance, names)}; "
                                   f"instances are {', '.join(names)}")
        return None
    return instance, variable


class _Builder(SweepAxesMixin):
    """Checks the meaning of a structurally valid document, section by section, into a Scenario.

    Every problem goes to the shared `Checker`; `build` returns None when there was any.
    """

    def __init__(self, doc: dict, path: Path, fmu_dir: Path, check_files: bool, check: Checker):
        self.doc, self.path, self.fmu_dir, self.check_files, self.check = (
            doc, path, fmu_dir, check_files, check)
        self.base = path.resolve().parent
        self.sim: dict = doc["simulation"]
        self.sweep: dict = doc.get("sweep", {})
        self.names: dict[str, None] = {}  # the instances, in file order
        self.targets: dict[tuple[str, str], str] = {}  # driven input -> the field driving it

    def fmu(self, value: str, where: str, check_file: bool = True) -> str | None:
        return _resolve_fmu(value, where, self.base, self.fmu_dir,
                            self.check_files and check_file, self.check)

    # -- sections -------------------------------------------------------------------------

    def output_interval(self, step: float) -> int:
        """``output_interval``, or ``record_interval`` [s] as a whole number of steps (refused when it
        is not a positive multiple of the step within 1e-9, or given with output_interval)."""
        if "record_interval" not in self.sim:
            return int(self.sim.get("output_interval", 1))
        value = self.sim["record_interval"]
        where = "simulation.record_interval"
        if "output_interval" in self.sim:
            self.check.error(where, "give record_interval [s] or output_interval [steps], not both")
            return 1
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            self.check.error(where, f"must be a number of seconds > 0; got {value!r}")
            return 1
        n = value / step if step > 0 else 0.0
        if n < 1 - STEP_TOLERANCE or abs(n - round(n)) > STEP_TOLERANCE * max(1.0, n):
            self.check.error(where, f"must be a whole multiple of step_size ({step!r} s); got {value!r} s = "
                                    f"{n!r} steps")
            return 1
        return int(round(n))

    def instances(self) -> list[FmuInstance]:
        table: dict = self.doc["fmus"]
        if not table:
            self.check.error("fmus", "needs at least one FMU instance")
        # the controller axis replaces the slot's own FMU in every run: its file need not exist
        filled_slot = self.sweep.get("controller_instance", "controller") \
            if "controller" in self.sweep else None
        instances = []
        for instance, spec in table.items():
            where = field_path("fmus", instance)
            resolved = self.fmu(spec["fmu"], field_path(where, "fmu"), instance != filled_slot)
            parameters = dict(spec.get("parameters", {}))
            for name, value in parameters.items():
                if isinstance(value, float) and not math.isfinite(value):
                    self.check.error(field_path(field_path(where, "parameters"), name),
                                     f"must be a finite number; got {value!r}")
            instances.append(FmuInstance(instance, resolved or spec["fmu"], parameters))
        self.names = dict.fromkeys(fmu.name for fmu in instances)
        return instances

    def connections(self) -> list[ScenarioConnection]:
        connections = []
        for index, spec in enumerate(self.doc.get("connections", [])):
            where = field_path("connections", index)
            source = _variable(spec["from"], field_path(where, "from"), self.names, self.check)
            target = _variable(spec["to"], field_path(where, "to"), self.names, self.check)
            saturation = spec.get("saturation", "none")
            block = saturation_block(saturation, field_path(where, "saturation"), self.check) \
                if isinstance(saturation, dict) else None
            if target is not None:
                if target in self.targets:
                    self.check.error(field_path(where, "to"),
                                     f"input {spec['to']!r} is already driven by "
                                     f"{self.targets[target]}; an input takes one connection")
                else:
                    self.targets[target] = where
            if source is not None and target is not None:
                connections.append(ScenarioConnection(source, target, block, saturation == "sweep"))
        return connections

    def reference_sets(self) -> dict[str, tuple[ReferenceConfig, ...]]:
        sets: dict[str, tuple[ReferenceConfig, ...]] = {}
        for set_name, entries in self.doc.get("references", {}).items():
            where_set = field_path("references", set_name)
            if not entries:
                self.check.error(where_set, "a reference set needs at least one input")
            items = []
            for target_text, spec in entries.items():
                item = self.reference(field_path(where_set, target_text), target_text, spec)
                if item is not None:
                    items.append(item)
            sets[set_name] = tuple(items)
        return sets

    def reference(self, where: str, target_text: str, spec: dict) -> ReferenceConfig | None:
        target = _variable(target_text, where, self.names, self.check)
        if target is not None and target in self.targets:
            self.check.error(where, f"input {target_text!r} is driven by {self.targets[target]} "
                                    f"already; an input takes a connection or a reference, not both")
            return None
        params = {k: v for k, v in spec.items() if k != "kind"}
        try:
            normalized = _references.validate_params(spec["kind"], params, base_dir=self.base)
        except _references.SignalError as exc:
            bad = re.search(r"parameter '([^']+)'", str(exc)) or re.search(r"'([^']+)' must", str(exc))
            self.check.error(field_path(where, bad.group(1)) if bad and bad.group(1) in params else where,
                             str(exc))
            return None
        return None if target is None else ReferenceConfig(target, spec["kind"], normalized)

    def record(self) -> list[tuple[str, str]]:
        """simulation.record as (instance, variable) pairs; each name is looked at once (linear time)."""
        record: list[tuple[str, str]] = []
        listed: set[str] = set()
        for index, item in enumerate(self.sim.get("record", [])):
            where = f"simulation.record[{index}]"
            if item in listed:  # the same text again (a variable has one spelling)
                self.check.error(where, lambda item=item: f"{item!r} is listed twice")
                continue
            listed.add(item)
            variable = _variable(item, where, self.names, self.check)
            if variable is not None:
                record.append(variable)
        return record

    def order(self) -> list[str]:
        names = self.names
        order = list(self.sim.get("order", names))
        for index, item in enumerate(order):
            if item not in names:
                self.check.error(field_path("simulation.order", index),
                                 f"unknown instance {item!r}{did_you_mean(item, names)}; "
                                 f"instances are {', '.join(names)}")
        if "order" in self.sim and sorted(order) != sorted(names) and all(i in names for i in order):
            self.check.error("simulation.order", f"must list every instance once: "
                                                 f"{', '.join(names)}; got {', '.join(order)}")
        return order

    def memory_limit(self) -> int | None:
        """simulation.memory_limit in bytes (0: no limit), None when not given."""
        value = self.sim.get("memory_limit")
        if value is None:
            return None
        if isinstance(value, str) and value.strip().lower() == "none":
            return 0
        try:
            return parse_byte_size(str(value), "")
        except ValueError:
            self.check.error("simulation.memory_limit", f"expected a size in bytes (e.g. 4G, 512M, "
                                                        f"2147483648) or \"none\"; got {value!r}")
            return None

    def build(self) -> Scenario | None:
        scenario_table = self.doc.get("scenario", {})
        name = scenario_table.get("name", self.path.stem)
        if not name:
            self.check.error("scenario.name", "must not be empty")
        start, stop, step = check_time_grid(self.sim, self.check)
        instances = self.instances()
        connections = self.connections()
        sets = self.reference_sets()
        record, order = self.record(), self.order()
        controller_instance, plant_instance = self.slot("controller"), self.slot("plant")
        axes = self.axes(connections, sets)
        if self.check.problems:
            return None
        return Scenario(
            path=str(self.path), name=name, description=scenario_table.get("description", ""),
            start_time=start, stop_time=stop, step_size=step,
            algorithm=self.sim.get("algorithm", "gauss-seidel"),
            output_interval=self.output_interval(step), record=tuple(record),
            order=tuple(order), fmus=tuple(instances), connections=tuple(connections),
            reference_sets=sets, axes=tuple(axes), controller_instance=controller_instance,
            plant_instance=plant_instance, fmu_dir=str(self.fmu_dir),
            run_timeout=float(self.sim["run_timeout"]) if "run_timeout" in self.sim else None,
            memory_limit=self.memory_limit())
