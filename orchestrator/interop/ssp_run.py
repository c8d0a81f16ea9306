"""An ``.ssp`` as the input of ``eyecosim run`` / ``eyecosim sweep``: `prepare_ssp` -> `scenario.prepared.Prepared`.

`orchestrator.sweep.pipeline.prepare` hands a path ending in ``.ssp`` here. The archive becomes one run
(`orchestrator.interop.ssp_load.load_ssp`: a file we exported runs exactly as the run it came from) wrapped in a
one-run `Scenario`, so the pipeline writes the same results, metrics and manifest as for a TOML
scenario (the manifest's scenario text is the archive's SystemStructure.ssd).
"""
from __future__ import annotations

import os
import zipfile
from pathlib import Path

from orchestrator.cosim.fmu_files import read_fmu_info
from orchestrator.cosim.master import check_run_config
from orchestrator.scenario import Scenario, ScenarioConnection, ScenarioError
from orchestrator.scenario.prepared import Prepared

from .ssp import SSD_NAME, SspError
from .ssp_load import load_ssp

__all__ = ["prepare_ssp"]


def prepare_ssp(path: str | os.PathLike) -> Prepared:
    """Load and check an SSP archive as a one-run scenario; `SspError` becomes `ScenarioError`."""
    try:
        run = load_ssp(path)
        with zipfile.ZipFile(path) as archive:
            text = archive.read(SSD_NAME).decode("utf-8")
    except SspError as exc:
        raise ScenarioError(path, [("", None, str(exc))]) from exc
    names = [fmu.name for fmu in run.fmus]
    controller = "controller" if "controller" in names else ""
    plant = "plant" if "plant" in names else ""
    scenario = Scenario(
        path=str(path), name=Path(path).stem, description=f"SSP archive {Path(path).name}",
        start_time=run.start_time, stop_time=run.stop_time, step_size=run.step_size,
        algorithm=run.algorithm, output_interval=run.output_interval, record=run.record, order=run.order,
        fmus=run.fmus,
        connections=tuple(ScenarioConnection(c.source, c.target, c.block, False) for c in run.connections),
        reference_sets={run.labels.get("reference", "ssp"): run.references} if run.references else {},
        axes=(), controller_instance=controller, plant_instance=plant,
        fmu_dir=str(Path(run.fmus[0].path).parent) if run.fmus else "")
    hashes = {fmu.path: read_fmu_info(fmu.path).sha256 for fmu in run.fmus}
    check_run_config(run)
    return Prepared(scenario, str(path), text, (run,), hashes)
