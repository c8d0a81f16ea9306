"""Run a `RunConfig` or an exported ``.ssp`` in libcosim (through `libcosimpy`), Jacobi-like.

libcosim's fixed-step algorithm steps every FMU from t_k to t_{k+1}, then copies outputs to the
connected inputs: every connection is one communication step late, as in our ``jacobi`` master.
A `RunConfig` runs as `orchestrator.interop.ssp.as_components(run)` (saturation blocks and references as
Saturation / Reference FMU instances); an ``.ssp`` runs as libcosim loads it
(``CosimExecution.from_ssp_file`` with the step size `orchestrator.interop.ssp_load.load_ssp` finds in it).
Time is integer nanoseconds in libcosim, so the step size and start time must be whole nanoseconds.
"""
from __future__ import annotations

import ctypes
import os
import time as _time
from pathlib import Path

from orchestrator.cosim.config import RunConfig, RunResult
from orchestrator.cosim.master import time_grid

from .common import EngineError, checked_fmus, make_result, nanoseconds, recorded_variables

__all__ = ["simulate_libcosim", "ENGINE"]

ENGINE = "libcosim"


def _lib():
    try:
        from libcosimpy import CosimLogging
        from libcosimpy._internal import get_last_error_message, libcosimc
    except ImportError as exc:  # pragma: no cover - libcosimpy is an install-time dependency here
        raise EngineError(f"{ENGINE}: libcosimpy is not installed ({exc}); pip install libcosimpy") from exc
    CosimLogging.log_output_level(CosimLogging.CosimLogLevel.WARNING)
    return libcosimc(), get_last_error_message


def _create_execution(start_ns: int, step_ns: int):
    from libcosimpy._internal import libcosimc, wrap_function
    from libcosimpy.CosimExecution import CosimExecution

    create = wrap_function(lib=libcosimc(), funcname="cosim_execution_create",
                           argtypes=[ctypes.c_int64, ctypes.c_int64], restype=ctypes.POINTER(CosimExecution))
    pointer = create(start_ns, step_ns)
    if not pointer:
        return None
    # libcosimpy's from_step_size always starts at t = 0; build the object the same way with our start
    return CosimExecution(CosimExecution._CosimExecution__create_key, pointer)


def _read_samples(lib, observer, slave: int, reference: int, count: int) -> tuple[list[int], list[float]]:
    """All real samples of one variable (libcosimpy's own reader drops the last one)."""
    from libcosimpy.CosimObserver import CosimObserver

    values = (ctypes.c_double * count)()
    steps = (ctypes.c_int64 * count)()
    times = (ctypes.c_int64 * count)()
    function = lib.cosim_observer_slave_get_real_samples
    function.argtypes = [ctypes.POINTER(CosimObserver), ctypes.c_int, ctypes.c_uint32, ctypes.c_int64,
                         ctypes.c_size_t, ctypes.c_double * count, ctypes.c_int64 * count, ctypes.c_int64 * count]
    function.restype = ctypes.c_int64
    got = function(observer.ptr(), slave, reference, 0, count, values, steps, times)
    return list(times[:max(got, 0)]), list(values[:max(got, 0)])


def _slave_variables(execution, index: int) -> dict[str, tuple[int, int]]:
    return {v.name.decode(): (v.reference, v.type) for v in execution.slave_variables(index)}


