"""Scenario files (TOML): a schema written as data, full validation before anything runs, sweeps.

`load_scenario(path)` reads and checks a scenario file completely (structure against `SCHEMA`, then
meaning: times, saturation bounds, connections, references, CSV tables, sweep axes) and returns a
`Scenario`; `expand_runs(scenario)` turns it into the cartesian product of its sweep axes, one
`orchestrator.cosim.config.RunConfig` per run, in a deterministic order with readable ids. What needs the
FMUs' model descriptions (variable names, causalities) is checked by
`check_against_model_descriptions(runs, describe)`, still naming the scenario field at fault.

Every problem is reported as a `ScenarioError` naming the file, the field path
(``sweep.saturation[2].lower``), the line where it can be found, the allowed values and the actual
value. All problems found are reported together.
"""
from __future__ import annotations

import difflib
import itertools
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

from fmibuild import paths as _paths

from orchestrator.cosim import references as _references
from orchestrator.cosim.config import Connection, FmuInstance, Reference, RunConfig, Saturation

__all__ = [
    "ScenarioError",
    "Field",
    "SCHEMA",
    "BUILTIN_FMUS",
    "ALGORITHMS",
    "DEFAULT_FMU_DIR",
    "SaturationLevel",
    "SweepAxis",
    "ScenarioConnection",
    "Scenario",
    "load_scenario",
    "parse_scenario",
    "expand_runs",
    "run_of",
    "check_against_model_descriptions",
    "schema_markdown",
]

BUILTIN_FMUS: tuple[str, ...] = (
    "DiamondRobot", "Hinf", "MuFull", "MuReduced", "MuPaper", "PID", "Saturation")
ALGORITHMS: tuple[str, ...] = ("gauss-seidel", "jacobi", "sampled")
DEFAULT_FMU_DIR = _paths.fmu_dir()  # at import; parse_scenario asks fmibuild.paths at each call
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_VARIABLE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_.\[\]]*)$")
_PARAMETER_AXIS = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\.[A-Za-z_][A-Za-z0-9_.\[\]]*$")
_STEP_TOLERANCE = 1e-9


class ScenarioError(ValueError):
    """A scenario file is invalid. ``problems`` lists (field path, line or None, message)."""

    def __init__(self, file: str | Path | None, problems: Sequence[tuple[str, int | None, str]]):
        self.file = None if file is None else str(file)
        self.problems = list(problems)
        where = f"scenario '{self.file}'" if self.file else "scenario"
        lines = []
        for path, line, message in self.problems:
            at = f", line {line}" if line else ""
            lines.append(f"{where}{at}: field '{path}': {message}" if path else f"{where}{at}: {message}")
        if len(lines) == 1:
            text = lines[0]
        else:
            text = f"{len(lines)} problems in {where}:\n  " + "\n  ".join(lines)
        super().__init__(text)

    def __reduce__(self):  # picklable (e.g. across a process pool) despite the two arguments
        return (type(self), (self.file, self.problems))


# --------------------------------------------------------------------------------------------
# the schema, as data


@dataclass(frozen=True)
class Field:
    """One field of the scenario format. ``path`` uses ``<name>`` for free keys and ``[]`` for
    array items; ``types`` are TOML types (string, number, integer, boolean, table, array)."""

    path: str
    types: tuple[str, ...]
    description: str
    required: bool = False
    default: object = None
    allowed: tuple[object, ...] = ()
    minimum: float | None = None
    exclusive_minimum: bool = False
    key_pattern: str | None = None  # for a ``<name>`` segment: what a key must look like
    open: bool = False  # a table whose other keys are checked elsewhere (reference parameters)


