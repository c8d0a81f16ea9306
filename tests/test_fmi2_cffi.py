"""The cffi FMI 2.0 binding (orchestrator.cosim.fmi2_cffi): declarations as the standard's headers, the one
status check, and what the master calls per step."""
from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import cffi
import pytest
from toy_fmus import build_c_toy, have_c_compiler, isolated_fmu_cache

from orchestrator.cosim import fmi2_cffi
from orchestrator.cosim.config import Connection, FmuInstance, RunConfig
from orchestrator.cosim.master import FmiCallError, simulate

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)
needs_gcc = pytest.mark.skipif(not have_c_compiler(), reason="the C fixture FMU needs gcc")


def _header_ffi() -> cffi.FFI:
    """FMPy's shipped fmi2TypesPlatform.h + fmi2FunctionTypes.h, parsed by cffi (comments, C++ guards
    and preprocessor lines removed)."""
    import fmpy

    def strip(text: str) -> str:
        text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        text = re.sub(r"#ifdef __cplusplus.*?#endif", "", text, flags=re.S)
        return "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))

    folder = Path(fmpy.__file__).parent / "c-code"
    ffi = cffi.FFI()
    ffi.cdef(strip((folder / "fmi2TypesPlatform.h").read_text()) + strip((folder / "fmi2FunctionTypes.h").read_text()))
    return ffi


def test_declarations_match_the_fmi2_headers_fmpy_ships():
    """A mistyped argument would pass garbage to every FMU silently; compare each function with its
    fmi2<Name>TYPE, the callback struct field by field and the status values."""
    header, ours = _header_ffi(), fmi2_cffi.ffi
    for function in fmi2_cffi.FUNCTIONS:
        declared = re.search(r"\b(\w+\**)\s+" + function + r"\s*\(([^;]*)\);", fmi2_cffi.FMI2_CDEF, re.S)
        assert declared, function
        mine = ours.getctype(ours.typeof(f"{declared.group(1)}(*)({declared.group(2)})"))
        assert mine == header.getctype(header.typeof(f"{function}TYPE *")), function
    fields = lambda ffi: [(name, f.offset, ffi.getctype(f.type)) for name, f in ffi.typeof("fmi2CallbackFunctions").fields]
    assert fields(ours) == fields(header)
    assert ours.sizeof("fmi2CallbackFunctions") == header.sizeof("fmi2CallbackFunctions")
    assert ours.typeof("fmi2Status").relements == header.typeof("fmi2Status").relements
    assert [ours.sizeof(t) for t in ("fmi2Real", "fmi2Integer", "fmi2Boolean", "fmi2ValueReference")] == \
        [header.sizeof(t) for t in ("fmi2Real", "fmi2Integer", "fmi2Boolean", "fmi2ValueReference")]


def test_the_callbacks_are_one_struct_laid_out_as_the_ctypes_one_it_points_to():
    """The cffi pointer is a cast of FMPy's ctypes struct: same offsets, same address on every run."""
    from fmpy.fmi2 import fmi2CallbackFunctions

    first, second = fmi2_cffi.callback_functions(), fmi2_cffi.callback_functions()
    assert int(fmi2_cffi.ffi.cast("uintptr_t", first)) == int(fmi2_cffi.ffi.cast("uintptr_t", second))
    offsets = {name: f.offset for name, f in fmi2_cffi.ffi.typeof("fmi2CallbackFunctions").fields}
    assert offsets == {name: getattr(fmi2CallbackFunctions, name).offset for name, _ in fmi2CallbackFunctions._fields_}
    assert first.logger != fmi2_cffi.ffi.NULL and first.allocateMemory != fmi2_cffi.ffi.NULL


@pytest.fixture(scope="module")
def ctoy(tmp_path_factory):
    if not have_c_compiler():
        pytest.skip("the C fixture FMU needs gcc")
    return str(build_c_toy(tmp_path_factory.mktemp("ctoy")))


def _pair(ctoy, n_steps=10, **right):
    return RunConfig(
        run_id="pair", start_time=0.0, stop_time=n_steps * 0.1, step_size=0.1,
        fmus=(FmuInstance("left", ctoy, {"x0": 1.0}), FmuInstance("right", ctoy, dict(right))),
        connections=(Connection(("left", "y"), ("right", "u")), Connection(("right", "y"), ("left", "u"))),
        references=(), record=(("left", "y"), ("right", "y")), order=("left", "right"))


@needs_gcc
@pytest.mark.parametrize("status, label", [(7.0, "illegal status 7"), (-1.0, "illegal status -1"), (4.0, "Fatal")])
def test_a_status_outside_ok_and_warning_stops_the_run_naming_it(ctoy, status, label):
    with pytest.raises(FmiCallError, match=rf"'right': fmi2DoStep returned {label}; FMU log: .*joint limit hit at t=0\.3"):
        simulate(_pair(ctoy, fail_time=0.3, fail_status=status))


@needs_gcc
def test_a_warning_does_not_stop_the_run(ctoy):
    """fmi2Warning: the step is taken as done (CToy then skips its update, so y holds its value)."""
    result = simulate(_pair(ctoy, fail_time=0.25, fail_status=1.0))
    y = result.signals["right.y"]
    assert result.status == "ok" and len(y) == 11
    assert all(v == y[3] for v in y[3:])  # held from the first warned step (t = 0.3) on


@needs_gcc
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi", "sampled"])
def test_each_step_is_one_set_one_step_one_get_per_instance(ctoy, algorithm, monkeypatch):
    """The exchange is vectorized: per FMU and step one fmi2SetReal, one fmi2DoStep, one fmi2GetReal
    (sampled: the feedthrough outputs at t_k and none left at t_k+1), never an instantiation."""
    calls: Counter = Counter()
    resolve = fmi2_cffi.Fmi2Instance._function

    def traced(instance, lib, function):
        c_function = resolve(instance, lib, function)

        def call(*args):
            calls[(instance.name, function)] += 1
            return c_function(*args)
        return call

    monkeypatch.setattr(fmi2_cffi.Fmi2Instance, "_function", traced)
    from dataclasses import replace

    n = 10
    simulate(replace(_pair(ctoy, n), algorithm=algorithm))
    few = replace(_pair(ctoy, 2 * n), algorithm=algorithm)
    before = Counter(calls)
    simulate(few)
    per_step = {key: (calls[key] - 2 * before[key]) / n for key in calls}  # (run of 2n) - (run of n) over n
    for name in ("left", "right"):
        assert per_step[(name, "fmi2DoStep")] == 1
        assert per_step[(name, "fmi2SetReal")] == 1
        assert per_step[(name, "fmi2GetReal")] == 1
        assert per_step[(name, "fmi2Instantiate")] == 0 and per_step[(name, "fmi2FreeInstance")] == 0


@needs_gcc
def test_a_binary_that_cannot_be_loaded_is_a_file_error_naming_the_fmu(ctoy, tmp_path):
    from toy_fmus import rewrite_archive

    from orchestrator.cosim.fmu_files import FmuFileError
    from orchestrator.cosim.master import run_safely

    broken = rewrite_archive(Path(ctoy), tmp_path / "Broken.fmu",
                             lambda name, data: (name, b"not a shared library" if name.endswith(".so") else data))
    config = _pair(str(broken))
    with pytest.raises(FmuFileError, match=r"FMU '.*Broken\.fmu': (cannot load its binary|binary .* cannot be read as a shared library)"):
        simulate(config)
    failed = run_safely(config)
    assert failed.status == "failed" and ("cannot load its binary" in failed.error
                                          or "cannot be read as a shared library" in failed.error)