def simulate_libcosim(run: RunConfig | str | os.PathLike, *, saturation_fmu: str | os.PathLike | None = None,
                      reference_fmu: str | os.PathLike | None = None,
                      isolated: bool = False) -> RunResult:
    """Run ``run`` (a `RunConfig`, or the path of an ``.ssp``) in libcosim; `EngineError` on failure.

    The result has the master's columns: ``run.record``, or every Real output of every instance of
    the component system (including the Saturation / Reference instances). With ``isolated`` the
    run happens in a child process, so an FMU failure that kills libcosim's host (an error during
    initialization ends in std::terminate) becomes an `EngineError` instead.
    """
    if isolated:
        from .common import run_isolated

        return run_isolated(ENGINE, simulate_libcosim, run, saturation_fmu=saturation_fmu, reference_fmu=reference_fmu)
    from libcosimpy.CosimObserver import CosimObserver

    wall_start = _time.perf_counter()
    lib, last_error = _lib()
    if isinstance(run, (str, os.PathLike)):
        system, execution, infos, slaves = _ssp_execution(Path(run), last_error)
    else:
        system, execution, infos, slaves = _run_execution(run, saturation_fmu, reference_fmu, last_error)
    n_steps = time_grid(system.start_time, system.stop_time, system.step_size)
    wanted = recorded_variables(system, infos, ENGINE)
    observer = CosimObserver.create_time_series()
    if not execution.add_observer(observer):
        raise EngineError(f"{ENGINE}: cannot add the time-series observer: {last_error()}")
    observed, references, units = _observe(execution, observer, system, infos, slaves, wanted, last_error)
    start_ns = nanoseconds(system.start_time, "start time", ENGINE)
    step_ns = nanoseconds(system.step_size, "step size", ENGINE)
    if not execution.simulate_until(start_ns + n_steps * step_ns):
        status = execution.status()
        raise EngineError(f"{ENGINE}: the simulation failed at t = {status.current_time * 1e-9!r} s: {last_error()}")
    samples: dict[tuple[str, str], list[float]] = {}
    expected_times = [start_ns + k * step_ns for k in range(n_steps + 1)]
    for (instance, variable), reference in references.items():
        times, values = _read_samples(lib, observer, slaves[instance], reference, n_steps + 1)
        if times != expected_times:
            raise EngineError(f"{ENGINE}: '{instance}.{variable}' was observed at {len(times)} points; expected "
                              f"the {n_steps + 1} points of the grid t0 + k h")
        samples[(instance, variable)] = values
    columns = {f"{i}.{v}": samples[observed[(i, v)]] for i, v in wanted}
    result = make_result(system, n_steps, columns, units, _time.perf_counter() - wall_start, ENGINE)
    del observer, execution
    return result


def _ssp_execution(ssp_path: Path, last_error):
    """libcosim's own execution of an ``.ssp``: (system, execution, FMU infos, slave index by instance)."""
    from libcosimpy.CosimExecution import CosimExecution

    from orchestrator.interop.ssp_load import load_ssp

    system = load_ssp(ssp_path, restore_blocks=False)
    try:  # the step size load_ssp found (libcosim's annotation, or ours) is given explicitly
        execution = CosimExecution.from_ssp_file(
            str(ssp_path.resolve()), step_size=nanoseconds(system.step_size, "step size", ENGINE))
    except AssertionError:
        raise EngineError(f"{ENGINE}: cannot load SSP '{ssp_path}': {last_error()}") from None
    infos = checked_fmus(system, ENGINE)
    slaves = {}
    for fmu in system.fmus:
        index = execution.slave_index_from_instance_name(fmu.name)
        if index is None:
            raise EngineError(f"{ENGINE}: SSP '{ssp_path}': libcosim has no instance '{fmu.name}'")
        slaves[fmu.name] = index
    return system, execution, infos, slaves


def _run_execution(run: RunConfig, saturation_fmu, reference_fmu, last_error):
    """An execution of ``run``'s component system built slave by slave (parameters set, connections
    made): (system, execution, FMU infos, slave index by instance)."""
    from orchestrator.interop.ssp import as_components

    system = as_components(run, saturation_fmu, reference_fmu)
    infos = checked_fmus(system, ENGINE)
    start_ns = nanoseconds(system.start_time, "start time", ENGINE)
    step_ns = nanoseconds(system.step_size, "step size", ENGINE)
    execution = _create_execution(start_ns, step_ns)
    if execution is None:
        raise EngineError(f"{ENGINE}: cannot create an execution: {last_error()}")
    order = list(system.order) if system.order else [fmu.name for fmu in system.fmus]
    by_name = {fmu.name: fmu for fmu in system.fmus}
    slaves = {name: _add_slave(execution, by_name[name], last_error) for name in order}
    _connect(execution, system, slaves, last_error)
    return system, execution, infos, slaves