SCHEMA: tuple[Field, ...] = (
    Field("scenario", ("table",), "About the scenario."),
    Field("scenario.name", ("string",), "Name of the scenario; the run id when nothing is swept.",
          default="the file name without .toml"),
    Field("scenario.description", ("string",), "Free text."),
    Field("simulation", ("table",), "Time grid and master algorithm.", required=True),
    Field("simulation.start_time", ("number",), "Start time t0 [s].", default=0.0),
    Field("simulation.stop_time", ("number",), "Stop time [s], > start_time.", required=True),
    Field("simulation.step_size", ("number",),
          "Communication step h [s]; (stop - start)/h must be an integer within 1e-9.",
          required=True, minimum=0.0, exclusive_minimum=True),
    Field("simulation.algorithm", ("string",), "Master algorithm.", default="gauss-seidel",
          allowed=ALGORITHMS),
    Field("simulation.output_interval", ("integer",), "Record every n-th communication point.",
          default=1, minimum=1),
    Field("simulation.run_timeout", ("number",),
          "Time limit of each run [s] of wall time: a run over it (an FMU hanging) fails with that reason "
          "and the sweep goes on; --run-timeout overrides it.",
          default="60 s + 0.05 s per communication step", minimum=0.0, exclusive_minimum=True),
    Field("simulation.record", ("array",),
          "Variables to record as \"instance.variable\"; empty = every output.", default=[]),
    Field("simulation.record[]", ("string",), "One variable \"instance.variable\"."),
    Field("simulation.order", ("array",),
          "Order in which Gauss-Seidel steps the instances; default: the order of [fmus].",
          default="the order of [fmus]"),
    Field("simulation.order[]", ("string",), "An instance name."),
    Field("fmus", ("table",), "The FMU instances, one table per instance name.", required=True),
    Field("fmus.<instance>", ("table",), "One FMU instance; the key is its instance name.",
          key_pattern=r"[A-Za-z_][A-Za-z0-9_]*"),
    Field("fmus.<instance>.fmu", ("string",),
          "A built-in name (" + ", ".join(BUILTIN_FMUS) + ") found in the FMU folder (--fmu-dir, "
          "default fmus/), or a path to a .fmu relative to the scenario file.", required=True),
    Field("fmus.<instance>.parameters", ("table",), "Start values of parameters, by name.",
          default={}),
    Field("fmus.<instance>.parameters.<name>", ("number", "integer", "boolean", "string"),
          "Start value of one parameter.", key_pattern=r"[A-Za-z_][A-Za-z0-9_.\[\]]*"),
    Field("connections", ("array",), "Connections, as [[connections]] tables.", default=[]),
    Field("connections[]", ("table",), "One connection from an output to an input."),
    Field("connections[].from", ("string",), "Source output \"instance.variable\".", required=True),
    Field("connections[].to", ("string",), "Target input \"instance.variable\".", required=True),
    Field("connections[].saturation", ("string", "table"),
          "Block on the connection: \"none\", \"sweep\" (the level of the saturation sweep axis) "
          "or a table {lower, upper, rate_limit}.", default="none", allowed=("none", "sweep")),
    Field("connections[].saturation.lower", ("number",), "Lower limit.", default="-inf"),
    Field("connections[].saturation.upper", ("number",), "Upper limit, >= lower.", default="inf"),
    Field("connections[].saturation.rate_limit", ("number",),
          "Largest rate of change [unit/s] after clamping.", minimum=0.0, exclusive_minimum=True),
    Field("references", ("table",),
          "Named sets of reference signals; a set maps inputs to signals.", default={}),
    Field("references.<set>", ("table",), "One named set, e.g. step_phi.",
          key_pattern=r"[A-Za-z0-9_][A-Za-z0-9_+-]*"),
    Field("references.<set>.<input>", ("table",),
          "The signal driving input \"instance.variable\": kind plus its parameters "
          "(see Reference kinds).", key_pattern=_VARIABLE.pattern[1:-1], open=True),
    Field("references.<set>.<input>.kind", ("string",), "Kind of signal.", required=True,
          allowed=tuple(_references.KINDS)),
    Field("sweep", ("table",), "Sweep axes; runs are their cartesian product.", default={}),
    Field("sweep.controller", ("array",),
          "FMUs (built-in names or paths) filling the controller slot.", ),
    Field("sweep.controller[]", ("string",), "A built-in FMU name or a path to a .fmu."),
    Field("sweep.controller_instance", ("string",), "The instance the controller axis fills.",
          default="controller"),
    Field("sweep.plant", ("string", "array"),
          "Plant variants: \"all\" (nominal + pert01..pert15 of plant_fmu.variants), names, or "
          "\"monte_carlo:N:seed\" where plant_fmu.variants offers it."),
    Field("sweep.plant[]", ("string",), "A variant name, \"all\" or \"monte_carlo:N:seed\"."),
    Field("sweep.plant_instance", ("string",), "The instance the plant axis sets parameters of.",
          default="plant"),
    Field("sweep.saturation", ("array",),
          "Levels of the connections whose saturation is \"sweep\": \"none\", a number x (+-x) or "
          "a table {lower, upper, rate_limit}."),
    Field("sweep.saturation[]", ("string", "number", "table"), "One level.", allowed=("none",)),
    Field("sweep.saturation[].lower", ("number",), "Lower limit.", default="-inf"),
    Field("sweep.saturation[].upper", ("number",), "Upper limit, >= lower.", default="inf"),
    Field("sweep.saturation[].rate_limit", ("number",), "Largest rate of change [unit/s].",
          minimum=0.0, exclusive_minimum=True),
    Field("sweep.reference", ("array",), "Names of reference sets (tables of [references])."),
    Field("sweep.reference[]", ("string",), "A reference set name."),
    Field("sweep.<instance.parameter>", ("array",),
          "Values of one FMU parameter, key quoted: \"plant.Kp1\" = [30.0, 32.32].",
          key_pattern=_PARAMETER_AXIS.pattern[1:-1]),
    Field("sweep.<instance.parameter>[]", ("number", "integer", "boolean", "string"), "One value."),
)


@dataclass
class _Node:
    spec: Field | None = None
    children: dict[str, "_Node"] = field(default_factory=dict)
    wildcard: "_Node | None" = None
    items: "_Node | None" = None


