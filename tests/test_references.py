"""Reference signals: closed forms of each kind, the cone's geometry, CSV tables, bad parameters."""
from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from orchestrator.cosim.config import ReferenceConfig
from orchestrator.cosim.references import (
    CsvTableError,
    SignalError,
    read_csv_table,
    validate_params,
    workspace_gamma_limit_deg,
)
from orchestrator.cosim.signals import cone_directions, make_signal, step_info, task_from_axis, tool_axis
from plant_fmu.runtime import kinematics

T = np.linspace(-1.0, 5.0, 6001)


def test_constant_and_scalar_vs_array():
    signal = make_signal("constant", {"value": 0.25})
    assert signal(1.0) == 0.25 and isinstance(signal(1.0), float)
    out = signal(T)
    assert out.shape == T.shape and np.all(out == 0.25)
    assert make_signal("constant", {})(3.0) == 0.0


def test_step_switches_at_its_time_inclusive():
    signal = make_signal(ReferenceConfig(("c", "r1"), "step", {"amplitude": 0.1, "time": 0.5, "initial": -0.2}))
    assert signal(0.5 - 1e-6) == -0.2
    assert signal(0.5 - 1e-12) == pytest.approx(-0.1)  # within 1e-9 of the switching time
    assert signal(0.5) == pytest.approx(-0.1, abs=1e-15)
    expected = np.where(T >= 0.5, -0.1, -0.2)
    np.testing.assert_allclose(signal(T), expected, atol=1e-15)


def test_step_on_the_grid_fires_at_its_sample_despite_rounding():
    """0.1 + 2 * 0.1 = 0.30000000000000004 and 3 * 0.1 = 0.30000000000000004, but 0.7 - 0.4 =
    0.29999999999999993: the step at 0.3 must fire at that sample all the same."""
    signal = make_signal("step", {"amplitude": 1.0, "time": 0.3})
    assert signal(0.7 - 0.4) == 1.0 and signal(0.2999) == 0.0
    steps = make_signal("multistep", {"times": [0.3], "values": [2.0]})
    assert steps(0.7 - 0.4) == 2.0


def test_multistep_is_piecewise_constant():
    signal = make_signal("multistep", {"times": [1.0, 2.0, 3.5], "values": [0.1, -0.3, 0.0],
                                       "initial": 0.05})
    expected = np.select([T < 1.0, T < 2.0, T < 3.5], [0.05, 0.1, -0.3], 0.0)
    np.testing.assert_array_equal(signal(T), expected)
    assert signal(2.0) == -0.3


def test_sine_closed_form():
    signal = make_signal("sine", {"amplitude": 0.2, "frequency_hz": 1.5, "phase_deg": 30.0,
                                  "offset": 0.01})
    np.testing.assert_allclose(signal(T), 0.01 + 0.2 * np.sin(3.0 * np.pi * T + np.pi / 6), atol=1e-14)


def test_ramp_closed_form_with_hold():
    signal = make_signal("ramp", {"slope": 0.3, "start_time": 1.0, "stop_time": 3.0, "initial": 0.1})
    expected = 0.1 + 0.3 * (np.clip(T, 1.0, 3.0) - 1.0)
    np.testing.assert_allclose(signal(T), expected, atol=1e-15)
    assert signal(10.0) == pytest.approx(0.7)


def test_csv_linear_interpolation_and_hold(tmp_path):
    path = tmp_path / "traj.csv"
    path.write_text("time,phi,gamma\n0,0,1\n1,2,1\n3,-2,0\n")
    signal = make_signal("csv", {"file": str(path), "column": "phi"})
    assert signal(0.5) == pytest.approx(1.0)
    assert signal(2.0) == pytest.approx(0.0)
    assert signal(2.5) == pytest.approx(-1.0)
    assert signal(-1.0) == 0.0 and signal(9.0) == -2.0
    # piecewise-linear data is reproduced exactly between the rows
    t = np.linspace(0, 3, 31)
    np.testing.assert_allclose(signal(t), np.interp(t, [0, 1, 3], [0, 2, -2]), atol=1e-14)


