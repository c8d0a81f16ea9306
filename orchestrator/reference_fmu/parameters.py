"""A reference as Reference.fmu's typed parameters and back (the SSP export and load use both).

`fmu_parameters(reference)` gives ``{variable: value}`` for an FMU instance: Integer ``kind``, the Real
parameters the kind reads, ``channel``/``deviation`` for a cone and the tables ``times``/``values`` as
text for a multistep or csv (`tables.table_text`); the rest keep their start values.
`reference_signal(parameters)` turns such values back into ``(kind, params)`` of
`orchestrator.cosim.references` that give the same signal.
"""
from __future__ import annotations

import json
from typing import Mapping

from orchestrator.cosim.config import ReferenceConfig
from orchestrator.cosim.reference_formulas import (
    CHANNELS,
    KIND_REALS,
    KINDS,
    NO_STOP,
    REALS,
    TABULATED,
    check_parameters,
    typed_parameters,
)
from orchestrator.cosim.references import validate_params

from .tables import read_table, table_text

__all__ = ["fmu_parameters", "reference_signal"]


def fmu_parameters(reference: ReferenceConfig) -> dict[str, object]:
    """The parameter values of the Reference.fmu instance that outputs ``reference``'s signal."""
    params = validate_params(reference.kind, reference.params)
    typed = typed_parameters(reference.kind, params)
    out: dict[str, object] = {"kind": typed["kind"]}
    out.update((name, typed[name]) for name in KIND_REALS[reference.kind])
    if reference.kind == "cone":
        out.update(channel=typed["channel"], deviation=typed["deviation"])
    if reference.kind in TABULATED:
        out.update(times=table_text(typed["times"]), values=table_text(typed["values"]))
    return out


_NAMES = frozenset({"kind", "channel", "deviation", "times", "values", *(name for name, *_ in REALS)})


def reference_signal(parameters: Mapping[str, object]) -> tuple[str, dict[str, object]]:
    """``(kind, params)`` of a Reference.fmu instance's parameter values (start values where absent);
    `ReferenceParameterError` or `TableTextError` (both ValueError) naming a bad one. The String
    ``signal`` of the Reference.fmu before typed parameters (JSON ``{"kind", "params"}``, in archives
    exported then, with that FMU inside) is read as it was written."""
    if set(parameters) == {"signal"}:
        spec = json.loads(str(parameters["signal"]))
        if not isinstance(spec, dict) or not isinstance(spec.get("params"), dict):
            raise ValueError(f"parameter 'signal': expected JSON {{\"kind\": ..., \"params\": {{...}}}}; "
                             f"got {str(parameters['signal'])[:80]!r}")
        return str(spec.get("kind")), dict(spec["params"])
    unknown = sorted(set(parameters) - _NAMES)
    if unknown:
        raise ValueError(f"{', '.join(repr(name) for name in unknown)}: not parameters of Reference.fmu; "
                         f"expected {', '.join(sorted(_NAMES))}")
    typed: dict = {name: float(parameters.get(name, start)) for name, start, _unit, _what in REALS}
    typed.update(kind=int(parameters.get("kind", 1)), channel=int(parameters.get("channel", 1)),
                 deviation=bool(parameters.get("deviation", True)), times=[], values=[])
    if 1 <= typed["kind"] <= len(KINDS) and KINDS[typed["kind"] - 1] in TABULATED:
        typed["times"] = read_table("times", str(parameters.get("times", "")))
        typed["values"] = read_table("values", str(parameters.get("values", "")))
    kind = check_parameters(typed)
    params: dict[str, object] = {name: typed[name] for name in KIND_REALS[kind]}
    if kind == "ramp" and typed["stop_time"] == NO_STOP:
        del params["stop_time"]
    if kind == "cone":
        params.update(channel=CHANNELS[typed["channel"] - 1], deviation=typed["deviation"])
    if kind == "multistep":
        params.update(times=tuple(typed["times"]), values=tuple(typed["values"]))
    if kind == "csv":
        params.update(column="values", time_column="times", times=tuple(typed["times"]),
                      values=tuple(typed["values"]))
    return kind, params
