"""Figures without layout defects (issue 17 item 6): no text leaves the canvas, no two texts overlap.

`figure_layout.text_defects` is checked on figures with known defects, then run on every design figure
of the paper preset (Figs. 4, 6, 8, 10, 12, 13 as the report draws them).
"""
import pytest
from design_run import paper_design

from orchestrator.study import design_figures
from orchestrator.study.figure_layout import text_defects


def _figure(width=4.0, height=3.0):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height))
    FigureCanvasAgg(figure)
    return figure, figure.subplots()


def test_a_clean_figure_has_no_defect():
    figure, ax = _figure()
    ax.plot([0, 1], [0, 1], label="line")
    ax.set_title("short")
    ax.legend()
    figure.tight_layout()
    assert text_defects(figure) == []


def test_a_title_off_the_edge_and_overlapping_texts_are_found():
    figure, ax = _figure()
    ax.set_title("a title far too long for a figure this narrow, running off both of its edges")
    ax.text(0.5, 0.5, "first", transform=ax.transAxes)
    ax.text(0.5, 0.5, "second", transform=ax.transAxes)
    defects = text_defects(figure, "toy")
    assert any("leaves the" in d and "far too long" in d for d in defects)
    assert any("'first' and 'second' overlap" in d for d in defects)


def test_tick_labels_outside_the_view_are_not_counted():
    # matplotlib keeps Text objects for ticks outside the limits; they are never drawn
    figure, ax = _figure()
    ax.semilogx([1e-4, 1e5], [0, 1])
    ax.set_xlim(1e-4, 1e5)
    figure.tight_layout()
    assert text_defects(figure) == []


def test_every_design_figure_of_the_paper_preset_is_free_of_layout_defects(tmp_path, monkeypatch):
    run = paper_design()
    from orchestrator.study.figure_sets import design_figure_set

    defects = []
    finish = design_figures._finish

    def checked(figure, path_stem):
        written = finish(figure, path_stem)
        defects.extend(text_defects(figure, str(path_stem.name if hasattr(path_stem, "name") else path_stem)))
        return written

    monkeypatch.setattr(design_figures, "_finish", checked)
    monkeypatch.setenv("EYECOSIM_FIGURE_JOBS", "1")  # in this process, where the check is patched in
    figures = design_figure_set("paper", run.result, run.out_root, tmp_path)
    assert len(figures) >= 6
    assert defects == [], "\n".join(defects)


@pytest.mark.parametrize("title", ["Robust-performance μ (paper's models (Eq. 3, 6))"])
def test_fig12_legend_sits_below_the_axes(title, tmp_path):
    # the legend inside the axes hid the printed Cμ2's μ peak of 1.6; it must not overlap the axes
    run = paper_design()
    from controller_fmu.loops import default_grid
    from controller_fmu.spec import read_spec

    specs = {n: read_spec(run.folder / f"{n}.json")[1] for n in ("Hinf", "MuReduced", "MuPaper")}
    captured = []
    finish = design_figures._finish
    design_figures._finish = lambda figure, stem: captured.append(figure) or finish(figure, stem)
    try:
        design_figures.fig_rp_mu(run.problem, specs, default_grid(200), tmp_path / "fig12", title=title,
                                 sample_time=1e-3)
    finally:
        design_figures._finish = finish
    (figure,) = captured
    renderer = figure.canvas.get_renderer()
    for ax in figure.axes:
        legend, frame = ax.get_legend().get_window_extent(renderer), ax.get_window_extent(renderer)
        assert legend.y1 <= frame.y0  # entirely below the plotting area
