"""Controller FMUs (LTI, PID) and Saturation.fmu, built from small hand-made specs.

References are independent of our runtime: scipy's ZOH discretization (`cont2discrete`), an ODE
solve of the continuous system between samples, and closed forms (DC gain, clamps).
"""
from __future__ import annotations

import json
import math
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmu_harness import ECOS_CSV_RESOLUTION, FmuRunner, instantiate, run_ecos, run_fmpy
from scipy import signal
from scipy.integrate import solve_ivp
from tolerances import EPS, SAFETY, recursion_bound, zoh_bounds

from controller_fmu.fmu_build import build_controller_fmu, build_saturation_fmu
from fmibuild import FmuBuildError, check_fmu

LTI_CHANNELS = [
    {"name": "phi", "A": [[-2.0, 1.0], [0.0, -3.0]], "B": [[0.0], [1.0]], "C": [[1.0, 0.5]],
     "D": [[0.2]]},
    {"name": "gamma", "A": [[-1.0]], "B": [[1.0]], "C": [[2.0]], "D": [[0.0]]},
]
LTI_B_CHANNELS = [
    {"name": "phi", "A": [[-5.0]], "B": [[1.0]], "C": [[4.0]], "D": [[0.0]]},
    {"name": "gamma", "A": [], "B": [], "C": [], "D": [[1.5]]},
]
PID_GAINS = [dict(kp=2.0, ki=1.0, kd=0.1, tf=0.01), dict(kp=1.0, ki=0.0, kd=0.0, tf=1.0)]
PID_LIMITS = (-0.5, 0.5)


def _spec(name: str, channels, kind: str = "lti") -> dict:
    return {"format": "eyecosim-controller", "format_version": 1, "name": name, "kind": kind,
            "method": "hand-made test controller", "preset": "test", "channels": channels,
            "design": {"note": "test", "order": sum(len(c["A"]) for c in channels)},
            "package_version": "0.1.0", "created": "2026-12-13T06:00:00Z"}


def _pid_channels() -> list[dict]:
    """PID channels with A, B, C, D = the parallel form x_i' = e, x_f' = (e − x_f)/tf."""
    channels = []
    for name, gains in zip(("phi", "gamma"), PID_GAINS, strict=False):
        kp, ki, kd, tf = gains["kp"], gains["ki"], gains["kd"], gains["tf"]
        poles, b, c = [], [], []
        if ki:
            poles, b, c = poles + [0.0], b + [[1.0]], c + [ki]
        if kd:
            poles, b, c = poles + [-1.0 / tf], b + [[1.0 / tf]], c + [-kd / tf]
        a = [[p if i == j else 0.0 for j, _ in enumerate(poles)] for i, p in enumerate(poles)]
        channel = {"name": name, "A": a, "B": b, "C": [c] if c else [], "D": [[kp + kd / tf]],
                   **gains}
        if name == "phi":
            channel.update(u_min=PID_LIMITS[0], u_max=PID_LIMITS[1])
        channels.append(channel)
    return channels


def _write(path: Path, data: dict) -> Path:
    path.write_text(json.dumps(data))
    return path


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("controller_fmus")
    specs = root / "specs"
    specs.mkdir()
    out = root / "fmus"
    return {
        "TestLti": build_controller_fmu(_write(specs / "TestLti.json", _spec("TestLti", LTI_CHANNELS)), out),
        "TestLtiB": build_controller_fmu(_write(specs / "b.json", _spec("TestLtiB", LTI_B_CHANNELS)), out),
        "TestPid": build_controller_fmu(_write(specs / "pid.json", _spec("TestPid", _pid_channels(), "pid")),
                                        out),
        "Saturation": build_saturation_fmu(out),
    }


def _zoh(channel: dict, h: float):
    a, b, c, d = (np.array(channel[k], dtype=float).reshape(s) for k, s in
                  zip("ABCD", _shapes(channel), strict=False))
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), h, method="zoh")
    return ad, bd, cd, dd


def _shapes(channel: dict):
    n = len(channel["A"])
    return (n, n), (n, 1), (1, n), (1, 1)


