"""Metrics against closed forms (first- and second-order step responses, sines, chords on the
sphere) and the metrics table (columns, empty cells for NaN, atomic CSV)."""
from __future__ import annotations

import csv
import math
import re

import numpy as np
import pytest

from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig, RunResult, SaturationConfig
from orchestrator.results.metrics import (
    COLUMNS,
    METRICS,
    MetricsError,
    MetricsTable,
    channel_signals,
    compute_metrics,
    error_integrals,
    overshoot_pct,
    rise_time_s,
    run_metrics,
    saturated_fraction,
    settling_time_s,
    steady_state_error,
    tip_error_um,
    tip_positions,
    total_variation,
)
from plant_fmu.runtime import kinematics

H = 1e-3
T = np.arange(0, 3000 + 1) * H  # integer time grid, t_k = k h
TAU, AMP = 0.1, 0.1


def first_order(t, step_time=0.0, tau=TAU, amplitude=AMP):
    elapsed = np.clip(t - step_time, 0.0, None)
    return amplitude * (1.0 - np.exp(-elapsed / tau))


def test_first_order_rise_and_settling_times():
    """y = A(1 - exp(-t/tau)): t10 = tau ln(10/9), t90 = tau ln 10, so rise = tau ln 9;
    |y/A - 1| = exp(-t/tau) = 0.02 at t = -tau ln 0.02."""
    y = first_order(T)
    assert rise_time_s(T, y, 0.0, 0.0, AMP) == pytest.approx(math.log(9) * TAU, rel=1e-5)
    assert settling_time_s(T, y, 0.0, 0.0, AMP) == pytest.approx(-math.log(0.02) * TAU, rel=1e-5)
    assert overshoot_pct(T, y, 0.0, 0.0, AMP) == 0.0


def test_first_order_error_integrals():
    """e = A exp(-t/tau): IAE = A tau, ISE = A^2 tau / 2, ITAE = A tau^2 (tail beyond 3 s ~ e^-30)."""
    e = AMP - first_order(T)
    iae, ise, itae = error_integrals(T, e)
    assert iae == pytest.approx(AMP * TAU, rel=1e-4)
    assert ise == pytest.approx(AMP ** 2 * TAU / 2, rel=1e-4)
    assert itae == pytest.approx(AMP * TAU ** 2, rel=1e-4)


def test_delayed_step_is_measured_from_the_step():
    step_time = 0.5
    y = first_order(T, step_time)
    assert rise_time_s(T, y, step_time, 0.0, AMP) == pytest.approx(math.log(9) * TAU, rel=1e-5)
    assert settling_time_s(T, y, step_time, 0.0, AMP) == pytest.approx(-math.log(0.02) * TAU, rel=1e-5)
    e = np.where(T >= step_time, AMP, 0.0) - y
    _, _, itae = error_integrals(T, e, step_time)
    assert itae == pytest.approx(AMP * TAU ** 2, rel=2e-3)  # the step's first sample costs O(h)


def test_negative_step_and_offset_start():
    y = 0.3 - first_order(T, amplitude=0.2)
    assert rise_time_s(T, y, 0.0, 0.3, 0.1) == pytest.approx(math.log(9) * TAU, rel=1e-5)
    assert overshoot_pct(T, y, 0.0, 0.3, 0.1) == 0.0


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_overshoot(zeta):
    """Unit step of wn^2/(s^2 + 2 zeta wn s + wn^2): peak overshoot exp(-zeta pi / sqrt(1-zeta^2))
    (the paper's Sec. III design rule), peak at t = pi / wd."""
    wn = 10.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = np.arange(0, 300001) * 1e-5
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
    assert overshoot_pct(t, y, 0.0, 0.0, 1.0) == pytest.approx(expected, rel=1e-6)


def test_not_settled_and_never_risen_give_nan():
    slow = first_order(T, tau=10.0)
    assert math.isnan(settling_time_s(T, slow, 0.0, 0.0, AMP))
    assert math.isnan(rise_time_s(T, slow, 0.0, 0.0, AMP))
    assert settling_time_s(T, np.full_like(T, AMP), 0.0, 0.0, AMP) == 0.0


def test_steady_state_error_is_the_mean_of_the_last_tenth():
    assert steady_state_error(T, np.full_like(T, 0.01)) == pytest.approx(0.01)
    # e = t: mean over [2.7, 3] is 2.85
    assert steady_state_error(T, T.copy()) == pytest.approx(2.85, rel=1e-6)


