"""The parsed scenario as data: `Scenario` (what `parse.parse_scenario` returns), its sweep axes,
connections and saturation levels, and the labels and run-id parts its values get."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Mapping

from orchestrator.cosim.config import FmuInstance, ReferenceConfig, SaturationConfig

__all__ = ["SaturationLevel", "SweepAxis", "ScenarioConnection", "Scenario", "saturation_label", "id_part",
           "format_number"]


@dataclass(frozen=True)
class SaturationLevel:
    """One level of the saturation axis; ``block`` None means no saturation."""

    label: str
    block: SaturationConfig | None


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
    block: SaturationConfig | None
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
    reference_sets: Mapping[str, tuple[ReferenceConfig, ...]]
    axes: tuple[SweepAxis, ...]
    controller_instance: str
    plant_instance: str
    fmu_dir: str
    run_timeout: float | None = None  # [s] per run; None = the executor's default from the run's length
    memory_limit: int | None = None  # [bytes] per worker (simulation.memory_limit); None = not given

    @property
    def n_steps(self) -> int:
        """Number of communication steps, (stop - start) / h."""
        return int(round((self.stop_time - self.start_time) / self.step_size))


def format_number(value: float) -> str:
    return format(value, "g")


def saturation_label(block: SaturationConfig | None) -> str:
    if block is None:
        return "none"
    if block.lower == -block.upper and math.isfinite(block.upper):
        label = format_number(block.upper)
    else:
        label = f"{format_number(block.lower)}_{format_number(block.upper)}"
    if block.rate_limit is not None:
        label += f"r{format_number(block.rate_limit)}"
    return label


def id_part(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]", "_", text)
