"""The co-simulation master: one `RunConfig` in, one `RunResult` out, on FMPy's low-level FMI 2.0 API.

Per run every FMU is instantiated once, its parameters set, initialized, then stepped on the exact
grid t_k = t0 + k·h (k an integer counter). Gauss-Seidel (default) steps the instances in
``RunConfig.order``, each reading the latest outputs (those stepped before it already at t_{k+1});
Jacobi lets every instance read the outputs of the previous communication point, so a loop of two
FMUs sees one extra step of delay (libcosim's and ecos' master). Sampled ("sampled") is the exact
sampled-data loop of a digital controller: at each t_k the inputs are set in ``order`` and the
outputs that depend directly on inputs (ModelStructure ``dependencies``, e.g. a PID's u or a
saturation) are read right after, so they carry the values at t_k; then every instance steps from t_k
and the other outputs are read at t_{k+1}. With it a ZOH-discretized controller FMU and the plant
form exactly the discrete-time loop u_k = K(e_k), whatever the controller's D. Saturation / rate limits on connections are master blocks
(`orchestrator.blocks`), references are evaluated at t_k.

Every FMI call goes through `_call`, which raises `FmiCallError` naming instance, function, status and
the FMU's own log messages; when several FMUs fail in one step a single error names all of them.
A NaN or inf in an exchanged value raises `NonFiniteValueError` naming variable and time.
`run_safely` turns any of these into ``RunResult(status="failed")``.

Speed: value references are resolved once, all exchanged values live in one float64 array that the
ctypes buffers of fmi2SetReal / fmi2GetReal point into (one call of each per FMU per step), and only
every output_interval-th point is copied into preallocated arrays.
"""
from __future__ import annotations

import ctypes
import math
from collections import deque
import os
import pathlib
import time as _time
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from .blocks import Observer, SaturationBlock, ValueView, make_block, BlockError
from .config import RunConfig, RunResult
from .fmu_files import FmuFileError, FmuInfo, check_fmu, extract_fmu

__all__ = [
    "FmiCallError",
    "FmiFailure",
    "NonFiniteValueError",
    "RunConfigError",
    "check_run_config",
    "simulate",
    "run_safely",
    "time_grid",
    "fatal_count",
    "ALGORITHMS",
]

ALGORITHMS = ("gauss-seidel", "jacobi", "sampled")
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_OK, _WARNING, _DISCARD, _ERROR, _FATAL = 0, 1, 2, 3, 4
_MAX_LOG_MESSAGES = 40


class RunConfigError(ValueError):
    """A RunConfig that does not fit its FMUs (unknown variable, wrong causality, bad grid, ...)."""


class NonFiniteValueError(FloatingPointError):
    """An exchanged value became NaN or inf; the message names the variable and the time."""

    def __init__(self, variable: str, value: float, time: float):
        super().__init__(f"{variable} = {value} at t = {time!r} s (non-finite value; the run is stopped)")
        self.variable = variable
        self.value = value
        self.time = time


@dataclass(frozen=True)
class FmiFailure:
    """One failed FMI call: which instance, which function, which status, what the FMU logged."""

    instance: str
    function: str
    status: int
    messages: tuple[str, ...] = ()

    def describe(self) -> str:
        label = _STATUS[self.status] if 0 <= self.status < len(_STATUS) else f"illegal status {self.status}"
        text = f"FMU instance '{self.instance}': {self.function} returned {label}"
        if self.messages:
            text += "; FMU log: " + " | ".join(self.messages)
        return text


class FmiCallError(RuntimeError):
    """One or more FMI calls failed in one step; names every failing instance, function and status."""

    def __init__(self, failures: Sequence[FmiFailure], time: float | None = None):
        self.failures = tuple(failures)
        self.time = time
        where = "" if time is None else f" at t = {time!r} s"
        names = ", ".join(f"'{f.instance}'" for f in self.failures)
        head = f"{len(self.failures)} FMU call(s) failed{where} ({names}): "
        super().__init__(head + "; ".join(f.describe() for f in self.failures))