def _inputs(steps: int, seed: int) -> np.ndarray:
    """Piecewise-constant r1, r2, y1, y2 (columns) for `steps` steps."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(steps, 4))


def _run_controller(fmu: Path, inputs: np.ndarray, steps_h, parameters=None) -> np.ndarray:
    """u_k (columns u1, u2) read after setting the inputs at t_k, then stepped by h_k."""
    runner = FmuRunner(fmu, parameters=parameters)
    names = ("r1", "r2", "y1", "y2")
    vrs = [runner.refs[n] for n in names]
    out_vrs = [runner.refs["u1"], runner.refs["u2"]]
    outputs = np.empty((len(inputs), 2))
    t = 0.0
    try:
        for k, (row, h) in enumerate(zip(inputs, steps_h, strict=False)):
            runner.slave.setReal(vrs, list(row))
            outputs[k] = runner.slave.getReal(out_vrs)
            runner.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t = sum(steps_h[: k + 1])
    finally:
        runner.close()
    return outputs


def test_every_built_fmu_has_no_problem(fmus):
    for path in fmus.values():
        assert check_fmu(path) == []


def test_dependencies_follow_feedthrough(fmus):
    """u_i depends on r_i and y_i exactly where D_i ≠ 0."""
    from fmpy import read_model_description

    expected = {"TestLti": {"u1": {"r1", "y1"}, "u2": set()},
                "TestLtiB": {"u1": set(), "u2": {"r2", "y2"}},
                "TestPid": {"u1": {"r1", "y1"}, "u2": {"r2", "y2"}},
                "Saturation": {"out1": {"in1"}, "out2": {"in2"}}}
    for name, deps in expected.items():
        description = read_model_description(str(fmus[name]))
        found = {o.variable.name: {d.name for d in o.dependencies} for o in description.outputs}
        for output, inputs in deps.items():
            assert found[output] == inputs, (name, output)
        assert found["last_error"] == set()


@pytest.mark.parametrize("name, channels", [("TestLti", LTI_CHANNELS), ("TestLtiB", LTI_B_CHANNELS)])
def test_step_equals_exact_zoh_of_the_spec(fmus, name, channels):
    """u_k = C x_k + D e_k, x_{k+1} = Ad x_k + Bd e_k with scipy's ZOH (Ad, Bd): to 1e-12."""
    h, steps = 0.01, 200
    inputs = _inputs(steps, seed=1)
    outputs = _run_controller(fmus[name], inputs, [h] * steps)
    for i, channel in enumerate(channels):
        ad, bd, cd, dd = _zoh(channel, h)
        x = np.zeros((ad.shape[0], 1))
        expected = []
        for row in inputs:
            e = row[i] - row[2 + i]
            expected.append((cd @ x + dd * e).item())
            x = ad @ x + bd * e
        # Derived: the FMU's and scipy's ZOH each within zoh_bounds, both recursions within recursion_bound.
        a, b = (np.array(channel[m], dtype=float).reshape(s) for m, s in zip("AB", _shapes(channel)[:2], strict=False))
        bound_ad, bound_bd = zoh_bounds(a, b, h) if a.size else (0.0, 0.0)
        errors = inputs[:, i] - inputs[:, 2 + i]
        bound = 2 * recursion_bound(ad, bd, cd, dd, errors, rel_ad=2 * bound_ad, rel_bd=2 * bound_bd) \
            if a.size else SAFETY * EPS * np.abs(dd.item() * errors)
        assert np.all(np.abs(outputs[:, i] - np.array(expected)) <= bound)


def _continuous_samples(channel: dict, errors: np.ndarray, steps_h) -> np.ndarray:
    """u(t_k) of the continuous system under piecewise-constant e, by a tight ODE solve."""
    a, b, c, d = (np.array(channel[k], dtype=float).reshape(s) for k, s in zip("ABCD", _shapes(channel), strict=False))
    x = np.zeros(a.shape[0])
    samples = []
    for e, h in zip(errors, steps_h, strict=False):
        samples.append((c @ x).item() + d.item() * e if x.size else d.item() * e)
        if x.size:
            solution = solve_ivp(lambda t, z: a @ z + b[:, 0] * e, (0.0, h), x, method="DOP853",
                                 rtol=1e-13, atol=1e-15)
            x = solution.y[:, -1]
    return np.array(samples)


