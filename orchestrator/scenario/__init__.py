"""Scenario files (TOML) and their runs, the package's API (the names below).

`schema` (the format as data, `ScenarioError`), `parse` (`load_scenario`, `parse_scenario` -> `Scenario`),
`variants` (the robots of the plant axis, lazily drawn), `expand` (`run_of`, `expand_runs`), `checks`
(against the FMUs' model descriptions), `run_space` (the lazy sequence of a huge sweep's runs).
"""
from .checks import check_against_model_descriptions
from .expand import expand_runs, run_of
from .parse import SaturationLevel, Scenario, ScenarioConnection, SweepAxis, load_scenario, parse_scenario
from .schema import ALGORITHMS, BUILTIN_FMUS, SCHEMA, Field, ScenarioError, schema_markdown

__all__ = [
    "ScenarioError", "Field", "SCHEMA", "BUILTIN_FMUS", "ALGORITHMS", "SaturationLevel",
    "SweepAxis", "ScenarioConnection", "Scenario", "load_scenario", "parse_scenario", "expand_runs", "run_of",
    "check_against_model_descriptions", "schema_markdown",
]
