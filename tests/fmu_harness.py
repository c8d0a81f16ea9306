"""Test helpers for our FMUs: an FMPy hand loop and the Python-free `ecos` host, on one grid.

Both hosts follow the same communication pattern, so their outputs can be compared row by row:
for k = 0 … N−1 with t_k = k·h: record every variable, apply the input actions scheduled at t_k,
then step from t_k to t_{k+1}. (This is what `ecos simulate` does with a scenario file: its CSV row
t_k is logged before the actions at t_k.)
"""
from __future__ import annotations

import csv
import os
import shutil
import stat
import subprocess
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

__all__ = ["ecos_binary", "run_ecos", "run_fmpy", "Action", "ECOS_CSV_RESOLUTION",
           "instantiate", "FmuRunner"]

Action = tuple[float, str, float]  # (time, variable, value)

# ecos writes values with printf("%f"): six decimals, so two runs agree to half a unit in the 6th.
ECOS_CSV_RESOLUTION = 5e-7 + 1e-12


def ecos_binary(work_dir: Path) -> Path:
    """The `ecos` CLI of the ecospy wheel, made executable (a copy in `work_dir` if needed)."""
    import ecospy

    binary = Path(ecospy.__file__).resolve().parent / "binaries" / "ecos"
    if os.access(binary, os.X_OK):
        return binary
    copy = Path(work_dir) / "ecos"
    shutil.copy2(binary, copy)
    copy.chmod(copy.stat().st_mode | stat.S_IXUSR)
    return copy


def _scenario_xml(actions: Sequence[Action]) -> str:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ecos:Scenario xmlns:ecos="http://github.com/Ecos-platform/libecos/resources/schema/'
             'ScenarioConfig">']
    for time, name, value in actions:
        lines.append(f'  <ecos:action t="{time!r}"><ecos:variable id="instance::{name}">'
                     f'<ecos:real value="{value!r}"/></ecos:variable></ecos:action>')
    lines.append("</ecos:Scenario>")
    return "\n".join(lines) + "\n"


def run_ecos(fmu: Path, work_dir: Path, stop_time: float, step_size: float,
             actions: Sequence[Action] = ()) -> dict[str, np.ndarray]:
    """Run `ecos simulate` under ``env -i`` (no Python, no venv) and return its CSV columns."""
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    local = work_dir / Path(fmu).name
    shutil.copy2(fmu, local)
    command = ["env", "-i", str(ecos_binary(work_dir)), "simulate", "--path", local.name,
               "--stopTime", repr(stop_time), "--stepSize", repr(step_size), "--noParallel"]
    if actions:
        (work_dir / "scenario.xml").write_text(_scenario_xml(actions))
        command += ["--scenarioConfig", "scenario.xml"]
    result = subprocess.run(command, cwd=work_dir, capture_output=True, text=True, timeout=120)
    if result.returncode != 0:
        raise AssertionError(f"ecos failed with {result.returncode}:\n{result.stdout}\n{result.stderr}")
    csv_path = work_dir / (local.stem + ".csv")
    with open(csv_path, newline="") as handle:
        rows = list(csv.reader(handle, skipinitialspace=True))
    header, data = rows[0], rows[1:]
    columns: dict[str, np.ndarray] = {}
    for j, title in enumerate(header):
        if title == "time":
            columns["time"] = np.array([float(r[j]) for r in data])
        elif title.endswith("[REAL]"):
            name = title.split("::", 1)[1][: -len("[REAL]")]
            columns[name] = np.array([float(r[j]) for r in data])
    return columns


def instantiate(fmu: Path, instance_name: str = "instance", unzip_dir: Path | None = None):
    """(FMU2Slave instantiated, {name: valueReference}, model description, unzip directory)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    description = read_model_description(str(fmu))
    directory = extract(str(fmu), unzipdir=None if unzip_dir is None else str(unzip_dir))
    slave = FMU2Slave(guid=description.guid, unzipDirectory=directory,
                      modelIdentifier=description.coSimulation.modelIdentifier,
                      instanceName=instance_name)
    slave.instantiate()
    refs = {v.name: v.valueReference for v in description.modelVariables}
    return slave, refs, description, directory


class FmuRunner:
    """A hand loop on `fmpy.fmi2.FMU2Slave`: set parameters, initialize, then step on t_k = k h."""

    def __init__(self, fmu: Path, instance_name: str = "instance",
                 parameters: Mapping[str, object] | None = None):
        self.slave, self.refs, self.description, self.directory = instantiate(fmu, instance_name)
        self.types = {v.name: v.type for v in self.description.modelVariables}
        self.slave.setupExperiment(startTime=0.0)
        for name, value in (parameters or {}).items():
            self.set(name, value)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def set(self, name: str, value) -> None:
        kind = self.types[name]
        vr = [self.refs[name]]
        if kind == "Real":
            self.slave.setReal(vr, [float(value)])
        elif kind == "Integer":
            self.slave.setInteger(vr, [int(value)])
        elif kind == "Boolean":
            self.slave.setBoolean(vr, [bool(value)])
        else:
            self.slave.setString(vr, [str(value)])

    def real(self, names: Sequence[str]) -> list[float]:
        return self.slave.getReal([self.refs[n] for n in names])

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()
        shutil.rmtree(self.directory, ignore_errors=True)


def run_fmpy(fmu: Path, stop_time: float, step_size: float, actions: Sequence[Action] = (),
             parameters: Mapping[str, object] | None = None,
             instance_name: str = "instance") -> dict[str, np.ndarray]:
    """The ecos communication pattern on FMPy: record, apply actions at t_k, step; Real columns."""
    runner = FmuRunner(fmu, instance_name, parameters)
    reals = [v.name for v in runner.description.modelVariables if v.type == "Real"]
    steps = int(round(stop_time / step_size))
    table = np.empty((steps, len(reals)))
    try:
        for k in range(steps):
            t = k * step_size
            table[k] = runner.real(reals)
            for time, name, value in actions:
                if abs(time - t) < 0.5 * step_size:
                    runner.set(name, value)
            runner.slave.doStep(currentCommunicationPoint=t, communicationStepSize=step_size)
    finally:
        runner.close()
    columns = {name: table[:, j] for j, name in enumerate(reals)}
    columns["time"] = np.arange(steps) * step_size
    return columns