def _split_schema_path(path: str) -> list[str]:
    parts: list[str] = []
    for token in re.findall(r"<[^>]*>|[^.\[\]<>]+|\[\]", path):
        parts.append(token)
    return parts


def _schema_tree() -> _Node:
    root = _Node(Field("", ("table",), "the scenario file"))
    for item in SCHEMA:
        node = root
        for part in _split_schema_path(item.path):
            if part == "[]":
                node.items = node.items or _Node()
                node = node.items
            elif part.startswith("<"):
                node.wildcard = node.wildcard or _Node()
                node = node.wildcard
            else:
                node = node.children.setdefault(part, _Node())
        node.spec = item
    return root


_TREE = _schema_tree()
_TYPE_NAMES = {"string": "a string", "number": "a number", "integer": "an integer",
               "boolean": "true or false", "table": "a table", "array": "an array"}


def _toml_type(value: object) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, dict):
        return "table"
    if isinstance(value, list):
        return "array"
    return type(value).__name__


def _type_ok(value: object, types: tuple[str, ...]) -> bool:
    actual = _toml_type(value)
    return actual in types or (actual == "integer" and "number" in types)


def _key(name: str) -> str:
    return name if _NAME.match(name) else '"' + name.replace('"', '\\"') + '"'


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{_key(key)}" if path else _key(key)


def _did_you_mean(word: str, choices: Iterable[str]) -> str:
    choices = list(choices)
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6) or \
        [c for c in choices if word and c.lower().startswith(word.lower())][:1]
    return f" (did you mean '{close[0]}'?)" if close else ""


# --------------------------------------------------------------------------------------------
# finding the line of a field in the source text


def _split_key(text: str) -> list[str]:
    """Split a TOML dotted key (``a."b.c".d``) into its parts."""
    parts = re.findall(r'"((?:[^"\\]|\\.)*)"|\'([^\']*)\'|([A-Za-z0-9_-]+)', text)
    return [a or b or c for a, b, c in parts]


def _path_parts(path: str) -> list[str | int]:
    parts: list[str | int] = []
    for quoted, bare, index in re.findall(r'"((?:[^"\\]|\\.)*)"|([A-Za-z0-9_+-]+)|\[(\d+)\]', path):
        if index:
            parts.append(int(index))
        else:
            parts.append(quoted or bare)
    return parts