def test_csv_relative_to_base_dir_and_carries_data(tmp_path):
    (tmp_path / "t.csv").write_text("# comment\ntime,x\n0,1\n\n2,3\n")
    params = validate_params("csv", {"file": "t.csv", "column": "x"}, base_dir=tmp_path)
    assert params["times"] == (0.0, 2.0) and params["values"] == (1.0, 3.0)
    (tmp_path / "t.csv").unlink()  # the run carries its data: the file is no longer needed
    assert make_signal("csv", params)(1.0) == pytest.approx(2.0)


@pytest.mark.parametrize("kind, params", [
    ("step", {"amplitude": 0.1, "time": 0.2}),
    ("sine", {"amplitude": 1.0, "frequency_hz": 2.0}),
    ("cone", {"channel": "phi", "half_angle_deg": 3.0, "period": 1.0}),
    ("multistep", {"times": [1.0], "values": [2.0]}),
])
def test_signals_pickle(kind, params):
    signal = make_signal(kind, params)
    clone = pickle.loads(pickle.dumps(signal))
    np.testing.assert_array_equal(clone(T), signal(T))


def _cone(channel, **extra):
    params = {"channel": channel, "half_angle_deg": 5.0, "period": 2.0, "phi0_deg": 90.0,
              "gamma0_deg": 50.0, **extra}
    return make_signal("cone", params)


def test_cone_keeps_the_half_angle_about_the_operating_direction():
    """Every reference pose lies on the cone: angle(d(phi, gamma), d0) = half-angle, with d from
    plant_fmu.runtime.kinematics (the plant's own convention)."""
    phi0, gamma0 = math.radians(90.0), math.radians(50.0)
    alpha = beta = math.radians(45.0)
    d0 = np.array(kinematics.axes(phi0, gamma0, alpha, beta).d)
    t = np.linspace(0.0, 2.0, 97)
    dphi, dgamma = _cone("phi")(t), _cone("gamma")(t)
    for p, g in zip(dphi, dgamma, strict=False):
        d = np.array(kinematics.axes(phi0 + p, gamma0 + g, alpha, beta).d)
        assert math.degrees(math.acos(np.clip(d @ d0, -1, 1))) == pytest.approx(5.0, abs=1e-9)


def test_cone_turns_uniformly_once_per_period():
    phi0, gamma0 = math.radians(90.0), math.radians(50.0)
    t = np.linspace(0.0, 4.0, 401)
    d = tool_axis(phi0 + _cone("phi")(t), gamma0 + _cone("gamma")(t))
    d0 = tool_axis(phi0, gamma0)
    e_gamma = np.array([math.cos(gamma0) * math.cos(phi0), math.cos(gamma0) * math.sin(phi0),
                        -math.sin(gamma0)])
    e_phi = np.cross(d0, e_gamma)  # right-handed about d0
    angle = np.unwrap(np.arctan2(d @ e_phi, d @ e_gamma))
    np.testing.assert_allclose(angle, 2 * np.pi * t / 2.0, atol=1e-9)
    # at phase 0 the tool starts tilted toward larger gamma, at the same azimuth
    assert _cone("gamma")(0.0) == pytest.approx(math.radians(5.0), abs=1e-12)
    assert _cone("phi")(0.0) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(_cone("phi")(t + 2.0), _cone("phi")(t), atol=1e-12)


def test_cone_ramp_and_absolute_angles():
    t = np.linspace(0.0, 3.0, 61)
    phi0, gamma0 = math.radians(90.0), math.radians(50.0)
    d = cone_directions(t, math.radians(5.0), 2.0, phi0, gamma0, ramp_time=1.5)
    angle = np.degrees(np.arccos(np.clip(d @ tool_axis(phi0, gamma0), -1, 1)))
    np.testing.assert_allclose(angle, 5.0 * np.clip(t / 1.5, 0, 1), atol=1e-6)
    absolute = _cone("phi", deviation=False)(t)
    np.testing.assert_allclose(absolute, phi0 + _cone("phi")(t), atol=1e-15)


