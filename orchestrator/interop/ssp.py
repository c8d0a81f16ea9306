"""SSP 1.0 export and import of a run: `export_ssp(RunConfig) -> .ssp` and `load_ssp(.ssp) -> RunConfig`.

An SSP (System Structure and Parameterization) archive is a zip with ``SystemStructure.ssd``
(components, their connectors with types and units, connections, units, the default experiment),
one ``.ssv`` parameter set per component and the FMUs under ``resources/``. Tools that read it
(libcosim, ecos, and others) know FMUs and connections only, so the export turns what our master
does itself into components:

* every saturation block on a connection becomes an instance of ``Saturation.fmu`` (two channels;
  blocks between the same two instances share one instance, its limits in its ``.ssv``);
* every reference signal becomes an instance of ``Reference.fmu`` (`orchestrator.reference_fmu`),
  whose output is the same signal at every communication point.

`as_components(run)` is that transformation on a `RunConfig`; the engines of `orchestrator.interop.engines`
run it too. The step size is written as libcosim's ``osp:FixedStepAlgorithm`` annotation; the rest of
the run (algorithm, order, recorded variables, labels) as an ``org.eyecosim`` annotation, from which
`load_ssp` restores the original run exactly (blocks and references included). An SSP written by
another tool loads as plain FMUs and connections.

Semantics to know: a saturation *component* in a Jacobi master (libcosim, ecos, our ``jacobi``)
delays the saturated signal by one more communication step than our block on a connection does;
in our Gauss-Seidel master (saturation stepped before its target) it adds no delay. A reference
component adds no delay in either.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import zipfile
import zlib
from dataclasses import replace
from pathlib import Path, PurePosixPath
from typing import Iterable, Mapping
from xml.etree import ElementTree as ET
from xml.parsers import expat

from fmibuild.paths import fmu_dir

from orchestrator.cosim.config import Connection, FmuInstance, Reference, RunConfig, Saturation

__all__ = [
    "SspError",
    "SSD_NAME",
    "ANNOTATION_TYPE",
    "as_components",
    "export_ssp",
    "load_ssp",
    "default_saturation_fmu",
    "PARAMETER_SET",
    "parameter_set_names",
]

SSD_NAME = "SystemStructure.ssd"
ANNOTATION_TYPE = "org.eyecosim"
# Every component's .ssv carries this set name: libcosim applies each component's first set whatever
# its name, ecos merges the sets of one name across components and applies the one chosen at init.
PARAMETER_SET = "eyecosim"
_FMU_MIME = "application/x-fmu-sharedlibrary"
_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "ecs": "urn:eyecosim:ssp:1",
}
for _prefix, _uri in _NS.items():  # libcosim matches tags by their literal prefixes: keep them
    ET.register_namespace(_prefix, _uri)

_DBL_MAX = 1.7976931348623157e308  # stands for an infinite limit (.ssv has no portable infinity)
_SATURATION_CHANNELS = 2


class SspError(ValueError):
    """An SSP archive cannot be written or read; names the file, element, name and line."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{_NS[prefix]}}}{tag}"


def default_saturation_fmu() -> Path:
    """``Saturation.fmu`` of the FMU folder (`fmibuild.paths.fmu_dir`; built by ``eyecosim build``)."""
    return fmu_dir() / "Saturation.fmu"


# ---------------------------------------------------------------------------------------------
# blocks and references as components


def _unique(name: str, taken: set[str]) -> str:
    """``name``, or ``name_2``, ``name_3``, ... if taken; marks the result taken."""
    candidate, index = name, 2
    while candidate in taken:
        candidate, index = f"{name}_{index}", index + 1
    taken.add(candidate)
    return candidate


def _limit(value: float) -> float:
    """A saturation limit as a finite double (an infinite one becomes the largest double)."""
    if math.isinf(value):
        return _DBL_MAX if value > 0 else -_DBL_MAX
    return float(value)


def _signal_json(reference: Reference) -> str:
    """The normalized signal of a reference as the JSON that Reference.fmu evaluates."""
    from orchestrator.cosim.references import validate_params

    params = dict(validate_params(reference.kind, reference.params))
    params.pop("file", None)  # a csv table travels as its times/values, not as a path
    params = {k: v.tolist() if hasattr(v, "tolist") else list(v) if isinstance(v, tuple) else v for k, v in params.items()}
    return json.dumps({"kind": reference.kind, "params": params}, sort_keys=True)


