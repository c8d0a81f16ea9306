"""SSP 1.0 import: `load_ssp(.ssp) -> RunConfig` (a file we exported restores its run exactly, blocks and
references included; another tool's loads as plain FMUs and connections), `parameter_set_names`."""
from __future__ import annotations

import hashlib
import math
import os
import shutil
import zipfile
import zlib
from dataclasses import replace
from pathlib import Path, PurePosixPath
from typing import Mapping
from xml.etree import ElementTree as ET
from xml.parsers import expat

from fmibuild.archive import max_fmu_bytes
from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig, SaturationConfig
from orchestrator.cosim.fmu_files import private_folder, user_cache_dir

from .ssp import (
    ANNOTATION_TYPE,
    DBL_MAX,
    FMU_MIME,
    NAMESPACES,
    SSD_NAME,
    SspError,
    model_variables,
    qualified,
    with_references,
)

__all__ = ["load_ssp", "parameter_set_names"]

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
        prefix = next((p for p, uri in NAMESPACES.items() if element.tag.startswith(f"{{{uri}}}")), None)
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
        if child.tag.startswith(f"{{{NAMESPACES['ssv']}}}") and kind in ("Real", "Integer", "Boolean", "String", "Enumeration"):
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
    if parameter_set.tag != qualified("ssv", "ParameterSet"):
        raise SspError(f"{doc.where(parameter_set)}: expected <ssv:ParameterSet>")
    out: dict[str, tuple[ET.Element, object]] = {}
    parameters = parameter_set.find(qualified("ssv", "Parameters"))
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
        if root.tag != qualified("ssd", "SystemStructureDescription"):
            raise SspError(f"{doc.where(root)}: the root element must be <ssd:SystemStructureDescription> "
                           f"of namespace {NAMESPACES['ssd']}")
        system = root.find(qualified("ssd", "System"))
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
            order=tuple(el.get("instance") for el in run_annotation.findall(qualified("ecs", "Order"))) or run.order,
            record=tuple((el.get("instance"), el.get("variable")) for el in run_annotation.findall(qualified("ecs", "Record"))),
            labels={el.get("name"): el.get("value") for el in run_annotation.findall(qualified("ecs", "Label"))})
    if restore_blocks and roles:
        run = _restore(run, roles, doc)
    elif roles and run_annotation is not None:
        # the eyecosim order names the original instances only: put the added ones where as_components does
        run = replace(run, order=_componentized_order(run, roles))
    return run


def _read_components(doc, system, archive, members, target_dir):
    """Components (name -> extracted FMU path), their parameters, variables, roles and connectors."""
    elements = system.find(qualified("ssd", "Elements"))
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
        if element.tag != qualified("ssd", "Component"):
            raise SspError(f"{doc.where(element)}: only <ssd:Component> elements (FMUs) are supported")
        name = doc.required(element, "name")
        if name in components:
            raise SspError(f"{doc.where(element)}: a component of this name is already defined")
        mime = element.get("type", FMU_MIME)
        if mime != FMU_MIME:
            raise SspError(f"{doc.where(element)}: component type {mime!r} is not supported; expected {FMU_MIME!r}")
        source = doc.required(element, "source")
        member = _safe_member(doc, element, _archive_path(base, source))
        if member not in members:
            raise SspError(f"{doc.where(element)}: its FMU '{source}' is not in the archive")
        if member not in extracted:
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
        variables, _description = model_variables(fmu_path, doc.where(element))
        components[name] = str(fmu_path)
        variables_of[name] = variables
        declared[name] = set()
        connectors = element.find(qualified("ssd", "Connectors"))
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
        annotations = element.find(qualified("ssd", "Annotations"))
        for annotation in (annotations if annotations is not None else ()):
            if annotation.get("type") == ANNOTATION_TYPE:
                role = annotation.find(qualified("ecs", "Role"))
                if role is not None and role.get("kind") in ("saturation", "reference"):
                    roles[name] = role.get("kind")
    return components, parameters, variables_of, roles, declared


def _read_bindings(doc, element, name, archive, members, base, variables) -> dict[str, object]:
    """A component's parameter values from its ``.ssv`` files and inline ``ssd:ParameterValues``."""
    values: dict[str, object] = {}
    bindings = element.find(qualified("ssd", "ParameterBindings"))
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
            inline = binding.find(qualified("ssd", "ParameterValues"))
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
    connections = system.find(qualified("ssd", "Connections"))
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
            if child.tag != qualified("ssd", "Annotations"):
                raise SspError(f"{doc.where(element)}: connection transformations (<{child.tag.split('}')[-1]}>) "
                               f"are not supported")
        out.append(Connection(ends[0], ends[1]))
    return out


def _run_annotation(root: ET.Element) -> ET.Element | None:
    """Our ``ecs:Run`` annotation, if the file has one."""
    annotations = root.find(qualified("ssd", "Annotations"))
    for annotation in (annotations if annotations is not None else ()):
        if annotation.get("type") == ANNOTATION_TYPE:
            return annotation.find(qualified("ecs", "Run"))
    return None


def _read_experiment(doc, root) -> tuple[float, float, float | None]:
    """(start, stop, step from libcosim's annotation or None) of ``ssd:DefaultExperiment``."""
    experiment = root.find(qualified("ssd", "DefaultExperiment"))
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
    for algorithm in experiment.iter(qualified("osp", "FixedStepAlgorithm")):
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
    return tuple(with_references(order, references, run.algorithm))


def _restore(run: RunConfig, roles: Mapping[str, str], doc: _Document) -> RunConfig:
    """Turn the Saturation / Reference instances of an exported file back into blocks and references."""
    params = {fmu.name: fmu.parameters for fmu in run.fmus}
    feeding: dict[tuple[str, str], tuple[str, str]] = {}
    plain: list[tuple[int, Connection]] = []
    saturated: list[tuple[int, Connection]] = []
    references: list[ReferenceConfig] = []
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
            lower, upper = float(p.get(f"lower{channel}", -DBL_MAX)), float(p.get(f"upper{channel}", DBL_MAX))
            block = SaturationConfig(lower=-math.inf if lower <= -DBL_MAX else lower,
                               upper=math.inf if upper >= DBL_MAX else upper)
            saturated.append((index, Connection(upstream, conn.target, block)))
        elif source_role == "reference":
            from orchestrator.reference_fmu.parameters import reference_signal

            try:
                kind, signal = reference_signal(params[conn.source[0]])
            except (TypeError, ValueError) as exc:
                raise SspError(f"{doc.filename}: reference component '{conn.source[0]}': {exc}") from None
            references.append(ReferenceConfig(conn.target, kind, signal))
        else:
            plain.append((index, conn))
    # the export wrote the original connections in order, each saturated one as in -> out pairs
    connections = tuple(conn for _index, conn in sorted(plain + saturated, key=lambda item: item[0]))
    fmus = tuple(fmu for fmu in run.fmus if fmu.name not in roles)
    order = tuple(name for name in run.order if name not in roles)
    return replace(run, fmus=fmus, connections=connections, references=tuple(references), order=order)