def test_total_variation_of_a_sine():
    """Over two periods a sine of amplitude a moves 8a (four monotone quarter-waves each 2a...)."""
    t = np.arange(0, 2001) * 1e-3
    assert total_variation(0.3 * np.sin(2 * np.pi * t)) == pytest.approx(8 * 0.3, rel=1e-9)
    assert total_variation([1.0]) == 0.0


def test_saturated_fraction_of_a_sine():
    """|sin| > 1/2 for 2/3 of a period."""
    t = np.arange(0, 600000) / 600000.0
    u = np.sin(2 * np.pi * t)
    assert saturated_fraction(u, -0.5, 0.5) == pytest.approx(2 / 3, abs=1e-5)
    assert saturated_fraction(u, applied=np.clip(u, -0.5, 0.5)) == pytest.approx(2 / 3, abs=1e-5)
    assert saturated_fraction(u) == 0.0


def test_tip_error_is_a_chord():
    """Two tool directions an angle apart put tips at distance 2 L sin(angle / 2)."""
    depth, gamma = 0.02, math.radians(50)
    dgamma = np.array([0.0, 0.01, 0.05])
    err = tip_error_um(np.full(3, 1.0), gamma + dgamma, np.full(3, 1.0), np.full(3, gamma), depth)
    assert err == pytest.approx(1e6 * 2 * depth * math.sin(0.05 / 2), rel=1e-12)
    dphi = 0.03
    err = tip_error_um(np.array([1.0 + dphi]), np.array([gamma]), np.array([1.0]), np.array([gamma]), depth)
    assert err == pytest.approx(1e6 * 2 * depth * math.sin(gamma) * math.sin(dphi / 2), rel=1e-12)


def test_tip_positions_follow_plant_kinematics():
    phi, gamma = np.array([1.2, 1.6]), np.array([0.8, 0.9])
    positions = tip_positions(phi, gamma, 0.015)
    for k in range(2):
        np.testing.assert_allclose(positions[k], kinematics.tool_tip(phi[k], gamma[k], 0.015))


def test_shape_mismatch_is_named():
    with pytest.raises(MetricsError, match=r"signal has shape \(3,\); expected \(4,\)"):
        steady_state_error(np.arange(4.0), np.arange(3.0))


# ------------------------------------------------------------------------------------------
# one run, from a synthetic result


def _config(run_id="Hinf__nominal__sat0.5__step_phi", labels=None):
    return RunConfig(
        run_id=run_id,
        fmus=(FmuInstance("plant", "/x/fmus/DiamondRobot.fmu",
                          {"insertion_depth": 0.02, "phi0": math.pi / 2, "gamma0": math.radians(50)}),
              FmuInstance("controller", "/x/fmus/Hinf.fmu")),
        connections=(Connection(("controller", "u1"), ("plant", "u1"), SaturationConfig(-0.5, 0.5)),
                     Connection(("controller", "u2"), ("plant", "u2"), SaturationConfig(-0.5, 0.5)),
                     Connection(("plant", "y1"), ("controller", "y1")),
                     Connection(("plant", "y2"), ("controller", "y2"))),
        references=(ReferenceConfig(("controller", "r1"), "step", {"amplitude": AMP}),
                    ReferenceConfig(("controller", "r2"), "constant", {"value": 0.0})),
        start_time=0.0, stop_time=3.0, step_size=H,
        labels=labels or {"controller": "Hinf", "plant": "nominal", "saturation": "0.5",
                          "reference": "step_phi"})


def _result(config, coupling=1e-3):
    y1 = first_order(T)
    y2 = coupling * np.sin(2 * np.pi * T)
    u1 = np.sin(2 * np.pi * T)  # |u1| > 0.5 for 2/3 of the time
    return RunResult(run_id=config.run_id, labels=config.labels, status="ok", time=T,
                     signals={"plant.y1": y1, "plant.y2": y2, "controller.u1": u1,
                              "controller.u2": 0.2 * u1})


def test_channel_signals_follow_the_connections():
    phi, gamma = channel_signals(_config())
    assert (phi.output, phi.command, phi.applied) == ("plant.y1", "controller.u1", "plant.u1")
    assert phi.reference.kind == "step" and gamma.reference.kind == "constant"
    assert (phi.lower, phi.upper) == (-0.5, 0.5)