# ---- logger: collects each instance's messages -----------------------------------------------------

_log_messages: dict[bytes, deque] = {}


def _collect_log(env, instance_name, status, category, message):
    """fmi2CallbackLogger target (behind FMPy's C proxy that formats the variadic message)."""
    try:
        text = (message or b"").decode("utf-8", "replace")
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        bucket = _log_messages.get(instance_name or b"")
        if bucket is None:
            bucket = _log_messages[instance_name or b""] = deque(maxlen=_MAX_LOG_MESSAGES)
        bucket.append(f"[{label}] {text}")  # the last messages are kept: the error comes last
    except Exception:  # a logger must never raise into C
        pass


_callbacks = None
_logger_function = None


def _get_callbacks():
    """One process-wide fmi2CallbackFunctions struct with our collecting logger (kept alive here).

    FMPy's C logger proxy (which formats the variadic message) forwards to one process-wide target,
    which anyone calling ``addLoggerProxy`` replaces (FMPy's own ``simulate_fmu`` does, with a
    callback it later frees). So the proxy is pointed back at our logger before every run.
    """
    global _callbacks, _logger_function
    if _callbacks is None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        callbacks = fmi2CallbackFunctions()
        _logger_function = fmi2CallbackLoggerTYPE(_collect_log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        _callbacks = callbacks
    _callbacks.logger = _logger_function  # the proxy only installs itself over a non-proxy logger
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(_callbacks))
    except (ImportError, OSError, AttributeError):  # messages then arrive unformatted
        pass
    return _callbacks


# ---- libraries and instances ------------------------------------------------------------------------

_libraries: dict[str, object] = {}

_FUNCTIONS = (
    "fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2FreeInstance", "fmi2DoStep",
    "fmi2SetReal", "fmi2GetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString",
)


def _library(info: FmuInfo, unzip_dir: str):
    """The FMU's shared library, loaded once per process (FMPy's FMU2Slave sets the ctypes signatures)."""
    lib = _libraries.get(unzip_dir)
    if lib is None:
        from fmpy.fmi2 import FMU2Slave

        try:
            lib = FMU2Slave(guid=info.guid, unzipDirectory=unzip_dir, modelIdentifier=info.model_identifier)
        except Exception as exc:  # FMPy raises a bare Exception when the library cannot be loaded
            raise FmuFileError(f"FMU '{info.path}': cannot load its binary ({exc})") from None
        _libraries[unzip_dir] = lib
    return lib


class _Instance:
    """One FMU instance of a run: its functions, component pointer and exchange layout."""

    def __init__(self, name: str, info: FmuInfo, unzip_dir: str):
        self.name = name
        self.name_bytes = name.encode("utf-8")
        self.info = info
        self.unzip_dir = unzip_dir
        lib = _library(info, unzip_dir)
        self.functions = {fn: getattr(lib.dll, fn) for fn in _FUNCTIONS}
        self.component = None
        self.initialized = False
        self.fatal = False
        # filled by the layout
        self.in_vr = self.out_vr = None
        self.in_buf = self.out_buf = None
        self.n_in = self.n_out = 0
        self.out_slice = (0, 0)  # [lo, hi) of its read variables in the value array
        # the read outputs split: without direct feedthrough [lo, mid), with it [mid, hi)
        self.ft_vr = self.ft_buf = self.nft_vr = self.nft_buf = None
        self.n_ft = self.n_nft = 0
        self.ft_slice = self.nft_slice = (0, 0)
        self.links: list = []  # (kind, target index, source index, block or table) per driven input

    def messages(self) -> tuple[str, ...]:
        return tuple(_log_messages.get(self.name_bytes, ()))


def _call(instance: _Instance, function: str, *args):
    """The one checked FMI call site: call, then raise `FmiCallError` on Discard/Error/Fatal/NULL."""
    result = instance.functions[function](*args)
    if function == "fmi2Instantiate":
        if not result:
            raise FmiCallError([FmiFailure(instance.name, function, _ERROR, instance.messages() or ("returned NULL",))])
        return result
    if result is not None and result > _WARNING:  # void functions (fmi2FreeInstance) return None
        if result >= _FATAL:
            instance.fatal = True
            global _fatal_count
            _fatal_count += 1
        raise FmiCallError([FmiFailure(instance.name, function, int(result), instance.messages())])
    return result


