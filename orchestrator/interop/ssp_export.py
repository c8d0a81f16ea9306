"""SSP 1.0 export of a run: `export_ssp(RunConfig, out) -> .ssp` (components of `ssp.as_components`,
one ``.ssv`` per component, the FMUs under ``resources/``, our run as an ``org.eyecosim`` annotation)."""
from __future__ import annotations

import hashlib
import math
import os
import zipfile
from pathlib import Path
from typing import Iterable, Mapping
from xml.etree import ElementTree as ET

from fmibuild.atomic import atomic_path
from orchestrator.cosim.config import FmuInstance, RunConfig

from .ssp import (
    ANNOTATION_TYPE,
    FMU_MIME,
    PARAMETER_SET,
    SSD_NAME,
    SspError,
    componentize,
    default_saturation_fmu,
    model_variables,
    qualified,
    variable_unit,
)

__all__ = ["export_ssp"]

# ---------------------------------------------------------------------------------------------
# export


def _ssv_value(instance: str, name: str, value: object, variable) -> tuple[str, str]:
    """(ssv type tag, text) of a parameter value, checked against the FMU variable's type."""
    kind = variable.type
    where = f"FMU instance '{instance}': parameter '{name}'"
    if kind == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SspError(f"{where} is Real; got {value!r} ({type(value).__name__})")
        if not math.isfinite(value):  # xs:double spells INF and NaN, which engines read as garbage or 0
            raise SspError(f"{where} is {value!r}; an .ssv holds finite numbers only")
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
    root = ET.Element(qualified("ssv", "ParameterSet"), {"version": "1.0", "name": PARAMETER_SET})
    params_el = ET.SubElement(root, qualified("ssv", "Parameters"))
    for name, value in parameters.items():
        if name not in variables:
            raise SspError(f"FMU instance '{instance}': parameter '{name}' is not a variable of its FMU; "
                           f"expected one of {', '.join(sorted(variables))}")
        tag, text = _ssv_value(instance, name, value, variables[name])
        param_el = ET.SubElement(params_el, qualified("ssv", "Parameter"), {"name": name})
        attributes = {"value": text}
        unit = variable_unit(variables[name]) if tag == "Real" else None
        if unit:
            attributes["unit"] = unit
        ET.SubElement(param_el, qualified("ssv", tag), attributes)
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
    annotations = parent.find(qualified("ssd", "Annotations"))
    if annotations is None:
        annotations = ET.SubElement(parent, qualified("ssd", "Annotations"))
    return ET.SubElement(annotations, qualified("ssc", "Annotation"), {"type": annotation_type})