def _componentize(run: RunConfig, saturation_fmu: Path, reference_fmu: Path | None
                  ) -> tuple[RunConfig, dict[str, str]]:
    """`as_components` plus each added instance's role (``saturation`` or ``reference``)."""
    taken = {fmu.name for fmu in run.fmus}
    roles: dict[str, str] = {}
    fmus = list(run.fmus)
    connections: list[Connection] = []
    sat_before: dict[str, list[str]] = {}  # target instance -> saturation instances feeding it
    groups: dict[tuple[str, str], list[list]] = {}  # (source, target) -> open [name, params, used]
    for index, conn in enumerate(run.connections):
        if conn.block is None:
            connections.append(conn)
            continue
        block = conn.block
        if block.rate_limit is not None:
            raise SspError(
                f"connection {index} {conn.source[0]}.{conn.source[1]} -> {conn.target[0]}.{conn.target[1]}: "
                f"a rate limit ({block.rate_limit!r}/s) cannot be exported: Saturation.fmu clamps only")
        key = (conn.source[0], conn.target[0])
        open_groups = groups.setdefault(key, [])
        if not open_groups or open_groups[-1][2] == _SATURATION_CHANNELS:
            name = _unique(f"sat_{conn.source[0]}_{conn.target[0]}", taken)
            params = {f"{side}{ch}": (-_DBL_MAX if side == "lower" else _DBL_MAX)
                      for ch in range(1, _SATURATION_CHANNELS + 1) for side in ("lower", "upper")}
            open_groups.append([name, params, 0])
            roles[name] = "saturation"
            sat_before.setdefault(conn.target[0], []).append(name)
        group = open_groups[-1]
        group[2] += 1
        channel = group[2]
        group[1][f"lower{channel}"] = _limit(block.lower)
        group[1][f"upper{channel}"] = _limit(block.upper)
        connections.append(Connection(conn.source, (group[0], f"in{channel}")))
        connections.append(Connection((group[0], f"out{channel}"), conn.target))
    for open_groups in groups.values():
        for name, params, _used in open_groups:
            fmus.append(FmuInstance(name, str(saturation_fmu), dict(params)))
    references: list[str] = []
    if run.references:
        if reference_fmu is None:
            from orchestrator.reference_fmu.build import default_reference_fmu

            reference_fmu = default_reference_fmu()
        for ref in run.references:
            name = _unique(f"ref_{ref.target[0]}_{ref.target[1]}", taken)
            roles[name] = "reference"
            references.append(name)
            fmus.append(FmuInstance(name, str(reference_fmu), {"signal": _signal_json(ref)}))
            connections.append(Connection((name, "r"), ref.target))
    base_order = list(run.order) if run.order else [fmu.name for fmu in run.fmus]
    order: list[str] = []
    for name in base_order:
        order.extend(sat_before.get(name, ()))
        order.append(name)
    order = _with_references(order, references, run.algorithm)
    structural = replace(run, fmus=tuple(fmus), connections=tuple(connections), references=(),
                         order=tuple(order))
    return structural, roles


def _with_references(order: list[str], references: list[str], algorithm: str) -> list[str]:
    """Where reference instances go in the order (see `as_components`)."""
    return order + references if algorithm == "gauss-seidel" else references + order


def as_components(run: RunConfig, saturation_fmu: str | os.PathLike | None = None,
                  reference_fmu: str | os.PathLike | None = None) -> RunConfig:
    """The run with every block and reference replaced by a Saturation / Reference FMU instance.

    This is the system an SSP file holds and a third-party engine runs. Saturation instances are
    ordered just before their target, so our Gauss-Seidel master sees no extra delay through them.
    Reference instances come first for Jacobi (the initialization exchange then hands r(t0) on)
    and last for Gauss-Seidel (stepped first they would hand the consumer r(t_{k+1}) during step k;
    last, the consumer reads r(t_k), as from the master's own references, except during the
    initialization exchange, where it still reads 0).
    """
    sat = Path(saturation_fmu) if saturation_fmu is not None else default_saturation_fmu()
    ref = Path(reference_fmu) if reference_fmu is not None else None
    return _componentize(run, sat, ref)[0]


# ---------------------------------------------------------------------------------------------
# model descriptions


def _model_variables(path: str | os.PathLike, who: str) -> tuple[dict[str, object], object]:
    """(variables by name, model description) of an FMU; `SspError` naming ``who`` if unreadable."""
    from fmpy import read_model_description

    from fmibuild.archive import inspect_fmu

    findings = inspect_fmu(path).findings  # the checker `run` uses, before FMPy parses anything
    if findings:
        raise SspError(f"{who}: FMU '{path}': {findings[0]}")
    try:
        description = read_model_description(str(path))
    except Exception as exc:  # fmpy raises bare exceptions for broken archives and XML
        raise SspError(f"{who}: cannot read the model description of '{path}': {exc}") from exc
    return {variable.name: variable for variable in description.modelVariables}, description


def _variable_unit(variable) -> str | None:
    """The variable's unit, its own or its declared type's."""
    if getattr(variable, "unit", None):
        return variable.unit
    declared = getattr(variable, "declaredType", None)
    return getattr(declared, "unit", None) if declared is not None else None


