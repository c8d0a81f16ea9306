"""Reading a scenario file: `load_scenario(path)` / `parse_scenario(text, path)` check it completely
(structure against `schema.SCHEMA`, then meaning: times, saturation bounds, connections, references,
CSV tables, sweep axes) and return a `Scenario`. Every problem is reported as a `ScenarioError`
naming the file, the field path (``sweep.saturation[2].lower``), the line, the allowed values and the
actual value; all problems found are reported together."""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from fmibuild import paths as _paths

from orchestrator.cosim import references as _references
from orchestrator.cosim.config import FmuInstance, Reference, Saturation
from .schema import (BUILTIN_FMUS, Checker, PARAMETER_AXIS_PATTERN, SCHEMA_TREE, STEP_TOLERANCE,
                     ScenarioError, VARIABLE_PATTERN, check_structure, did_you_mean, field_path, toml_key)
from .variants import (ChainedSequence, LAZY_MONTE_CARLO_FROM, MonteCarloAxis, monte_carlo_robots,
                       plant_axis_variants)

# --------------------------------------------------------------------------------------------
# the parsed scenario


@dataclass(frozen=True)
class SaturationLevel:
    """One level of the saturation axis; ``block`` None means no saturation."""

    label: str
    block: Saturation | None


@dataclass(frozen=True)
class SweepAxis:
    """A named axis: ``name`` is controller, plant, saturation, reference or "inst.parameter"."""

    name: str
    source_field: str  # the scenario field that declares it
    values: tuple[object, ...]
    labels: tuple[str, ...]
    id_parts: tuple[str, ...]


@dataclass(frozen=True)
class ScenarioConnection:
    """A connection as written: its fixed block, or ``swept`` for the saturation axis' level."""

    source: tuple[str, str]
    target: tuple[str, str]
    block: Saturation | None
    swept: bool


@dataclass(frozen=True)
class Scenario:
    """A fully validated scenario; `expand_runs` turns it into runs."""

    path: str
    name: str
    description: str
    start_time: float
    stop_time: float
    step_size: float
    algorithm: str
    output_interval: int
    record: tuple[tuple[str, str], ...]
    order: tuple[str, ...]
    fmus: tuple[FmuInstance, ...]
    connections: tuple[ScenarioConnection, ...]
    reference_sets: Mapping[str, tuple[Reference, ...]]
    axes: tuple[SweepAxis, ...]
    controller_instance: str
    plant_instance: str
    fmu_dir: str
    run_timeout: float | None = None  # [s] per run; None = the executor's default from the run's length

    @property
    def n_steps(self) -> int:
        """Number of communication steps, (stop - start) / h."""
        return int(round((self.stop_time - self.start_time) / self.step_size))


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


def _variable(value: str, where: str, instances: Iterable[str], check: Checker
              ) -> tuple[str, str] | None:
    match = VARIABLE_PATTERN.match(value)
    if not match:
        check.error(where, f"expected \"instance.variable\" (e.g. \"plant.y1\"); got {value!r}")
        return None
    instance, variable = match.group(1), match.group(2)
    names = list(instances)
    if instance not in names:
        check.error(where, f"unknown instance {instance!r} in {value!r}{did_you_mean(instance, names)}; "
                           f"instances are {', '.join(names)}")
        return None
    return instance, variable


def _saturation_block(value: object, where: str, check: Checker) -> Saturation | None:
    """A Saturation from a table {lower, upper, rate_limit} (types already checked)."""
    assert isinstance(value, dict)
    lower = float(value.get("lower", -math.inf))
    upper = float(value.get("upper", math.inf))
    rate = value.get("rate_limit")
    if math.isnan(lower) or math.isnan(upper):
        check.error(where, "lower and upper must be numbers, not nan")
        return None
    if lower > upper:
        check.error(field_path(where, "lower"), f"must be <= upper ({upper:g}); got {lower:g}")
        return None
    if "lower" not in value and "upper" not in value and rate is None:
        check.error(where, "a saturation table needs lower, upper or rate_limit; got an empty table")
        return None
    return Saturation(lower=lower, upper=upper, rate_limit=None if rate is None else float(rate))


def _format_number(value: float) -> str:
    return format(value, "g")