_fatal_count = 0


def fatal_count() -> int:
    """How many FMI calls in this process returned fmi2Fatal (FMI 2.0: every instance is then
    suspect; a worker process retires after a run that raised this count)."""
    return _fatal_count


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
        infos[fmu.name] = check_fmu(fmu.path)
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
    return infos


# ---- the run -----------------------------------------------------------------------------------------

class _Recorder:
    """The built-in observer: copies every exchanged value at recorded points into preallocated arrays."""

    def start(self, view: ValueView, n_rows: int) -> None:
        self.outputs = np.full((n_rows, len(view.names)), np.nan)
        self.inputs = np.full((n_rows, len(view.names)), np.nan)

    def outputs_at(self, row: int, view: ValueView) -> None:
        self.outputs[row] = view.values

    def inputs_at(self, row: int, view: ValueView) -> None:
        self.inputs[row] = view.values

    def finish(self) -> None:
        pass


def _non_finite(values: np.ndarray, names: Sequence[str], lo: int, hi: int, t: float):
    for j in range(lo, hi):
        v = float(values[j])
        if not math.isfinite(v):
            raise NonFiniteValueError(names[j], v, t)


def _set_parameters(inst: _Instance, parameters) -> None:
    for name, value in parameters.items():
        var = inst.info.variable(name)
        vr = (ctypes.c_uint * 1)(var.value_reference)
        if var.type == "Real":
            _call(inst, "fmi2SetReal", inst.component, vr, 1, (ctypes.c_double * 1)(float(value)))
        elif var.type in ("Integer", "Enumeration"):
            _call(inst, "fmi2SetInteger", inst.component, vr, 1, (ctypes.c_int * 1)(int(value)))
        elif var.type == "Boolean":
            _call(inst, "fmi2SetBoolean", inst.component, vr, 1, (ctypes.c_int * 1)(1 if value else 0))
        else:
            _call(inst, "fmi2SetString", inst.component, vr, 1, (ctypes.c_char_p * 1)(str(value).encode("utf-8")))


def _reference_tables(config: RunConfig, n_steps: int) -> list[list[float]]:
    """Each reference evaluated once on the whole grid t_k = t0 + k·h (vectorized where it can be)."""
    if not config.references:
        return []
    from .references import make_signal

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


