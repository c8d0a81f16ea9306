"""The sampled and Gauss-Seidel loops in C (``step_kernel.c``): one cffi call per run instead of ~7 FMI
calls a step.

Why: a cffi ABI-mode call costs ~0.6 µs and a paper-loop step makes 7 of them plus the Python master's
own work, ~7 µs a step, while the two native FMUs need 0.85 µs (issue 10 item 8). The kernel makes the
same calls in the same order on the same value array as `orchestrator.cosim.algorithms.Sampled`, so
results are bit-identical; the Python loop stays the reference and the fallback.

`Sampled` and `GaussSeidel` use the kernel (`run_sampled`, `run_gauss_seidel`) when all of these hold, else
their Python loop (Jacobi has no kernel):
* the kernel is available (`kernel_library`): a C compiler built it once into the user's cache folder
  (``$XDG_CACHE_HOME/eyecosim/kernel``, created 0700 like the FMU cache), named by the SHA-256 of its
  source and flags; ``EYECOSIM_KERNEL=python`` turns it off;
* the only observer is the master's recorder;
* every connection block is a saturation without a rate limit;
* every instance calls the FMU's own C functions (no test seam in between, `Fmi2Instance.calls_direct`).
A failed call or a non-finite value stops the C loop; the same `FmiCallError` / `NonFiniteValueError`
as the Python loop's is raised from where it stopped.
"""
from __future__ import annotations

import functools
import logging
import os
import threading
import time as _time

import numpy as np

from .fmi2_cffi import FmiCallError, FmiFailure, ffi
from .kernel_cache import SOURCE, KernelBuildError, ensure_built
from .run_state import BLOCK, Recorder, RunState, non_finite

__all__ = ["KERNEL_ENV", "SOURCE", "kernel_library", "kernel_problem", "prepare_kernel", "run_sampled", "run_gauss_seidel"]

KERNEL_ENV = "EYECOSIM_KERNEL"
_log = logging.getLogger(__name__)
_STOP_DONE, _STOP_SET, _STOP_DIRECT, _STOP_DIRECT_VALUE, _STOP_STEP, _STOP_OTHER, _STOP_OTHER_VALUE, _STOP_INVALID = range(8)
_INVALID = {1: "the run's arrays, steps or interval", 2: "the recorder's arrays", 3: "its component or functions",
            4: "its value references or value buffers", 5: "its exchange indices", 6: "its reference tables"}


def _cdef(source: str) -> str:
    start, end = source.index("/* cdef-begin */"), source.index("/* cdef-end */")
    return source[start + len("/* cdef-begin */"):end]


_LOAD_LOCK = threading.Lock()


def _load() -> tuple[object | None, str | None]:
    """`_load_once` under a lock: two threads of one process (reproduce designs in the background while
    the main thread simulates) must not both declare the kernel's cdef (cffi refuses a second one)."""
    with _LOAD_LOCK:
        return _load_once()


@functools.lru_cache(maxsize=None)
def _load_once() -> tuple[object | None, str | None]:
    """Build (once per source, compiler and flags, in the cache folder) or check, then load the kernel,
    once per process; a refused cache, a rebuilt file or a failed build is said once (logged)."""
    from fmibuild.native.build import c_compiler

    from .fmu_files import FmuCacheError, private_folder, user_cache_dir

    try:
        source = SOURCE.read_bytes()
        compiler = c_compiler()
        if compiler is None:
            raise KernelBuildError("no C compiler found (cc, gcc, clang or $CC)")
        folder = private_folder(user_cache_dir("kernel"), "kernel cache folder")
        path, note = ensure_built(folder, source, compiler)
        if note:
            _log.warning("%s", note)
        ffi.cdef(_cdef(source.decode("utf-8")))
        library = ffi.dlopen(str(path))
        library.ec_run_sampled  # noqa: B018 - the symbol must be there
    except (OSError, ValueError, AttributeError, FmuCacheError) as exc:
        problem = f"{type(exc).__name__}: {exc}"
        _log.warning("the C step kernel is not used, runs step in Python (~8x slower): %s", problem)
        return None, problem
    return library, None


def _switched_off() -> bool:
    return os.environ.get(KERNEL_ENV, "").strip().lower() in ("python", "0", "off", "no")


def kernel_library():
    """The compiled kernel (a cffi library, loaded once per process), or None (`kernel_problem` says why)."""
    return None if _switched_off() else _load()[0]


def kernel_problem() -> str | None:
    """Why the kernel is not used (None when it is)."""
    return f"{KERNEL_ENV}={os.environ[KERNEL_ENV]}" if _switched_off() else _load()[1]


def _longs(values) -> object:
    return ffi.new("long[]", [int(v) for v in values]) if values else ffi.NULL


def _doubles(values) -> object:
    return ffi.new("double[]", [float(v) for v in values]) if values else ffi.NULL


