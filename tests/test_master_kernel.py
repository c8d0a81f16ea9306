"""The sampled loop's C kernel (orchestrator.cosim.kernel): the Python loop's numbers and errors, bit for bit."""
from __future__ import annotations

from pathlib import Path

import pytest
from toy_fmus import build_c_toy, build_toy_gain, build_toy_plant, have_c_compiler, isolated_fmu_cache

from orchestrator.cosim import algorithms, kernel
from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig, SaturationConfig
from orchestrator.cosim.master import FmiCallError, NonFiniteValueError, simulate

pytestmark = pytest.mark.skipif(not have_c_compiler(), reason="the kernel is compiled with the system C compiler")

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    return {"plant": str(build_toy_plant(out, "K")), "gain": str(build_toy_gain(out, "K")), "c": str(build_c_toy(out))}


def loop(fmus, plant_params=None, block=None, stop=0.3, h=0.01, references=(), output_interval=1, plant="plant",
         algorithm="sampled"):
    """u = g (r - y) around x+ = a x + b u (ctrl has direct feedthrough)."""
    return RunConfig(
        run_id="kernel-loop", algorithm=algorithm, start_time=0.0, stop_time=stop, step_size=h,
        fmus=(FmuInstance("ctrl", fmus["gain"], {"g": 0.5, "r": 1.0}),
              FmuInstance("plant", fmus[plant], {"a": 0.9, "b": 0.2, "x0": 0.3, **(plant_params or {})})),
        connections=(Connection(("plant", "y"), ("ctrl", "y")), Connection(("ctrl", "u"), ("plant", "u"), block)),
        references=tuple(references), order=("ctrl", "plant"), output_interval=output_interval,
    )


def _use_kernel(monkeypatch, use: bool) -> None:
    for algorithm in (algorithms.Sampled, algorithms.GaussSeidel):
        monkeypatch.setattr(algorithm, "use_kernel", use)


def both(config, monkeypatch):
    """The run through the Python loop and through the kernel (which must have been used)."""
    _use_kernel(monkeypatch, False)
    python = simulate(config)
    used = []
    for name in ("run_sampled", "run_gauss_seidel"):
        original = getattr(kernel, name)
        monkeypatch.setattr(kernel, name, lambda run, *segment, original=original: used.append(original(run, *segment)) or used[-1])
    _use_kernel(monkeypatch, True)
    compiled = simulate(config)
    return python, compiled, used


def assert_same(python, compiled):
    assert python.time.tobytes() == compiled.time.tobytes()
    assert list(python.signals) == list(compiled.signals)
    for name in python.signals:
        assert python.signals[name].tobytes() == compiled.signals[name].tobytes(), name


def test_the_kernel_is_built_when_a_compiler_is_there():
    assert kernel.kernel_problem() is None and kernel.kernel_library() is not None


@pytest.mark.parametrize("algorithm", ["sampled", "gauss-seidel"])
@pytest.mark.parametrize("case", ["plain", "saturated", "references", "interval", "c-plant"])
def test_kernel_results_are_the_python_loop_s_bit_for_bit(fmus, monkeypatch, case, algorithm):
    config = {
        "plain": lambda: loop(fmus, algorithm=algorithm),
        "saturated": lambda: loop(fmus, block=SaturationConfig(-0.1, 0.05), algorithm=algorithm),
        "references": lambda: loop(fmus, references=(ReferenceConfig(("ctrl", "r"), "sine", {"amplitude": 0.7, "frequency_hz": 3.0}),),
                                   algorithm=algorithm),
        "interval": lambda: loop(fmus, output_interval=3, stop=0.3, algorithm=algorithm),
        "c-plant": lambda: loop(fmus, plant="c", algorithm=algorithm),
    }[case]()
    python, compiled, used = both(config, monkeypatch)
    assert used == [True]
    assert_same(python, compiled)


def test_the_paper_loop_on_the_native_fmus_is_bit_identical(monkeypatch):
    from orchestrator.sweep.pipeline import prepare

    if not (ROOT / "fmus" / "DiamondRobot.fmu").is_file() or not (ROOT / "fmus" / "MuReduced.fmu").is_file():
        pytest.skip("the native FMUs are not built (eyecosim build)")
    runs = [r for r in prepare(ROOT / "scenarios" / "paper.toml").runs
            if r.labels.get("controller") in ("MuReduced", "PID") and r.labels.get("saturation") == "1.5"][:4]
    for run in runs:
        python, compiled, used = both(run, monkeypatch)
        assert used[-1] is True
        assert_same(python, compiled)


