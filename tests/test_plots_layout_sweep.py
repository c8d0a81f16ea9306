"""Issue 17 item 6: the sweep's tracking figures (Fig. 14's PID against reduced μ, and the tracking plot of
runs that are not single steps) pass the layout checker too: no text off the canvas, no two texts overlapping."""
from __future__ import annotations

import numpy as np
import pytest

from orchestrator.cosim.config import RunResult
from orchestrator.results import figures as figures_module
from orchestrator.results import plots
from orchestrator.results.plots import Curve, TrackingErrors
from orchestrator.study.figure_layout import text_defects


@pytest.fixture
def captured(monkeypatch):
    figures = []
    save = figures_module.save_figure
    recording = lambda figure, stem: figures.append(figure) or save(figure, stem)
    monkeypatch.setattr(figures_module, "save_figure", recording)
    monkeypatch.setattr(plots, "save_figure", recording)
    return figures


def _curves(step: float, overshoot: float):
    t = np.linspace(0.0, 3.0, 301)
    return tuple(Curve(run_id=f"r{k}", plant="nominal" if k == 0 else f"pert{k:02d}", time=t,
                       reference=step + 0 * t,
                       output=step * (1 - np.exp(-6 * t) * np.cos(8 * t) * (1 + overshoot * k / 15)),
                       command=None) for k in range(16))


def test_the_pid_against_mu_tracking_figure_is_free_of_layout_defects(tmp_path, captured):
    curves = {ch: {c: _curves(0.1, 0.2 if c == "PID" else 0.1) for c in ("PID", "MuReduced")}
              for ch in ("phi", "gamma")}
    summary = {ch: {"PID": 0.0123, "MuReduced": 0.0145} for ch in ("phi", "gamma")}
    TrackingErrors(("PID", "MuReduced"), "1.5", curves, summary).plot(tmp_path / "fig14")
    (figure,) = captured
    assert text_defects(figure, "fig14") == []


def test_the_tracking_plot_of_a_sweep_is_free_of_layout_defects(tmp_path, captured):
    t = np.linspace(0.0, 3.0, 301)
    results = [RunResult(run_id=f"cone-{name}-with-a-long-run-id", labels={"controller": "MuReduced", "plant": name},
                         status="ok", time=t,
                         signals={"plant.y1": 0.02 * np.sin(2 * t), "plant.y2": 0.02 * np.cos(2 * t),
                                  "controller.r1": 0.021 * np.sin(2 * t), "controller.r2": 0.021 * np.cos(2 * t)})
               for name in ("nominal", "pert01", "pert02")]
    plots.plot_tracking(results, tmp_path / "tracking")
    (figure,) = captured
    assert text_defects(figure, "tracking") == []
