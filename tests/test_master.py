"""The co-simulation master (orchestrator.cosim.master): grid, algorithms by closed form, blocks, failures."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from toy_fmus import build_c_toy, build_toy_gain, build_toy_plant, have_c_compiler, isolated_fmu_cache

from orchestrator.cosim import fmi2_cffi, master
from orchestrator.cosim.blocks import BlockError, SaturationBlock, ValueView
from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig, SaturationConfig
from orchestrator.cosim.master import (
    FmiCallError,
    NonFiniteValueError,
    RunConfigError,
    run_safely,
    simulate,
    time_grid,
)

A, B, G, R, X0 = 0.9, 0.2, 0.5, 1.0, 0.3


_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    built = {"plant": str(build_toy_plant(out, "M")), "gain": str(build_toy_gain(out, "M"))}
    if have_c_compiler():
        built["c"] = str(build_c_toy(out))
    return built


def loop(fmus, algorithm="gauss-seidel", plant_params=None, block=None, stop=0.2, h=0.01, t0=0.0,
         record=(), references=(), gain_params=None, plant_fmu="plant", output_interval=1):
    """Controller u = g (r - y) around the plant x+ = a x + b u, stepped controller first."""
    plant = {"a": A, "b": B, "x0": X0, **(plant_params or {})}
    gain = {"g": G, "r": R, **(gain_params or {})}
    return RunConfig(
        run_id=f"loop-{algorithm}",
        fmus=(FmuInstance("ctrl", fmus["gain"], gain), FmuInstance("plant", fmus[plant_fmu], plant)),
        connections=(Connection(("plant", "y"), ("ctrl", "y")), Connection(("ctrl", "u"), ("plant", "u"), block)),
        references=tuple(references), start_time=t0, stop_time=stop, step_size=h, algorithm=algorithm,
        record=tuple(record), order=("ctrl", "plant"), labels={"case": "loop"}, output_interval=output_interval,
    )


# ---- time grid ------------------------------------------------------------------------------------

def test_time_grid_is_exact_integer_multiples(fmus):
    t0, h, n = 0.1, 0.1, 37
    result = simulate(loop(fmus, t0=t0, h=h, stop=t0 + n * h))
    assert len(result.time) == n + 1
    for k in range(n + 1):
        assert result.time[k] == t0 + k * h  # bit-exact, not approximately
    passed = result.signals["plant.last_time"][1:]  # what the master gave doStep as currentCommunicationPoint
    for k in range(n):
        assert passed[k] == t0 + k * h
    accumulated, sums = t0, []
    for _ in range(n):
        sums.append(accumulated)
        accumulated += h
    assert any(s != t0 + k * h for k, s in enumerate(sums))  # the grid would not survive accumulation


def test_output_interval_records_every_nth_point(fmus):
    for algorithm in ("gauss-seidel", "jacobi"):
        record = [("plant", "y"), ("ctrl", "u"), ("plant", "u"), ("ctrl", "y")]  # outputs and inputs
        full = simulate(loop(fmus, algorithm, stop=0.3, record=record, block=SaturationConfig(-0.1, 0.1, 4.0)))
        sparse = simulate(loop(fmus, algorithm, stop=0.3, output_interval=5, record=record, block=SaturationConfig(-0.1, 0.1, 4.0)))
        assert np.array_equal(sparse.time, full.time[::5])
        for name in full.signals:
            assert np.array_equal(sparse.signals[name], full.signals[name][::5]), (algorithm, name)


@pytest.mark.parametrize("start, stop, step, message", [
    (0.0, 1.0, 0.3, r"not an integer; stop_time 1\.0 is not on the grid"),
    (0.0, 1.0, 0.0, r"step_size 0\.0; expected > 0"),
    (1.0, 1.0, 0.1, r"stop_time 1\.0 must be > start_time 1\.0"),
    (0.0, math.inf, 0.1, r"expected finite numbers"),
])
def test_bad_time_grid(start, stop, step, message):
    with pytest.raises(RunConfigError, match=message):
        time_grid(start, stop, step)


# ---- algorithms by closed form ----------------------------------------------------------------------

def test_gauss_seidel_matches_the_closed_form_without_delay(fmus):
    """Controller first, plant reads its fresh output: y_{k+1} = (a - b g) y_k + b g r, a geometric sequence."""
    result = simulate(loop(fmus, "gauss-seidel", stop=0.4, h=0.01))
    k = np.arange(len(result.time))
    pole = A - B * G
    y_star = B * G * R / (1 - pole)
    np.testing.assert_allclose(result.signals["plant.y"], y_star + pole ** k * (X0 - y_star), rtol=1e-12, atol=1e-15)
    y = result.signals["plant.y"]
    np.testing.assert_allclose(result.signals["ctrl.u"][1:], G * (R - y[:-1]), rtol=1e-14)


def test_jacobi_has_the_one_step_delay_of_the_recursion(fmus):
    """Both read the previous point: y_{k+1} = a y_k + b u_k, u_{k+1} = g (r - y_k), u_0 = initial output 0."""
    n = 40
    result = simulate(loop(fmus, "jacobi", stop=n * 0.01, h=0.01))
    y, u = [X0], [0.0]
    for _ in range(n):
        y_next, u_next = A * y[-1] + B * u[-1], G * (R - y[-1])
        y.append(y_next)
        u.append(u_next)
    np.testing.assert_allclose(result.signals["plant.y"], y, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(result.signals["ctrl.u"], u, rtol=1e-14, atol=1e-16)
    gauss_seidel = simulate(loop(fmus, "gauss-seidel", stop=n * 0.01, h=0.01))
    assert result.signals["plant.y"][1] == A * X0  # the controller's first command is not seen yet
    assert gauss_seidel.signals["plant.y"][1] == pytest.approx(A * X0 + B * G * (R - X0), rel=1e-14)


def test_reruns_are_bit_identical(fmus):
    first = simulate(loop(fmus, "gauss-seidel", block=SaturationConfig(-0.2, 0.2, 5.0)))
    second = simulate(loop(fmus, "gauss-seidel", block=SaturationConfig(-0.2, 0.2, 5.0)))
    assert first.time.tobytes() == second.time.tobytes()
    assert first.signals.keys() == second.signals.keys()
    for name in first.signals:
        assert first.signals[name].tobytes() == second.signals[name].tobytes()


def test_recording_default_is_every_output_with_units(fmus):
    result = simulate(loop(fmus))
    assert list(result.signals) == ["ctrl.u", "plant.y", "plant.last_time"]
    assert result.units == {"ctrl.u": "rad", "plant.y": "rad", "plant.last_time": "s"}
    assert result.status == "ok" and result.labels == {"case": "loop"}
    assert 0 < result.fmu_time_s < result.wall_time_s


# ---- blocks ---------------------------------------------------------------------------------------------

def test_saturation_on_a_connection_clamps_what_reaches_the_input(fmus):
    lower, upper = -0.05, 0.05
    result = simulate(loop(fmus, block=SaturationConfig(lower, upper), record=[("ctrl", "u"), ("plant", "u"), ("plant", "y")]))
    commanded, applied = result.signals["ctrl.u"], result.signals["plant.u"]
    # Gauss-Seidel: the plant's input over [t_k, t_k+1) is the controller output just computed (row k+1)
    np.testing.assert_array_equal(applied[:-1], np.clip(commanded[1:], lower, upper))
    assert applied.max() == upper and commanded.max() > upper  # the limit was active
    y = result.signals["plant.y"]
    np.testing.assert_allclose(y[1:], A * y[:-1] + B * applied[:-1], rtol=1e-14)  # the plant got the clamped value


def test_rate_limit_on_a_connection_bounds_the_change_per_step(fmus):
    rate, h = 2.0, 0.01
    result = simulate(loop(fmus, block=SaturationConfig(-1.0, 1.0, rate), h=h, record=[("ctrl", "u"), ("plant", "u")]))
    applied = result.signals["plant.u"]
    assert np.all(np.abs(np.diff(applied)) <= rate * h * (1 + 1e-12))
    assert np.isclose(np.abs(np.diff(applied)).max(), rate * h)  # and it was reached


def test_rate_limiter_ramps_a_step_at_the_rate():
    values = []
    block = SaturationBlock(-10.0, 10.0, rate_limit=10.0)
    block.attach(values.append, 0.01)
    block.apply(0, 0.0)
    block.apply(0, 0.0)  # the same index twice gives the same output and does not advance
    for k in range(1, 15):
        block.apply(k, 1.0)
    assert values[0] == values[1] == 0.0
    np.testing.assert_allclose(values[2:], [min(0.1 * k, 1.0) for k in range(1, 15)], rtol=1e-12)


@pytest.mark.parametrize("lower, upper, rate, message", [
    (1.0, -1.0, None, r"lower 1\.0 must be <= upper -1\.0"),
    (-1.0, 1.0, 0.0, r"rate_limit 0\.0; expected a positive number"),
    (math.nan, 1.0, None, r"lower nan must be <= upper 1\.0"),
])
def test_bad_block_settings(lower, upper, rate, message):
    with pytest.raises(BlockError, match=message):
        SaturationBlock(lower, upper, rate)


def test_observers_get_a_read_only_view():
    values = np.array([1.0, 2.0])
    view = ValueView(["a.x", "b.y"], ["rad", ""], values)
    with pytest.raises(ValueError, match="read-only"):
        view.values[0] = 3.0
    values[1] = 5.0
    assert view.value("b.y") == 5.0  # it sees the master's current values


def test_references_are_evaluated_on_the_grid(fmus):
    step = ReferenceConfig(("ctrl", "r"), "step", {"amplitude": 1.0, "time": 0.05})
    result = simulate(loop(fmus, references=[step], gain_params={"r": 0.0}, record=[("ctrl", "r"), ("plant", "y")]))
    from orchestrator.cosim.signals import make_signal

    expected = [make_signal(step)(t) for t in result.time]
    np.testing.assert_array_equal(result.signals["ctrl.r"], expected)
    assert result.signals["ctrl.r"][0] == 0.0 and result.signals["ctrl.r"][-1] == 1.0


# ---- failures --------------------------------------------------------------------------------------------

def test_nan_output_stops_the_run_naming_variable_and_time(fmus):
    with pytest.raises(NonFiniteValueError, match=r"plant\.y = nan at t = 0\.06 s"):
        simulate(loop(fmus, plant_params={"nan_time": 0.05}))
    failed = run_safely(loop(fmus, plant_params={"nan_time": 0.05}))
    assert failed.status == "failed" and failed.time is None and failed.signals == {}
    assert "plant.y = nan at t = 0.06 s" in failed.error and "loop-gauss-seidel" in failed.error


def test_discard_stops_the_run_with_the_fmu_log(fmus):
    with pytest.raises(FmiCallError, match=r"at t = 0\.1 s .*'plant': fmi2DoStep returned Discard; FMU log: .*cannot step at t=0\.1"):
        simulate(loop(fmus, plant_params={"discard_time": 0.1}))


def test_python_exception_in_a_slave_is_fatal_and_carries_its_log(fmus):
    with pytest.raises(FmiCallError, match=r"'plant': fmi2DoStep returned Fatal; FMU log: .*plant left its workspace at t=0\.1"):
        simulate(loop(fmus, plant_params={"fail_time": 0.1}))


needs_gcc = pytest.mark.skipif(not have_c_compiler(), reason="the C fixture FMU needs gcc")


@needs_gcc
def test_error_status_stops_the_run_with_the_fmu_log(fmus):
    with pytest.raises(FmiCallError, match=r"'plant': fmi2DoStep returned Error; FMU log: \[Error\] ctoy: joint limit hit at t=0\.1"):
        simulate(loop(fmus, plant_fmu="c", plant_params={"fail_time": 0.1, "fail_status": 3.0}))


@needs_gcc
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_several_failures_in_one_step_are_one_error_naming_all(fmus, algorithm):
    config = RunConfig(
        run_id="two", algorithm=algorithm, start_time=0.0, stop_time=1.0, step_size=0.1,
        fmus=(FmuInstance("left", fmus["c"], {"fail_time": 0.5}), FmuInstance("right", fmus["c"], {"fail_time": 0.5, "fail_status": 2.0})),
        connections=(Connection(("left", "y"), ("right", "u")),), references=(),
    )
    with pytest.raises(FmiCallError, match=r"2 FMU call\(s\) failed at t = 0\.5 s \('left', 'right'\)") as info:
        simulate(config)
    assert [(f.instance, f.status) for f in info.value.failures] == [("left", 3), ("right", 2)]
    assert "left': fmi2DoStep returned Error" in str(info.value) and "right': fmi2DoStep returned Discard" in str(info.value)


def test_instances_are_terminated_and_freed_also_on_failure(fmus, monkeypatch):
    calls = []
    resolve = fmi2_cffi.Fmi2Instance._function

    def traced(instance, lib, function):
        c_function = resolve(instance, lib, function)

        def call(*args):
            calls.append((instance.name, function))
            return c_function(*args)
        return call

    monkeypatch.setattr(fmi2_cffi.Fmi2Instance, "_function", traced)  # every C function an instance calls
    run_safely(loop(fmus, plant_params={"nan_time": 0.05}))
    assert calls[-4:] == [("ctrl", "fmi2Terminate"), ("ctrl", "fmi2FreeInstance"),
                          ("plant", "fmi2Terminate"), ("plant", "fmi2FreeInstance")]
    assert sum(1 for _, f in calls if f == "fmi2Instantiate") == 2  # once per run, never per step
    calls.clear()
    fatal_before = master.fatal_count()
    run_safely(loop(fmus, plant_params={"fail_time": 0.05}))
    # FMI 2.0: no call at all on an instance after fmi2Fatal (freeing it crashes pythonfmu); the others are freed
    assert calls[-2:] == [("ctrl", "fmi2Terminate"), ("ctrl", "fmi2FreeInstance")]
    assert [c for c in calls if c[0] == "plant"][-1] == ("plant", "fmi2DoStep")  # the Fatal call was its last
    assert master.fatal_count() == fatal_before + 1


def _replace(config, **changes):
    from dataclasses import replace

    return replace(config, **changes)


BAD_CONFIGS = [
    ("algorithm", lambda c: _replace(c, algorithm="newton"), r"algorithm 'newton'; expected one of gauss-seidel, jacobi"),
    ("unknown instance", lambda c: _replace(c, connections=(Connection(("robot", "y"), ("ctrl", "y")),)),
     r"connection source names instance 'robot'; instances are: ctrl, plant"),
    ("unknown variable", lambda c: _replace(c, connections=(Connection(("plant", "phi"), ("ctrl", "y")),)),
     r"FMU instance 'plant' \(ToyPlantM\.fmu\) has no variable 'phi'; its inputs: u; outputs: y, last_time"),
    ("output to output", lambda c: _replace(c, connections=(Connection(("plant", "y"), ("ctrl", "u")),)),
     r"connection plant\.y -> ctrl\.u: target has causality 'output'; expected input"),
    ("driven twice", lambda c: _replace(c, references=(ReferenceConfig(("plant", "u"), "constant", {"value": 1.0}),)),
     r"input 'plant\.u' is driven twice"),
    ("parameter type", lambda c: _replace(c, fmus=(FmuInstance("ctrl", c.fmus[0].path, {"g": "big"}), c.fmus[1])),
     r"parameter 'ctrl\.g' is Real; got str 'big'"),
    ("parameter causality", lambda c: _replace(c, fmus=(FmuInstance("ctrl", c.fmus[0].path, {"u": 1.0}), c.fmus[1])),
     r"parameter 'ctrl\.u' has causality 'output'"),
    ("order", lambda c: _replace(c, order=("ctrl",)), r"order \['ctrl'\] must list every FMU instance exactly once"),
    ("output interval", lambda c: _replace(c, output_interval=0), r"output_interval 0; expected an integer >= 1"),
    ("bad block", lambda c: _replace(c, connections=(Connection(("ctrl", "u"), ("plant", "u"), SaturationConfig(1.0, 0.0)),)),
     r"connection ctrl\.u -> plant\.u: saturation block: lower 1\.0 must be <= upper 0\.0"),
]


@pytest.mark.parametrize("case, change, message", BAD_CONFIGS, ids=[row[0] for row in BAD_CONFIGS])
def test_bad_run_config_names_the_culprit(fmus, case, change, message):
    config = change(loop(fmus))
    with pytest.raises(RunConfigError, match=message):
        simulate(config)
    failed = run_safely(config)
    assert failed.status == "failed" and "RunConfigError" in failed.error


def test_non_finite_reference_is_named_before_the_run(fmus, monkeypatch):
    from orchestrator.cosim import signals

    monkeypatch.setattr(signals, "make_signal", lambda ref: (lambda t: np.where(np.asarray(t) >= 0.05, np.inf, 0.0)))
    step = ReferenceConfig(("ctrl", "r"), "step", {"amplitude": 1.0})
    with pytest.raises(NonFiniteValueError, match=r"reference 'step' -> ctrl\.r = inf at t = 0\.05 s"):
        simulate(loop(fmus, references=[step], gain_params={"r": 0.0}))


ROBOT = Path(__file__).resolve().parent.parent / "fmus" / "DiamondRobot.fmu"


@pytest.mark.skipif(not ROBOT.is_file(), reason="fmus/DiamondRobot.fmu is not built (eyecosim build)")
def test_the_real_plant_leaving_its_workspace_fails_the_run_naming_fmu_and_time():
    """Open loop, setpoint mode: gamma0 = 50 deg plus a 0.8 rad command heads past the 90 deg singularity."""
    config = RunConfig(
        run_id="leave", fmus=(FmuInstance("plant", str(ROBOT), {"input_mode": 0}),), connections=(),
        references=(ReferenceConfig(("plant", "u2"), "step", {"amplitude": 0.8, "time": 0.1}),),
        start_time=0.0, stop_time=2.0, step_size=0.001, record=(("plant", "gamma"),))
    with pytest.raises(FmiCallError, match=r"'plant': fmi2DoStep returned Discard; FMU log: .*DiamondRobot.*step from t = ") as info:
        simulate(config)
    assert 0.1 < info.value.time < 2.0  # it got going, then left
    result = run_safely(config)
    assert result.status == "failed" and f"at t = {info.value.time!r} s" in result.error


def test_the_last_log_messages_are_kept_when_an_fmu_logs_a_lot(fmus, monkeypatch):
    """The error an FMU logs last is the one that explains the failure; earlier chatter is dropped."""
    monkeypatch.setattr(fmi2_cffi, "_MAX_LOG_MESSAGES", 3)
    fmi2_cffi.clear_log()
    for i in range(10):
        fmi2_cffi._collect_log(None, b"plant", 1, b"logAll", f"chatter {i}".encode())
    fmi2_cffi._collect_log(None, b"plant", 3, b"logStatusError", b"the real reason")
    assert list(fmi2_cffi._log_messages[b"plant"]) == ["[Warning] chatter 8", "[Warning] chatter 9", "[Error] the real reason"]


def test_fmu_logs_still_arrive_after_fmpy_simulate_fmu_took_over_its_logger_proxy(fmus):
    """fmpy.simulate_fmu(logger=...) points FMPy's process-wide C logger proxy at a callback of its
    own, freed afterwards; without re-pointing it our FMUs' messages would go there (or crash)."""
    import fmpy

    simulate(loop(fmus))  # our callbacks exist
    seen = []
    fmpy.simulate_fmu(fmus["plant"], stop_time=0.01, output_interval=0.01, validate=False,
                      logger=lambda *args: seen.append(args))
    import gc

    gc.collect()  # FMPy's callback object is gone now
    with pytest.raises(FmiCallError, match=r"FMU log: .*cannot step at t=0\.1"):
        simulate(loop(fmus, plant_params={"discard_time": 0.1}))
    assert seen == []  # and none went to FMPy's logger