def test_run_metrics_stepped_and_unstepped_channels():
    config = _config()
    phi, gamma = run_metrics(_result(config), config)
    assert list(phi) == list(COLUMNS)
    assert (phi["run"], phi["controller"], phi["channel"], gamma["channel"]) == (
        config.run_id, "Hinf", "phi", "gamma")
    assert phi["rise_time_s"] == pytest.approx(math.log(9) * TAU, rel=1e-5)
    assert phi["iae"] == pytest.approx(AMP * TAU, rel=1e-3)
    for name in ("overshoot_pct", "rise_time_s", "settling_time_s"):
        assert math.isnan(gamma[name])  # gamma is not stepped
    # the coupling on gamma is still measured: IAE of 1e-3 |sin 2 pi t| over 3 periods = 6e-3/pi
    assert gamma["iae"] == pytest.approx(6e-3 / math.pi, rel=1e-5)
    assert phi["saturated_fraction"] == pytest.approx(2 / 3, abs=2e-3)
    assert gamma["saturated_fraction"] == 0.0  # 0.2 |sin| never leaves +-0.5
    assert phi["peak_u"] == pytest.approx(1.0, abs=1e-5)
    assert gamma["u_total_variation"] == pytest.approx(0.2 * 12, rel=1e-6)


def test_run_tip_error_uses_the_worst_pose():
    """At t = 0 the phi error is A = 0.1 rad and gamma ~ 0: chord 2 L sin(gamma0) sin(A / 2)."""
    config = _config()
    rows = run_metrics(_result(config, coupling=0.0), config)
    expected = 1e6 * 2 * 0.02 * math.sin(math.radians(50)) * math.sin(AMP / 2)
    assert rows[0]["tip_error_um"] == pytest.approx(expected, rel=1e-9)
    assert rows[1]["tip_error_um"] == rows[0]["tip_error_um"]


def test_missing_output_is_named():
    config = _config()
    result = _result(config)
    del result.signals["plant.y2"]
    with pytest.raises(MetricsError, match=r"output 'plant.y2' was not recorded"):
        run_metrics(result, config)


def test_table_csv_columns_empty_cells_and_round_trip(tmp_path):
    config = _config()
    failed = RunResult(run_id="bad", labels={}, status="failed", error="boom")
    table = compute_metrics([_result(config), failed], [config])
    assert len(table) == 2 and table.failed == ["bad"]
    path = table.to_csv(tmp_path / "out" / "metrics.csv")
    assert sorted(p.name for p in path.parent.iterdir()) == ["metrics.csv"]  # no temporary left
    with open(path, newline="") as stream:
        rows = list(csv.reader(stream))
    assert tuple(rows[0]) == COLUMNS
    gamma = dict(zip(rows[0], rows[2], strict=False))
    assert gamma["overshoot_pct"] == gamma["rise_time_s"] == gamma["settling_time_s"] == ""
    assert float(gamma["iae"]) == pytest.approx(6e-3 / math.pi, rel=1e-5)
    again = MetricsTable.from_csv(path)
    np.testing.assert_array_equal(again.column("iae"), table.column("iae"))
    assert again.column("controller") == ["Hinf", "Hinf"]
    assert len(table.select(channel="phi")) == 1


def test_format_table_lists_runs_and_marks_nan():
    config = _config()
    text = compute_metrics([_result(config)], [config]).format_table(
        columns=("run", "channel", "overshoot_pct", "iae"))
    lines = text.splitlines()
    assert lines[0].split() == ["run", "channel", "overshoot_pct", "iae"]
    assert lines[3].split()[:3] == [config.run_id, "gamma", "-"]


def test_table_rejects_rows_without_columns_and_unknown_columns():
    with pytest.raises(MetricsError, match=r"metrics row 0: missing column\(s\) run"):
        MetricsTable([{c: 0.0 for c in COLUMNS if c != "run"}])
    with pytest.raises(MetricsError, match=r"unknown column 'iea'"):
        MetricsTable([]).column("iea")
    assert set(METRICS) < set(COLUMNS)


