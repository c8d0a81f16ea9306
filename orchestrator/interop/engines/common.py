"""What the engine adapters share: their error class, the recorded variables, the result."""
from __future__ import annotations

import numpy as np

from orchestrator.cosim.config import RunConfig, RunResult
from orchestrator.cosim.fmu_files import FmuFileError, FmuInfo, read_fmu_info

__all__ = ["EngineError", "checked_fmus", "recorded_variables", "nanoseconds", "make_result", "run_isolated"]


class EngineError(RuntimeError):
    """A third-party engine refused or failed a run; names the engine, FMU instance and variable."""


def checked_fmus(run: RunConfig, engine: str) -> dict[str, FmuInfo]:
    """Each instance's checked FMU; `EngineError` for an unknown variable in parameters or connections."""
    infos: dict[str, FmuInfo] = {}
    for fmu in run.fmus:
        try:
            infos[fmu.name] = read_fmu_info(fmu.path)
        except FmuFileError as exc:
            raise EngineError(f"{engine}: FMU instance '{fmu.name}': {exc}") from exc
    known = {name: {v.name for v in info.variables} for name, info in infos.items()}
    for fmu in run.fmus:
        for parameter in fmu.parameters:
            if parameter not in known[fmu.name]:
                raise EngineError(f"{engine}: FMU instance '{fmu.name}' ({infos[fmu.name].model_name}) has no "
                                  f"variable '{parameter}' to set")
    for conn in run.connections:
        for side, (instance, variable) in (("source", conn.source), ("target", conn.target)):
            if instance not in infos:
                raise EngineError(f"{engine}: connection {side} '{instance}.{variable}': no FMU instance "
                                  f"'{instance}'; instances are {', '.join(infos)}")
            if variable not in known[instance]:
                raise EngineError(f"{engine}: connection {side} '{instance}.{variable}': FMU instance "
                                  f"'{instance}' ({infos[instance].model_name}) has no variable '{variable}'")
    return infos


def recorded_variables(run: RunConfig, infos: dict[str, FmuInfo], engine: str) -> list[tuple[str, str]]:
    """``run.record``, or every Real output of every instance in run order (the master's rule)."""
    if run.record:
        for instance, variable in run.record:
            where = f"{engine}: recorded variable '{instance}.{variable}'"
            if instance not in infos:
                raise EngineError(f"{where}: no FMU instance '{instance}'; instances are {', '.join(infos)}")
            if variable not in {v.name for v in infos[instance].variables}:
                raise EngineError(f"{where}: FMU instance '{instance}' ({infos[instance].model_name}) has no "
                                  f"variable '{variable}'")
        return list(run.record)
    order = list(run.order) if run.order else [fmu.name for fmu in run.fmus]
    return [(name, v.name) for name in order for v in infos[name].by_causality("output") if v.type == "Real"]


def nanoseconds(seconds: float, what: str, engine: str) -> int:
    """``seconds`` as integer nanoseconds (libcosim's time), refusing a value off the 1 ns grid."""
    ns = round(seconds * 1e9)
    if abs(ns * 1e-9 - seconds) > 1e-12 * max(1.0, abs(seconds)):
        raise EngineError(f"{engine}: {what} {seconds!r} s is not a whole number of nanoseconds")
    return int(ns)


def make_result(run: RunConfig, n_steps: int, columns: dict[str, list[float]], units: dict[str, str],
                wall_time_s: float, engine: str) -> RunResult:
    """A `RunResult` on the grid t_k = t0 + k h, every output_interval-th point.

    The engines do not stop on NaN or inf as our master does, so a recorded non-finite value is an
    `EngineError` naming the variable and the first time it appeared.
    """
    interval = run.output_interval
    grid = float(run.start_time) + np.arange(0, n_steps + 1, dtype=np.float64) * float(run.step_size)
    time = grid[::interval]
    for key, values in columns.items():
        bad = np.flatnonzero(~np.isfinite(np.asarray(values, dtype=np.float64)))
        if bad.size:
            raise EngineError(f"{engine}: {key} = {values[bad[0]]} at t = {float(grid[bad[0]])!r} s (non-finite value)")
    signals = {key: np.asarray(values, dtype=np.float64)[::interval] for key, values in columns.items()}
    return RunResult(run_id=run.run_id, labels=dict(run.labels), status="ok", time=time, signals=signals,
                     units=dict(units), wall_time_s=wall_time_s, fmu_time_s=0.0)


def _child(queue, function, args, kwargs) -> None:
    try:
        queue.put(("ok", function(*args, **kwargs)))
    except BaseException as exc:  # sent back to the parent, which re-raises it
        queue.put(("error", exc))
        # flushed while the traceback still holds the engine's objects: their teardown after a failed
        # FMU may crash the process, which must not lose the error already reported
        queue.close()
        queue.join_thread()
        return
    queue.close()
    queue.join_thread()


def run_isolated(engine: str, function, *args, **kwargs):
    """``function(*args, **kwargs)`` in a fresh child process; an `EngineError` if the child dies.

    Both engines kill their host process on some FMU failures (libcosim: std::terminate on an error
    during initialization; ecos: a segmentation fault when an FMU returns fmi2Fatal), which no
    Python code can catch. In a child process such a failure becomes an error naming the signal.
    """
    import multiprocessing
    import queue as _queue
    import signal

    context = multiprocessing.get_context("spawn")
    results = context.Queue()
    process = context.Process(target=_child, args=(results, function, args, kwargs), daemon=True)
    process.start()
    try:
        while True:
            try:
                status, value = results.get(timeout=0.5)
                break
            except _queue.Empty:
                if not process.is_alive():
                    try:
                        status, value = results.get(timeout=1.0)
                        break
                    except _queue.Empty:
                        code = process.exitcode
                        name = signal.Signals(-code).name if code is not None and code < 0 else f"exit code {code}"
                        raise EngineError(f"{engine}: the engine process died ({name}) before returning a "
                                          f"result; an FMU most likely failed in a way the engine does not "
                                          f"survive (see docs/interop.md)") from None
    finally:
        process.join(timeout=10)
        if process.is_alive():
            process.kill()
    if status == "error":
        raise value
    return value
