"""The co-simulation master: one `RunConfig` in, one `RunResult` out, on the FMI 2.0 C API through cffi.

Per run every FMU is instantiated once, its parameters set, initialized, then stepped on the exact
grid t_k = t0 + k·h (k an integer counter). The algorithms are one class each (`orchestrator.cosim.algorithms`):
Gauss-Seidel (default) steps the instances in ``RunConfig.order``, each reading the latest outputs
(those stepped before it already at t_{k+1}); Jacobi lets every instance read the outputs of the
previous communication point, so a loop of two FMUs sees one extra step of delay (libcosim's and ecos'
master). Sampled ("sampled") is the exact sampled-data loop of a digital controller: at each t_k the
inputs are set in ``order`` and the outputs that depend directly on inputs (ModelStructure
``dependencies``, e.g. a PID's u or a saturation) are read right after, so they carry the values at
t_k; then every instance steps from t_k and the other outputs are read at t_{k+1}. With it a
ZOH-discretized controller FMU and the plant form exactly the discrete-time loop u_k = K(e_k), whatever
the controller's D. Saturation / rate limits on connections are master blocks (`orchestrator.cosim.blocks`),
references are evaluated at t_k.

The run's state (instances, value array, links, recorder, the initialization exchange) is
`orchestrator.cosim.run_state.RunState`: this module builds it from a `RunConfig` and turns what the
recorder holds into a `RunResult`; the algorithm steps it.

Every FMI call is a method of `orchestrator.cosim.fmi2_cffi.Fmi2Instance`, whose one status check raises
`FmiCallError` naming instance, function, status and the FMU's own log messages; when several FMUs
fail in one step a single error names all of them. A NaN or inf in an exchanged value raises
`NonFiniteValueError` naming variable and time. `run_safely` turns any of these into
``RunResult(status="failed")``.

Speed: value references are resolved once, all exchanged values live in one float64 array that the
cffi buffers of fmi2SetReal / fmi2GetReal point into (one call of each per FMU per step; cffi in ABI
mode costs a fraction of a ctypes call), and only every output_interval-th point is copied into
preallocated arrays. The Gauss-Seidel and sampled loops run in C where they can
(`orchestrator.cosim.kernel`: the same calls on the same arrays, one cffi call per run; the paper loop
1.4 µs a step instead of 12 µs); `benchmarks/master_step.py` measures both.
"""
from __future__ import annotations

import math
import os
import time as _time
from typing import Callable, Iterable

import numpy as np

from .algorithms import ALGORITHM_CLASSES, Algorithm
from .blocks import BlockError, Observer, SaturationBlock, ValueView, make_block
from .config import ALGORITHMS, RunConfig, RunResult
from .fmi2_cffi import FmiCallError, FmiFailure, callback_functions, clear_log, fatal_count, ffi
from .fmu_files import FmuFileError, FmuInfo, extract_fmu, read_fmu_info
from .run_state import BLOCK, COPY, REFERENCE, Layout, Link, NonFiniteValueError, Recorder, RunInstance, RunState

__all__ = [
    "FmiCallError",
    "FmiFailure",
    "NonFiniteValueError",
    "RunConfigError",
    "check_run_config",
    "simulate",
    "run_safely",
    "failure_reason",
    "time_grid",
    "fatal_count",
    "reference_tables",
]



class RunConfigError(ValueError):
    """A RunConfig that does not fit its FMUs (unknown variable, wrong causality, bad grid, ...)."""


# ---- configuration checks ---------------------------------------------------------------------------

def time_grid(start_time: float, stop_time: float, step_size: float) -> int:
    """The number of steps N with t0 + N·h == stop (to 1e-9 relative); `RunConfigError` otherwise."""
    if not (math.isfinite(start_time) and math.isfinite(stop_time) and math.isfinite(step_size)):
        raise RunConfigError(f"time grid: start {start_time}, stop {stop_time}, step {step_size}; expected finite numbers")
    if step_size <= 0:
        raise RunConfigError(f"time grid: step_size {step_size}; expected > 0")
    if stop_time <= start_time:
        raise RunConfigError(f"time grid: stop_time {stop_time} must be > start_time {start_time}")
    ratio = (stop_time - start_time) / step_size
    steps = round(ratio)
    if abs(ratio - steps) > 1e-9 * max(1.0, ratio):
        raise RunConfigError(
            f"time grid: (stop - start)/step = {ratio!r} is not an integer; stop_time {stop_time} "
            f"is not on the grid {start_time} + k*{step_size}"
        )
    return int(steps)