def test_task_from_axis_inverts_tool_axis():
    phi = np.linspace(-3.0, 3.0, 25)
    gamma = np.linspace(0.1, 1.5, 25)
    p, g = task_from_axis(tool_axis(phi, gamma))
    np.testing.assert_allclose(p, phi, atol=1e-12)
    np.testing.assert_allclose(g, gamma, atol=1e-12)


def test_step_info():
    assert step_info(ReferenceConfig(("c", "r1"), "step", {"amplitude": 0.1, "time": 0.5})) == (0.5, 0.0, 0.1)
    assert step_info(ReferenceConfig(("c", "r1"), "step", {"amplitude": 0.0})) is None
    assert step_info(ReferenceConfig(("c", "r1"), "constant", {"value": 1.0})) is None


@pytest.mark.parametrize("kind, params, pattern", [
    ("stpe", {}, r"unknown reference kind 'stpe'; expected one of constant, step"),
    ("step", {}, r"'amplitude' is required"),
    ("step", {"amplitude": "big"}, r"'amplitude' must be a finite number; got 'big' \(str\)"),
    ("step", {"amplitude": True}, r"'amplitude' must be a finite number; got True"),
    ("step", {"amplitude": 1.0, "tme": 0.0},
     r"unknown parameter 'tme' \(did you mean 'time'\?\); expected one of amplitude"),
    ("constant", {"value": float("nan")}, r"'value' must be a finite number"),
    ("multistep", {"times": [1.0, 1.0], "values": [1, 2]}, r"strictly increasing; times\[1\]"),
    ("multistep", {"times": [1.0, 2.0], "values": [1]}, r"'values' has 1 entries; expected 2"),
    ("multistep", {"times": [], "values": []}, r"'times' must be a non-empty list"),
    ("multistep", {"times": [1, "x"], "values": [1, 2]}, r"'times\[1\]' must be a finite number"),
    ("sine", {"amplitude": 1.0, "frequency_hz": 0.0}, r"'frequency_hz' must be > 0; got 0.0"),
    ("ramp", {"slope": 1.0, "start_time": 2.0, "stop_time": 1.0}, r"'stop_time' must be > start_time"),
    ("cone", {"channel": "theta", "half_angle_deg": 5, "period": 1}, r"'channel' must be \"phi\" or"),
    ("cone", {"channel": "phi", "half_angle_deg": -5, "period": 1}, r"'half_angle_deg' must be > 0"),
    ("cone", {"channel": "phi", "half_angle_deg": 45, "period": 1},
     r"out of the workspace: gamma0_deg \+- half_angle_deg must stay in \(0, 90\); got \[5, 95\]"),
    ("cone", {"channel": "phi", "half_angle_deg": 5, "period": 1, "gamma0_deg": 95},
     r"'gamma0_deg' must lie in \(0, 90\)"),
    ("cone", {"channel": "phi", "half_angle_deg": 5, "period": 0}, r"'period' must be > 0"),
    ("cone", {"channel": "phi", "half_angle_deg": 5, "period": 1, "deviation": 1},
     r"'deviation' must be true or false"),
    ("csv", {"file": "x.csv"}, r"'column' must be a non-empty string"),
])
def test_bad_parameters(kind, params, pattern):
    with pytest.raises(SignalError, match=pattern):
        make_signal(kind, params)


def test_workspace_limit_is_alpha_plus_beta():
    assert workspace_gamma_limit_deg() == pytest.approx(90.0)