# ---------------------------------------------------------------------------------------------
# export


def _ssv_value(instance: str, name: str, value: object, variable) -> tuple[str, str]:
    """(ssv type tag, text) of a parameter value, checked against the FMU variable's type."""
    kind = variable.type
    where = f"FMU instance '{instance}': parameter '{name}'"
    if kind == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SspError(f"{where} is Real; got {value!r} ({type(value).__name__})")
        return "Real", repr(float(value))
    if kind in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
            raise SspError(f"{where} is {kind}; got {value!r} ({type(value).__name__})")
        return "Integer", str(int(value))
    if kind == "Boolean":
        if not isinstance(value, (bool, int)) or value not in (0, 1):
            raise SspError(f"{where} is Boolean; got {value!r} ({type(value).__name__})")
        return "Boolean", "true" if value else "false"
    if kind == "String":
        return "String", str(value)
    raise SspError(f"{where}: variable type {kind} cannot be written to an .ssv")


def _ssv_document(instance: str, parameters: Mapping[str, object], variables: Mapping[str, object]
                  ) -> bytes:
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": PARAMETER_SET})
    params_el = ET.SubElement(root, _q("ssv", "Parameters"))
    for name, value in parameters.items():
        if name not in variables:
            raise SspError(f"FMU instance '{instance}': parameter '{name}' is not a variable of its FMU; "
                           f"expected one of {', '.join(sorted(variables))}")
        tag, text = _ssv_value(instance, name, value, variables[name])
        param_el = ET.SubElement(params_el, _q("ssv", "Parameter"), {"name": name})
        attributes = {"value": text}
        unit = _variable_unit(variables[name]) if tag == "Real" else None
        if unit:
            attributes["unit"] = unit
        ET.SubElement(param_el, _q("ssv", tag), attributes)
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def _archive_names(fmus: Iterable[FmuInstance]) -> dict[str, str]:
    """FMU file path -> its name under resources/ (one copy per distinct file)."""
    names: dict[str, str] = {}
    digests: dict[str, str] = {}
    for fmu in fmus:
        path = str(Path(fmu.path).resolve())
        if path in names:
            continue
        if not Path(path).is_file():
            raise SspError(f"FMU instance '{fmu.name}': FMU file '{fmu.path}' does not exist")
        digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        for known, other in names.items():
            if digests[known] == digest:
                names[path] = other
                break
        else:
            stem, suffix = Path(path).stem, Path(path).suffix or ".fmu"
            candidate, index = f"resources/{stem}{suffix}", 2
            while candidate in names.values():
                candidate, index = f"resources/{stem}_{index}{suffix}", index + 1
            names[path] = candidate
        digests[path] = digest
    return names


def _annotation(parent: ET.Element, annotation_type: str) -> ET.Element:
    """A new ``ssc:Annotation`` of ``annotation_type`` under the element's ``ssd:Annotations``."""
    annotations = parent.find(_q("ssd", "Annotations"))
    if annotations is None:
        annotations = ET.SubElement(parent, _q("ssd", "Annotations"))
    return ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": annotation_type})


