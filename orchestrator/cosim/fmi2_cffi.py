"""FMI 2.0 co-simulation calls through cffi (ABI mode): what the master's hot loop pays per FMI call.

Why: measured on two native FMUs with 6 calls a step (issue 10 item 8), a call costs ~5 µs through
FMPy's ``FMU2Slave`` wrappers, ~2.4 µs through the library's functions with ctypes, ~0.6 µs with cffi. So FMPy still
loads the library (and reads model descriptions, validates), while the calls of a run go through the
cffi functions declared once in `FMI2_CDEF` (no compiler needed: ABI mode).

Every FMI call of a run is a method of `Fmi2Instance`; every returned status goes through its one
check (`Fmi2Instance.raise_for`), which raises `FmiCallError` naming instance, function, status and the
FMU's own log messages. The hot calls are bound once per run (`bound_set_real` / `bound_get_real` /
`bound_do_step`: partials of the C functions, whose non-zero status the caller hands to `raise_for`)
to pre-allocated value-reference arrays and buffers (`RealBuffer`) that point into the caller's
float64 array.

Lifetimes (see also docs/interfaces.md): the callback struct and its logger are created once per
process and never freed (`callback_functions`), since an instance may outlive any run (an instance
that returned fmi2Fatal is never freed, FMI 2.0) and an FMU may log until the process ends; the
libraries are never unloaded (FMPy's ctypes handle is kept, cffi's is made immortal).
"""
from __future__ import annotations

import ctypes
import functools
import pathlib
from collections import deque
from dataclasses import dataclass
from typing import Callable, Sequence

import cffi
import numpy as np

from .fmu_files import FmuFileError, FmuInfo

__all__ = [
    "FMI2_CDEF",
    "STATUS_NAMES",
    "FmiFailure",
    "FmiCallError",
    "RealBuffer",
    "Fmi2Instance",
    "callback_functions",
    "clear_log",
    "fatal_count",
]

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_OK, _WARNING, _DISCARD, _ERROR, _FATAL = 0, 1, 2, 3, 4
_CO_SIMULATION = 1  # fmi2Type fmi2CoSimulation
_MAX_LOG_MESSAGES = 40

# The FMI 2.0.1 declarations the master uses, written once (as fmi2TypesPlatform.h / fmi2FunctionTypes.h;
# tests/test_fmi2_cffi.py checks them against the headers FMPy ships).
FMI2_CDEF = """
typedef void*               fmi2Component;
typedef void*               fmi2ComponentEnvironment;
typedef unsigned int        fmi2ValueReference;
typedef double              fmi2Real;
typedef int                 fmi2Integer;
typedef int                 fmi2Boolean;
typedef const char*         fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef void  (*fmi2CallbackLogger)        (fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void* (*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void  (*fmi2CallbackFreeMemory)    (void*);
typedef void  (*fmi2StepFinished)          (fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    fmi2CallbackLogger         logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory     freeMemory;
    fmi2StepFinished           stepFinished;
    fmi2ComponentEnvironment   componentEnvironment;
} fmi2CallbackFunctions;

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn);
void       fmi2FreeInstance(fmi2Component c);
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime);
fmi2Status fmi2EnterInitializationMode(fmi2Component c);
fmi2Status fmi2ExitInitializationMode(fmi2Component c);
fmi2Status fmi2Terminate(fmi2Component c);
fmi2Status fmi2GetReal   (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]);
fmi2Status fmi2SetReal   (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]);
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]);
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]);
fmi2Status fmi2SetString (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]);
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint);
"""

FUNCTIONS = (
    "fmi2Instantiate", "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2GetReal", "fmi2SetReal", "fmi2SetInteger",
    "fmi2SetBoolean", "fmi2SetString", "fmi2DoStep",
)

ffi = cffi.FFI()
ffi.cdef(FMI2_CDEF)


# ---- errors -------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FmiFailure:
    """One failed FMI call: which instance, which function, which status, what the FMU logged."""

    instance: str
    function: str
    status: int
    messages: tuple[str, ...] = ()

    def describe(self) -> str:
        label = STATUS_NAMES[self.status] if 0 <= self.status < len(STATUS_NAMES) else f"illegal status {self.status}"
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


_fatal_count = 0


def fatal_count() -> int:
    """How many FMI calls in this process returned fmi2Fatal (FMI 2.0: every instance is then
    suspect; a worker process retires after a run that raised this count)."""
    return _fatal_count


# ---- logger: collects each instance's messages ---------------------------------------------------------

_log_messages: dict[bytes, deque] = {}