def _param_ok(var, value) -> bool:
    if var.type == "Real":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if var.type in ("Integer", "Enumeration"):
        return isinstance(value, int) and not isinstance(value, bool)
    if var.type == "Boolean":
        return isinstance(value, bool)
    return isinstance(value, str)


def check_run_config(config: RunConfig) -> dict[str, FmuInfo]:
    """Check a RunConfig against its FMUs' model descriptions; the checked FMUs by instance name.

    Raises `RunConfigError` (or `FmuFileError` for a bad archive) naming the run, instance and
    variable at fault with what was expected.
    """
    run = f"run '{config.run_id}'"
    if config.algorithm not in ALGORITHMS:
        raise RunConfigError(f"{run}: algorithm '{config.algorithm}'; expected one of {', '.join(ALGORITHMS)}")
    time_grid(config.start_time, config.stop_time, config.step_size)
    if not isinstance(config.output_interval, int) or isinstance(config.output_interval, bool) or config.output_interval < 1:
        raise RunConfigError(f"{run}: output_interval {config.output_interval!r}; expected an integer >= 1")
    infos: dict[str, FmuInfo] = {}
    for fmu in config.fmus:
        if fmu.name in infos:
            raise RunConfigError(f"{run}: FMU instance name '{fmu.name}' used twice")
        if not fmu.name or "." in fmu.name:
            raise RunConfigError(f"{run}: FMU instance name {fmu.name!r}; expected a non-empty name without '.'")
        infos[fmu.name] = read_fmu_info(fmu.path)
    if not infos:
        raise RunConfigError(f"{run}: no FMUs")
    if config.order:
        if sorted(config.order) != sorted(infos):
            raise RunConfigError(
                f"{run}: order {list(config.order)} must list every FMU instance exactly once: {sorted(infos)}"
            )

    def variable(where: str, instance: str, name: str):
        if instance not in infos:
            raise RunConfigError(f"{run}: {where} names instance '{instance}'; instances are: {', '.join(infos)}")
        try:
            return infos[instance].variable(name)
        except FmuFileError:
            raise RunConfigError(
                f"{run}: {where}: FMU instance '{instance}' ({os.path.basename(infos[instance].path)}) has no "
                f"variable '{name}'; its inputs: {', '.join(v.name for v in infos[instance].by_causality('input')) or 'none'}; "
                f"outputs: {', '.join(v.name for v in infos[instance].by_causality('output')) or 'none'}"
            ) from None

    for fmu in config.fmus:
        for name, value in fmu.parameters.items():
            var = variable("parameters", fmu.name, name)
            if var.causality not in ("parameter", "input") or var.variability == "constant":
                raise RunConfigError(
                    f"{run}: parameter '{fmu.name}.{name}' has causality '{var.causality}', variability "
                    f"'{var.variability}'; expected a settable parameter or input"
                )
            if not _param_ok(var, value):
                raise RunConfigError(
                    f"{run}: parameter '{fmu.name}.{name}' is {var.type}; got {type(value).__name__} {value!r}"
                )
    _check_drivers(config, run, variable)
    return infos