def _unit_element(units_el: ET.Element, unit, name: str) -> None:
    """``ssc:Unit`` with the SI base-unit exponents of the FMU's unit definition."""
    unit_el = ET.SubElement(units_el, qualified("ssc", "Unit"), {"name": name})
    base = {}
    if unit is not None and unit.baseUnit is not None:
        b = unit.baseUnit
        base = {k: str(getattr(b, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                if getattr(b, k)}
        if b.factor != 1.0:
            base["factor"] = repr(float(b.factor))
        if b.offset != 0.0:
            base["offset"] = repr(float(b.offset))
    ET.SubElement(unit_el, qualified("ssc", "BaseUnit"), base)


def _ssd_document(run: RunConfig, structural: RunConfig, roles: Mapping[str, str],
                  archive_names: Mapping[str, str], descriptions: Mapping[str, tuple]) -> bytes:
    """SystemStructure.ssd of the component system, with ``run`` itself in our annotation."""
    root = ET.Element(qualified("ssd", "SystemStructureDescription"), {"version": "1.0", "name": run.run_id})
    system = ET.SubElement(root, qualified("ssd", "System"), {"name": run.run_id})
    elements = ET.SubElement(system, qualified("ssd", "Elements"))
    used_units: dict[str, object] = {}
    for fmu in structural.fmus:
        variables, description = descriptions[fmu.name]
        component = ET.SubElement(elements, qualified("ssd", "Component"), {
            "name": fmu.name, "type": FMU_MIME,
            "source": archive_names[str(Path(fmu.path).resolve())]})
        connectors = ET.SubElement(component, qualified("ssd", "Connectors"))
        for variable in variables.values():
            if variable.causality in ("input", "output"):
                kind = variable.causality
            elif variable.name in fmu.parameters:
                kind = "parameter"
            else:
                continue
            connector = ET.SubElement(connectors, qualified("ssd", "Connector"), {"name": variable.name, "kind": kind})
            type_tag = "Integer" if variable.type == "Enumeration" else variable.type
            type_attributes = {}
            unit = variable_unit(variable)
            definitions = {u.name: u for u in description.unitDefinitions}
            if unit and type_tag == "Real" and definitions.get(unit) is not None:
                # a unit is named only with its definition (base-unit exponents) in ssd:Units
                type_attributes["unit"] = unit
                used_units.setdefault(unit, definitions[unit])
            ET.SubElement(connector, qualified("ssc", type_tag), type_attributes)
        if fmu.parameters:
            bindings = ET.SubElement(component, qualified("ssd", "ParameterBindings"))
            ET.SubElement(bindings, qualified("ssd", "ParameterBinding"), {
                "type": "application/x-ssp-parameter-set", "source": f"resources/{fmu.name}.ssv"})
        if fmu.name in roles:
            annotation = _annotation(component, ANNOTATION_TYPE)
            ET.SubElement(annotation, qualified("ecs", "Role"), {"kind": roles[fmu.name]})
    connections = ET.SubElement(system, qualified("ssd", "Connections"))
    for conn in structural.connections:
        ET.SubElement(connections, qualified("ssd", "Connection"), {
            "startElement": conn.source[0], "startConnector": conn.source[1],
            "endElement": conn.target[0], "endConnector": conn.target[1]})
    if used_units:
        units_el = ET.SubElement(root, qualified("ssd", "Units"))
        for name, unit in sorted(used_units.items()):
            _unit_element(units_el, unit, name)
    experiment = ET.SubElement(root, qualified("ssd", "DefaultExperiment"), {
        "startTime": repr(float(run.start_time)), "stopTime": repr(float(run.stop_time))})
    osp = _annotation(experiment, "com.opensimulationplatform")
    algorithm = ET.SubElement(osp, qualified("osp", "Algorithm"))
    ET.SubElement(algorithm, qualified("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(float(run.step_size))})
    ours = _annotation(root, ANNOTATION_TYPE)
    run_el = ET.SubElement(ours, qualified("ecs", "Run"), {
        "runId": run.run_id, "algorithm": run.algorithm, "stepSize": repr(float(run.step_size)),
        "outputInterval": str(run.output_interval)})
    for name in run.order:
        ET.SubElement(run_el, qualified("ecs", "Order"), {"instance": name})
    for instance, variable in run.record:
        ET.SubElement(run_el, qualified("ecs", "Record"), {"instance": instance, "variable": variable})
    for key, value in run.labels.items():
        ET.SubElement(run_el, qualified("ecs", "Label"), {"name": str(key), "value": str(value)})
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
    structural, roles = componentize(run, sat, Path(reference_fmu) if reference_fmu else None)
    names = {fmu.name for fmu in structural.fmus}
    for index, conn in enumerate(structural.connections):
        for side, (instance, _variable) in (("source", conn.source), ("target", conn.target)):
            if instance not in names:
                raise SspError(f"connection {index}: {side} instance '{instance}' is not an FMU instance "
                               f"of run '{run.run_id}'; instances are {', '.join(sorted(names))}")
    descriptions = {fmu.name: model_variables(fmu.path, f"FMU instance '{fmu.name}'") for fmu in structural.fmus}
    for index, conn in enumerate(structural.connections):
        for side, (instance, variable) in (("source", conn.source), ("target", conn.target)):
            if variable not in descriptions[instance][0]:
                raise SspError(f"connection {index}: {side} variable '{variable}' is not a variable of "
                               f"FMU instance '{instance}' ({Path(dict((f.name, f.path) for f in structural.fmus)[instance]).name})")
    archive_names = _archive_names(structural.fmus)
    ssd = _ssd_document(run, structural, roles, archive_names, descriptions)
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