class _LineFinder:
    """Maps field paths to line numbers by scanning the text for table headers and keys."""

    def __init__(self, text: str):
        self.entries: list[tuple[tuple, int]] = []  # (path parts, line number)
        self.lines = text.splitlines()
        header: list = []
        counts: dict[tuple, int] = {}
        for number, raw in enumerate(self.lines, start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            match = re.match(r"^\[\[\s*([^\]]+?)\s*\]\]", line)
            if match:
                base = tuple(_split_key(match.group(1)))
                counts[base] = counts.get(base, -1) + 1
                header = [*base, counts[base]]
                self.entries.append((tuple(header), number))
                continue
            match = re.match(r"^\[\s*([^\]]+?)\s*\]", line)
            if match:
                header = _split_key(match.group(1))
                self.entries.append((tuple(header), number))
                continue
            match = re.match(r'^((?:"(?:[^"\\]|\\.)*"|\'[^\']*\'|[A-Za-z0-9_-]+)'
                             r'(?:\s*\.\s*(?:"(?:[^"\\]|\\.)*"|\'[^\']*\'|[A-Za-z0-9_-]+))*)\s*=', line)
            if match:
                self.entries.append((tuple(header) + tuple(_split_key(match.group(1))), number))

    def line_of(self, path: str) -> int | None:
        target = tuple(_path_parts(path))
        for parts, number in self.entries:  # the field itself, or a dotted key inside it
            if len(parts) >= len(target) and parts[:len(target)] == target:
                return number
        best, best_len = None, -1
        for parts, number in self.entries:
            if len(parts) <= len(target) and target[:len(parts)] == parts and len(parts) > best_len:
                best, best_len = number, len(parts)
        if best is None:
            return None
        rest = [part for part in target[best_len:] if isinstance(part, str)]
        if rest:  # an inline table or array: look for the key on the following lines
            pattern = re.compile(r'(^|[{,\s])"?' + re.escape(rest[-1]) + r'"?\s*=')
            for number in range(best, min(best + 50, len(self.lines)) + 1):
                text = self.lines[number - 1]
                if number > best and text.strip().startswith("["):
                    break
                if pattern.search(text):
                    return number
        return best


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


class _Checker:
    """Collects problems with their field paths and lines, raised together as one ScenarioError."""

    def __init__(self, file: str | None, text: str):
        self.file = file
        self.finder = _LineFinder(text)
        self.problems: list[tuple[str, int | None, str]] = []

    def error(self, path: str, message: str) -> None:
        self.problems.append((path, self.finder.line_of(path) if path else None, message))

    def raise_if_any(self) -> None:
        if self.problems:
            raise ScenarioError(self.file, self.problems)


def _walk(value: object, node: _Node, path: str, check: _Checker) -> None:
    spec = node.spec
    if spec is not None and not _type_ok(value, spec.types):
        expected = " or ".join(_TYPE_NAMES.get(t, t) for t in spec.types)
        hint = ""
        if isinstance(value, dict) and path.startswith("sweep."):
            hint = (f" (an unquoted dotted key? write a parameter axis quoted: "
                    f"\"{path.split('.')[1]}.{next(iter(value), 'name')}\" = [...])")
        check.error(path, f"expected {expected}; got {value!r} ({_toml_type(value)}){hint}")
        return
    if spec is not None and spec.allowed and isinstance(value, str) and "string" in spec.types:
        if value not in spec.allowed:
            check.error(path, f"expected one of {', '.join(map(str, spec.allowed))}; got {value!r}"
                        + _did_you_mean(value, map(str, spec.allowed)))
            return
    if spec is not None and spec.minimum is not None and _toml_type(value) in ("integer", "number"):
        bad = value <= spec.minimum if spec.exclusive_minimum else value < spec.minimum
        if bad or (isinstance(value, float) and not math.isfinite(value)):
            relation = ">" if spec.exclusive_minimum else ">="
            check.error(path, f"must be {relation} {spec.minimum:g}; got {value!r}")
            return
    if isinstance(value, dict) and (node.children or node.wildcard):
        for key, item in value.items():
            if key in node.children:
                _walk(item, node.children[key], _join(path, key), check)
            elif node.wildcard is not None and node.wildcard.spec is not None and re.fullmatch(
                    node.wildcard.spec.key_pattern or r".+", key):
                _walk(item, node.wildcard, _join(path, key), check)
            elif spec is not None and spec.open:
                continue
            else:
                choices = list(node.children)
                hint = _did_you_mean(key, choices)
                if node.wildcard is not None and node.wildcard.spec is not None:
                    wild = node.wildcard.spec
                    like = wild.path.rsplit(".", 1)[-1]
                    dotted = (f" (an unquoted dotted key? quote it: \"{key}.{next(iter(item))}\")"
                              if isinstance(item, dict) and item and "\\." in (wild.key_pattern or "")
                              else "")
                    check.error(_join(path, key),
                                f"unknown key {key!r}{hint}; expected one of {', '.join(choices)} "
                                f"or a key {like} matching {wild.key_pattern}{dotted}" if choices else
                                f"invalid key {key!r}; expected a key {like} matching "
                                f"{wild.key_pattern}{dotted}")
                else:
                    check.error(_join(path, key),
                                f"unknown key {key!r}{hint}; expected one of {', '.join(choices)}")
        for key, child in node.children.items():
            if child.spec is not None and child.spec.required and key not in value:
                check.error(_join(path, key), f"is required ({child.spec.description})")
    if isinstance(value, list) and node.items is not None:
        for index, item in enumerate(value):
            _walk(item, node.items, _join(path, index), check)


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
    check = _Checker(str(path), text)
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
            where = ".".join(_key(k) for k in keys)
            hint = " (duplicate instance name)" if keys and keys[0] == "fmus" else ""
            raise ScenarioError(path, [(where, line, f"declared twice{hint}")]) from None
        raise ScenarioError(path, [(where, line, f"not valid TOML: {message}")]) from None
    _walk(document, _TREE, "", check)
    check.raise_if_any()
    scenario = _Builder(document, path, _paths.fmu_dir(fmu_dir), check_files,
                        check).build()
    check.raise_if_any()
    assert scenario is not None
    return scenario


def _resolve_fmu(value: str, where: str, base: Path, fmu_dir: Path, check_files: bool,
                 check: _Checker) -> str | None:
    if value in BUILTIN_FMUS or ("/" not in value and not value.endswith(".fmu")):
        candidate = fmu_dir / f"{value}.fmu"
        if value not in BUILTIN_FMUS and not candidate.is_file():
            check.error(where, f"unknown FMU {value!r}{_did_you_mean(value, BUILTIN_FMUS)}; expected "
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


def _variable(value: str, where: str, instances: Iterable[str], check: _Checker
              ) -> tuple[str, str] | None:
    match = _VARIABLE.match(value)
    if not match:
        check.error(where, f"expected \"instance.variable\" (e.g. \"plant.y1\"); got {value!r}")
        return None
    instance, variable = match.group(1), match.group(2)
    names = list(instances)
    if instance not in names:
        check.error(where, f"unknown instance {instance!r} in {value!r}{_did_you_mean(instance, names)}; "
                           f"instances are {', '.join(names)}")
        return None
    return instance, variable


def _saturation_block(value: object, where: str, check: _Checker) -> Saturation | None:
    """A Saturation from a table {lower, upper, rate_limit} (types already checked)."""
    assert isinstance(value, dict)
    lower = float(value.get("lower", -math.inf))
    upper = float(value.get("upper", math.inf))
    rate = value.get("rate_limit")
    if math.isnan(lower) or math.isnan(upper):
        check.error(where, "lower and upper must be numbers, not nan")
        return None
    if lower > upper:
        check.error(_join(where, "lower"), f"must be <= upper ({upper:g}); got {lower:g}")
        return None
    if "lower" not in value and "upper" not in value and rate is None:
        check.error(where, "a saturation table needs lower, upper or rate_limit; got an empty table")
        return None
    return Saturation(lower=lower, upper=upper, rate_limit=None if rate is None else float(rate))


def _format_number(value: float) -> str:
    return format(value, "g")


def _saturation_label(block: Saturation | None) -> str:
    if block is None:
        return "none"
    if block.lower == -block.upper and math.isfinite(block.upper):
        label = _format_number(block.upper)
    else:
        label = f"{_format_number(block.lower)}_{_format_number(block.upper)}"
    if block.rate_limit is not None:
        label += f"r{_format_number(block.rate_limit)}"
    return label


def _id_part(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]", "_", text)


def _plant_variants() -> list[tuple[str, dict]]:
    from plant_fmu.variants import plant_variants  # the seeded design shared with identification

    return [(name, dict(params)) for name, params in plant_variants()]


def _monte_carlo(n: int, seed: int) -> list[tuple[str, dict]]:
    from plant_fmu import variants

    generator = getattr(variants, "monte_carlo_variants", None)
    if generator is None:
        raise LookupError("plant_fmu.variants offers no monte_carlo_variants(n, seed)")
    return [(name, dict(params)) for name, params in generator(n, seed)]


class _MonteCarloAxis(Sequence):
    """The robots of ``monte_carlo:n:seed`` drawn on demand (plant_fmu.variants.iter_monte_carlo_variants):
    index i is reached by drawing forward from the last one asked for (from the start when going
    back), so a sweep iterating its runs in order draws each robot once per pass; ``part`` picks
    the names (``"names"``) or the parameters (``"values"``). Its names are distinct by construction
    and its values all set the same parameters from the same range (`homogeneous`)."""

    distinct = True
    homogeneous = True

    def __init__(self, n: int, seed: int, part: str):
        from plant_fmu.variants import iter_monte_carlo_variants

        self.n, self.seed, self.part = n, seed, part
        self.width = max(4, len(str(n)))
        self._generator = iter_monte_carlo_variants
        self._restart()

    def _restart(self) -> None:
        self._draws = self._generator(self.n, self.seed)
        self._position, self._current = -1, None

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self.n))]
        if index < 0:
            index += self.n
        if not 0 <= index < self.n:
            raise IndexError(f"robot {index} of monte_carlo:{self.n}:{self.seed}")
        if self.part == "names":
            return f"mc{index + 1:0{self.width}d}"
        if index < self._position:
            self._restart()
        while self._position < index:
            self._current = next(self._draws)
            self._position += 1
        return dict(self._current[1])

    def __getstate__(self):
        return {"n": self.n, "seed": self.seed, "part": self.part}

    def __setstate__(self, state):
        self.__init__(state["n"], state["seed"], state["part"])