def _check_drivers(config: RunConfig, run: str, variable) -> None:
    """The connections, references and recorded variables of ``config`` (``variable(where, instance,
    name)`` finds a variable or raises); each input driven once. `RunConfigError` naming the culprit."""
    driven: dict[tuple[str, str], str] = {}
    for conn in config.connections:
        src = variable("connection source", *conn.source)
        tgt = variable("connection target", *conn.target)
        label = f"connection {'.'.join(conn.source)} -> {'.'.join(conn.target)}"
        if src.causality != "output":
            raise RunConfigError(f"{run}: {label}: source has causality '{src.causality}'; expected output")
        if tgt.causality != "input":
            raise RunConfigError(f"{run}: {label}: target has causality '{tgt.causality}'; expected input")
        if src.type != "Real" or tgt.type != "Real":
            raise RunConfigError(f"{run}: {label}: types {src.type} -> {tgt.type}; expected Real -> Real")
        if conn.target in driven:
            raise RunConfigError(f"{run}: input '{'.'.join(conn.target)}' is driven twice ({driven[conn.target]} and {label})")
        driven[conn.target] = label
        if conn.block is not None:
            try:
                make_block(conn.block)
            except BlockError as exc:
                raise RunConfigError(f"{run}: {label}: {exc}") from None
    for ref in config.references:
        tgt = variable("reference target", *ref.target)
        label = f"reference '{ref.kind}' -> {'.'.join(ref.target)}"
        if tgt.causality != "input" or tgt.type != "Real":
            raise RunConfigError(f"{run}: {label}: target is {tgt.type} {tgt.causality}; expected a Real input")
        if ref.target in driven:
            raise RunConfigError(f"{run}: input '{'.'.join(ref.target)}' is driven twice ({driven[ref.target]} and {label})")
        driven[ref.target] = label
    for instance, name in config.record:
        var = variable("record", instance, name)
        if var.type != "Real":
            raise RunConfigError(f"{run}: record '{instance}.{name}' is {var.type}; only Real variables are recorded")


def _reference_tables(config: RunConfig, n_steps: int) -> list[list[float]]:
    """Each reference evaluated once on the whole grid t_k = t0 + k·h (vectorized where it can be)."""
    if not config.references:
        return []
    from .signals import make_signal

    grid = float(config.start_time) + np.arange(n_steps + 1, dtype=np.float64) * float(config.step_size)
    tables = []
    for ref in config.references:
        signal = make_signal(ref)
        try:
            table = np.asarray(signal(grid), dtype=np.float64)
        except (TypeError, ValueError):
            table = None
        if table is None or table.shape != grid.shape:
            table = np.array([float(signal(float(t))) for t in grid])
        bad = np.flatnonzero(~np.isfinite(table))
        if bad.size:
            k = int(bad[0])
            raise NonFiniteValueError(f"reference '{ref.kind}' -> {'.'.join(ref.target)}", float(table[k]), float(grid[k]))
        tables.append(table.tolist())
    return tables


#: each reference of a run on its grid t_0 … t_N (the tables the run uses; orchestrator.sweep.grouping
#: compares them to find the runs that share their start)
reference_tables = _reference_tables



# ---- the layout: every exchanged value in one array ---------------------------------------------------

def _layout(config: RunConfig, infos: dict[str, FmuInfo], order: list[str]) -> Layout:
    driven = {c.target for c in config.connections} | {r.target for r in config.references}
    read: dict[str, list[str]] = {name: [] for name in order}
    wanted = list(config.record) if config.record else [
        (name, v.name) for name in order for v in infos[name].by_causality("output") if v.type == "Real"
    ]
    for inst_name, var_name in [c.source for c in config.connections] + wanted:
        if (inst_name, var_name) not in driven and var_name not in read[inst_name]:
            read[inst_name].append(var_name)
    names: list[str] = []
    units: list[str] = []
    index: dict[tuple[str, str], int] = {}
    spans = {}
    for inst_name in order:
        ins = sorted((key for key in driven if key[0] == inst_name), key=lambda key: infos[inst_name].variable(key[1]).value_reference)
        start_in = len(names)
        for key in ins:
            index[key] = len(names)
            names.append(f"{key[0]}.{key[1]}")
            units.append(infos[inst_name].variable(key[1]).unit)
        start_out = len(names)
        read[inst_name].sort(key=lambda v: infos[inst_name].variable(v).feedthrough)  # stable: direct ones last
        for var_name in read[inst_name]:
            index[(inst_name, var_name)] = len(names)
            names.append(f"{inst_name}.{var_name}")
            units.append(infos[inst_name].variable(var_name).unit)
        spans[inst_name] = (start_in, start_out, len(names), ins)
    return Layout(names, units, index, spans, read, wanted, driven)


def _setter(flat, index: int) -> Callable[[float], None]:
    """A block's way to write its target input: ``flat[index] = value``."""
    def set_value(value: float) -> None:
        flat[index] = value
    return set_value


