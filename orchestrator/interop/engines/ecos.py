"""Run a `RunConfig` or an exported ``.ssp`` in ecos (through `ecospy`, in this process).

ecos's fixed-step master steps every model from t_k to t_{k+1} and then transfers the connections,
so, like libcosim, every connection is one communication step late (our ``jacobi``). A `RunConfig`
runs as `orchestrator.interop.ssp.as_components(run)`; an ``.ssp`` as ecos loads it (``step_size`` taken from
the file's own annotation through `orchestrator.interop.ssp_load.load_ssp`). Values are read by a post-step
listener, so every communication point is recorded.

The ``ecos`` command-line program shipped in ``ecospy/binaries`` is a process without Python: it can
load our FMUs only when their binary declares libpython (``fmibuild`` does so); see docs/interop.md.
"""
from __future__ import annotations

import csv
import os
import stat
import subprocess
import tempfile
import time as _time
from pathlib import Path
from xml.sax.saxutils import quoteattr

from orchestrator.cosim.config import RunConfig, RunResult
from orchestrator.cosim.master import time_grid

from .common import EngineError, checked_fmus, make_result, recorded_variables

__all__ = ["simulate_ecos", "simulate_ecos_cli", "ecos_executable", "ENGINE"]

ENGINE = "ecos"


def _ecos():
    try:
        from ecospy import EcosLib
    except (ImportError, OSError) as exc:  # OSError: libecosc.so needs Debian's libtbb12
        raise EngineError(f"{ENGINE}: ecospy cannot be loaded ({exc}); pip install ecospy and apt-get install "
                          f"libtbb12") from exc
    EcosLib.set_log_level("warn")
    return EcosLib


def _typed(value, kind: str):
    if kind == "Real":
        return float(value)
    if kind in ("Integer", "Enumeration"):
        return int(value)
    if kind == "Boolean":
        return bool(value)
    return str(value)


def simulate_ecos(run: RunConfig | str | os.PathLike, *, saturation_fmu: str | os.PathLike | None = None,
                  reference_fmu: str | os.PathLike | None = None,
                  isolated: bool = False) -> RunResult:
    """Run ``run`` (a `RunConfig`, or the path of an ``.ssp``) in ecos; `EngineError` on failure.

    Columns as in `orchestrator.interop.engines.libcosim.simulate_libcosim`. With ``isolated`` the run
    happens in a child process, so an FMU returning fmi2Fatal (which makes ecos crash with a
    segmentation fault) becomes an `EngineError` instead.
    """
    if isolated:
        from .common import run_isolated

        return run_isolated(ENGINE, simulate_ecos, run, saturation_fmu=saturation_fmu, reference_fmu=reference_fmu)
    wall_start = _time.perf_counter()
    ecos_lib = _ecos()
    from ecospy.EcosSimulation import SimulationListener

    if isinstance(run, (str, os.PathLike)):
        system, infos, simulation, parameter_set = _ssp_simulation(Path(run))
        structure = None
    else:
        system, infos, simulation, parameter_set, structure = _run_simulation(run, saturation_fmu, reference_fmu,
                                                                              ecos_lib)
    n_steps = time_grid(system.start_time, system.stop_time, system.step_size)
    wanted = recorded_variables(system, infos, ENGINE)
    identifiers = [f"{instance}::{variable}" for instance, variable in wanted]
    for (instance, variable) in wanted:
        if infos[instance].variable(variable).type != "Real":
            raise EngineError(f"{ENGINE}: recorded variable '{instance}.{variable}' is not Real")
    columns: list[list[float]] = [[] for _ in wanted]
    failures: list[str] = []

    def sample() -> None:
        for column, identifier in zip(columns, identifiers, strict=False):
            try:
                column.append(simulation.get_real(identifier))
            except Exception as exc:  # ecos: unknown identifier
                failures.append(f"'{identifier}': {exc}")
                column.append(float("nan"))

    class _Recorder(SimulationListener):
        def post(self, info):
            sample()

    try:
        if not simulation.init(float(system.start_time), parameter_set):
            raise EngineError(f"{ENGINE}: initialization failed: {ecos_lib.get_last_error()}")
        sample()
        simulation.add_listener("eyecosim-recorder", _Recorder())
        simulation.step(n_steps)
        if failures:
            raise EngineError(f"{ENGINE}: cannot read {failures[0]}")
        if len(columns[0] if columns else []) != n_steps + 1:
            raise EngineError(f"{ENGINE}: recorded {len(columns[0])} points; expected {n_steps + 1} "
                              f"(stopped early: {ecos_lib.get_last_error()})")
        simulation.terminate()
    finally:
        simulation.free()
        if structure is not None:
            structure.free()
    units = {f"{i}.{v}": infos[i].variable(v).unit for i, v in wanted}
    return make_result(system, n_steps, {f"{i}.{v}": column for (i, v), column in zip(wanted, columns, strict=False)},
                       units, _time.perf_counter() - wall_start, ENGINE)