class _Chain(Sequence):
    """Sequences one after the other, indexed without copying them (a lazy Monte Carlo part stays lazy)."""

    def __init__(self, parts):
        self.parts = [part for part in parts if len(part)]
        self.distinct = all(getattr(part, "distinct", False) for part in self.parts)
        self.homogeneous = len(self.parts) == 1 and getattr(self.parts[0], "homogeneous", False)

    def __len__(self) -> int:
        return sum(len(part) for part in self.parts)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if index < 0:
            index += len(self)
        for part in self.parts:
            if index < len(part):
                return part[index]
            index -= len(part)
        raise IndexError("index out of range")

    def __iter__(self):
        for part in self.parts:
            yield from part


LAZY_MONTE_CARLO_FROM = 10_000  # robots; a larger monte_carlo:N:seed is drawn on demand


class _Builder:
    """Checks the meaning of a structurally valid document, section by section, into a Scenario.

    Every problem goes to the shared `_Checker`; `build` returns None when there was any.
    """

    def __init__(self, doc: dict, path: Path, fmu_dir: Path, check_files: bool, check: _Checker):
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
                self.check.error(_join(where, index), f"value {value!r} appears twice in the axis")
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
            if abs(n - round(n)) > _STEP_TOLERANCE * max(1.0, abs(n)):
                check.error("simulation.step_size",
                            f"(stop_time - start_time) / step_size must be an integer within 1e-9; "
                            f"got ({stop:g} - {start:g}) / {step:g} = {n!r}")
        return start, stop, step

    def instances(self) -> list[FmuInstance]:
        table: dict = self.doc["fmus"]
        if not table:
            self.check.error("fmus", "needs at least one FMU instance")
        # the controller axis replaces the slot's own FMU in every run: its file need not exist
        filled_slot = self.sweep.get("controller_instance", "controller") \
            if "controller" in self.sweep else None
        instances = []
        for instance, spec in table.items():
            where = _join("fmus", instance)
            resolved = self.fmu(spec["fmu"], _join(where, "fmu"), instance != filled_slot)
            parameters = dict(spec.get("parameters", {}))
            for name, value in parameters.items():
                if isinstance(value, float) and not math.isfinite(value):
                    self.check.error(_join(_join(where, "parameters"), name),
                                     f"must be a finite number; got {value!r}")
            instances.append(FmuInstance(instance, resolved or spec["fmu"], parameters))
        self.names = [fmu.name for fmu in instances]
        return instances

    def connections(self) -> list[ScenarioConnection]:
        connections = []
        for index, spec in enumerate(self.doc.get("connections", [])):
            where = _join("connections", index)
            source = _variable(spec["from"], _join(where, "from"), self.names, self.check)
            target = _variable(spec["to"], _join(where, "to"), self.names, self.check)
            saturation = spec.get("saturation", "none")
            block = _saturation_block(saturation, _join(where, "saturation"), self.check) \
                if isinstance(saturation, dict) else None
            if target is not None:
                if target in self.targets:
                    self.check.error(_join(where, "to"),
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
            where_set = _join("references", set_name)
            if not entries:
                self.check.error(where_set, "a reference set needs at least one input")
            items = []
            for target_text, spec in entries.items():
                item = self.reference(_join(where_set, target_text), target_text, spec)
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
            self.check.error(_join(where, bad.group(1)) if bad and bad.group(1) in params else where,
                             str(exc))
            return None
        return None if target is None else Reference(target, spec["kind"], normalized)

    def record(self) -> list[tuple[str, str]]:
        record: list[tuple[str, str]] = []
        for index, item in enumerate(self.sim.get("record", [])):
            variable = _variable(item, _join("simulation.record", index), self.names, self.check)
            if variable is not None:
                if variable in record:
                    self.check.error(_join("simulation.record", index), f"{item!r} is listed twice")
                record.append(variable)
        return record

    def order(self) -> list[str]:
        names = self.names
        order = list(self.sim.get("order", names))
        for index, item in enumerate(order):
            if item not in names:
                self.check.error(_join("simulation.order", index),
                                 f"unknown instance {item!r}{_did_you_mean(item, names)}; "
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
                             f"{_did_you_mean(instance, self.names)}; instances are "
                             f"{', '.join(self.names)}")
        return instance

    def controller_axis(self) -> SweepAxis | None:
        values = self.sweep["controller"]
        if not self.unique(values, "sweep.controller"):
            return None
        resolved = [self.fmu(v, _join("sweep.controller", i)) for i, v in enumerate(values)]
        labels = [Path(v).stem if v.endswith(".fmu") else v for v in values]
        for index, label in enumerate(labels):
            if labels.index(label) != index:
                self.check.error(_join("sweep.controller", index),
                                 f"{values[index]!r} has the same name {label!r} as "
                                 f"{values[labels.index(label)]!r}; run ids would collide")
        return SweepAxis("controller", "sweep.controller",
                         tuple(r or v for r, v in zip(resolved, values)), tuple(labels),
                         tuple(_id_part(label) for label in labels))

    def plant_axis(self) -> SweepAxis | None:
        raw = self.sweep["plant"]
        items = [raw] if isinstance(raw, str) else list(raw)
        try:
            known = _plant_variants()
        except ImportError as exc:
            self.check.error("sweep.plant", f"plant_fmu.variants is not available: {exc}")
            return None
        by_name = dict(known)
        variants: list[tuple[str, dict]] = []
        lazy: list[tuple[str, int, int]] = []  # (where, n, seed) of large monte_carlo items
        for index, item in enumerate(items):
            where = "sweep.plant" if isinstance(raw, str) else _join("sweep.plant", index)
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
                    variants.extend(_monte_carlo(int(match.group(1)), int(match.group(2))))
                except (ImportError, LookupError, ValueError) as exc:
                    self.check.error(where, f"{item!r} cannot be expanded: {exc}")
            elif item in by_name:
                variants.append((item, by_name[item]))
            else:
                self.check.error(where, f"unknown plant variant {item!r}"
                                        f"{_did_you_mean(item, by_name)}; expected \"all\", "
                                        f"\"monte_carlo:N:seed\" or one of {', '.join(by_name)}")
        names = [name for name, _ in variants]
        if lazy:
            return self._lazy_plant_axis(variants, lazy)
        if not self.unique(names, "sweep.plant"):
            return None
        return SweepAxis("plant", "sweep.plant", tuple(params for _, params in variants),
                         tuple(names), tuple(_id_part(name) for name in names))

    def _lazy_plant_axis(self, variants: list[tuple[str, dict]], lazy: list[tuple[str, int, int]]
                         ) -> SweepAxis | None:
        """The plant axis with large Monte Carlo parts drawn on demand; names checked without
        listing them (Monte Carlo names are mc + the index padded to the width of N)."""
        try:
            import plant_fmu.variants as module

            getattr(module, "iter_monte_carlo_variants")
        except (ImportError, AttributeError) as exc:
            self.check.error(lazy[0][0], f"monte_carlo cannot be expanded: {exc}")
            return None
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
        values = _Chain([tuple(params for _, params in variants),
                         *(_MonteCarloAxis(n, seed, "values") for _, n, seed in lazy)])
        labels = _Chain([tuple(names), *(_MonteCarloAxis(n, seed, "names") for _, n, seed in lazy)])
        id_parts = _Chain([tuple(_id_part(name) for name in names),
                           *(_MonteCarloAxis(n, seed, "names") for _, n, seed in lazy)])
        return SweepAxis("plant", "sweep.plant", values, labels, id_parts)

    def saturation_axis(self) -> SweepAxis | None:
        levels: list[SaturationLevel] = []
        for index, item in enumerate(self.sweep["saturation"]):
            where = _join("sweep.saturation", index)
            if isinstance(item, str):  # "none", the only word the schema lets through
                levels.append(SaturationLevel("none", None))
            elif isinstance(item, dict):
                block = _saturation_block(item, where, self.check)
                if block is not None:
                    levels.append(SaturationLevel(_saturation_label(block), block))
            elif not (item > 0 and math.isfinite(item)):
                self.check.error(where, f"a level x means [-x, +x] and must be a finite number > 0; "
                                        f"got {item!r}")
            else:
                block = Saturation(lower=-float(item), upper=float(item))
                levels.append(SaturationLevel(_saturation_label(block), block))
        labels = [level.label for level in levels]
        if not self.unique(labels, "sweep.saturation"):
            return None
        return SweepAxis("saturation", "sweep.saturation", tuple(lv.block for lv in levels),
                         tuple(labels), tuple("sat" + _id_part(label) for label in labels))

    def reference_axis(self, sets: Mapping[str, object]) -> SweepAxis | None:
        values = self.sweep["reference"]
        unknown = [(i, v) for i, v in enumerate(values) if v not in sets]
        for index, value in unknown:
            self.check.error(_join("sweep.reference", index),
                             f"unknown reference set {value!r}{_did_you_mean(value, sets)}; "
                             f"[references] has {', '.join(sets) or 'no sets'}")
        if unknown or not self.unique(values, "sweep.reference"):
            return None
        return SweepAxis("reference", "sweep.reference", tuple(values), tuple(values),
                         tuple(_id_part(v) for v in values))

    def parameter_axes(self) -> list[SweepAxis]:
        keys = [k for k in self.sweep if _PARAMETER_AXIS.fullmatch(k)]
        short_names = [k.split(".", 1)[1] for k in keys]
        axes = []
        for key in keys:
            where = _join("sweep", key)
            instance, parameter = key.split(".", 1)
            if instance not in self.names:
                self.check.error(where, f"unknown instance {instance!r}"
                                        f"{_did_you_mean(instance, self.names)}; instances are "
                                        f"{', '.join(self.names)}")
                continue
            values = self.sweep[key]
            texts = [str(v).lower() if isinstance(v, bool) else
                     _format_number(v) if isinstance(v, float) else str(v) for v in values]
            for index, value in enumerate(values):
                if isinstance(value, float) and not math.isfinite(value):
                    self.check.error(_join(where, index), f"must be a finite number; got {value!r}")
            if not self.unique(texts, where):
                continue
            numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
            if len({type(v) for v in values}) > 1 and not numeric:
                self.check.error(where, f"all values of one parameter must have one type; got "
                                        f"{', '.join(type(v).__name__ for v in values)}")
                continue
            label_name = parameter if short_names.count(parameter) == 1 else key
            axes.append(SweepAxis(key, where, tuple(values), tuple(texts),
                                  tuple(_id_part(f"{label_name}={t}") for t in texts)))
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
            output_interval=int(self.sim.get("output_interval", 1)), record=tuple(record),
            order=tuple(order), fmus=tuple(instances), connections=tuple(connections),
            reference_sets=sets, axes=tuple(axes), controller_instance=controller_instance,
            plant_instance=plant_instance, fmu_dir=str(self.fmu_dir),
            run_timeout=float(self.sim["run_timeout"]) if "run_timeout" in self.sim else None)


