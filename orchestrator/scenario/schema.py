"""The scenario format as data: `SCHEMA` (every field, its type, default, allowed values), the
structural check of a parsed TOML document against it, the line finder that lets every problem name
its line, `ScenarioError`, and `schema_markdown` (the field reference of docs/scenarios.md)."""
from __future__ import annotations

import difflib
import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

from controller_fmu.names import CONTROLLER_NAMES
from orchestrator.cosim import references as _references
from orchestrator.cosim.config import ALGORITHMS

#: FMU names a scenario may give without a path (looked up in the FMU folder).
BUILTIN_FMUS: tuple[str, ...] = ("DiamondRobot", *CONTROLLER_NAMES, "Saturation")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
VARIABLE_PATTERN = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_.\[\]]*)$")
PARAMETER_AXIS_PATTERN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\.[A-Za-z_][A-Za-z0-9_.\[\]]*$")
STEP_TOLERANCE = 1e-9
#: Problems a ScenarioError lists in full; the rest are counted (a file of 10⁶ bad names gives one screen).
MAX_PROBLEMS = 20
#: Characters of one problem's message (and field path) shown; the rest is cut with its length said.
MAX_MESSAGE_CHARS = 2000
#: Choices `did_you_mean` compares (difflib costs about a microsecond a choice).
_SUGGESTION_CHOICES = 10_000


class ScenarioError(ValueError):
    """A scenario file is invalid. ``problems`` lists (field path, line or None, message); ``more``
    counts the problems found beyond them (not listed)."""

    def __init__(self, file: str | Path | None, problems: Sequence[tuple[str, int | None, str]], more: int = 0):
        self.file = None if file is None else str(file)
        self.problems = list(problems)
        self.more = more
        where = f"scenario '{self.file}'" if self.file else "scenario"
        lines = []
        for path, line, message in self.problems:
            at = f", line {line}" if line else ""
            lines.append(f"{where}{at}: field '{path}': {message}" if path else f"{where}{at}: {message}")
        if len(lines) == 1 and not more:
            text = lines[0]
        else:
            shown = f" (the first {len(lines)} listed)" if more else ""
            text = f"{len(lines) + more} problems in {where}{shown}:\n  " + "\n  ".join(lines)
            if more:
                text += f"\n  ... and {more} more problem(s)"
        super().__init__(text)

    def __reduce__(self):  # picklable (e.g. across a process pool) despite the arguments
        return (type(self), (self.file, self.problems, self.more))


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
    Field("simulation.record_interval", ("number",),
          "Record every record_interval seconds: a whole multiple of step_size (instead of output_interval).",
          minimum=0.0, exclusive_minimum=True),
    Field("simulation.run_timeout", ("number",),
          "Time limit of each run [s] of wall time: a run over it (an FMU hanging) fails with that reason "
          "and the sweep goes on; --run-timeout overrides it.",
          default="60 s + 0.05 s per communication step", minimum=0.0, exclusive_minimum=True),
    Field("simulation.memory_limit", ("string", "integer"),
          "Address-space limit of each worker process (RLIMIT_AS): a size such as \"4G\" or \"512M\", "
          "bytes as an integer, or \"none\"; a run whose FMU allocates past it fails with that reason and "
          "the sweep goes on. --memory-limit overrides it; without either, $EYECOSIM_MEMORY_LIMIT, else "
          "the default.", default="8G, or the machine's memory shared among the workers"),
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
          "(see Reference kinds).", key_pattern=VARIABLE_PATTERN.pattern[1:-1], open=True),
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
          key_pattern=PARAMETER_AXIS_PATTERN.pattern[1:-1]),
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


SCHEMA_TREE = _schema_tree()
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


def toml_key(name: str) -> str:
    return name if _NAME.match(name) else '"' + name.replace('"', '\\"') + '"'


def field_path(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{toml_key(key)}" if path else toml_key(key)


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    choices = list(itertools.islice(choices, _SUGGESTION_CHOICES))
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


class LineFinder:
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


def _cut(text: str) -> str:
    """``text``, or its first `MAX_MESSAGE_CHARS` characters and how many there were."""
    if len(text) <= MAX_MESSAGE_CHARS:
        return text
    return f"{text[:MAX_MESSAGE_CHARS]}... ({len(text)} characters in all)"


class Checker:
    """Collects problems with their field paths and lines, raised together as one ScenarioError.

    The first `MAX_PROBLEMS` are kept; later ones are only counted (``more``), without finding their
    line or building their message: give a costly message as a function returning it."""

    def __init__(self, file: str | None, text: str):
        self.file = file
        self.finder = LineFinder(text)
        self.problems: list[tuple[str, int | None, str]] = []
        self.more = 0

    def error(self, path: str, message: str | Callable[[], str]) -> None:
        if len(self.problems) >= MAX_PROBLEMS:
            self.more += 1
            return
        text = message() if callable(message) else message
        self.problems.append((_cut(path), self.finder.line_of(path) if path else None, _cut(text)))

    def raise_if_any(self) -> None:
        if self.problems:
            raise ScenarioError(self.file, self.problems, self.more)


def check_structure(value: object, node: _Node, path: str, check: Checker) -> None:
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
                        + did_you_mean(value, map(str, spec.allowed)))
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
                check_structure(item, node.children[key], field_path(path, key), check)
            elif node.wildcard is not None and node.wildcard.spec is not None and re.fullmatch(
                    node.wildcard.spec.key_pattern or r".+", key):
                check_structure(item, node.wildcard, field_path(path, key), check)
            elif spec is not None and spec.open:
                continue
            else:
                choices = list(node.children)
                hint = did_you_mean(key, choices)
                if node.wildcard is not None and node.wildcard.spec is not None:
                    wild = node.wildcard.spec
                    like = wild.path.rsplit(".", 1)[-1]
                    dotted = (f" (an unquoted dotted key? quote it: \"{key}.{next(iter(item))}\")"
                              if isinstance(item, dict) and item and "\\." in (wild.key_pattern or "")
                              else "")
                    check.error(field_path(path, key),
                                f"unknown key {key!r}{hint}; expected one of {', '.join(choices)} "
                                f"or a key {like} matching {wild.key_pattern}{dotted}" if choices else
                                f"invalid key {key!r}; expected a key {like} matching "
                                f"{wild.key_pattern}{dotted}")
                else:
                    check.error(field_path(path, key),
                                f"unknown key {key!r}{hint}; expected one of {', '.join(choices)}")
        for key, child in node.children.items():
            if child.spec is not None and child.spec.required and key not in value:
                check.error(field_path(path, key), f"is required ({child.spec.description})")
    if isinstance(value, list) and node.items is not None:
        plain = _plain_leaf_types(node.items)  # e.g. the strings of record: checked without recursion
        for index, item in enumerate(value):
            if type(item) not in plain:
                check_structure(item, node.items, field_path(path, index), check)


_PYTHON_TYPES = {"string": (str,), "number": (float, int), "integer": (int,), "boolean": (bool,)}


def _plain_leaf_types(node: _Node) -> frozenset[type]:
    """The Python types an array item of ``node`` may have without any further check (empty when
    the item has parts, allowed values or a minimum)."""
    spec = node.spec
    if spec is None or node.children or node.wildcard or node.items or spec.allowed or spec.minimum is not None:
        return frozenset()
    return frozenset(t for name in spec.types for t in _PYTHON_TYPES.get(name, ()))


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