def _collect_log(env, instance_name, status, category, message):
    """fmi2CallbackLogger target (behind FMPy's C proxy that formats the variadic message)."""
    try:
        text = (message or b"").decode("utf-8", "replace")
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        bucket = _log_messages.get(instance_name or b"")
        if bucket is None:
            bucket = _log_messages[instance_name or b""] = deque(maxlen=_MAX_LOG_MESSAGES)
        bucket.append(f"[{label}] {text}")  # the last messages are kept: the error comes last
    except Exception:  # a logger must never raise into C
        pass


def clear_log() -> None:
    """Forget every instance's collected messages (a run starts with none)."""
    _log_messages.clear()


_callbacks = None
_logger_function = None


def callback_functions():
    """The process-wide fmi2CallbackFunctions (a cffi pointer) with our collecting logger.

    The logger is variadic, which neither cffi nor ctypes can implement in Python; FMPy's C logger
    proxy formats the message and forwards it to one process-wide ctypes target. That proxy can be
    re-pointed by anyone calling ``addLoggerProxy`` (FMPy's own ``simulate_fmu`` does, with a callback
    it later frees), so it is pointed back at our logger before every run. The struct and the logger
    are made immortal (one extra reference never released): instances may hold the pointer until the
    process exits, and a callback freed during interpreter shutdown would be a use-after-free.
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
        logger = fmi2CallbackLoggerTYPE(_collect_log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        for keep in (callbacks, logger, _collect_log):
            ctypes.pythonapi.Py_IncRef(ctypes.py_object(keep))
        _callbacks, _logger_function = callbacks, logger
    _callbacks.logger = _logger_function  # the proxy only installs itself over a non-proxy logger
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(_callbacks))
    except (ImportError, OSError, AttributeError):  # messages then arrive unformatted
        pass
    return ffi.cast("const fmi2CallbackFunctions *", ctypes.addressof(_callbacks))


# ---- libraries ------------------------------------------------------------------------------------------

_libraries: dict[str, tuple[object, object]] = {}


def _library(info: FmuInfo, unzip_dir: str):
    """The FMU's shared library as a cffi library, loaded once per process and never unloaded.

    FMPy's ``FMU2Slave`` loads it first (finding the binary for this platform, checking that every
    FMI function is there) and is kept: its ctypes handle is never closed. cffi's handle (a second
    reference to the same library) is made immortal, as cffi would dlclose it when its object is
    deallocated at interpreter exit, while instances (a Fatal one is never freed) may still exist.
    """
    entry = _libraries.get(unzip_dir)
    if entry is None:
        from fmpy.fmi2 import FMU2Slave

        try:
            slave = FMU2Slave(guid=info.guid, unzipDirectory=unzip_dir, modelIdentifier=info.model_identifier)
            lib = ffi.dlopen(slave.dll._name)
            ctypes.pythonapi.Py_IncRef(ctypes.py_object(lib))  # never deallocated: cffi would dlclose it
            for name in FUNCTIONS:
                getattr(lib, name)
        except Exception as exc:  # FMPy raises a bare Exception when the library cannot be loaded
            raise FmuFileError(f"FMU '{info.path}': cannot load its binary ({exc})") from None
        entry = _libraries[unzip_dir] = (slave, lib)
    return entry[1]


# ---- instances ------------------------------------------------------------------------------------------

class RealBuffer:
    """Value references and the slice ``values[lo:hi]`` of a float64 array that SetReal/GetReal use in place."""

    __slots__ = ("vr", "n", "values", "lo", "hi")

    def __init__(self, value_references: Sequence[int], values: np.ndarray, lo: int):
        self.n = len(value_references)
        self.lo, self.hi = lo, lo + self.n
        self.vr = ffi.new("fmi2ValueReference[]", list(value_references)) if self.n else ffi.NULL
        # a double[] over the slice (the numpy view keeps the array alive; iterable for finite checks)
        self.values = ffi.from_buffer("double[]", values[lo:self.hi]) if self.n else ffi.NULL


class Fmi2Instance:
    """One FMU instance: its cffi functions, component pointer and state (initialized, fatal).

    Every FMI call on the instance is one of its methods, and every status goes through `raise_for`.
    """

    def __init__(self, name: str, info: FmuInfo, unzip_dir: str):
        self.name = name
        self.name_bytes = name.encode("utf-8")
        self.info = info
        self.unzip_dir = unzip_dir
        lib = _library(info, unzip_dir)
        self.functions = {fn: self._function(lib, fn) for fn in FUNCTIONS}
        self._set_real = self.functions["fmi2SetReal"]
        self._get_real = self.functions["fmi2GetReal"]
        self._do_step = self.functions["fmi2DoStep"]
        self.component = None
        self.initialized = False
        self.fatal = False

    def _function(self, lib, name: str):
        """The C function ``name`` of the library (a seam for tests that trace the calls)."""
        return getattr(lib, name)

    def calls_direct(self) -> bool:
        """Whether the instance's functions are the library's own C functions (no `_function` seam in
        between), so C code may call them in its place (`orchestrator.cosim.kernel`)."""
        return type(self)._function is _LIBRARY_FUNCTION

    def messages(self) -> tuple[str, ...]:
        return tuple(_log_messages.get(self.name_bytes, ()))

    def raise_for(self, function: str, status: int) -> None:
        """The one status check: raise `FmiCallError` for Discard/Error/Fatal (and illegal statuses)."""
        if status > _WARNING or status < _OK:
            if status >= 1 << 31:  # cffi reads the (non-negative) enum as unsigned: the FMU returned < 0
                status -= 1 << 32
            if status >= _FATAL:
                self.fatal = True
                global _fatal_count
                _fatal_count += 1
            raise FmiCallError([FmiFailure(self.name, function, int(status), self.messages())])

    def call(self, function: str, *args):
        """Call ``function(component, *args)`` and check its status (the functions off the hot loop)."""
        result = self.functions[function](self.component, *args)
        if result is not None:  # void functions (fmi2FreeInstance) return None
            self.raise_for(function, result)
        return result

    def instantiate(self, callbacks) -> None:
        """fmi2Instantiate as co-simulation, not visible, logging on; ``callbacks`` from `callback_functions`."""
        resources = pathlib.Path(self.unzip_dir, "resources").as_uri().encode("utf-8")
        component = self.functions["fmi2Instantiate"](
            self.name_bytes, _CO_SIMULATION, self.info.guid.encode("utf-8"), resources, callbacks, 0, 1)
        if component == ffi.NULL:
            raise FmiCallError([FmiFailure(self.name, "fmi2Instantiate", _ERROR, self.messages() or ("returned NULL",))])
        self.component = component

    def set_parameter(self, variable, value) -> None:
        """Set one start value through the fmi2Set* function of its type."""
        vr = ffi.new("fmi2ValueReference[1]", [variable.value_reference])
        if variable.type == "Real":
            self.call("fmi2SetReal", vr, 1, ffi.new("fmi2Real[1]", [float(value)]))
        elif variable.type in ("Integer", "Enumeration"):
            self.call("fmi2SetInteger", vr, 1, ffi.new("fmi2Integer[1]", [int(value)]))
        elif variable.type == "Boolean":
            self.call("fmi2SetBoolean", vr, 1, ffi.new("fmi2Boolean[1]", [1 if value else 0]))
        else:
            text = ffi.new("char[]", str(value).encode("utf-8"))
            self.call("fmi2SetString", vr, 1, ffi.new("fmi2String[1]", [text]))

    # -- the hot loop: pre-allocated buffers, one C call and one comparison each

    def bound_set_real(self, buffer: RealBuffer) -> Callable[[], int]:
        """fmi2SetReal of the buffer as a call without arguments that returns the status (a
        ``functools.partial`` of the C function: no Python frame). A non-zero status goes to `raise_for`."""
        return functools.partial(self._set_real, self.component, buffer.vr, buffer.n, buffer.values)

    def bound_get_real(self, buffer: RealBuffer) -> Callable[[], int]:
        """fmi2GetReal into the buffer, as `bound_set_real`."""
        return functools.partial(self._get_real, self.component, buffer.vr, buffer.n, buffer.values)

    def bound_do_step(self) -> Callable[[float, float, int], int]:
        """fmi2DoStep as ``step(t, h, 1) -> status``, as `bound_set_real`."""
        return functools.partial(self._do_step, self.component)

    def release(self) -> None:
        """fmi2Terminate (when initialized) and fmi2FreeInstance, except after fmi2Fatal.

        FMI 2.0: after fmi2Fatal no function may be called on the instance, not even fmi2FreeInstance
        (pythonfmu then corrupts the interpreter's heap); it is leaked. The instance is freed even when
        fmi2Terminate fails (whose `FmiCallError` is raised after the free).
        """
        if self.component is None:
            return
        if self.fatal:
            self.component = None
            return
        failure = None
        if self.initialized:
            try:
                self.call("fmi2Terminate")
            except FmiCallError as exc:
                failure = exc
        self.call("fmi2FreeInstance")  # void: nothing to check
        self.component = None
        if failure is not None:
            raise failure


_LIBRARY_FUNCTION = Fmi2Instance._function