# --------------------------------------------------------------------------------------------
# sweeps


def run_of(scenario: Scenario, combination: Sequence[int], base_labels: Mapping[str, str] | None = None) -> RunConfig:
    """The run at ``combination`` (one value index per axis of ``scenario.axes``); `expand_runs`
    and the lazy `orchestrator.scenario.run_space.RunSpace` build every run with it."""
    axes = scenario.axes
    base_labels = _base_labels(scenario) if base_labels is None else base_labels
    fmus = {fmu.name: (fmu.path, dict(fmu.parameters)) for fmu in scenario.fmus}
    block_level: Saturation | None = None
    reference_set = next(iter(scenario.reference_sets), None)
    labels = dict(base_labels)
    id_parts: list[str] = []
    for axis, index in zip(axes, combination):
        value = axis.values[index]
        labels[axis.name] = axis.labels[index]
        id_parts.append(axis.id_parts[index])
        if axis.name == "controller":
            fmus[scenario.controller_instance] = (str(value), fmus[scenario.controller_instance][1])
        elif axis.name == "plant":
            fmus[scenario.plant_instance][1].update(value)  # type: ignore[arg-type]
        elif axis.name == "saturation":
            block_level = value  # type: ignore[assignment]
        elif axis.name == "reference":
            reference_set = str(value)
    for axis, index in zip(axes, combination):  # parameter axes override variants
        if "." in axis.name:
            instance, parameter = axis.name.split(".", 1)
            fmus[instance][1][parameter] = axis.values[index]  # type: ignore[assignment]
    connections = tuple(
        Connection(c.source, c.target, block_level if c.swept else c.block)
        for c in scenario.connections)
    references = scenario.reference_sets.get(reference_set, ()) if reference_set else ()
    return RunConfig(
        run_id="__".join(id_parts) if id_parts else _id_part(scenario.name),
        fmus=tuple(FmuInstance(name, path, params) for name, (path, params) in fmus.items()),
        connections=connections, references=tuple(references),
        start_time=scenario.start_time, stop_time=scenario.stop_time,
        step_size=scenario.step_size, algorithm=scenario.algorithm, record=scenario.record,
        output_interval=scenario.output_interval, labels=labels, order=scenario.order)


