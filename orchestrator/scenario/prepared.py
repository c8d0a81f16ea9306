"""`Prepared`: a validated scenario with its runs and the SHA-256 of every FMU they use.

What `orchestrator.sweep.pipeline.prepare` (a TOML scenario) and `orchestrator.interop.ssp_run.prepare_ssp`
(an SSP archive) return and `orchestrator.sweep.pipeline.execute` runs.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from orchestrator.cosim.config import RunConfig

from .parse import Scenario

__all__ = ["Prepared"]


@dataclass(frozen=True)
class Prepared:
    """A validated scenario with its runs and the SHA-256 of every FMU they use."""

    scenario: Scenario
    scenario_path: str
    scenario_text: str
    runs: Sequence[RunConfig]  # a tuple, or a lazy orchestrator.scenario.run_space.RunSpace for a huge sweep
    fmu_hashes: dict[str, str]