def test_samples_equal_the_continuous_system_also_when_the_step_changes(fmus):
    """ZOH is exact for piecewise-constant input: FMU = continuous K(s) at t_k to 1e-9, with the
    communication step changed half-way (the FMU re-discretizes)."""
    steps_h = [0.01] * 60 + [0.004] * 60
    inputs = _inputs(len(steps_h), seed=2)
    outputs = _run_controller(fmus["TestLti"], inputs, steps_h)
    for i, channel in enumerate(LTI_CHANNELS):
        expected = _continuous_samples(channel, inputs[:, i] - inputs[:, 2 + i], steps_h)
        np.testing.assert_allclose(outputs[:, i], expected, rtol=0, atol=1e-9)


def test_frequency_response_equals_the_specs(fmus):
    """From the FMU's pulse response: H(e^{jωh}) equals the ZOH transform of the spec's K(s), and
    H(1) equals K(0) (a ZOH preserves the DC gain)."""
    h, steps = 0.01, 3000
    inputs = np.zeros((steps, 4))
    inputs[0, 0] = inputs[0, 1] = 1.0  # unit pulse on e1 and e2 through r1, r2
    pulse = _run_controller(fmus["TestLti"], inputs, [h] * steps)
    k = np.arange(steps)
    for i, channel in enumerate(LTI_CHANNELS):
        ad, bd, cd, dd = _zoh(channel, h)
        a, b, c, d = (np.array(channel[m], dtype=float).reshape(s) for m, s in zip("ABCD", _shapes(channel), strict=False))
        for omega in (0.0, 0.3, 3.0, 30.0):
            z = np.exp(1j * omega * h)
            fmu_response = np.sum(pulse[:, i] * z ** (-k))
            zoh_response = (cd @ np.linalg.solve(z * np.eye(len(ad)) - ad, bd) + dd).item()
            assert abs(fmu_response - zoh_response) <= 1e-9 * abs(zoh_response)
        dc = (d - c @ np.linalg.solve(a, b)).item()
        assert np.sum(pulse[:, i]).real == pytest.approx(dc, rel=1e-9)


def test_two_controllers_and_saturation_in_one_process(fmus):
    """TestLti, TestLtiB and Saturation instantiated together, stepped interleaved, each correct."""
    h, steps = 0.01, 50
    inputs = _inputs(steps, seed=3)
    runners = {name: FmuRunner(fmus[name], instance_name=name)
               for name in ("TestLti", "TestLtiB", "Saturation")}
    recorded = {"TestLti": [], "TestLtiB": [], "Saturation": []}
    try:
        for k, row in enumerate(inputs):
            for name in ("TestLti", "TestLtiB"):
                runner = runners[name]
                runner.slave.setReal([runner.refs[n] for n in ("r1", "r2", "y1", "y2")], list(row))
                recorded[name].append(runner.real(["u1", "u2"]))
            sat = runners["Saturation"]
            sat.slave.setReal([sat.refs["in1"], sat.refs["in2"]], [4.0 * row[0], 4.0 * row[1]])
            recorded["Saturation"].append(sat.real(["out1", "out2"]))
            for runner in runners.values():
                runner.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    finally:
        for runner in runners.values():
            runner.close()
    alone = {name: _run_controller(fmus[name], inputs, [h] * steps) for name in ("TestLti", "TestLtiB")}
    for name in ("TestLti", "TestLtiB"):
        np.testing.assert_array_equal(np.array(recorded[name]), alone[name])
    assert not np.allclose(alone["TestLti"], alone["TestLtiB"])
    np.testing.assert_array_equal(np.array(recorded["Saturation"]),
                                  np.clip(4.0 * inputs[:, :2], -math.pi, math.pi))