def expand_runs(scenario: Scenario) -> list[RunConfig]:
    """Every run of the scenario: the cartesian product of its axes, in the axes' order
    (controller, plant, saturation, reference, then parameter axes in file order), the last axis
    varying fastest. Run ids join the axis values with ``__``; labels always hold controller,
    plant, saturation and reference (the fixed value where that axis is not swept)."""
    axes = scenario.axes
    base_labels = _base_labels(scenario)
    runs: list[RunConfig] = [run_of(scenario, combination, base_labels)
                             for combination in itertools.product(*(range(len(axis.values)) for axis in axes))]
    ids = [run.run_id for run in runs]
    if len(set(ids)) != len(ids):
        duplicate = next(i for i in ids if ids.count(i) > 1)
        raise ScenarioError(scenario.path, [("sweep", None, f"two runs get the id {duplicate!r}; "
                                                            f"make the axis values distinct")])
    return runs


def _base_labels(scenario: Scenario) -> dict[str, str]:
    by_name = {fmu.name: fmu for fmu in scenario.fmus}
    controller = by_name.get(scenario.controller_instance)
    fixed_blocks = {_saturation_label(c.block) for c in scenario.connections if c.block is not None}
    return {
        "controller": Path(controller.path).stem if controller else "",
        "plant": "nominal" if scenario.plant_instance in by_name else "",
        "saturation": ",".join(sorted(fixed_blocks)) if fixed_blocks else "none",
        "reference": next(iter(scenario.reference_sets), ""),
    }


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
            finder = _LineFinder(Path(scenario_file).read_text(encoding="utf-8-sig"))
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

    try:
        known_variants = dict(_plant_variants()) if any("plant" in r.labels for r in runs) else {}
    except ImportError:
        known_variants = {}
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
                           f"{_did_you_mean(variable, known)}; its {role}s are {', '.join(listed)}")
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
                    where = _join("sweep", axis)
                elif parameter in variant and variant[parameter] == value:
                    where = "sweep.plant"
                else:
                    where = _join(_join(_join("fmus", fmu.name), "parameters"), parameter)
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
            where = _join("connections", index)
            lookup(*connection.source, _join(where, "from"), ("output",), "output")
            lookup(*connection.target, _join(where, "to"), ("input",), "input")
        for reference in run.references:
            where = _join(_join("references", run.labels.get("reference", "")),
                          ".".join(reference.target))
            lookup(*reference.target, where, ("input",), "input")
        for index, variable in enumerate(run.record):
            lookup(*variable, _join("simulation.record", index), (), "variable")
    if problems:
        raise ScenarioError(scenario_file, problems)


# --------------------------------------------------------------------------------------------
# documentation


def schema_markdown() -> str:
    """The field reference of the scenario format (and the reference kinds) as Markdown tables."""
    rows = ["| field | type | required | default | allowed | description |",
            "|---|---|---|---|---|---|"]
    for item in SCHEMA:
        allowed = ", ".join(f"`{a}`" for a in item.allowed)
        if item.minimum is not None:
            relation = ">" if item.exclusive_minimum else ">="
            allowed = (allowed + "; " if allowed else "") + f"{relation} {item.minimum:g}"
        default = "" if item.default is None else f"`{item.default}`"
        rows.append(f"| `{item.path}` | {' or '.join(item.types)} | {'yes' if item.required else ''} "
                    f"| {default} | {allowed} | {item.description} |")
    rows += ["", "| reference kind | parameter | meaning |", "|---|---|---|"]
    for kind, params in _references.KINDS.items():
        for pname, meaning in params.items():
            rows.append(f"| `{kind}` | `{pname}` | {meaning} |")
    return "\n".join(rows) + "\n"