@pytest.mark.parametrize("text, pattern", [
    ("time,phi\n0,0\n1,abc\n", r"row 3, column 'phi': not a number: 'abc'"),
    ("time,phi\n0,0\n1\n", r"row 3: 1 cells; expected 2"),
    ("time,phi\n0,0\n0,1\n", r"row 3, column 'time': time must be strictly increasing"),
    ("time,psi\n0,0\n1,1\n", r"no column 'phi'; columns are time, psi"),
    ("t,phi\n0,0\n1,1\n", r"no time column 'time'; columns are t, phi"),
    ("time,phi\n", r"has a header but no data rows"),
    ("", r"is empty"),
    ("time,phi,phi\n0,0,0\n", r"duplicate column 'phi'"),
    ("time,phi\n0,inf\n", r"row 2, column 'phi': not a finite number"),
])
def test_bad_csv_tables(tmp_path, text, pattern):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(CsvTableError, match=r"CSV file '.*bad\.csv'.*" + pattern):
        make_signal("csv", {"file": str(path), "column": "phi"})


def test_unreadable_csv(tmp_path):
    with pytest.raises(CsvTableError, match=r"CSV file '.*nothere\.csv' cannot be read"):
        read_csv_table(tmp_path / "nothere.csv")


_PEAK_SCRIPT = """
import resource, sys
from orchestrator.cosim.references import validate_params
validate_params("csv", {"file": sys.argv[2], "column": "phi"})  # warm: every import and code path
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
params = validate_params("csv", {"file": sys.argv[1], "column": "phi"})
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(len(params["times"]), (after - before) * 1024)  # ru_maxrss is in KiB on Linux
"""


@pytest.mark.slow
def test_a_large_csv_reference_is_streamed_in_bounded_memory(tmp_path):
    """Peak memory while reading a ~60 MB CSV stays below 3x the float64 data it yields (two
    columns of 8 bytes a row): the file is streamed, never held whole. The text takes ~40 bytes a
    row here (plus an unused column), so reading it whole, or into Python floats (32 bytes each),
    exceeds the bound several times over."""
    import subprocess
    import sys

    rows = 1_200_000
    rng = np.random.default_rng(7)
    times = np.cumsum(rng.uniform(1e-4, 2e-4, rows))
    path = tmp_path / "big.csv"
    with open(path, "w") as handle:
        handle.write("time,phi,unused\n")
        for start in range(0, rows, 100_000):
            block = np.column_stack([times[start:start + 100_000], rng.standard_normal(min(100_000, rows - start)),
                                     rng.standard_normal(min(100_000, rows - start))])
            np.savetxt(handle, block, fmt="%.17g", delimiter=",")
    (tmp_path / "small.csv").write_text("time,phi\n0,0\n1,1\n")
    data_bytes = rows * 2 * 8
    assert path.stat().st_size > 3 * data_bytes  # the text alone would break the bound
    done = subprocess.run([sys.executable, "-c", _PEAK_SCRIPT, str(path), str(tmp_path / "small.csv")],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    count, growth = map(int, done.stdout.split())
    assert count == rows
    assert growth <= 3 * data_bytes, f"peak grew by {growth / 1e6:.0f} MB for {data_bytes / 1e6:.0f} MB of data"


def test_a_csv_table_is_float64_compact_picklable_and_compares_as_a_sequence(tmp_path):
    from orchestrator.cosim.references import FloatTable
    from orchestrator.sweep.resume import run_key  # noqa: F401  (the key hashes a table by its SHA-256)

    (tmp_path / "t.csv").write_text("time,x,y\n0,1,5\n1,2,6\n2,4,7\n")
    params = validate_params("csv", {"file": "t.csv", "column": "x"}, base_dir=tmp_path)
    times, values = params["times"], params["values"]
    assert isinstance(times, FloatTable) and np.asarray(times).dtype == np.float64
    assert times == (0.0, 1.0, 2.0) and values == [1.0, 2.0, 4.0] and values != (1.0, 2.0, 5.0)
    assert "sha256=" in repr(values) and len(repr(values)) < 120  # never the numbers themselves
    again = pickle.loads(pickle.dumps(values))
    assert again == values and hash(again) == hash(values) and again.sha256 == values.sha256
    assert np.shares_memory(np.asarray(values), np.asarray(values))  # no copy to evaluate
    with pytest.raises(ValueError, match="read-only"):
        np.asarray(values)[0] = 9.0
    assert make_signal("csv", params)(1.5) == pytest.approx(3.0)