def saturation_label(block: Saturation | None) -> str:
    if block is None:
        return "none"
    if block.lower == -block.upper and math.isfinite(block.upper):
        label = _format_number(block.upper)
    else:
        label = f"{_format_number(block.lower)}_{_format_number(block.upper)}"
    if block.rate_limit is not None:
        label += f"r{_format_number(block.rate_limit)}"
    return label


def id_part(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]", "_", text)


class _Builder:
    """Checks the meaning of a structurally valid document, section by section, into a Scenario.

    Every problem goes to the shared `Checker`; `build` returns None when there was any.
    """

    def __init__(self, doc: dict, path: Path, fmu_dir: Path, check_files: bool, check: Checker):
        self.doc, self.path, self.fmu_dir, self.check_files, self.check = (
            doc, path, fmu_dir, check_files, check)
        self.base = path.resolve().parent
        self.sim: dict = doc["simulation"]
        self.sweep: dict = doc.get("sweep", {})
        self.names: list[str] = []
        self.targets: dict[tuple[str, str], str] = {}  # driven input -> the field driving it

    def fmu(self, value: str, where: str, check_file: bool = True) -> str | None:
        return _resolve_fmu(value, where, self.base, self.fmu_dir,
                            self.check_files and check_file, self.check)

    def unique(self, values: Sequence[str], where: str) -> bool:
        """An axis has at least one value and no value twice."""
        if not values:
            self.check.error(where, "an axis needs at least one value; got an empty array")
            return False
        for index, value in enumerate(values):
            if value in values[:index]:
                self.check.error(field_path(where, index), f"value {value!r} appears twice in the axis")
                return False
        return True

    # -- sections -------------------------------------------------------------------------

    def time_grid(self) -> tuple[float, float, float]:
        sim, check = self.sim, self.check
        start = float(sim.get("start_time", 0.0))
        stop = float(sim["stop_time"])
        step = float(sim["step_size"])
        for key, value in (("start_time", start), ("stop_time", stop)):
            if not math.isfinite(value):
                check.error(f"simulation.{key}", f"must be a finite number; got {value!r}")
        if not (math.isfinite(start) and math.isfinite(stop)):
            return start, stop, step
        if not stop > start:
            check.error("simulation.stop_time", f"must be > start_time ({start:g}); got {stop:g}")
        elif step > 0:
            n = (stop - start) / step
            if abs(n - round(n)) > STEP_TOLERANCE * max(1.0, abs(n)):
                check.error("simulation.step_size",
                            f"(stop_time - start_time) / step_size must be an integer within 1e-9; "
                            f"got ({stop:g} - {start:g}) / {step:g} = {n!r}")
        return start, stop, step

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
        self.names = [fmu.name for fmu in instances]
        return instances

    def connections(self) -> list[ScenarioConnection]:
        connections = []
        for index, spec in enumerate(self.doc.get("connections", [])):
            where = field_path("connections", index)
            source = _variable(spec["from"], field_path(where, "from"), self.names, self.check)
            target = _variable(spec["to"], field_path(where, "to"), self.names, self.check)
            saturation = spec.get("saturation", "none")
            block = _saturation_block(saturation, field_path(where, "saturation"), self.check) \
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

    def reference_sets(self) -> dict[str, tuple[Reference, ...]]:
        sets: dict[str, tuple[Reference, ...]] = {}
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

    def reference(self, where: str, target_text: str, spec: dict) -> Reference | None:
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
        return None if target is None else Reference(target, spec["kind"], normalized)

    def record(self) -> list[tuple[str, str]]:
        record: list[tuple[str, str]] = []
        for index, item in enumerate(self.sim.get("record", [])):
            variable = _variable(item, field_path("simulation.record", index), self.names, self.check)
            if variable is not None:
                if variable in record:
                    self.check.error(field_path("simulation.record", index), f"{item!r} is listed twice")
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

    # -- sweep axes -----------------------------------------------------------------------

    def slot(self, axis: str) -> str:
        """The instance an axis (controller, plant) acts on, checked when the axis exists."""
        key = f"{axis}_instance"
        instance = self.sweep.get(key, axis)
        if axis in self.sweep and instance not in self.names:
            self.check.error(f"sweep.{key}" if key in self.sweep else f"sweep.{axis}",
                             f"the {axis} axis fills instance {instance!r}, which is not in [fmus]"
                             f"{did_you_mean(instance, self.names)}; instances are "
                             f"{', '.join(self.names)}")
        return instance

    def controller_axis(self) -> SweepAxis | None:
        values = self.sweep["controller"]
        if not self.unique(values, "sweep.controller"):
            return None
        resolved = [self.fmu(v, field_path("sweep.controller", i)) for i, v in enumerate(values)]
        labels = [Path(v).stem if v.endswith(".fmu") else v for v in values]
        for index, label in enumerate(labels):
            if labels.index(label) != index:
                self.check.error(field_path("sweep.controller", index),
                                 f"{values[index]!r} has the same name {label!r} as "
                                 f"{values[labels.index(label)]!r}; run ids would collide")
        return SweepAxis("controller", "sweep.controller",
                         tuple(r or v for r, v in zip(resolved, values)), tuple(labels),
                         tuple(id_part(label) for label in labels))

    def plant_axis(self) -> SweepAxis | None:
        raw = self.sweep["plant"]
        items = [raw] if isinstance(raw, str) else list(raw)
        known = plant_axis_variants()
        by_name = dict(known)
        variants: list[tuple[str, dict]] = []
        lazy: list[tuple[str, int, int]] = []  # (where, n, seed) of large monte_carlo items
        for index, item in enumerate(items):
            where = "sweep.plant" if isinstance(raw, str) else field_path("sweep.plant", index)
            if item == "all":
                variants.extend(known)
            elif item.startswith("monte_carlo"):
                match = re.fullmatch(r"monte_carlo:(\d+):(\d+)", item)
                if not match or int(match.group(1)) < 1:
                    self.check.error(where, f"expected \"monte_carlo:N:seed\" with integers N >= 1 "
                                            f"and seed >= 0; got {item!r}")
                    continue
                if int(match.group(1)) >= LAZY_MONTE_CARLO_FROM:
                    lazy.append((where, int(match.group(1)), int(match.group(2))))
                    continue
                try:
                    variants.extend(monte_carlo_robots(int(match.group(1)), int(match.group(2))))
                except ValueError as exc:
                    self.check.error(where, f"{item!r} cannot be expanded: {exc}")
            elif item in by_name:
                variants.append((item, by_name[item]))
            else:
                self.check.error(where, f"unknown plant variant {item!r}"
                                        f"{did_you_mean(item, by_name)}; expected \"all\", "
                                        f"\"monte_carlo:N:seed\" or one of {', '.join(by_name)}")
        names = [name for name, _ in variants]
        if lazy:
            return self._lazy_plant_axis(variants, lazy)
        if not self.unique(names, "sweep.plant"):
            return None
        return SweepAxis("plant", "sweep.plant", tuple(params for _, params in variants),
                         tuple(names), tuple(id_part(name) for name in names))

    def _lazy_plant_axis(self, variants: list[tuple[str, dict]], lazy: list[tuple[str, int, int]]
                         ) -> SweepAxis | None:
        """The plant axis with large Monte Carlo parts drawn on demand; names checked without
        listing them (Monte Carlo names are mc + the index padded to the width of N)."""
        widths = [max(4, len(str(n))) for _, n, _ in lazy]
        for (where, n, _), width in zip(lazy, widths):
            clash = next((name for name, _ in variants if re.fullmatch(rf"mc\d{{{width}}}", name)
                          and 1 <= int(name[2:]) <= n), None)
            if clash is not None or widths.count(width) > 1:
                self.check.error(where, f"value {clash or 'mc' + '1'.zfill(width)!r} appears twice in the axis")
                return None
        names = [name for name, _ in variants]
        if names and not self.unique(names, "sweep.plant"):
            return None
        values = ChainedSequence([tuple(params for _, params in variants),
                         *(MonteCarloAxis(n, seed, "values") for _, n, seed in lazy)])
        labels = ChainedSequence([tuple(names), *(MonteCarloAxis(n, seed, "names") for _, n, seed in lazy)])
        id_parts = ChainedSequence([tuple(id_part(name) for name in names),
                           *(MonteCarloAxis(n, seed, "names") for _, n, seed in lazy)])
        return SweepAxis("plant", "sweep.plant", values, labels, id_parts)

    def saturation_axis(self) -> SweepAxis | None:
        levels: list[SaturationLevel] = []
        for index, item in enumerate(self.sweep["saturation"]):
            where = field_path("sweep.saturation", index)
            if isinstance(item, str):  # "none", the only word the schema lets through
                levels.append(SaturationLevel("none", None))
            elif isinstance(item, dict):
                block = _saturation_block(item, where, self.check)
                if block is not None:
                    levels.append(SaturationLevel(saturation_label(block), block))
            elif not (item > 0 and math.isfinite(item)):
                self.check.error(where, f"a level x means [-x, +x] and must be a finite number > 0; "
                                        f"got {item!r}")
            else:
                block = Saturation(lower=-float(item), upper=float(item))
                levels.append(SaturationLevel(saturation_label(block), block))
        labels = [level.label for level in levels]
        if not self.unique(labels, "sweep.saturation"):
            return None
        return SweepAxis("saturation", "sweep.saturation", tuple(lv.block for lv in levels),
                         tuple(labels), tuple("sat" + id_part(label) for label in labels))

    def reference_axis(self, sets: Mapping[str, object]) -> SweepAxis | None:
        values = self.sweep["reference"]
        unknown = [(i, v) for i, v in enumerate(values) if v not in sets]
        for index, value in unknown:
            self.check.error(field_path("sweep.reference", index),
                             f"unknown reference set {value!r}{did_you_mean(value, sets)}; "
                             f"[references] has {', '.join(sets) or 'no sets'}")
        if unknown or not self.unique(values, "sweep.reference"):
            return None
        return SweepAxis("reference", "sweep.reference", tuple(values), tuple(values),
                         tuple(id_part(v) for v in values))

    def parameter_axes(self) -> list[SweepAxis]:
        keys = [k for k in self.sweep if PARAMETER_AXIS_PATTERN.fullmatch(k)]
        short_names = [k.split(".", 1)[1] for k in keys]
        axes = []
        for key in keys:
            where = field_path("sweep", key)
            instance, parameter = key.split(".", 1)
            if instance not in self.names:
                self.check.error(where, f"unknown instance {instance!r}"
                                        f"{did_you_mean(instance, self.names)}; instances are "
                                        f"{', '.join(self.names)}")
                continue
            values = self.sweep[key]
            texts = [str(v).lower() if isinstance(v, bool) else
                     _format_number(v) if isinstance(v, float) else str(v) for v in values]
            for index, value in enumerate(values):
                if isinstance(value, float) and not math.isfinite(value):
                    self.check.error(field_path(where, index), f"must be a finite number; got {value!r}")
            if not self.unique(texts, where):
                continue
            numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
            if len({type(v) for v in values}) > 1 and not numeric:
                self.check.error(where, f"all values of one parameter must have one type; got "
                                        f"{', '.join(type(v).__name__ for v in values)}")
                continue
            label_name = parameter if short_names.count(parameter) == 1 else key
            axes.append(SweepAxis(key, where, tuple(values), tuple(texts),
                                  tuple(id_part(f"{label_name}={t}") for t in texts)))
        return axes

    def axes(self, connections: Sequence[ScenarioConnection],
             sets: Mapping[str, object]) -> list[SweepAxis]:
        """The axes in their fixed order: controller, plant, saturation, reference, parameters."""
        axes: list[SweepAxis | None] = []
        if "controller" in self.sweep:
            axes.append(self.controller_axis())
        if "plant" in self.sweep:
            axes.append(self.plant_axis())
        swept = [index for index, c in enumerate(connections) if c.swept]
        if "saturation" in self.sweep:
            axes.append(self.saturation_axis())
            if not swept:
                self.check.error("sweep.saturation", "no connection has saturation = \"sweep\"; "
                                                     "the axis would change nothing")
        elif swept:
            self.check.error(f"connections[{swept[0]}].saturation",
                             "is \"sweep\" but [sweep] has no saturation axis")
        if "reference" in self.sweep:
            axes.append(self.reference_axis(sets))
        elif len(sets) > 1:
            self.check.error("sweep.reference", f"[references] has {len(sets)} sets "
                                                f"({', '.join(sets)}); name the ones to run in "
                                                f"sweep.reference")
        return [axis for axis in axes if axis is not None] + self.parameter_axes()

    def build(self) -> Scenario | None:
        scenario_table = self.doc.get("scenario", {})
        name = scenario_table.get("name", self.path.stem)
        if not name:
            self.check.error("scenario.name", "must not be empty")
        start, stop, step = self.time_grid()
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
            run_timeout=float(self.sim["run_timeout"]) if "run_timeout" in self.sim else None)
