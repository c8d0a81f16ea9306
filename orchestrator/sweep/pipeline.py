"""A scenario's runs, executed: load + validate, check against the FMUs, execute, and the result object.

`prepare(scenario, fmu_dir)` loads and validates a scenario (a file, or a loaded and possibly modified
`Scenario`), expands its runs and checks every
connection, reference, record entry and parameter against the FMUs' model descriptions before
anything runs (errors name the scenario field, the FMU and the variable). A sweep of more than
`run_space.CHECK_EVERY_RUN_UP_TO` runs is not expanded: its runs are a lazy `RunSpace` and the
checks run on a sample that uses every value of every axis, so the first run starts at once. `execute(prepared, runs,
executor)` runs them and returns a `SweepResult`, whose methods write the results (``to_csv_dir``,
``to_hdf5``, ``to_mat``, ``manifest``, ``metrics``), so analysis returns data and writing/plotting are
methods on it.
"""
from __future__ import annotations

import os
import re
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from orchestrator.cosim.config import RunConfig, RunResult
from orchestrator.cosim.fmu_files import read_fmu_info
from orchestrator.cosim.master import check_run_config
from orchestrator.interop.ssp_run import prepare_ssp
from orchestrator.results.export import (
    build_manifest,
    run_csv_name,
    write_hdf5,
    write_hdf5_and_mat,
    write_manifest,
    write_manifest_streamed,
    write_mat,
    write_run_csvs,
)
from orchestrator.results.metrics import compute_metrics
from orchestrator.scenario import Scenario, ScenarioError, check_against_model_descriptions, expand_runs, load_scenario
from orchestrator.scenario.prepared import Prepared
from orchestrator.scenario.run_space import CHECK_EVERY_RUN_UP_TO, RunSpace
from plant_fmu.variants import VARIANT_SEED

from .executors import Executor, Progress
from .spool import SpooledResults

__all__ = ["SweepResult", "prepare", "execute", "scenario_seeds"]


def scenario_seeds(text: str) -> dict[str, object]:
    """The seeds a scenario depends on: plant_fmu.variants' default and any monte_carlo:N:seed axis."""
    seeds: dict[str, object] = {"plant_variants": VARIANT_SEED}
    try:
        plant_axis = tomllib.loads(text).get("sweep", {}).get("plant", [])
    except tomllib.TOMLDecodeError:
        plant_axis = []
    entries = [plant_axis] if isinstance(plant_axis, str) else list(plant_axis)
    monte_carlo = [int(m.group(2)) for e in entries if isinstance(e, str)
                   for m in [re.fullmatch(r"monte_carlo:(\d+):(\d+)", e)] if m]
    if monte_carlo:
        seeds["monte_carlo"] = monte_carlo
    return seeds


def _describe_for_scenario(path: str) -> dict[str, tuple[str, str]]:
    return {v.name: (v.causality, v.type) for v in read_fmu_info(path).variables}


def _ranges_for_scenario(path: str) -> dict[str, tuple[object, object]]:
    return {v.name: (v.minimum, v.maximum) for v in read_fmu_info(path).variables}


def prepare(scenario: str | os.PathLike | Scenario, fmu_dir: str | os.PathLike | None = None) -> Prepared:
    """Load, validate and expand a scenario (a ``.toml`` or ``.ssp`` file, or a loaded `Scenario`, which
    may have been modified after `load_scenario`); check every run against its FMUs.

    Raises `orchestrator.scenario.ScenarioError`, `FmuFileError` or `master.RunConfigError`; ValueError
    for a `Scenario` with ``fmu_dir`` (its FMU paths are resolved already).
    """
    if isinstance(scenario, Scenario):
        if fmu_dir is not None:
            raise ValueError(f"scenario '{scenario.path}' is loaded already (its FMUs resolved against "
                             f"{scenario.fmu_dir}); fmu_dir={str(fmu_dir)!r} applies only to a scenario file")
        return _checked(scenario, scenario.path, _loaded_text(scenario))
    if Path(scenario).suffix.lower() == ".ssp":  # an SSP archive (orchestrator.interop.ssp_run)
        return prepare_ssp(scenario)
    loaded = load_scenario(scenario, fmu_dir=fmu_dir)
    return _checked(loaded, scenario, Path(scenario).read_text(encoding="utf-8"))