def _unit_element(units_el: ET.Element, unit, name: str) -> None:
    """``ssc:Unit`` with the SI base-unit exponents of the FMU's unit definition."""
    unit_el = ET.SubElement(units_el, _q("ssc", "Unit"), {"name": name})
    base = {}
    if unit is not None and unit.baseUnit is not None:
        b = unit.baseUnit
        base = {k: str(getattr(b, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                if getattr(b, k)}
        if b.factor != 1.0:
            base["factor"] = repr(float(b.factor))
        if b.offset != 0.0:
            base["offset"] = repr(float(b.offset))
    ET.SubElement(unit_el, _q("ssc", "BaseUnit"), base)


def _ssd_document(run: RunConfig, structural: RunConfig, roles: Mapping[str, str],
                  archive_names: Mapping[str, str], descriptions: Mapping[str, tuple]) -> bytes:
    """SystemStructure.ssd of the component system, with ``run`` itself in our annotation."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": run.run_id})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": run.run_id})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    used_units: dict[str, object] = {}
    for fmu in structural.fmus:
        variables, description = descriptions[fmu.name]
        component = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": fmu.name, "type": _FMU_MIME,
            "source": archive_names[str(Path(fmu.path).resolve())]})
        connectors = ET.SubElement(component, _q("ssd", "Connectors"))
        for variable in variables.values():
            if variable.causality in ("input", "output"):
                kind = variable.causality
            elif variable.name in fmu.parameters:
                kind = "parameter"
            else:
                continue
            connector = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": variable.name, "kind": kind})
            type_tag = "Integer" if variable.type == "Enumeration" else variable.type
            type_attributes = {}
            unit = _variable_unit(variable)
            definitions = {u.name: u for u in description.unitDefinitions}
            if unit and type_tag == "Real" and definitions.get(unit) is not None:
                # a unit is named only with its definition (base-unit exponents) in ssd:Units
                type_attributes["unit"] = unit
                used_units.setdefault(unit, definitions[unit])
            ET.SubElement(connector, _q("ssc", type_tag), type_attributes)
        if fmu.parameters:
            bindings = ET.SubElement(component, _q("ssd", "ParameterBindings"))
            ET.SubElement(bindings, _q("ssd", "ParameterBinding"), {
                "type": "application/x-ssp-parameter-set", "source": f"resources/{fmu.name}.ssv"})
        if fmu.name in roles:
            annotation = _annotation(component, ANNOTATION_TYPE)
            ET.SubElement(annotation, _q("ecs", "Role"), {"kind": roles[fmu.name]})
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for conn in structural.connections:
        ET.SubElement(connections, _q("ssd", "Connection"), {
            "startElement": conn.source[0], "startConnector": conn.source[1],
            "endElement": conn.target[0], "endConnector": conn.target[1]})
    if used_units:
        units_el = ET.SubElement(root, _q("ssd", "Units"))
        for name, unit in sorted(used_units.items()):
            _unit_element(units_el, unit, name)
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"), {
        "startTime": repr(float(run.start_time)), "stopTime": repr(float(run.stop_time))})
    osp = _annotation(experiment, "com.opensimulationplatform")
    algorithm = ET.SubElement(osp, _q("osp", "Algorithm"))
    ET.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(float(run.step_size))})
    ours = _annotation(root, ANNOTATION_TYPE)
    run_el = ET.SubElement(ours, _q("ecs", "Run"), {
        "runId": run.run_id, "algorithm": run.algorithm, "stepSize": repr(float(run.step_size)),
        "outputInterval": str(run.output_interval)})
    for name in run.order:
        ET.SubElement(run_el, _q("ecs", "Order"), {"instance": name})
    for instance, variable in run.record:
        ET.SubElement(run_el, _q("ecs", "Record"), {"instance": instance, "variable": variable})
    for key, value in run.labels.items():
        ET.SubElement(run_el, _q("ecs", "Label"), {"name": str(key), "value": str(value)})
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def export_ssp(run: RunConfig, out: str | os.PathLike, *, saturation_fmu: str | os.PathLike | None = None,
               reference_fmu: str | os.PathLike | None = None) -> Path:
    """Write ``run`` as an SSP 1.0 archive at ``out`` (atomically) and return its path.

    ``saturation_fmu`` defaults to `default_saturation_fmu()`; ``reference_fmu`` to a Reference.fmu
    built from `orchestrator.reference_fmu`.
    """
    out = Path(out)
    sat = Path(saturation_fmu) if saturation_fmu is not None else default_saturation_fmu()
    if any(conn.block is not None for conn in run.connections) and not sat.is_file():
        raise SspError(f"saturation FMU '{sat}' does not exist; build it with 'eyecosim build' "
                       f"(the run has saturation blocks)")
    structural, roles = _componentize(run, sat, Path(reference_fmu) if reference_fmu else None)
    names = {fmu.name for fmu in structural.fmus}
    for index, conn in enumerate(structural.connections):
        for side, (instance, _variable) in (("source", conn.source), ("target", conn.target)):
            if instance not in names:
                raise SspError(f"connection {index}: {side} instance '{instance}' is not an FMU instance "
                               f"of run '{run.run_id}'; instances are {', '.join(sorted(names))}")
    descriptions = {fmu.name: _model_variables(fmu.path, f"FMU instance '{fmu.name}'") for fmu in structural.fmus}
    for index, conn in enumerate(structural.connections):
        for side, (instance, variable) in (("source", conn.source), ("target", conn.target)):
            if variable not in descriptions[instance][0]:
                raise SspError(f"connection {index}: {side} variable '{variable}' is not a variable of "
                               f"FMU instance '{instance}' ({Path(dict((f.name, f.path) for f in structural.fmus)[instance]).name})")
    archive_names = _archive_names(structural.fmus)
    ssd = _ssd_document(run, structural, roles, archive_names, descriptions)
    from fmibuild.atomic import atomic_path

    with atomic_path(out) as temporary:
        with zipfile.ZipFile(temporary, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(SSD_NAME, ssd)
            for fmu in structural.fmus:
                if fmu.parameters:
                    archive.writestr(f"resources/{fmu.name}.ssv",
                                     _ssv_document(fmu.name, fmu.parameters, descriptions[fmu.name][0]))
            for path, name in sorted(set(archive_names.items()), key=lambda item: item[1]):
                if name not in archive.namelist():
                    archive.write(path, name)
    return out


# ---------------------------------------------------------------------------------------------
# import


class _Document:
    """A parsed XML file of the archive with the line of every element."""

    def __init__(self, data: bytes, filename: str):
        self.filename = filename
        self.lines: dict[int, int] = {}
        builder = ET.TreeBuilder()
        parser = expat.ParserCreate(namespace_separator="}")
        stack_lines = self.lines

        def start(tag, attributes):
            element = builder.start(_expat_tag(tag), {_expat_tag(k): v for k, v in attributes.items()})
            stack_lines[id(element)] = parser.CurrentLineNumber

        def refuse_doctype(*_args):  # no DTD: no entity expansion (billion laughs) nor external entities
            raise SspError(f"{filename}: has a DOCTYPE declaration (DTDs and entities are refused)")

        parser.StartElementHandler = start
        parser.EndElementHandler = lambda tag: builder.end(_expat_tag(tag))
        parser.CharacterDataHandler = builder.data
        parser.StartDoctypeDeclHandler = refuse_doctype
        try:
            parser.Parse(data, True)
            self.root = builder.close()
        except expat.ExpatError as exc:
            raise SspError(f"{filename}: not well-formed XML at line {exc.lineno}, column {exc.offset + 1}: "
                           f"{expat.ErrorString(exc.code)}") from None
        self._keep = list(self.root.iter())  # ids in self.lines stay valid while the tree lives

    def where(self, element: ET.Element) -> str:
        tag = element.tag.split("}", 1)[-1]
        prefix = next((p for p, uri in _NS.items() if element.tag.startswith(f"{{{uri}}}")), None)
        shown = f"{prefix}:{tag}" if prefix else tag
        name = element.get("name")
        named = f" '{name}'" if name is not None else ""
        return f"{self.filename} line {self.lines.get(id(element), '?')}: <{shown}>{named}"

    def required(self, element: ET.Element, attribute: str) -> str:
        value = element.get(attribute)
        if value is None or value == "":
            raise SspError(f"{self.where(element)} has no attribute '{attribute}'")
        return value


def _expat_tag(tag: str) -> str:
    """expat's ``uri}local`` as ElementTree's ``{uri}local``."""
    return f"{{{tag}" if "}" in tag else tag


def _parse_ssv_value(doc: _Document, element: ET.Element) -> tuple[str, object]:
    """(type, value) of an ``ssv:Parameter``; `SspError` naming it for a missing or bad value."""
    for child in element:
        kind = child.tag.split("}", 1)[-1]
        if child.tag.startswith(f"{{{_NS['ssv']}}}") and kind in ("Real", "Integer", "Boolean", "String", "Enumeration"):
            text = doc.required(child, "value")
            try:
                if kind == "Real":
                    return kind, float(text)
                if kind in ("Integer", "Enumeration"):
                    return kind, int(text)
                if kind == "Boolean":
                    if text not in ("true", "false", "1", "0"):
                        raise ValueError(text)
                    return kind, text in ("true", "1")
                return kind, text
            except ValueError:
                raise SspError(f"{doc.where(element)}: value {text!r} is not a valid {kind}") from None
    raise SspError(f"{doc.where(element)} has no ssv:Real/Integer/Boolean/String value")


def _parameter_set(doc: _Document, parameter_set: ET.Element, prefix: str) -> dict[str, tuple[ET.Element, object]]:
    """Parameter name (binding prefix removed) -> (its element, its value)."""
    if parameter_set.tag != _q("ssv", "ParameterSet"):
        raise SspError(f"{doc.where(parameter_set)}: expected <ssv:ParameterSet>")
    out: dict[str, tuple[ET.Element, object]] = {}
    parameters = parameter_set.find(_q("ssv", "Parameters"))
    for element in (parameters if parameters is not None else ()):
        name = doc.required(element, "name")
        if prefix and name.startswith(prefix):
            name = name[len(prefix):]
        out[name] = (element, _parse_ssv_value(doc, element)[1])
    return out


def _archive_path(base: PurePosixPath, source: str) -> str:
    """The archive member a ``source`` attribute names (relative to the archive root)."""
    if source.startswith("file:"):
        source = source[5:]
    path = PurePosixPath(os.path.normpath(str(base / source))).as_posix()
    return path[2:] if path.startswith("./") else path


def _safe_member(doc: "_Document", element: ET.Element, member: str) -> str:
    """Refuse a member that would be extracted outside the extraction folder."""
    parts = PurePosixPath(member).parts
    if member.startswith("/") or ".." in parts or (parts and ":" in parts[0]):
        raise SspError(f"{doc.where(element)}: source '{member}' leaves the archive")
    return member


def _extract_dir(path: Path, extract_dir: str | os.PathLike | None) -> Path:
    """``extract_dir``, or a folder of the user's private cache named by the archive's SHA-256 (reused by later loads)."""
    if extract_dir is not None:
        return Path(extract_dir)
    from orchestrator.cosim.fmu_files import private_folder, user_cache_dir

    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    return private_folder(user_cache_dir("ssp"), "SSP extraction folder") / digest


def parameter_set_names(path: str | os.PathLike) -> set[str]:
    """The names of the parameter sets (``ssv:ParameterSet name``) the .ssv files of an archive hold."""
    names: set[str] = set()
    try:
        with zipfile.ZipFile(path) as archive:
            for member in archive.namelist():
                if member.endswith(".ssv"):
                    document = _Document(archive.read(member), member)
                    names.add(document.root.get("name", ""))
    except zipfile.BadZipFile:
        raise SspError(f"SSP file '{path}' is not a zip archive") from None
    return names


def load_ssp(path: str | os.PathLike, *, extract_dir: str | os.PathLike | None = None,
             restore_blocks: bool = True, step_size: float | None = None) -> RunConfig:
    """Read an SSP archive into a `RunConfig` (its FMUs extracted to ``extract_dir``).

    With ``restore_blocks`` (default) the Saturation and Reference instances that `export_ssp`
    added become blocks and references again, so a file we exported runs exactly as the original
    run; with ``restore_blocks=False`` the run holds them as FMU instances, as other tools see the
    file. ``step_size`` is needed only for a file that states none. Raises `SspError`.
    """
    path = Path(path)
    if not path.is_file():
        raise SspError(f"SSP file '{path}' does not exist")
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise SspError(f"SSP file '{path}' is not a zip archive") from None
    with archive:
        members = set(archive.namelist())
        if SSD_NAME not in members:
            raise SspError(f"SSP file '{path}' has no {SSD_NAME}; it holds {', '.join(sorted(members)) or 'nothing'}")
        doc = _Document(archive.read(SSD_NAME), f"{path.name}:{SSD_NAME}")
        root = doc.root
        if root.tag != _q("ssd", "SystemStructureDescription"):
            raise SspError(f"{doc.where(root)}: the root element must be <ssd:SystemStructureDescription> "
                           f"of namespace {_NS['ssd']}")
        system = root.find(_q("ssd", "System"))
        if system is None:
            raise SspError(f"{doc.where(root)} has no <ssd:System>")
        target_dir = _extract_dir(path, extract_dir)
        components, parameters, variables_of, roles, declared = _read_components(
            doc, system, archive, members, target_dir)
        connections = _read_connections(doc, system, components, declared, variables_of)
    run_annotation = _run_annotation(root)
    start, stop, osp_step = _read_experiment(doc, root)
    step = osp_step if osp_step is not None else (
        float(run_annotation.get("stepSize")) if run_annotation is not None and run_annotation.get("stepSize")
        else step_size)
    if step is None:
        raise SspError(f"{doc.where(root)}: no step size (neither an osp:FixedStepAlgorithm annotation "
                       f"nor an {ANNOTATION_TYPE} Run annotation); pass step_size")
    fmus = tuple(FmuInstance(name, components[name], parameters[name]) for name in components)
    run = RunConfig(run_id=system.get("name") or path.stem, fmus=fmus, connections=tuple(connections),
                    references=(), start_time=start, stop_time=stop, step_size=step, algorithm="jacobi",
                    order=tuple(components))
    if run_annotation is not None:
        run = replace(
            run, run_id=run_annotation.get("runId", run.run_id),
            algorithm=run_annotation.get("algorithm", run.algorithm),
            output_interval=int(run_annotation.get("outputInterval", "1")),
            order=tuple(el.get("instance") for el in run_annotation.findall(_q("ecs", "Order"))) or run.order,
            record=tuple((el.get("instance"), el.get("variable")) for el in run_annotation.findall(_q("ecs", "Record"))),
            labels={el.get("name"): el.get("value") for el in run_annotation.findall(_q("ecs", "Label"))})
    if restore_blocks and roles:
        run = _restore(run, roles, doc)
    elif roles and run_annotation is not None:
        # the eyecosim order names the original instances only: put the added ones where as_components does
        run = replace(run, order=_componentized_order(run, roles))
    return run


def _read_components(doc, system, archive, members, target_dir):
    """Components (name -> extracted FMU path), their parameters, variables, roles and connectors."""
    elements = system.find(_q("ssd", "Elements"))
    if elements is None:
        raise SspError(f"{doc.where(system)} has no <ssd:Elements>")
    base = PurePosixPath(".")
    components: dict[str, str] = {}
    parameters: dict[str, dict[str, object]] = {}
    variables_of: dict[str, dict] = {}
    declared: dict[str, set[str]] = {}
    roles: dict[str, str] = {}
    extracted: dict[str, Path] = {}
    for element in elements:
        if element.tag != _q("ssd", "Component"):
            raise SspError(f"{doc.where(element)}: only <ssd:Component> elements (FMUs) are supported")
        name = doc.required(element, "name")
        if name in components:
            raise SspError(f"{doc.where(element)}: a component of this name is already defined")
        mime = element.get("type", _FMU_MIME)
        if mime != _FMU_MIME:
            raise SspError(f"{doc.where(element)}: component type {mime!r} is not supported; expected {_FMU_MIME!r}")
        source = doc.required(element, "source")
        member = _safe_member(doc, element, _archive_path(base, source))
        if member not in members:
            raise SspError(f"{doc.where(element)}: its FMU '{source}' is not in the archive")
        if member not in extracted:
            from fmibuild.archive import max_fmu_bytes

            if archive.getinfo(member).file_size > max_fmu_bytes():  # the FMU size limit, before writing it
                raise SspError(f"{doc.where(element)}: its FMU '{source}' expands to {archive.getinfo(member).file_size} "
                               f"bytes, over the limit of {max_fmu_bytes()} bytes (EYECOSIM_FMU_MAX_BYTES)")
            destination = target_dir / member
            if not destination.is_file() or zlib.crc32(destination.read_bytes()) != archive.getinfo(member).CRC:
                from fmibuild.atomic import atomic_open

                with archive.open(member) as src, atomic_open(destination, "wb") as dst:
                    shutil.copyfileobj(src, dst)
            extracted[member] = destination
        fmu_path = extracted[member]
        variables, _description = _model_variables(fmu_path, doc.where(element))
        components[name] = str(fmu_path)
        variables_of[name] = variables
        declared[name] = set()
        connectors = element.find(_q("ssd", "Connectors"))
        for connector in (connectors if connectors is not None else ()):
            cname = doc.required(connector, "name")
            if cname not in variables:
                raise SspError(f"{doc.where(connector)} of component '{name}': no variable '{cname}' in its FMU "
                               f"'{source}'")
            kind = connector.get("kind")
            causality = variables[cname].causality
            if kind in ("input", "output") and kind != causality:
                raise SspError(f"{doc.where(connector)} of component '{name}': kind {kind!r} but the FMU "
                               f"variable's causality is {causality!r}")
            declared[name].add(cname)
        parameters[name] = _read_bindings(doc, element, name, archive, members, base, variables)
        annotations = element.find(_q("ssd", "Annotations"))
        for annotation in (annotations if annotations is not None else ()):
            if annotation.get("type") == ANNOTATION_TYPE:
                role = annotation.find(_q("ecs", "Role"))
                if role is not None and role.get("kind") in ("saturation", "reference"):
                    roles[name] = role.get("kind")
    return components, parameters, variables_of, roles, declared


def _read_bindings(doc, element, name, archive, members, base, variables) -> dict[str, object]:
    """A component's parameter values from its ``.ssv`` files and inline ``ssd:ParameterValues``."""
    values: dict[str, object] = {}
    bindings = element.find(_q("ssd", "ParameterBindings"))
    for binding in (bindings if bindings is not None else ()):
        prefix = binding.get("prefix", "")
        source = binding.get("source")
        if source is not None:
            member = _archive_path(base, source)
            if member not in members:
                raise SspError(f"{doc.where(binding)} of component '{name}': parameter file '{source}' "
                               f"is not in the archive")
            ssv = _Document(archive.read(member), member)
            entries = _parameter_set(ssv, ssv.root, prefix)
            where_doc = ssv
        else:
            inline = binding.find(_q("ssd", "ParameterValues"))
            if inline is None or len(inline) == 0:
                raise SspError(f"{doc.where(binding)} of component '{name}': neither 'source' nor "
                               f"<ssd:ParameterValues>")
            entries = _parameter_set(doc, inline[0], prefix)
            where_doc = doc
        for pname, (pelement, value) in entries.items():
            if pname not in variables:
                raise SspError(f"{where_doc.where(pelement)}: component '{name}' has no variable '{pname}'")
            values[pname] = value
    return values


def _read_connections(doc, system, components, declared, variables_of) -> list[Connection]:
    """The connections, each end checked against the components, their connectors and FMUs."""
    out: list[Connection] = []
    connections = system.find(_q("ssd", "Connections"))
    for element in (connections if connections is not None else ()):
        ends = []
        for side in ("start", "end"):
            component = doc.required(element, f"{side}Element")
            connector = doc.required(element, f"{side}Connector")
            if component not in components:
                raise SspError(f"{doc.where(element)}: {side}Element '{component}' is not a component; "
                               f"components are {', '.join(sorted(components))}")
            if declared[component] and connector not in declared[component]:
                raise SspError(f"{doc.where(element)}: {side}Connector '{connector}' is not a connector of "
                               f"component '{component}'; its connectors are {', '.join(sorted(declared[component]))}")
            if connector not in variables_of[component]:
                raise SspError(f"{doc.where(element)}: {side}Connector '{connector}' is not a variable of "
                               f"component '{component}'")
            ends.append((component, connector))
        for child in element:
            if child.tag != _q("ssd", "Annotations"):
                raise SspError(f"{doc.where(element)}: connection transformations (<{child.tag.split('}')[-1]}>) "
                               f"are not supported")
        out.append(Connection(ends[0], ends[1]))
    return out


def _run_annotation(root: ET.Element) -> ET.Element | None:
    """Our ``ecs:Run`` annotation, if the file has one."""
    annotations = root.find(_q("ssd", "Annotations"))
    for annotation in (annotations if annotations is not None else ()):
        if annotation.get("type") == ANNOTATION_TYPE:
            return annotation.find(_q("ecs", "Run"))
    return None


def _read_experiment(doc, root) -> tuple[float, float, float | None]:
    """(start, stop, step from libcosim's annotation or None) of ``ssd:DefaultExperiment``."""
    experiment = root.find(_q("ssd", "DefaultExperiment"))
    if experiment is None:
        raise SspError(f"{doc.where(root)} has no <ssd:DefaultExperiment> (start and stop time)")

    def number(element, attribute, default=None):
        text = element.get(attribute)
        if text is None:
            if default is None:
                raise SspError(f"{doc.where(element)} has no attribute '{attribute}'")
            return default
        try:
            return float(text)
        except ValueError:
            raise SspError(f"{doc.where(element)}: '{attribute}' = {text!r} is not a number") from None

    start = number(experiment, "startTime", 0.0)
    stop = number(experiment, "stopTime")
    step = None
    for algorithm in experiment.iter(_q("osp", "FixedStepAlgorithm")):
        step = number(algorithm, "baseStepSize")
    return start, stop, step


def _componentized_order(run: RunConfig, roles: Mapping[str, str]) -> tuple[str, ...]:
    """The original order with the added instances placed as `as_components` places them."""
    feeds = {conn.target[0]: [] for conn in run.connections}
    for conn in run.connections:
        if roles.get(conn.source[0]) == "saturation" and conn.source[0] not in feeds[conn.target[0]]:
            feeds[conn.target[0]].append(conn.source[0])
    references = [name for name in (f.name for f in run.fmus) if roles.get(name) == "reference"]
    order: list[str] = []
    for name in run.order:
        if name in roles:
            continue
        order.extend(s for s in feeds.get(name, ()) if s not in order)
        order.append(name)
    return tuple(_with_references(order, references, run.algorithm))


def _restore(run: RunConfig, roles: Mapping[str, str], doc: _Document) -> RunConfig:
    """Turn the Saturation / Reference instances of an exported file back into blocks and references."""
    params = {fmu.name: fmu.parameters for fmu in run.fmus}
    feeding: dict[tuple[str, str], tuple[str, str]] = {}
    plain: list[tuple[int, Connection]] = []
    saturated: list[tuple[int, Connection]] = []
    references: list[Reference] = []
    for conn in run.connections:
        if roles.get(conn.target[0]) == "saturation":
            feeding[conn.target] = conn.source
    for index, conn in enumerate(run.connections):
        source_role, target_role = roles.get(conn.source[0]), roles.get(conn.target[0])
        if target_role == "saturation":
            continue
        if source_role == "saturation":
            instance, output = conn.source
            channel = output[len("out"):]
            upstream = feeding.get((instance, f"in{channel}"))
            if upstream is None:
                raise SspError(f"{doc.filename}: saturation component '{instance}' drives "
                               f"{conn.target[0]}.{conn.target[1]} from '{output}' but its 'in{channel}' "
                               f"is not connected")
            p = params[instance]
            lower, upper = float(p.get(f"lower{channel}", -_DBL_MAX)), float(p.get(f"upper{channel}", _DBL_MAX))
            block = Saturation(lower=-math.inf if lower <= -_DBL_MAX else lower,
                               upper=math.inf if upper >= _DBL_MAX else upper)
            saturated.append((index, Connection(upstream, conn.target, block)))
        elif source_role == "reference":
            spec = params[conn.source[0]].get("signal")
            try:
                signal = json.loads(spec)
                references.append(Reference(conn.target, signal["kind"], signal["params"]))
            except (TypeError, ValueError, KeyError):
                raise SspError(f"{doc.filename}: reference component '{conn.source[0]}' has no valid "
                               f"'signal' parameter; got {spec!r}") from None
        else:
            plain.append((index, conn))
    # the export wrote the original connections in order, each saturated one as in -> out pairs
    connections = tuple(conn for _index, conn in sorted(plain + saturated, key=lambda item: item[0]))
    fmus = tuple(fmu for fmu in run.fmus if fmu.name not in roles)
    order = tuple(name for name in run.order if name not in roles)
    return replace(run, fmus=fmus, connections=connections, references=tuple(references), order=order)