def _links(config: RunConfig, layout: Layout, reference_tables, flat, h: float) -> dict[str, list[Link]]:
    """Per instance the `Link` of each driven input."""
    plan: dict[str, list[Link]] = {name: [] for name in layout.read}
    index = layout.index
    for conn in config.connections:
        tgt, src = index[conn.target], index[conn.source]
        if conn.block is not None:
            block: SaturationBlock = make_block(conn.block)
            block.attach(_setter(flat, tgt), h)
            plan[conn.target[0]].append(Link(BLOCK, tgt, src, block=block))
        else:
            plan[conn.target[0]].append(Link(COPY, tgt, src))
    for ref, table in zip(config.references, reference_tables, strict=True):
        plan[ref.target[0]].append(Link(REFERENCE, index[ref.target], -1, table=table))
    return plan


# ---- the run ------------------------------------------------------------------------------------------

def _open_instances(config: RunConfig, order: list[str], layout: Layout, values: np.ndarray, plan,
                    instances: list[RunInstance]) -> float:
    """Instantiate, set parameters, set up and enter initialization, in order; appends to ``instances``
    as it goes (so a failure leaves the opened ones to be released). Returns the time inside FMI calls."""
    fmu_by_name = {f.name: f for f in config.fmus}
    callbacks = callback_functions()
    fmu_time = 0.0
    for inst_name in order:
        info, unzip_dir = extract_fmu(fmu_by_name[inst_name].path)
        inst = RunInstance(inst_name, info, unzip_dir, layout, values, plan[inst_name])
        instances.append(inst)
        tic = _time.perf_counter()
        inst.instantiate(callbacks)
        inst.bind()
        for name, value in fmu_by_name[inst_name].parameters.items():
            inst.set_parameter(info.variable(name), value)
        inst.call("fmi2SetupExperiment", 0, 0.0, float(config.start_time), 1, float(config.stop_time))
        inst.call("fmi2EnterInitializationMode")
        fmu_time += _time.perf_counter() - tic
    return fmu_time