def _loaded_text(scenario: Scenario) -> str:
    """The text the manifest records for a loaded `Scenario`: its file's, marked when the object was
    modified after loading (the runs themselves are in results.h5 with their configs)."""
    path = Path(scenario.path)
    text = path.read_text(encoding="utf-8") if path.is_file() else ""
    try:
        unchanged = path.is_file() and load_scenario(path, fmu_dir=scenario.fmu_dir, check_files=False) == scenario
    except ScenarioError:
        unchanged = False
    if unchanged:
        return text
    return (f"# eyecosim: this scenario was modified in memory after loading {scenario.path}; the text below\n"
            f"# is the file as loaded, the runs as run are the configs in results.h5.\n{text}")


def _checked(scenario: Scenario, scenario_path: str | os.PathLike, text: str) -> Prepared:
    """Expand ``scenario`` (lazily for a huge sweep) and check its runs against the FMUs and the master."""
    space = RunSpace(scenario)
    if len(space) <= CHECK_EVERY_RUN_UP_TO:
        runs: Sequence[RunConfig] = tuple(expand_runs(scenario))
        checked: Sequence[RunConfig] = runs
    else:  # lazy: never expanded; every value of every axis is checked in the sample
        problem = space.id_problem()
        if problem is not None:
            reason = ("an axis value holds '__', so two of its runs could get one id" if problem == "ambiguous"
                      else problem)
            raise ScenarioError(scenario_path, [("sweep", None, f"{reason}; make the axis values distinct")])
        runs, checked = space, space.sample()
    hashes: dict[str, str] = {}
    for run in checked:
        for fmu in run.fmus:
            if fmu.path not in hashes:
                hashes[fmu.path] = read_fmu_info(fmu.path).sha256  # FmuFileError names the archive
    check_against_model_descriptions(checked, _describe_for_scenario, scenario_path, ranges=_ranges_for_scenario)
    for run in checked:
        check_run_config(run)  # the master's own rules (grid, blocks, driven twice, ...)
    return Prepared(scenario, str(scenario_path), text, runs, hashes)


