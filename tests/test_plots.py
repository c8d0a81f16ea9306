"""Plots: the selection of data (analysis) and the files written (valid PNG and PDF, atomically)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig, RunResult, SaturationConfig
from orchestrator.results.metrics import compute_metrics
from orchestrator.results.plots import (
    PlotError,
    plot_step_family,
    plot_sweep,
    plot_tracking_error_comparison,
    select_step_family,
    select_tracking_errors,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PDF_MAGIC = b"%PDF-"
T = np.arange(0, 1501) * 2e-3
PLANTS = ["nominal"] + [f"pert{k:02d}" for k in range(1, 4)]
CONTROLLERS = {"PID": 0.3, "MuReduced": 0.6}  # damping ratio of the synthetic closed loop


def _second_order(zeta, wn=10.0):
    wd = wn * math.sqrt(1 - zeta ** 2)
    return 1 - np.exp(-zeta * wn * T) * (np.cos(wd * T) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * T))


def _runs(saturations=("none",)):
    """Synthetic sweep: each controller x plant x saturation x stepped channel."""
    configs, results = [], []
    for controller, zeta in CONTROLLERS.items():
        for p, plant in enumerate(PLANTS):
            for sat in saturations:
                for stepped in ("phi", "gamma"):
                    run_id = f"{controller}__{plant}__sat{sat}__step_{stepped}"
                    amplitude = {"phi": (0.1, 0.0), "gamma": (0.0, 0.1)}[stepped]
                    refs = tuple(
                        ReferenceConfig(("controller", f"r{i}"), "step", {"amplitude": a}) if a else
                        ReferenceConfig(("controller", f"r{i}"), "constant", {"value": 0.0})
                        for i, a in enumerate(amplitude, start=1))
                    block = None if sat == "none" else SaturationConfig(-float(sat), float(sat))
                    labels = {"controller": controller, "plant": plant, "saturation": sat,
                              "reference": f"step_{stepped}"}
                    configs.append(RunConfig(
                        run_id=run_id,
                        fmus=(FmuInstance("plant", "/f/DiamondRobot.fmu", {"insertion_depth": 0.012}),
                              FmuInstance("controller", f"/f/{controller}.fmu")),
                        connections=(Connection(("controller", "u1"), ("plant", "u1"), block),
                                     Connection(("controller", "u2"), ("plant", "u2"), block)),
                        references=refs, start_time=0.0, stop_time=3.0, step_size=2e-3,
                        labels=labels))
                    y = [a * _second_order(zeta * (1 + 0.05 * p)) for a in amplitude]
                    results.append(RunResult(
                        run_id=run_id, labels=labels, status="ok", time=T,
                        signals={"plant.y1": y[0], "plant.y2": y[1],
                                 "controller.u1": amplitude[0] * 20 * np.exp(-5 * T),
                                 "controller.u2": amplitude[1] * 20 * np.exp(-5 * T)}))
    return results, configs


def test_select_step_family_picks_one_curve_per_plant_nominal_first():
    results, configs = _runs()
    family = select_step_family(results, "MuReduced", "gamma", configs=configs)
    assert [c.plant for c in family.curves] == PLANTS
    assert all(c.run_id.endswith("step_gamma") for c in family.curves)
    np.testing.assert_array_equal(family.curves[0].output, results[[r.run_id for r in results].index(
        "MuReduced__nominal__satnone__step_gamma")].signals["plant.y2"])
    np.testing.assert_allclose(family.curves[0].reference, 0.1)  # evaluated from the config
    assert family.curves[0].error[0] == pytest.approx(0.1)


def test_select_without_configs_uses_recorded_references():
    results, _ = _runs()
    for result in results:
        stepped = result.labels["reference"] == "step_phi"
        result.signals["controller.r1"] = np.full_like(T, 0.1 if stepped else 0.0)
        result.signals["controller.r2"] = np.full_like(T, 0.0 if stepped else 0.1)
        result.signals["controller.r1" if stepped else "controller.r2"][0] = 0.0  # varies
    family = select_step_family(results, "PID", "phi")
    assert len(family.curves) == len(PLANTS)
    assert all("step_phi" in c.run_id for c in family.curves)


def test_step_family_summary_is_the_worst_plant():
    results, configs = _runs()
    metrics = compute_metrics(results, configs)
    family = select_step_family(results, "PID", "phi", configs=configs, metrics=metrics)
    rows = metrics.select(controller="PID", channel="phi", reference="step_phi")
    assert family.summary["overshoot_pct"] == pytest.approx(np.nanmax(rows.column("overshoot_pct")))
    # the nominal PID loop (zeta 0.3) overshoots by exp(-zeta pi / sqrt(1 - zeta^2)), the most
    assert family.summary["overshoot_pct"] == pytest.approx(
        100 * math.exp(-0.3 * math.pi / math.sqrt(1 - 0.09)), rel=1e-3)


def _assert_files(paths, tmp_path):
    assert [p.suffix for p in paths] == [".png", ".pdf"]
    assert paths[0].read_bytes()[:8] == PNG_MAGIC
    assert paths[1].read_bytes()[:5] == PDF_MAGIC
    assert paths[1].read_bytes().rstrip().endswith(b"%%EOF")
    leftovers = [p.name for p in paths[0].parent.iterdir() if p.name.startswith(".")]
    assert leftovers == []  # temporary files were renamed


@pytest.mark.parametrize("controller, channel", [("PID", "phi"), ("MuReduced", "gamma"), ("PID", 2)])
def test_plot_step_family_writes_png_and_pdf(tmp_path, controller, channel):
    results, configs = _runs()
    metrics = compute_metrics(results, configs)
    paths = plot_step_family(results, controller, channel, tmp_path / "figs" / f"fig9_{controller}",
                             configs=configs, metrics=metrics)
    _assert_files(paths, tmp_path)


def test_plot_tracking_error_comparison_writes_png_and_pdf(tmp_path):
    results, configs = _runs(saturations=("none", "1.5"))
    metrics = compute_metrics(results, configs)
    errors = select_tracking_errors(results, saturation="1.5", configs=configs, metrics=metrics)
    assert set(errors.curves) == {"phi", "gamma"}
    assert [c.plant for c in errors.curves["phi"]["PID"]] == PLANTS
    # the less damped PID loop has the larger worst-case IAE (as in the paper's Fig. 14)
    assert errors.summary["phi"]["PID"] > errors.summary["phi"]["MuReduced"]
    paths = plot_tracking_error_comparison(results, tmp_path / "fig14", saturation="1.5",
                                           configs=configs, metrics=metrics)
    _assert_files(paths, tmp_path)


@pytest.mark.parametrize("call, pattern", [
    (lambda r, c: select_step_family(r, "Hinf", "phi", configs=c),
     r"no successful runs of controller 'Hinf'; controllers: MuReduced, PID"),
    (lambda r, c: select_step_family(r, "PID", "theta", configs=c),
     r"channel 'theta'; expected 'phi' \(1\) or 'gamma' \(2\)"),
    (lambda r, c: select_step_family(r, "PID", "phi", configs=c),
     r"saturation levels 1.5, none; choose one with saturation="),
    (lambda r, c: select_step_family(r, "PID", "phi", saturation="2.5", configs=c),
     r"no run of controller 'PID' at saturation '2.5' steps channel 'phi' alone"),
    (lambda r, c: select_tracking_errors(r, ("PID", "MuFull"), saturation="none", configs=c),
     r"no run of controller 'MuFull'"),
])
def test_plot_errors(call, pattern):
    results, configs = _runs(saturations=("none", "1.5"))
    with pytest.raises(PlotError, match=pattern):
        call(results, configs)


def test_missing_signal_is_named():
    results, configs = _runs()
    for result in results:
        del result.signals["plant.y1"]
    with pytest.raises(PlotError, match=r"signal 'plant.y1' was not recorded"):
        select_step_family(results, "PID", "phi", configs=configs)


def test_plot_sweep_draws_every_family_and_the_comparison(tmp_path):
    results, configs = _runs(saturations=("1.5",))
    paths = plot_sweep(results, configs, tmp_path / "plots")
    names = sorted(p.name for p in paths)
    expected = sorted(f"step_{c}_{ch}_sat1.5.{ext}" for c in CONTROLLERS for ch in ("phi", "gamma")
                      for ext in ("png", "pdf"))
    expected += [f"tracking_error_PID_vs_MuReduced_sat1.5.{ext}" for ext in ("png", "pdf")]
    assert names == sorted(expected)
    for path in paths:
        magic = PNG_MAGIC if path.suffix == ".png" else PDF_MAGIC
        assert path.read_bytes()[:len(magic)] == magic


def test_plot_tracking_for_runs_that_are_not_steps(tmp_path):
    results, configs = _runs()
    cone = [RunConfig(**{**c.__dict__, "references": (
        ReferenceConfig(("controller", "r1"), "cone", {"channel": "phi", "half_angle_deg": 3.0, "period": 2.0}),
        ReferenceConfig(("controller", "r2"), "cone", {"channel": "gamma", "half_angle_deg": 3.0, "period": 2.0}))})
        for c in configs[:2]]
    paths = plot_sweep(results[:2], cone, tmp_path)
    assert [p.name for p in paths] == ["tracking_PID.png", "tracking_PID.pdf"]
    assert paths[0].read_bytes()[:8] == PNG_MAGIC


def test_plot_sweep_of_runs_without_a_plant_draws_nothing(tmp_path):
    config = RunConfig(run_id="toy", fmus=(FmuInstance("gain", "/x/Gain.fmu"),), connections=(),
                       references=(), start_time=0.0, stop_time=1.0, step_size=0.5)
    result = RunResult(run_id="toy", labels={}, status="ok", time=np.array([0.0, 0.5, 1.0]),
                       signals={"gain.y": np.zeros(3)})
    assert plot_sweep([result], [config], tmp_path) == []


def test_tracking_error_summary_is_the_median_iae_as_in_the_claims():
    results, configs = _runs()
    metrics = compute_metrics(results, configs)
    errors = select_tracking_errors(results, configs=configs, metrics=metrics)
    rows = metrics.select(controller="PID", channel="phi", reference="step_phi")
    assert errors.summary["phi"]["PID"] == pytest.approx(float(np.median(rows.column("iae"))))


def test_effort_panel_shows_the_command_after_the_saturation(tmp_path):
    """With plant.u<i> recorded the curve carries the received command, clipped at the limit."""
    results, configs = _runs(saturations=("1.5",))
    for result in results:
        for i in (1, 2):
            result.signals[f"plant.u{i}"] = np.clip(result.signals[f"controller.u{i}"] * 10, -1.5, 1.5)
    family = select_step_family(results, "PID", "phi", saturation="1.5", configs=configs)
    nominal = family.curves[0]
    assert np.max(nominal.command) > 1.5 >= np.max(nominal.received)
    np.testing.assert_array_equal(nominal.received, np.clip(nominal.command * 10, -1.5, 1.5))
    _assert_files(family.plot(tmp_path / "fig9_sat"), tmp_path)
