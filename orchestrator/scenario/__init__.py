"""Scenario files (TOML) and their runs: `load_scenario`, `expand_runs`, the lazy `run_space.RunSpace`.

The names below are the package's API; the submodules hold them (`parse`).
"""
from .parse import (ALGORITHMS, BUILTIN_FMUS, DEFAULT_FMU_DIR, SCHEMA, Field, SaturationLevel, Scenario,
                    ScenarioConnection, ScenarioError, SweepAxis, check_against_model_descriptions, expand_runs,
                    load_scenario, parse_scenario, run_of, schema_markdown)

__all__ = [
    "ScenarioError", "Field", "SCHEMA", "BUILTIN_FMUS", "ALGORITHMS", "DEFAULT_FMU_DIR", "SaturationLevel",
    "SweepAxis", "ScenarioConnection", "Scenario", "load_scenario", "parse_scenario", "expand_runs", "run_of",
    "check_against_model_descriptions", "schema_markdown",
]