@dataclass
class SweepResult:
    """The runs of a scenario with their results, and the ways to write them."""

    prepared: Prepared
    configs: Sequence[RunConfig]
    results: list[RunResult]
    jobs: int | None = None
    wall_time_s: float = 0.0
    files: list[Path] = field(default_factory=list)
    csv_files: dict[str, str] = field(default_factory=dict)
    table: object | None = None  # the metrics, when computed as the runs came back (run_sweep)

    @property
    def failed(self) -> list[RunResult]:
        """The runs that did not finish."""
        if isinstance(self.results, SpooledResults):
            return self.results.failed  # kept in memory: no pass over the spool
        return [r for r in self.results if r.status != "ok"]

    def fmu_time_s(self) -> float:
        """Time spent inside FMU calls, summed over runs."""
        if isinstance(self.results, SpooledResults):
            return self.results.spool.fmu_time_s
        return sum(r.fmu_time_s for r in self.results)

    def master_time_s(self) -> float:
        """Run wall time outside FMU calls (the master's own overhead), summed over runs."""
        if isinstance(self.results, SpooledResults):
            return self.results.spool.master_time_s
        return sum(r.wall_time_s - r.fmu_time_s for r in self.results if r.status == "ok")

    def to_csv_dir(self, directory: str | os.PathLike) -> list[Path]:
        """One CSV per successful run, ``<directory>/<run_id>.csv`` (`export.run_csv_name`)."""
        items = []
        for result in self.results:
            if result.status == "ok":
                name = run_csv_name(result.run_id)
                items.append((result, Path(directory) / name))
                self.csv_files[result.run_id] = f"{Path(directory).name}/{name}"
        written = write_run_csvs(items)  # over forked processes (repr of 17 M floats: ~20 s in one)
        self.files.extend(written)
        return written

    def to_hdf5(self, path: str | os.PathLike) -> Path:
        """Every run in one HDF5 file."""
        written = write_hdf5(self.results, path, configs=self.configs,
                             attributes={"scenario": self.prepared.scenario_path})
        self.files.append(written)
        return written

    def to_hdf5_and_mat(self, hdf5_path: str | os.PathLike, mat_path: str | os.PathLike) -> list[Path]:
        """`to_hdf5` and `to_mat` at once: the MAT file is written by a forked process meanwhile."""
        write_hdf5_and_mat(self.results, hdf5_path, mat_path, configs=self.configs,
                           attributes={"scenario": self.prepared.scenario_path})
        written = [Path(hdf5_path), Path(mat_path)]
        self.files.extend(written)
        return written

    def to_mat(self, path: str | os.PathLike) -> Path:
        """Every run as a MATLAB struct in one .mat file."""
        write_mat(self.results, path)
        self.files.append(Path(path))
        return Path(path)

    def manifest(self, files: Sequence[str] | None = None) -> dict:
        """The manifest of this sweep (scenario, FMU hashes, versions, git, seeds, per-run status);
        ``files``: every file of the result set, listed in it. A spooled sweep's ``runs`` are left
        empty here (`write_manifest` streams them) and its ``summary`` counted from the spool."""
        spooled = isinstance(self.results, SpooledResults)
        manifest = build_manifest(
            scenario_text=self.prepared.scenario_text, scenario_path=self.prepared.scenario_path,
            fmu_hashes=self.prepared.fmu_hashes, results=[] if spooled else self.results,
            seed=scenario_seeds(self.prepared.scenario_text), jobs=self.jobs,
            wall_time_s=self.wall_time_s, files=files, csv_files=self.csv_files,
            extra={"fmu_time_s": self.fmu_time_s(), "master_time_s": self.master_time_s()})
        if spooled:
            manifest["summary"] = {"runs": len(self.results), "failed": len(self.failed)}
        return manifest

    def write_manifest(self, path: str | os.PathLike, files: Sequence[str] | None = None) -> Path:
        """Write `manifest` as JSON (``files``: the result set's files, the manifest included); a
        spooled sweep's run entries one at a time (`export.write_manifest_streamed`)."""
        if isinstance(self.results, SpooledResults):
            written = write_manifest_streamed(path, self.manifest(files), self.results, self.csv_files)
            self.files.append(written)
            return written
        written = write_manifest(path, self.manifest(files))
        self.files.append(written)
        return written

    def metrics(self):
        """The metrics table of the successful runs (`orchestrator.results.metrics.compute_metrics`;
        the one `run_sweep` computed as the runs came back, whose signals may have left memory since)."""
        if self.table is not None:
            return self.table
        return compute_metrics(self.results, self.configs)


def execute(prepared: Prepared, runs: Sequence[RunConfig], executor: Executor,
            progress: Progress | None = None, jobs: int | None = None) -> SweepResult:
    """Run ``runs`` (a selection of ``prepared.runs``) on ``executor``."""
    start = time.perf_counter()
    configs = runs if isinstance(runs, (list, tuple)) or hasattr(runs, "sample") else list(runs)
    try:
        results = executor.run(configs, progress)  # a lazy RunSpace stays lazy: runs start at once
    finally:
        if progress is not None:
            progress.close()
    return SweepResult(prepared, configs, results, jobs=jobs, wall_time_s=time.perf_counter() - start)