@pytest.mark.parametrize("params, error, match", [
    ({"nan_time": 0.05}, NonFiniteValueError, r"plant\.y = nan at t = 0\.06 s"),
    ({"discard_time": 0.1}, FmiCallError, r"at t = 0\.1 s .*'plant': fmi2DoStep returned Discard; FMU log: .*cannot step"),
    ({"fail_time": 0.1}, FmiCallError, r"'plant': fmi2DoStep returned Fatal; FMU log: .*left its workspace"),
])
@pytest.mark.parametrize("algorithm", ["sampled", "gauss-seidel"])
def test_kernel_failures_are_the_python_loop_s_errors(fmus, monkeypatch, params, error, match, algorithm):
    messages = []
    for use in (False, True):
        _use_kernel(monkeypatch, use)
        with pytest.raises(error, match=match) as info:
            simulate(loop(fmus, plant_params=params, algorithm=algorithm))
        messages.append(str(info.value))
    assert messages[0] == messages[1]


@pytest.mark.parametrize("algorithm", ["sampled", "gauss-seidel"])
def test_several_failures_in_one_step_are_one_error_in_the_kernel_too(fmus, monkeypatch, algorithm):
    config = RunConfig(
        run_id="two", algorithm=algorithm, start_time=0.0, stop_time=1.0, step_size=0.1,
        fmus=(FmuInstance("left", fmus["c"], {"fail_time": 0.5}),
              FmuInstance("right", fmus["c"], {"fail_time": 0.5, "fail_status": 2.0})),
        connections=(Connection(("left", "y"), ("right", "u")),), references=(),
    )
    errors = []
    for use in (False, True):
        _use_kernel(monkeypatch, use)
        with pytest.raises(FmiCallError, match=r"2 FMU call\(s\) failed at t = 0\.5 s \('left', 'right'\)") as info:
            simulate(config)
        errors.append((str(info.value), [(f.instance, f.status) for f in info.value.failures]))
    assert errors[0] == errors[1] and errors[1][1] == [("left", 3), ("right", 2)]


def test_a_rate_limit_or_an_observer_runs_the_python_loop(fmus, monkeypatch):
    calls = []
    monkeypatch.setattr(kernel, "run_sampled", lambda run, *segment, original=kernel.run_sampled: calls.append(original(run, *segment)) or calls[-1])
    monkeypatch.setattr(kernel, "run_gauss_seidel", lambda run, *segment, original=kernel.run_gauss_seidel: calls.append(original(run, *segment)) or calls[-1])
    simulate(loop(fmus, block=SaturationConfig(-1.0, 1.0, rate_limit=2.0)))

    class Watcher:
        def start(self, view, n_rows): pass
        def outputs_at(self, row, view): pass
        def inputs_at(self, row, view): pass
        def finish(self): pass
    simulate(loop(fmus), observers=[Watcher()])
    assert calls == [False, False]


def test_the_environment_switch_turns_the_kernel_off(monkeypatch):
    monkeypatch.setenv(kernel.KERNEL_ENV, "python")
    assert kernel.kernel_library() is None and kernel.kernel_problem() == f"{kernel.KERNEL_ENV}=python"


def test_the_kernel_refuses_unusable_arguments_before_any_call():
    """Every pointer, length and index from Python is checked first (EC_STOP_INVALID names what)."""
    from orchestrator.cosim.fmi2_cffi import ffi

    library = kernel.kernel_library()
    values = ffi.new("double[]", 4)
    rows = ffi.new("double[]", 4 * 3)
    stop, failed = ffi.new("ec_stop *"), ffi.new("int[]", 2)

    def run(instance, n_rows=3, n_steps=2, interval=1, k_begin=0):
        entries = ffi.new("ec_instance[]", 1)
        entries[0] = instance
        library.ec_run_sampled(entries, 1, values, 4, 0.0, 0.1, k_begin, n_steps, interval, rows, rows, n_rows,
                               failed, stop)
        return stop.what, stop.status

    assert run({"component": ffi.NULL}) == (7, 3)  # no component / functions
    assert run({"component": ffi.NULL}, k_begin=3) == (7, 1)  # a first step past the last
    assert run({"component": ffi.NULL}, k_begin=-1) == (7, 1)
    # never called: each case below is refused before the first FMI call
    fine = {"component": ffi.cast("void *", 1), "set_real": ffi.cast("ec_set_real", 1),
            "get_real": ffi.cast("ec_get_real", 1), "do_step": ffi.cast("ec_do_step", 1)}
    vr, targets, table = ffi.new("unsigned int[]", 2), ffi.new("long[]", [0]), ffi.new("double[]", 1)
    tables, copies = ffi.new("double *[]", [table]), ffi.new("long[]", [0, 4])  # kept alive: the C reads them
    assert run({**fine, "n_in": 2, "in_vr": vr, "in_values": values + 3}) == (7, 4)  # values[3:5]: past the 4
    assert run({**fine, "n_copies": 1, "copies": copies}) == (7, 5)  # index 4 of 4 values
    assert run({**fine, "n_references": 1, "reference_targets": targets, "reference_tables": tables,
                "reference_length": 1}) == (7, 6)  # 1 entry for 2 steps
    assert run(fine, n_rows=2) == (7, 2)  # 3 rows needed
    assert run(fine, interval=0) == (7, 1)
