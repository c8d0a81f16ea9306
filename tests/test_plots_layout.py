"""Step figures without layout defects (issue 17 item 6): the title lines stay on the canvas."""
from __future__ import annotations

import numpy as np

from orchestrator.results import figures as figures_module
from orchestrator.results import plots
from orchestrator.results.plots import Curve, StepFamily
from orchestrator.study.figure_layout import text_defects


def test_a_limited_step_figure_keeps_its_title_on_the_canvas(tmp_path, monkeypatch):
    t = np.linspace(0.0, 2.0, 50)
    curves = tuple(Curve(run_id=f"r{k}", plant="nominal" if k == 0 else f"p{k}", time=t, reference=0.1 + 0 * t,
                         output=0.1 * (1 - np.exp(-5 * t)), command=4.9 * np.exp(-5 * t),
                         received=np.clip(4.9 * np.exp(-5 * t), -1.5, 1.5)) for k in range(16))
    family = StepFamily("MuReduced", "phi", "1.5", curves,
                        {"overshoot_pct": 25.34, "settling_time_s": 0.713, "peak_u": 4.91},
                        controller_title="reduced μ (order 4)")
    captured = []
    save = figures_module.save_figure
    recording = lambda figure, stem: captured.append(figure) or save(figure, stem)
    monkeypatch.setattr(figures_module, "save_figure", recording)
    monkeypatch.setattr(plots, "save_figure", recording)
    family.plot(tmp_path / "step")
    (figure,) = captured
    assert text_defects(figure, "step") == []
