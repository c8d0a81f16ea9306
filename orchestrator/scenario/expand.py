"""A scenario's runs: `run_of(scenario, combination)` builds the run at one combination of the sweep
axes, `expand_runs` all of them (the cartesian product, last axis fastest, readable ids)."""
from __future__ import annotations

import itertools
from pathlib import Path
from typing import Mapping, Sequence

from orchestrator.cosim.config import Connection, FmuInstance, RunConfig, SaturationConfig

from .parse import Scenario, id_part, saturation_label
from .schema import ScenarioError

# --------------------------------------------------------------------------------------------
# sweeps


def run_of(scenario: Scenario, combination: Sequence[int], base_labels: Mapping[str, str] | None = None) -> RunConfig:
    """The run at ``combination`` (one value index per axis of ``scenario.axes``); `expand_runs`
    and the lazy `orchestrator.scenario.run_space.RunSpace` build every run with it."""
    axes = scenario.axes
    base_labels = default_labels(scenario) if base_labels is None else base_labels
    fmus = {fmu.name: (fmu.path, dict(fmu.parameters)) for fmu in scenario.fmus}
    block_level: SaturationConfig | None = None
    reference_set = next(iter(scenario.reference_sets), None)
    labels = dict(base_labels)
    id_parts: list[str] = []
    for axis, index in zip(axes, combination, strict=False):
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
    for axis, index in zip(axes, combination, strict=False):  # parameter axes override variants
        if "." in axis.name:
            instance, parameter = axis.name.split(".", 1)
            fmus[instance][1][parameter] = axis.values[index]  # type: ignore[assignment]
    connections = tuple(
        Connection(c.source, c.target, block_level if c.swept else c.block)
        for c in scenario.connections)
    references = scenario.reference_sets.get(reference_set, ()) if reference_set else ()
    return RunConfig(
        run_id="__".join(id_parts) if id_parts else id_part(scenario.name),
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
    base_labels = default_labels(scenario)
    runs: list[RunConfig] = [run_of(scenario, combination, base_labels)
                             for combination in itertools.product(*(range(len(axis.values)) for axis in axes))]
    ids = [run.run_id for run in runs]
    if len(set(ids)) != len(ids):
        duplicate = next(i for i in ids if ids.count(i) > 1)
        raise ScenarioError(scenario.path, [("sweep", None, f"two runs get the id {duplicate!r}; "
                                                            f"make the axis values distinct")])
    return runs


def default_labels(scenario: Scenario) -> dict[str, str]:
    by_name = {fmu.name: fmu for fmu in scenario.fmus}
    controller = by_name.get(scenario.controller_instance)
    fixed_blocks = {saturation_label(c.block) for c in scenario.connections if c.block is not None}
    return {
        "controller": Path(controller.path).stem if controller else "",
        "plant": "nominal" if scenario.plant_instance in by_name else "",
        "saturation": ",".join(sorted(fixed_blocks)) if fixed_blocks else "none",
        "reference": next(iter(scenario.reference_sets), ""),
    }