def test_tip_error_defaults_to_the_plant_insertion_depth_and_uses_recorded_pose():
    """Without an insertion_depth parameter the plant's default (PlantConfig) is used; recorded
    phi/gamma outputs are preferred over phi0 + y."""
    from plant_fmu.runtime.robot import PlantConfig

    config = _config()
    plant = config.fmus[0]
    params = {k: v for k, v in plant.parameters.items() if k != "insertion_depth"}
    config = RunConfig(**{**config.__dict__,
                          "fmus": (FmuInstance("plant", plant.path, params), config.fmus[1])})
    result = _result(config, coupling=0.0)
    gamma0 = math.radians(50)
    result.signals["plant.phi"] = math.pi / 2 + result.signals["plant.y1"]
    result.signals["plant.gamma"] = np.full_like(T, gamma0 + 0.02)  # a constant gamma error
    rows = run_metrics(result, config)
    depth = PlantConfig().insertion_depth
    # worst at t = 0: phi off by A at gamma0 + 0.02 vs the reference pose (pi/2 + A, gamma0)
    actual = tip_positions(np.array([math.pi / 2]), np.array([gamma0 + 0.02]), depth)
    wanted = tip_positions(np.array([math.pi / 2 + AMP]), np.array([gamma0]), depth)
    assert rows[0]["tip_error_um"] == pytest.approx(1e6 * np.linalg.norm(actual - wanted), rel=1e-9)


def test_runs_without_a_plant_are_skipped_not_failed():
    config = RunConfig(run_id="toy", fmus=(FmuInstance("gain", "/x/Gain.fmu"),), connections=(),
                       references=(), start_time=0.0, stop_time=1.0, step_size=0.5)
    result = RunResult(run_id="toy", labels={}, status="ok", time=np.array([0.0, 0.5, 1.0]),
                       signals={"gain.y": np.zeros(3)})
    table = compute_metrics([result], [config])
    assert (len(table), table.skipped, table.failed) == (0, ["toy"], [])
    with pytest.raises(MetricsError, match=r"run 'toy': no plant instance \(a DiamondRobot FMU or "
                                           r"an instance named 'plant'\); instances are gain"):
        run_metrics(result, config)


def test_worst_over_plants():
    def row(plant, channel, overshoot, sse):
        base = {c: 0.0 for c in METRICS}
        base.update(run=f"r_{plant}_{channel}", controller="Hinf", plant=plant, saturation="none",
                    reference="step_phi", channel=channel, overshoot_pct=overshoot,
                    steady_state_error=sse)
        return base

    table = MetricsTable([row("nominal", "phi", 10.0, 0.01), row("pert01", "phi", 14.0, -0.03),
                          row("nominal", "gamma", math.nan, 0.0), row("pert01", "gamma", math.nan, 0.002)])
    worst = table.worst(metrics=("overshoot_pct", "steady_state_error"))
    assert worst[("Hinf", "none", "step_phi", "phi")] == {"overshoot_pct": 14.0, "steady_state_error": 0.03}
    gamma = worst[("Hinf", "none", "step_phi", "gamma")]
    assert math.isnan(gamma["overshoot_pct"]) and gamma["steady_state_error"] == 0.002
    with pytest.raises(MetricsError, match=r"unknown column\(s\) plnt"):
        table.worst(by=("plnt",))


def test_error_integrals_do_not_overflow_where_the_integral_is_finite():
    """|e| = 2e154 for 0.1 s: e² overflows a double (4e308) but ISE = 4e307 does not."""
    with np.errstate(all="raise"):
        iae, ise, itae = error_integrals(np.array([0.0, 0.1]), np.array([2e154, -2e154]))
    # Scaling by max|e| = 2e154 is exact (the scaled samples are ±1), so only the final products round.
    assert ise == pytest.approx(4e307, rel=4 * np.finfo(float).eps)
    assert iae == pytest.approx(2e153, rel=4 * np.finfo(float).eps)
    assert steady_state_error(np.array([0.0, 1.0]), np.array([1.5e308, 1.5e308])) == 1.5e308


@pytest.mark.parametrize(("reference", "pattern"), [
    (1e200, r"ISE overflows a double: the error reaches \|e\| = 1e\+200"),
    (1.7e308, r"IAE overflows a double"),  # r - y itself is still finite
])
def test_overflowing_error_is_a_metrics_error_naming_run_and_channel(reference, pattern):
    """A CSV reference whose square overflows: a clear error, not a RuntimeWarning and ISE = inf."""
    config = _config()
    result = _result(config)
    result.signals["controller.r2"] = np.full_like(T, reference)  # recorded reference of channel gamma
    with np.errstate(all="raise"), pytest.raises(MetricsError) as info:
        run_metrics(result, config)
    assert re.search(rf"run '{config.run_id}', channel gamma \(output 'plant.y2'\): {pattern}", str(info.value))