def _instance_struct(inst, entry, keep: list) -> bool:
    """Fill one ``ec_instance`` from a master instance; False when the kernel cannot run it."""
    if not inst.calls_direct():
        return False
    clamps, references, tables = [], [], []
    for kind, tgt, src, block, table in inst.actions:
        if kind == BLOCK:
            if block.rate_limit is not None:
                return False
            clamps.append((tgt, src, block.lower, block.upper))
        else:
            tables.append(np.ascontiguousarray(table, dtype=np.float64))
            references.append((tgt, ffi.from_buffer("double[]", tables[-1])))
    functions = inst.functions
    entry.component = inst.component
    entry.set_real = ffi.cast("ec_set_real", functions["fmi2SetReal"])
    entry.get_real = ffi.cast("ec_get_real", functions["fmi2GetReal"])
    entry.do_step = ffi.cast("ec_do_step", functions["fmi2DoStep"])
    for prefix, buffer in (("in", inst.inputs), ("direct", inst.direct), ("other", inst.other), ("out", inst.outputs)):
        setattr(entry, f"{prefix}_vr", buffer.vr)
        setattr(entry, f"n_{prefix}", buffer.n)
        setattr(entry, f"{prefix}_values", buffer.values)
    arrays = {
        "copies": _longs([i for pair in inst.copies for i in pair]),
        "reference_targets": _longs([tgt for tgt, _ in references]),
        "reference_tables": ffi.new("double *[]", [t for _, t in references]) if references else ffi.NULL,
        "clamp_targets": _longs([c[0] for c in clamps]), "clamp_sources": _longs([c[1] for c in clamps]),
        "clamp_lower": _doubles([c[2] for c in clamps]), "clamp_upper": _doubles([c[3] for c in clamps]),
    }
    keep.extend([*arrays.values(), *tables, *(t for _, t in references)])
    for name, array in arrays.items():
        setattr(entry, name, array)
    entry.n_copies, entry.n_references, entry.n_clamps = len(inst.copies), len(references), len(clamps)
    entry.reference_length = min((len(t) for t in tables), default=0)
    return True


_CALLS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")  # EC_CALL_SET, EC_CALL_STEP, EC_CALL_GET


def _raise_stop(run: RunState, stop, failed, gauss_seidel: bool) -> None:
    """Raise what the Python loop raises at the point where the C loop stopped."""
    k = int(stop.k)
    t, t_next = run.t0 + k * run.h, run.t0 + (k + 1) * run.h
    if stop.what == _STOP_INVALID:  # a bug of ours: the C refused what it was given before any call
        raise RuntimeError(f"step kernel: {_INVALID.get(stop.status, stop.status)} of instance "
                           f"{stop.instance} not usable (run not stepped)")
    if stop.what == _STOP_STEP:
        failures: list[FmiFailure] = []
        for j in range(stop.n_failed):
            index, function, status = ((failed[3 * j], _CALLS[failed[3 * j + 1]], failed[3 * j + 2]) if gauss_seidel
                                       else (failed[2 * j], "fmi2DoStep", failed[2 * j + 1]))
            try:
                run.instances[index].raise_for(function, status)
            except FmiCallError as exc:
                failures.extend(exc.failures)
        raise FmiCallError(failures, t)
    inst = run.instances[stop.instance]
    if stop.what in (_STOP_SET, _STOP_DIRECT, _STOP_OTHER):
        inst.raise_for("fmi2SetReal" if stop.what == _STOP_SET else "fmi2GetReal", stop.status)
    buffer, at = ((inst.direct, t) if stop.what == _STOP_DIRECT_VALUE else
                  (inst.outputs if gauss_seidel else inst.other, t_next))
    non_finite(run.values, run.names, buffer.lo, buffer.hi, at)
    raise AssertionError(f"step kernel stopped at k = {k} ({stop.what}) without a Python error")


def _run_in_c(run: RunState, gauss_seidel: bool, k_begin: int, k_end: int) -> bool:
    """Steps k = k_begin … k_end-1 in C, recording as the Python loop does; False (nothing done) when the
    kernel cannot run this run. Raises the Python loop's errors."""
    library = kernel_library()
    if library is None:
        run.loop = f"Python: the C kernel is not available ({kernel_problem()})"
        return False
    if len(run.observers) != 1 or not isinstance(run.observers[0], Recorder):
        run.loop = "Python: an observer besides the recorder"
        return False
    recorder = run.observers[0]
    keep: list = []
    entries = ffi.new("ec_instance[]", len(run.instances))
    for i, inst in enumerate(run.instances):
        if not _instance_struct(inst, entries[i], keep):
            run.loop = (f"Python: instance '{inst.name}' has a rate-limited connection block or "
                        f"calls its FMU through a wrapper")
            return False
    run.loop = "C kernel"
    n_values = len(run.names)
    pointers = [ffi.from_buffer("double[]", a) if n_values else ffi.NULL
                for a in (run.values, recorder.inputs, recorder.outputs)]
    stop = ffi.new("ec_stop *")
    failed = ffi.new("int[]", 3 * len(run.instances))
    loop = library.ec_run_gauss_seidel if gauss_seidel else library.ec_run_sampled
    tic = _time.perf_counter()
    loop(entries, len(run.instances), pointers[0], n_values, run.t0, run.h, k_begin, k_end, run.interval,
         pointers[1], pointers[2], len(recorder.inputs), failed, stop)
    run.fmu_time += _time.perf_counter() - tic
    if stop.what != _STOP_DONE:
        _raise_stop(run, stop, failed, gauss_seidel)
    return True


def run_sampled(run: RunState, k_begin: int = 0, k_end: int | None = None) -> bool:
    """Steps k = k_begin … k_end-1 (default 0 … N-1) of `Sampled` in C (see `_run_in_c`)."""
    return _run_in_c(run, False, k_begin, run.n_steps if k_end is None else k_end)


def run_gauss_seidel(run: RunState, k_begin: int = 0, k_end: int | None = None) -> bool:
    """Steps k = k_begin … k_end-1 (default 0 … N-1) of `GaussSeidel` in C (see `_run_in_c`)."""
    return _run_in_c(run, True, k_begin, run.n_steps if k_end is None else k_end)


def prepare_kernel() -> str | None:
    """Build or check and load the kernel now (a sweep calls it before its first run, so a slow or
    hanging compiler never eats into a run's time limit); why it is not used, or None."""
    return kernel_problem()