def simulate(config: RunConfig, observers: Iterable[Observer] = (), *,
             save_at: tuple[int, Callable[[RunState], None]] | None = None,
             resume: Callable[[RunState], int] | None = None) -> RunResult:
    """Run one configuration; raises `RunConfigError`, `FmiCallError`, `NonFiniteValueError`, `FmuFileError`.

    ``save_at = (k, save)``: ``save(run)`` is called after step k-1, when every instance is at t_k;
    ``resume(run) -> k``: called after the initial exchange, it brings the run to a saved step k, from
    which it is stepped on (`orchestrator.cosim.checkpoint`; both need a resumable algorithm)."""
    wall_start = _time.perf_counter()
    infos = check_run_config(config)
    algorithm: Algorithm = ALGORITHM_CLASSES[config.algorithm]()
    n_steps = time_grid(config.start_time, config.stop_time, config.step_size)
    if (save_at is not None or resume is not None) and not getattr(algorithm, "resumable", False):
        raise RunConfigError(f"run '{config.run_id}': algorithm '{config.algorithm}' cannot save or resume a run")
    t0, h = float(config.start_time), float(config.step_size)
    interval = config.output_interval
    order = list(config.order) if config.order else [f.name for f in config.fmus]
    reference_tables = _reference_tables(config, n_steps)

    layout = _layout(config, infos, order)
    values = np.zeros(len(layout.names))
    view = ValueView(layout.names, layout.units, values)
    flat = ffi.from_buffer("double[]", values) if layout.names else None
    plan = _links(config, layout, reference_tables, flat, h)

    recorder = Recorder()
    all_observers = [recorder, *observers]
    instances: list[RunInstance] = []
    run = RunState(instances, values, layout.names, flat, view, all_observers, t0, h, n_steps, interval)
    clear_log()
    try:
        run.fmu_time += _open_instances(config, order, layout, values, plan, instances)
        for obs in all_observers:
            obs.start(view, n_steps // interval + 1)
        run.initial_exchange()
        run.outputs_at(0)
        algorithm.after_initialization(run)
        if save_at is None and resume is None:
            algorithm.run(run)
        else:
            _segments(algorithm, run, save_at, resume)
        for obs in all_observers:
            obs.finish()
    except BaseException:
        try:
            _release(instances)
        except FmiCallError:  # the first error is the one to report
            pass
        raise
    fmu_time = run.fmu_time + _release(instances)

    time_axis = t0 + np.arange(0, n_steps + 1, interval, dtype=np.float64) * h
    signals: dict[str, np.ndarray] = {}
    out_units: dict[str, str] = {}
    for inst_name, var_name in layout.wanted:
        j = layout.index[(inst_name, var_name)]
        # inputs, and under "sampled" the direct-feedthrough outputs, hold the value applied from t_k on
        at_point = (inst_name, var_name) in layout.driven or (
            algorithm.feedthrough_at_point and infos[inst_name].variable(var_name).feedthrough)
        column = recorder.inputs[:, j] if at_point else recorder.outputs[:, j]
        key = f"{inst_name}.{var_name}"
        signals[key] = column.copy()
        out_units[key] = layout.units[j]
    return RunResult(
        run_id=config.run_id,
        labels=dict(config.labels),
        status="ok",
        time=time_axis,
        signals=signals,
        units=out_units,
        wall_time_s=_time.perf_counter() - wall_start,
        fmu_time_s=fmu_time,
        loop=run.loop,
    )


def _segments(algorithm, run: RunState, save_at, resume) -> None:
    """Steps 0 (or where ``resume`` brought the run) … N-1, ``save_at``'s call after its step; the end."""
    k = resume(run) if resume is not None else 0
    if save_at is not None and k < save_at[0] <= run.n_steps:
        algorithm.steps(run, k, save_at[0])
        k = save_at[0]
        save_at[1](run)
    algorithm.steps(run, k, run.n_steps)
    algorithm.finish(run)


def _release(instances: list[RunInstance]) -> float:
    """Terminate (when initialized) and free every instance except a fatal one; the time it took."""
    tic = _time.perf_counter()
    errors: list[FmiFailure] = []
    for inst in instances:
        try:
            inst.release()
        except FmiCallError as exc:
            errors.extend(exc.failures)
    if errors:
        raise FmiCallError(errors)
    return _time.perf_counter() - tic


_OUT_OF_MEMORY = ("memoryerror", "out of memory", "cannot allocate memory", "bad_alloc")


def failure_reason(exc: Exception) -> str:
    """'Type: message' on one line (an FMU's log may hold a traceback); a memory error says so first,
    naming the FMU instance whose log reports it (a Python MemoryError, a C "out of memory")."""
    text = " ".join(part.strip() for part in f"{type(exc).__name__}: {exc}".splitlines() if part.strip())
    if isinstance(exc, MemoryError):
        return f"out of memory: {text}"
    for failure in getattr(exc, "failures", ()):
        if any(word in message.lower() for message in failure.messages for word in _OUT_OF_MEMORY):
            return f"FMU instance '{failure.instance}' ran out of memory in {failure.function}: {text}"
    return text


def run_safely(config: RunConfig, observers: Iterable[Observer] = (), **segments) -> RunResult:
    """`simulate` (``segments``: its ``save_at`` / ``resume``), but any failure becomes
    ``RunResult(status="failed", error=...)`` naming the culprit. A task that runs itself (a
    `orchestrator.cosim.checkpoint.RunGroup` in an executor's place of a RunConfig) is its ``run_safely()``."""
    runs_itself = getattr(config, "run_safely", None)
    if runs_itself is not None:
        return runs_itself()
    wall_start = _time.perf_counter()
    try:
        return simulate(config, observers, **segments)
    except (RunConfigError, FmiCallError, NonFiniteValueError, FmuFileError) as exc:
        error = failure_reason(exc)
    except Exception as exc:  # anything else (e.g. a reference that raises) must not stop a sweep
        error = failure_reason(exc)
    return RunResult(
        run_id=config.run_id,
        labels=dict(config.labels),
        status="failed",
        error=f"run '{config.run_id}': {error}",
        wall_time_s=_time.perf_counter() - wall_start,
    )