def test_pid_clamps_and_does_not_wind_up(fmus):
    """Channel 1 has limits ±0.5 in its spec (limits_on by default). Under e = 1 for 2 s the output
    sits at 0.5 and the integral stays where the clamp began; after e flips to −1 the output
    leaves the limit at once: u = −kp − kd/tf + ki x_i + (kd/tf) x_f with x_i ≤ the clamp value."""
    h, steps = 0.001, 4000
    inputs = np.zeros((steps, 4))
    inputs[:2000, 0] = 1.0
    inputs[2000:, 0] = -1.0
    outputs = _run_controller(fmus["TestPid"], inputs, [h] * steps)
    u1 = outputs[:, 0]
    assert np.all(u1 <= PID_LIMITS[1] + 1e-15) and np.all(u1 >= PID_LIMITS[0] - 1e-15)
    assert u1[1999] == PID_LIMITS[1]
    # without anti-windup the integral would be 2.0 at t = 2 s and u would stay at +0.5 for ~1.5 s
    assert u1[2000] == PID_LIMITS[0]
    assert np.all(u1[2000:2100] < 0.0)
    # channel 2 is a pure gain kp = 1 without limits
    np.testing.assert_array_equal(outputs[:, 1], np.zeros(steps))


def test_pid_output_before_saturation_is_the_parallel_form(fmus):
    """Small e: u_k = kp e + ki h Σ_{j<k} e + (kd/tf)(e_k − x_f,k) with the exact filter recursion."""
    h, steps = 0.001, 300
    e = 0.01 * np.sin(np.arange(steps) * 0.05)
    inputs = np.zeros((steps, 4))
    inputs[:, 0] = e
    outputs = _run_controller(fmus["TestPid"], inputs, [h] * steps)
    kp, ki, kd, tf = (PID_GAINS[0][k] for k in ("kp", "ki", "kd", "tf"))
    integral, filtered, expected = 0.0, 0.0, []
    decay = math.exp(-h / tf)
    for value in e:
        expected.append(kp * value + ki * integral + (kd / tf) * (value - filtered))
        integral += h * value
        filtered = decay * filtered + (1.0 - decay) * value
    np.testing.assert_allclose(outputs[:, 0], expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("fmu_name, parameters, message", [
    ("TestLti", {"limits_on": True, "u_min1": 1.0, "u_max1": -1.0},
     r"FMU 'TestLti' instance 'instance': bad parameter: channel 1 \(phi\): limits u_min = 1(\.0)? > "
     r"u_max = -1(\.0)?"),
    ("TestPid", {"u_min2": 2.0, "u_max2": 1.0, "limits_on": True},
     r"FMU 'TestPid' instance 'instance': bad parameter: channel 2 \(gamma\): limits u_min = 2(\.0)? "),
    ("Saturation", {"lower2": 0.5, "upper2": 0.25},
     r"FMU 'Saturation' instance 'instance': bad parameter: channel 2 \(lower2, upper2\): limits "
     r"lower = 0.5 > upper = 0.25"),
])
def test_bad_parameters_fail_initialization(fmus, fmu_name, parameters, message):
    from fmpy.fmi1 import FMICallException

    slave, refs, description, directory = instantiate(fmus[fmu_name])
    types = {v.name: v.type for v in description.modelVariables}
    try:
        slave.setupExperiment(startTime=0.0)
        for name, value in parameters.items():
            if types[name] == "Boolean":
                slave.setBoolean([refs[name]], [value])
            else:
                slave.setReal([refs[name]], [value])
        slave.enterInitializationMode()
        with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
            slave.exitInitializationMode()
        (error,) = slave.getString([refs["last_error"]])
        assert re.search(message, error.decode()), error
    finally:
        slave.freeInstance()
        shutil.rmtree(directory, ignore_errors=True)


def _bad(channels_change, top_change=None):
    channels = json.loads(json.dumps(LTI_CHANNELS))
    channels_change(channels)
    data = _spec("BadSpec", channels)
    data.update(top_change or {})
    return data


@pytest.mark.parametrize("data, message", [
    (_bad(lambda ch: ch[0].update(B=[[0.0], [1.0], [2.0]])),
     r"controller spec 'BadSpec' \(.*bad.json\), channel 1 'phi': .*B"),
    (_bad(lambda ch: ch[1].update(C=[[2.0, 1.0]])),
     r"controller spec 'BadSpec' \(.*bad.json\), channel 2 'gamma': .*C"),
    (_bad(lambda ch: ch[0]["A"][0].__setitem__(0, float("nan"))),
     r"controller spec 'BadSpec' \(.*bad.json\), channel 1 'phi': .*A"),
    (_bad(lambda ch: ch[1].update(D=[[float("inf")]])),
     r"controller spec 'BadSpec' \(.*bad.json\), channel 2 'gamma': .*D"),
    (_bad(lambda ch: ch.pop()), r"controller spec 'BadSpec' \(.*bad.json\): channel 2 'gamma' is missing"),
])
def test_bad_specs_are_rejected_at_build_time(tmp_path, data, message):
    spec = tmp_path / "bad.json"
    spec.write_text(json.dumps(data))
    out = tmp_path / "out"
    with pytest.raises(FmuBuildError, match=message):
        build_controller_fmu(spec, out)
    assert not out.exists() or list(out.iterdir()) == []


def test_documentation_shows_transfer_function_and_design(fmus):
    with zipfile.ZipFile(fmus["TestLti"]) as archive:
        text = archive.read("documentation/index.html").decode()
        spec = json.loads(archive.read("resources/controller.json"))
    assert spec["name"] == "TestLti"
    # channel 2: K(s) = 2/(s + 1); channel 1 has order 2 and poles −2, −3
    assert "K(s) = (2) / (1 s + 1)" in text
    assert "-2+0j" in text and "-3+0j" in text
    assert "hand-made test controller" in text and "order" in text


@pytest.mark.slow
@pytest.mark.interop
def test_ecos_runs_a_controller_without_python(fmus, tmp_path):
    """`env -i ecos simulate` of TestLti with input steps; its CSV equals FMPy's run."""
    actions = [(0.0, "r1", 1.0), (0.1, "y2", -0.5), (0.3, "y1", 0.25), (0.3, "r2", 0.75)]
    ecos = run_ecos(fmus["TestLti"], tmp_path, 0.5, 0.001, actions)
    fmpy = run_fmpy(fmus["TestLti"], 0.5, 0.001, actions)
    assert ecos["u1"].shape == fmpy["u1"].shape == (500,)
    for name in ("u1", "u2", "r1", "r2", "y1", "y2"):
        np.testing.assert_allclose(ecos[name], fmpy[name], rtol=0, atol=ECOS_CSV_RESOLUTION)
    assert np.ptp(fmpy["u1"]) > 0.1 and np.ptp(fmpy["u2"]) > 0.1


def test_one_sided_spec_limit_leaves_the_other_side_open(tmp_path):
    """A spec with only u_max: the FMU clamps above and never below (no invented ∓π bound)."""
    from fmpy import read_model_description

    channels = [{"name": ch, "A": [], "B": [], "C": [], "D": [[10.0]], "kp": 10.0, "ki": 0.0,
                 "kd": 0.0, "tf": 1.0, "u_max": 0.2} for ch in ("phi", "gamma")]
    spec = _write(tmp_path / "one_sided.json", _spec("OneSided", channels, "pid"))
    fmu = build_controller_fmu(spec, tmp_path / "out")
    starts = {v.name: v.start for v in read_model_description(str(fmu)).modelVariables}
    assert starts["limits_on"] == "true" and float(starts["u_max1"]) == 0.2
    assert float(starts["u_min1"]) == -1e300
    inputs = np.array([[1.0, -1.0, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0]])
    outputs = _run_controller(fmu, inputs, [0.01, 0.01])
    np.testing.assert_array_equal(outputs, [[0.2, -10.0], [-10.0, 0.2]])
