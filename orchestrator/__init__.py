"""The orchestrator: co-simulation of FMUs, scenarios, sweeps, results, interop, the paper study, the CLI.

Sub-packages, each one job (imports go downward: cli -> study -> sweep, fmu_build -> interop, results ->
scenario, reference_fmu -> cosim; tests/test_layers.py): `cosim` (run config, FMU files, the FMI master, its algorithms, blocks, references),
`scenario` (scenario files and their runs), `sweep` (preparing and executing many runs, executors,
the resumable run store, `run_sweep`), `results` (export, metrics, plots, aggregation, the atomic
output folder), `interop` (SSP, libcosim, ecos), `study` (the paper: robot identification,
reproduce, report, figures), `cli` (the `eyecosim` command). `fmu_build` builds every FMU.

The public Python API is the names below (``from orchestrator import load_scenario, run_sweep, ...``),
imported on first use so that ``import orchestrator`` (and ``eyecosim --help``) stays fast; the
example in docs/interfaces.md "Python API" shows them together. One verb per job: `simulate` runs one
run, `run_sweep` a whole sweep; the steps of a sweep (`prepare`, `execute`, `SweepResult`) are one
level down, in `orchestrator.sweep`, and `run_safely` (simulate, failures as a result) in
`orchestrator.cosim.master`.
"""
from __future__ import annotations

import importlib

#: public name -> the module that owns it
_API = {
    "scenario_file": "fmibuild.paths",
    "fmu_dir": "fmibuild.paths",
    "designs_dir": "fmibuild.paths",
    "RunConfig": "orchestrator.cosim.config",
    "RunResult": "orchestrator.cosim.config",
    "FmuInstance": "orchestrator.cosim.config",
    "Connection": "orchestrator.cosim.config",
    "ReferenceConfig": "orchestrator.cosim.config",
    "SaturationConfig": "orchestrator.cosim.config",
    "Status": "orchestrator.cosim.config",
    "simulate": "orchestrator.cosim.master",
    "Scenario": "orchestrator.scenario",
    "ScenarioError": "orchestrator.scenario",
    "load_scenario": "orchestrator.scenario",
    "expand_runs": "orchestrator.scenario",
    "SweepOptions": "orchestrator.sweep.run",
    "SweepReport": "orchestrator.sweep.run",
    "run_sweep": "orchestrator.sweep.run",
    "compute_metrics": "orchestrator.results.metrics",
    "MetricsTable": "orchestrator.results.metrics",
    "export_ssp": "orchestrator.interop.ssp_export",
    "load_ssp": "orchestrator.interop.ssp_load",
    "BuildOptions": "orchestrator.fmu_build",
    "build_fmus": "orchestrator.fmu_build",
    "reproduce": "orchestrator.study.reproduce",
}

__all__ = sorted(_API)


def __getattr__(name: str):
    """The public names, imported from their owning module on first use."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'orchestrator' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