def test_an_observer_sees_the_documented_lifecycle_and_the_recorded_values(fmus):
    class Watcher:
        def __init__(self):
            self.calls, self.y, self.u = [], {}, {}

        def start(self, view, n_rows):
            self.calls.append(("start", n_rows))

        def outputs_at(self, row, view):
            self.calls.append(("outputs", row))
            self.y[row] = view.value("plant.y")

        def inputs_at(self, row, view):
            self.calls.append(("inputs", row))
            self.u[row] = view.value("plant.u")
            with pytest.raises(ValueError, match="read-only"):
                view.values[0] = 0.0  # an observer cannot change the run

        def finish(self):
            self.calls.append(("finish", None))

    watcher = Watcher()
    result = simulate(loop(fmus, stop=0.05, h=0.01, record=[("plant", "y"), ("plant", "u")]), observers=[watcher])
    # Gauss-Seidel: start, outputs at t0, then per step k the inputs applied from t_k and the outputs at t_k+1
    expected = [("start", 6), ("outputs", 0)]
    for k in range(5):
        expected += [("inputs", k), ("outputs", k + 1)]
    assert watcher.calls == expected + [("inputs", 5), ("finish", None)]
    assert [watcher.y[r] for r in range(6)] == result.signals["plant.y"].tolist()
    assert [watcher.u[r] for r in range(6)] == result.signals["plant.u"].tolist()