def simulate(config: RunConfig, observers: Iterable[Observer] = ()) -> RunResult:
    """Run one configuration; raises `RunConfigError`, `FmiCallError`, `NonFiniteValueError`, `FmuFileError`."""
    wall_start = _time.perf_counter()
    infos = check_run_config(config)
    n_steps = time_grid(config.start_time, config.stop_time, config.step_size)
    t0, h = float(config.start_time), float(config.step_size)
    interval = config.output_interval
    order = list(config.order) if config.order else [f.name for f in config.fmus]
    fmu_by_name = {f.name: f for f in config.fmus}
    reference_tables = _reference_tables(config, n_steps)

    # -- layout: per instance [driven inputs][read variables], all in one array
    driven = {c.target: ("conn", c) for c in config.connections}
    driven.update({r.target: ("ref", i) for i, r in enumerate(config.references)})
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
    values = np.zeros(len(names))
    view = ValueView(names, units, values)
    flat = (ctypes.c_double * max(len(names), 1)).from_buffer(values) if names else None

    # blocks and exchange plan per instance: list of (kind, target_index, source_index | signal | block)
    blocks: list[SaturationBlock] = []
    plan: dict[str, list[tuple]] = {name: [] for name in order}
    for conn in config.connections:
        tgt, src = index[conn.target], index[conn.source]
        if conn.block is not None:
            block = make_block(conn.block)
            block.attach(lambda v, _i=tgt: flat.__setitem__(_i, v), h)
            blocks.append(block)
            plan[conn.target[0]].append((2, tgt, src, block))
        else:
            plan[conn.target[0]].append((1, tgt, src, None))
    for ref, table in zip(config.references, reference_tables):
        plan[ref.target[0]].append((0, index[ref.target], -1, table))

    n_rows = n_steps // interval + 1
    recorder = _Recorder()
    all_observers = [recorder, *observers]
    instances: list[_Instance] = []
    fmu_time = 0.0
    _log_messages.clear()
    callbacks = _get_callbacks()
    try:
        for inst_name in order:
            info, unzip_dir = extract_fmu(fmu_by_name[inst_name].path)
            inst = _Instance(inst_name, info, unzip_dir)
            start_in, start_out, end, ins = spans[inst_name]
            inst.n_in, inst.n_out = start_out - start_in, end - start_out
            inst.in_vr = (ctypes.c_uint * max(inst.n_in, 1))(*[info.variable(k[1]).value_reference for k in ins])
            inst.out_vr = (ctypes.c_uint * max(inst.n_out, 1))(*[info.variable(v).value_reference for v in read[inst_name]])
            inst.in_buf = (ctypes.c_double * max(inst.n_in, 1)).from_buffer(values, 8 * start_in) if inst.n_in else None
            inst.out_buf = (ctypes.c_double * max(inst.n_out, 1)).from_buffer(values, 8 * start_out) if inst.n_out else None
            inst.out_slice = (start_out, end)
            direct = [v for v in read[inst_name] if info.variable(v).feedthrough]
            inst.n_ft = len(direct)
            inst.n_nft = inst.n_out - inst.n_ft
            mid = end - inst.n_ft
            inst.ft_vr = (ctypes.c_uint * max(inst.n_ft, 1))(*[info.variable(v).value_reference for v in direct])
            inst.ft_buf = (ctypes.c_double * inst.n_ft).from_buffer(values, 8 * mid) if inst.n_ft else None
            inst.nft_vr = (ctypes.c_uint * max(inst.n_nft, 1))(*[info.variable(v).value_reference
                                                                   for v in read[inst_name] if v not in direct])
            inst.nft_buf = (ctypes.c_double * inst.n_nft).from_buffer(values, 8 * start_out) if inst.n_nft else None
            inst.ft_slice, inst.nft_slice = (mid, end), (start_out, mid)
            inst.links = plan[inst_name]
            resources = pathlib.Path(unzip_dir, "resources").as_uri().encode("utf-8")
            instances.append(inst)
            tic = _time.perf_counter()
            inst.component = _call(inst, "fmi2Instantiate", inst.name_bytes, 1, info.guid.encode("utf-8"),
                                   resources, ctypes.byref(callbacks), 0, 1)
            _set_parameters(inst, fmu_by_name[inst_name].parameters)
            _call(inst, "fmi2SetupExperiment", inst.component, 0, 0.0, t0, 1, float(config.stop_time))
            _call(inst, "fmi2EnterInitializationMode", inst.component)
            fmu_time += _time.perf_counter() - tic
        for obs in all_observers:
            obs.start(view, n_rows)

        def exchange(inst: _Instance, k: int, t: float) -> None:
            for kind, tgt, src, extra in inst.links:  # flat: a ctypes view of values (faster items)
                if kind == 1:
                    flat[tgt] = flat[src]
                elif kind == 2:
                    extra.apply(k, flat[src])
                else:
                    flat[tgt] = extra[k]

        def set_inputs(inst: _Instance) -> None:
            if inst.n_in:
                _call(inst, "fmi2SetReal", inst.component, inst.in_vr, inst.n_in, inst.in_buf)

        def get_outputs(inst: _Instance, t: float) -> None:
            if inst.n_out:
                _call(inst, "fmi2GetReal", inst.component, inst.out_vr, inst.n_out, inst.out_buf)
                lo, hi = inst.out_slice
                if not math.isfinite(sum(inst.out_buf)):
                    _non_finite(values, names, lo, hi, t)

        # -- initialization exchange at t0, in order (feedthrough propagates along the order)
        tic = _time.perf_counter()
        for inst in instances:  # first every instance's initial outputs, so no input reads a blank
            get_outputs(inst, t0)
        for inst in instances:
            exchange(inst, 0, t0)
            set_inputs(inst)
            get_outputs(inst, t0)
        for inst in instances:
            _call(inst, "fmi2ExitInitializationMode", inst.component)
            inst.initialized = True
        fmu_time += _time.perf_counter() - tic
        for obs in all_observers:
            obs.outputs_at(0, view)
        if config.algorithm == "jacobi":
            for obs in all_observers:
                obs.inputs_at(0, view)

        perf = _time.perf_counter

        def step_all(t: float) -> None:
            """fmi2DoStep on every instance from t; one FmiCallError naming every instance that failed."""
            failures: list[FmiFailure] = []
            for inst in instances:
                try:
                    _call(inst, "fmi2DoStep", inst.component, t, h, 1)
                except FmiCallError as exc:
                    failures.extend(exc.failures)
                    if inst.fatal:  # FMI 2.0: after fmi2Fatal no further call this step
                        break
            if failures:
                raise FmiCallError(failures, t)

        def resolve_point(k: int, t: float) -> None:
            """Set every instance's inputs at t_k in order; read its direct-feedthrough outputs."""
            for inst in instances:
                exchange(inst, k, t)
                if inst.n_in:
                    _call(inst, "fmi2SetReal", inst.component, inst.in_vr, inst.n_in, inst.in_buf)
                if inst.n_ft:
                    _call(inst, "fmi2GetReal", inst.component, inst.ft_vr, inst.n_ft, inst.ft_buf)
                    if not math.isfinite(sum(inst.ft_buf)):
                        _non_finite(values, names, inst.ft_slice[0], inst.ft_slice[1], t)

        if config.algorithm == "sampled":
            for k in range(n_steps):
                t = t0 + k * h
                t_next = t0 + (k + 1) * h
                tic = perf()
                resolve_point(k, t)
                if k % interval == 0:
                    for obs in all_observers:
                        obs.inputs_at(k // interval, view)
                try:
                    step_all(t)
                except FmiCallError:
                    fmu_time += perf() - tic
                    raise
                for inst in instances:
                    if inst.n_nft:
                        _call(inst, "fmi2GetReal", inst.component, inst.nft_vr, inst.n_nft, inst.nft_buf)
                        if not math.isfinite(sum(inst.nft_buf)):
                            _non_finite(values, names, inst.nft_slice[0], inst.nft_slice[1], t_next)
                fmu_time += perf() - tic
                if (k + 1) % interval == 0:
                    for obs in all_observers:
                        obs.outputs_at((k + 1) // interval, view)
            t_end = t0 + n_steps * h
            resolve_point(n_steps, t_end)  # the values at t_N (recorded, not stepped)
            if n_steps % interval == 0:
                for obs in all_observers:
                    obs.inputs_at(n_steps // interval, view)
        elif config.algorithm == "gauss-seidel":
            for k in range(n_steps):
                t = t0 + k * h
                t_next = t0 + (k + 1) * h
                failures: list[FmiFailure] = []
                for inst in instances:
                    exchange(inst, k, t)
                    tic = perf()
                    try:
                        if inst.n_in:
                            _call(inst, "fmi2SetReal", inst.component, inst.in_vr, inst.n_in, inst.in_buf)
                        _call(inst, "fmi2DoStep", inst.component, t, h, 1)
                        if inst.n_out:
                            _call(inst, "fmi2GetReal", inst.component, inst.out_vr, inst.n_out, inst.out_buf)
                            if not math.isfinite(sum(inst.out_buf)):
                                _non_finite(values, names, inst.out_slice[0], inst.out_slice[1], t_next)
                    except FmiCallError as exc:
                        failures.extend(exc.failures)
                        if inst.fatal:  # FMI 2.0: after fmi2Fatal no further call this step
                            fmu_time += perf() - tic
                            break
                    fmu_time += perf() - tic
                if failures:
                    raise FmiCallError(failures, t)
                if k % interval == 0:
                    for obs in all_observers:
                        obs.inputs_at(k // interval, view)
                if (k + 1) % interval == 0:
                    for obs in all_observers:
                        obs.outputs_at((k + 1) // interval, view)
            # final exchange: the inputs at t_N (recorded, not stepped)
            t_end = t0 + n_steps * h
            for inst in instances:
                exchange(inst, n_steps, t_end)
            if n_steps % interval == 0:
                for obs in all_observers:
                    obs.inputs_at(n_steps // interval, view)
        else:
            for k in range(n_steps):
                t = t0 + k * h
                t_next = t0 + (k + 1) * h
                tic = perf()
                step_all(t)
                for inst in instances:
                    get_outputs(inst, t_next)
                fmu_time += perf() - tic
                for inst in instances:
                    exchange(inst, k + 1, t_next)
                tic = perf()
                if k + 1 < n_steps:
                    for inst in instances:
                        set_inputs(inst)
                fmu_time += perf() - tic
                if (k + 1) % interval == 0:
                    row = (k + 1) // interval
                    for obs in all_observers:
                        obs.outputs_at(row, view)
                        obs.inputs_at(row, view)
        for obs in all_observers:
            obs.finish()
    except BaseException:
        try:
            _release(instances)
        except FmiCallError:  # the first error is the one to report
            pass
        raise
    fmu_time += _release(instances)

    time_axis = t0 + np.arange(0, n_steps + 1, interval, dtype=np.float64) * h
    signals: dict[str, np.ndarray] = {}
    out_units: dict[str, str] = {}
    for inst_name, var_name in wanted:
        j = index[(inst_name, var_name)]
        # inputs, and under "sampled" the direct-feedthrough outputs, hold the value applied from t_k on
        at_point = (inst_name, var_name) in driven or (
            config.algorithm == "sampled" and infos[inst_name].variable(var_name).feedthrough)
        column = recorder.inputs[:, j] if at_point else recorder.outputs[:, j]
        key = f"{inst_name}.{var_name}"
        signals[key] = column.copy()
        out_units[key] = units[j]
    return RunResult(
        run_id=config.run_id,
        labels=dict(config.labels),
        status="ok",
        time=time_axis,
        signals=signals,
        units=out_units,
        wall_time_s=_time.perf_counter() - wall_start,
        fmu_time_s=fmu_time,
    )


def _release(instances: list[_Instance]) -> float:
    """Terminate (when initialized) and free every instance except a fatal one; the time it took."""
    tic = _time.perf_counter()
    errors: list[FmiFailure] = []
    for inst in instances:
        if inst.component is None:
            continue
        if inst.fatal:
            # FMI 2.0: after fmi2Fatal no function may be called on the instance, not even
            # fmi2FreeInstance (pythonfmu then corrupts the interpreter's heap); it is leaked.
            inst.component = None
            continue
        if inst.initialized:
            try:
                _call(inst, "fmi2Terminate", inst.component)
            except FmiCallError as exc:
                errors.extend(exc.failures)
        _call(inst, "fmi2FreeInstance", inst.component)  # void: nothing to check
        inst.component = None
    if errors:
        raise FmiCallError(errors)
    return _time.perf_counter() - tic


def run_safely(config: RunConfig, observers: Iterable[Observer] = ()) -> RunResult:
    """`simulate`, but any failure becomes ``RunResult(status="failed", error=...)`` naming the culprit."""
    wall_start = _time.perf_counter()
    try:
        return simulate(config, observers)
    except (RunConfigError, FmiCallError, NonFiniteValueError, FmuFileError) as exc:
        error = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # anything else (e.g. a reference that raises) must not stop a sweep
        error = f"{type(exc).__name__}: {exc}"
    return RunResult(
        run_id=config.run_id,
        labels=dict(config.labels),
        status="failed",
        error=f"run '{config.run_id}': {error}",
        wall_time_s=_time.perf_counter() - wall_start,
    )