def _add_slave(execution, fmu, last_error) -> int:
    """Add the instance ``fmu`` to ``execution`` with its parameters; its slave index."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimSlave import CosimLocalSlave

    name = fmu.name
    slave = CosimLocalSlave(str(Path(fmu.path).resolve()), name)
    index = execution.add_local_slave(slave) if slave.ptr() else -1
    if index < 0:
        raise EngineError(f"{ENGINE}: FMU instance '{name}' ({fmu.path}) cannot be loaded: {last_error()}")
    variables = _slave_variables(execution, index)
    for parameter, value in fmu.parameters.items():
        reference, kind = variables[parameter]
        setter = {CosimVariableType.REAL.value: (execution.real_initial_value, float),
                  CosimVariableType.INTEGER.value: (execution.integer_initial_value, int),
                  CosimVariableType.BOOLEAN.value: (execution.boolean_initial_value, bool),
                  CosimVariableType.STRING.value: (execution.string_initial_value, str)}[kind]
        if not setter[0](index, reference, setter[1](value)):
            raise EngineError(f"{ENGINE}: FMU instance '{name}': cannot set parameter '{parameter}' = "
                              f"{value!r}: {last_error()}")
    return index


def _connect(execution, system: RunConfig, slaves: dict[str, int], last_error) -> None:
    """Every connection of ``system`` in ``execution`` (source and target of one type)."""
    from libcosimpy.CosimEnums import CosimVariableType

    connect = {CosimVariableType.REAL.value: execution.connect_real_variables,
               CosimVariableType.INTEGER.value: execution.connect_integer_variables,
               CosimVariableType.BOOLEAN.value: execution.connect_boolean_variables,
               CosimVariableType.STRING.value: execution.connect_string_variables}
    for conn in system.connections:
        source_ref, source_type = _slave_variables(execution, slaves[conn.source[0]])[conn.source[1]]
        target_ref, target_type = _slave_variables(execution, slaves[conn.target[0]])[conn.target[1]]
        if source_type != target_type:
            raise EngineError(f"{ENGINE}: connection {conn.source[0]}.{conn.source[1]} -> "
                              f"{conn.target[0]}.{conn.target[1]}: types differ ({source_type} vs {target_type})")
        if connect[source_type](slaves[conn.source[0]], source_ref, slaves[conn.target[0]], target_ref) < 0:
            raise EngineError(f"{ENGINE}: cannot connect {conn.source[0]}.{conn.source[1]} -> "
                              f"{conn.target[0]}.{conn.target[1]}: {last_error()}")


def _observe(execution, observer, system: RunConfig, infos, slaves: dict[str, int], wanted, last_error):
    """Time series of every recorded variable: (observed source of each, value reference of each
    source, units). libcosim observes an input as the value used during the step that ends at t_k;
    the master records the value applied from t_k on, which for a connected input is its source at t_k."""
    from libcosimpy.CosimEnums import CosimVariableType

    driven_by = {conn.target: conn.source for conn in system.connections}
    observed: dict[tuple[str, str], tuple[str, str]] = {}
    references: dict[tuple[str, str], int] = {}
    units: dict[str, str] = {}
    for instance, variable in wanted:
        source = driven_by.get((instance, variable), (instance, variable))
        reference, kind = _slave_variables(execution, slaves[source[0]])[source[1]]
        if kind != CosimVariableType.REAL.value:
            raise EngineError(f"{ENGINE}: recorded variable '{instance}.{variable}' is not Real")
        if source not in references:
            if not observer.start_time_series(slaves[source[0]], reference, CosimVariableType.REAL):
                raise EngineError(f"{ENGINE}: cannot observe '{source[0]}.{source[1]}': {last_error()}")
            references[source] = reference
        observed[(instance, variable)] = source
        units[f"{instance}.{variable}"] = infos[instance].variable(variable).unit
    return observed, references, units