def _ssp_simulation(ssp_path: Path):
    """ecos's own simulation of an ``.ssp``: (system, FMU infos, simulation, the parameter set to apply)."""
    from ecospy.EcosSimulation import EcosSimulation

    from orchestrator.interop.ssp import PARAMETER_SET
    from orchestrator.interop.ssp_load import load_ssp, parameter_set_names

    system = load_ssp(ssp_path, restore_blocks=False)
    infos = checked_fmus(system, ENGINE)
    try:
        simulation = EcosSimulation(step_size=float(system.step_size), ssp_path=str(ssp_path.resolve()))
    except Exception as exc:  # ecospy raises bare Exception with ecos's last error
        raise EngineError(f"{ENGINE}: cannot load SSP '{ssp_path}': {exc}") from None
    # ecos applies no parameter set unless named at init: ours, or the file's only one
    names = parameter_set_names(ssp_path)
    parameter_set = PARAMETER_SET if PARAMETER_SET in names else (next(iter(names)) if len(names) == 1 else None)
    return system, infos, simulation, parameter_set


def _run_simulation(run: RunConfig, saturation_fmu, reference_fmu, ecos_lib):
    """A simulation of ``run``'s component system built model by model (parameters as one set,
    connections of one type): (system, FMU infos, simulation, parameter set, structure to free)."""
    from ecospy.EcosSimulation import EcosSimulation
    from ecospy.EcosSimulationStructure import EcosSimulationStructure

    from orchestrator.interop.ssp import as_components

    system = as_components(run, saturation_fmu, reference_fmu)
    infos = checked_fmus(system, ENGINE)
    structure = EcosSimulationStructure()
    order = list(system.order) if system.order else [fmu.name for fmu in system.fmus]
    by_name = {fmu.name: fmu for fmu in system.fmus}
    values: dict[str, object] = {}
    for name in order:
        fmu = by_name[name]
        try:
            structure.add_model(name, str(Path(fmu.path).resolve()))
        except Exception as exc:
            raise EngineError(f"{ENGINE}: FMU instance '{name}' ({fmu.path}) cannot be loaded: {exc}") from None
        for parameter, value in fmu.parameters.items():
            values[f"{name}::{parameter}"] = _typed(value, infos[name].variable(parameter).type)
    connect = {"Real": structure.make_real_connection, "Integer": structure.make_int_connection,
               "Boolean": structure.make_bool_connection, "String": structure.make_string_connection}
    for conn in system.connections:
        kind = infos[conn.source[0]].variable(conn.source[1]).type
        target_kind = infos[conn.target[0]].variable(conn.target[1]).type
        if kind != target_kind:
            raise EngineError(f"{ENGINE}: connection {conn.source[0]}.{conn.source[1]} -> "
                              f"{conn.target[0]}.{conn.target[1]}: types differ ({kind} vs {target_kind})")
        connect[kind](f"{conn.source[0]}::{conn.source[1]}", f"{conn.target[0]}::{conn.target[1]}")
    parameter_set = None
    if values:
        parameter_set = "eyecosim"
        if structure.add_parameter_set(parameter_set, values) is False:
            raise EngineError(f"{ENGINE}: parameter set refused: {ecos_lib.get_last_error()}")
    try:
        simulation = EcosSimulation(step_size=float(system.step_size), structure=structure)
    except Exception as exc:
        raise EngineError(f"{ENGINE}: cannot create the simulation: {exc}") from None
    return system, infos, simulation, parameter_set, structure


