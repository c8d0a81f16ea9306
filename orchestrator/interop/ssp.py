"""SSP 1.0 of a run, what is shared: the components a run becomes (`as_components`), names, `SspError`.

Export and import are `orchestrator.interop.ssp_export.export_ssp(RunConfig) -> .ssp` and
`orchestrator.interop.ssp_load.load_ssp(.ssp) -> RunConfig`.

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

import math
import os
from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree as ET

from fmibuild.paths import fmu_dir
from orchestrator.cosim.config import Connection, FmuInstance, RunConfig

__all__ = ["SspError", "SSD_NAME", "ANNOTATION_TYPE", "as_components", "default_saturation_fmu", "PARAMETER_SET"]

SSD_NAME = "SystemStructure.ssd"
ANNOTATION_TYPE = "org.eyecosim"
# Every component's .ssv carries this set name: libcosim applies each component's first set whatever
# its name, ecos merges the sets of one name across components and applies the one chosen at init.
PARAMETER_SET = "eyecosim"
FMU_MIME = "application/x-fmu-sharedlibrary"
NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "ecs": "urn:eyecosim:ssp:1",
}
for _prefix, _uri in NAMESPACES.items():  # libcosim matches tags by their literal prefixes: keep them
    ET.register_namespace(_prefix, _uri)

DBL_MAX = 1.7976931348623157e308  # stands for an infinite limit (.ssv has no portable infinity)
_SATURATION_CHANNELS = 2


class SspError(ValueError):
    """An SSP archive cannot be written or read; names the file, element, name and line."""


def qualified(prefix: str, tag: str) -> str:
    return f"{{{NAMESPACES[prefix]}}}{tag}"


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
        return DBL_MAX if value > 0 else -DBL_MAX
    return float(value)


def componentize(run: RunConfig, saturation_fmu: Path, reference_fmu: Path | None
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
            params = {f"{side}{ch}": (-DBL_MAX if side == "lower" else DBL_MAX)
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
        from orchestrator.reference_fmu.parameters import fmu_parameters

        if reference_fmu is None:
            from orchestrator.reference_fmu.build import default_reference_fmu

            reference_fmu = default_reference_fmu()
        for ref in run.references:
            name = _unique(f"ref_{ref.target[0]}_{ref.target[1]}", taken)
            roles[name] = "reference"
            references.append(name)
            fmus.append(FmuInstance(name, str(reference_fmu), fmu_parameters(ref)))
            connections.append(Connection((name, "r"), ref.target))
    base_order = list(run.order) if run.order else [fmu.name for fmu in run.fmus]
    order: list[str] = []
    for name in base_order:
        order.extend(sat_before.get(name, ()))
        order.append(name)
    order = with_references(order, references, run.algorithm)
    structural = replace(run, fmus=tuple(fmus), connections=tuple(connections), references=(),
                         order=tuple(order))
    return structural, roles


def with_references(order: list[str], references: list[str], algorithm: str) -> list[str]:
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
    return componentize(run, sat, ref)[0]


# ---------------------------------------------------------------------------------------------
# model descriptions


def model_variables(path: str | os.PathLike, who: str) -> tuple[dict[str, object], object]:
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


def variable_unit(variable) -> str | None:
    """The variable's unit, its own or its declared type's."""
    if getattr(variable, "unit", None):
        return variable.unit
    declared = getattr(variable, "declaredType", None)
    return getattr(declared, "unit", None) if declared is not None else None