def ecos_executable() -> Path:
    """The ``ecos`` program shipped in ``ecospy/binaries`` (made executable if pip dropped the bit)."""
    try:
        import ecospy
    except (ImportError, OSError) as exc:
        raise EngineError(f"{ENGINE}: ecospy cannot be loaded ({exc})") from exc
    program = Path(ecospy.__file__).resolve().parent / "binaries" / ("ecos.exe" if os.name == "nt" else "ecos")
    if not program.is_file():
        raise EngineError(f"{ENGINE}: no ecos program at {program}")
    if not os.access(program, os.X_OK):
        program.chmod(program.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return program


def _csv_config(record) -> str:
    by_instance: dict[str, list[str]] = {}
    for instance, variable in record:
        by_instance.setdefault(instance, []).append(variable)
    parts = [f"    <ecos:component name={quoteattr(i)}>" + "".join(
        f"<ecos:variable name={quoteattr(v)}/>" for v in variables) + "</ecos:component>"
        for i, variables in by_instance.items()]
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<ecos:CsvConfig xmlns:ecos="urn:ecos" decimationFactor="1">\n'
            "  <ecos:components>\n" + "\n".join(parts) + "\n  </ecos:components>\n</ecos:CsvConfig>\n")


def simulate_ecos_cli(ssp_path: str | os.PathLike, record, *, clean_environment: bool = True,
                      timeout_s: float = 600.0) -> RunResult:
    """Run an ``.ssp`` in the ``ecos`` program (a process without Python) and read its CSV.

    ``record``: (instance, variable) pairs of Real variables. With ``clean_environment`` the program
    runs with only PATH and HOME set, as a C host on a partner's machine would: our FMUs then load
    libpython through the library they declare. Observed limits of the program (ecos 0.7.2): its
    CSV holds reals with 6 decimals (``std::to_string``), and it writes no row for the stop time
    itself (so we ask for half a step more); values are read after the connections are transferred.
    """
    from orchestrator.interop.ssp import PARAMETER_SET
    from orchestrator.interop.ssp_load import load_ssp, parameter_set_names

    wall_start = _time.perf_counter()
    ssp_path = Path(ssp_path).resolve()
    system = load_ssp(ssp_path, restore_blocks=False)
    infos = checked_fmus(system, ENGINE)
    record = list(record)
    for instance, variable in record:
        if instance not in infos or variable not in {v.name for v in infos[instance].variables}:
            raise EngineError(f"{ENGINE}: recorded variable '{instance}.{variable}' is not in '{ssp_path.name}'")
    n_steps = time_grid(system.start_time, system.stop_time, system.step_size)
    names = parameter_set_names(ssp_path)
    with tempfile.TemporaryDirectory(prefix="eyecosim_ecos_cli_") as work:
        work = Path(work)
        (work / "csv.xml").write_text(_csv_config(record), encoding="utf-8")
        command = [str(ecos_executable()), "simulate", "--path", str(ssp_path),
                   "--startTime", repr(float(system.start_time)),
                   "--stopTime", repr(float(system.stop_time) + 0.5 * float(system.step_size)),
                   "--stepSize", repr(float(system.step_size)), "--csvConfig", str(work / "csv.xml"),
                   "-l", "warn"]
        if PARAMETER_SET in names:
            command += ["--parameterSet", PARAMETER_SET]
        environment = ({"PATH": "/usr/bin:/bin", "HOME": str(work)} if clean_environment else None)
        try:
            finished = subprocess.run(command, cwd=work, env=environment, capture_output=True, text=True,
                                      timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise EngineError(f"{ENGINE}: the ecos program did not finish '{ssp_path.name}' in {timeout_s} s") from None
        table = work / f"{ssp_path.stem}.csv"
        if finished.returncode != 0 or not table.is_file():
            tail = (finished.stderr or finished.stdout).strip().splitlines()[-5:]
            raise EngineError(f"{ENGINE}: the ecos program failed on '{ssp_path.name}' (exit {finished.returncode}): "
                              + " | ".join(tail))
        with open(table, newline="", encoding="utf-8") as handle:
            rows = [[cell.strip() for cell in row] for row in csv.reader(handle)]
    header, body = rows[0], rows[1:]
    if len(body) != n_steps + 1:
        raise EngineError(f"{ENGINE}: the ecos program wrote {len(body)} rows; expected {n_steps + 1}")
    columns = {}
    for instance, variable in record:
        title = f"{instance}::{variable}[REAL]"
        if title not in header:
            raise EngineError(f"{ENGINE}: the ecos program's CSV has no column {title}")
        index = header.index(title)
        columns[f"{instance}.{variable}"] = [float(row[index]) for row in body]
    units = {f"{i}.{v}": infos[i].variable(v).unit for i, v in record}
    return make_result(system, n_steps, columns, units, _time.perf_counter() - wall_start, ENGINE)
