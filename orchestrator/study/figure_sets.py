"""The report's figures: which are drawn from a design or a sweep, with titles in words.

Each function draws one set into ``figures/`` (PNG and PDF), one figure per task (`_draw`), and
returns its `Figure` entries in order: the design figures of a preset (Figs. 4, 6, 8, 10, 12, 13, by
`design_figures`), the step families and the PID comparison of a sweep (Figs. 9, 11, 14, by
`orchestrator.results.plots`).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from controller_fmu.loops import default_grid, freqresp
from controller_fmu.spec import read_spec

from . import design_figures as df
from .paper import CHANNEL_SYMBOLS, CONTROLLER_NAMES, CONTROLLER_TITLES, ROBOTS
from .report import Figure

__all__ = ["design_figure_set", "sweep_figure_set", "settled_figure_set", "large_step_figure_set", "FIG14_SATURATION"]

#: The saturation level of Fig. 14 (the PID comparison rows use the same one).
FIG14_SATURATION = "1.5"


def _limit(saturation: str) -> str:
    return "no saturation" if saturation == "none" else f"saturation ±{saturation} rad"


def _draw(tasks) -> list[Figure]:
    """Run the one-figure tasks on the cores (`orchestrator.results.forked.in_processes`: this process
    and forked ones), entries in the order of ``tasks``. On an idle 2-core machine this halves the
    figure stages (measured on 2026-12-18: see docs/benchmarks.md); under heavy load from other jobs it
    is slower, which a shared machine's user can avoid with ``EYECOSIM_FIGURE_JOBS=1``."""
    import os

    from orchestrator.results.forked import in_processes

    jobs = os.environ.get("EYECOSIM_FIGURE_JOBS")
    return in_processes(tasks, jobs=int(jobs) if jobs and jobs.isdigit() and int(jobs) > 0 else None)


def _task(draw, figure: Figure):
    """A zero-argument task that draws one figure and returns its entry."""
    def run() -> Figure:
        draw()
        return figure
    return run


def design_figure_set(preset: str, design, designs: Path, figures: Path) -> list[Figure]:
    """Figs. 4, 6, 8, 10, 12, 13 of one preset (from its problem, summary and written specs)."""
    problem = design.problem
    summary = json.loads((designs / preset / "summary.json").read_text(encoding="utf-8"))
    specs = {name: read_spec(designs / preset / f"{name}.json")[1] for name in CONTROLLER_NAMES}
    omega = default_grid(400, 1e-3, 1e5)
    label = "paper's models (Eq. 3, 6)" if preset == "paper" else "our identified models"
    tasks = []
    for channel in problem.channels:
        stem = f"fig4_uncertainty_{preset}_{channel.name}"
        g0 = freqresp(channel.G, omega)[:, 0, 0]
        profiles = np.array([np.abs(freqresp(gp, omega)[:, 0, 0] / g0 - 1.0) for gp in channel.perturbed])
        tasks.append(_task(lambda c=channel, p=profiles, st=stem: df.fig_uncertainty(
            omega, p, np.abs(freqresp(c.W, omega)[:, 0, 0]), c.name, figures / st, title=f"Uncertainty profiles, {label}",
            weight_label="|W| (" + ("Eq. 6" if preset == "paper" else "fitted") + ")"),
            Figure(f"Multiplicative uncertainty profiles and weight, {label}, channel {CHANNEL_SYMBOLS[channel.name]}",
                   "Fig. 4", f"figures/{stem}")))
    tasks.append(_task(lambda: df.fig_controller_bode({"Hinf": specs["Hinf"]}, omega, figures / f"fig6_hinf_bode_{preset}",
                                                      title=f"H∞ controllers ({label})"),
                       Figure(f"Bode plot of the H∞ controllers, {label}", "Fig. 6", f"figures/fig6_hinf_bode_{preset}")))
    first = problem.channels[0]
    tasks.append(_task(lambda: df.fig_closed_loop_gains(
        first, specs["Hinf"][0], omega, figures / f"fig8_singular_values_{preset}", a=first.a_hinf,
        title=f"H∞ closed loop, channel φ ({label}), a = {first.a_hinf:g}, W_u = {first.alpha:g}"),
        Figure(f"Closed-loop gains of the H∞ design, {label}, channel φ", "Fig. 8", f"figures/fig8_singular_values_{preset}")))
    hsv = {name: ch["mu"]["hankel_singular_values"] for name, ch in summary["channels"].items()}
    tasks.append(_task(lambda: df.fig_hankel(hsv, figures / f"fig10_hankel_{preset}", reduced_order=4,
                                             title=f"Hankel singular values of the full μ controllers ({label})"),
                       Figure(f"Hankel singular values of the full μ controllers, {label}", "Fig. 10",
                              f"figures/fig10_hankel_{preset}")))
    tasks.append(_task(lambda: df.fig_rp_mu(
        problem, {"Hinf": specs["Hinf"], "MuReduced": specs["MuReduced"], "MuPaper": specs["MuPaper"]}, omega,
        figures / f"fig12_mu_{preset}", title=f"Robust-performance μ ({label})",
        sample_time=float(summary.get("sample_time") or 0.0) or None),
        Figure(f"Robust-performance μ of the H∞, reduced μ and printed μ controllers, continuous and in the 1 kHz loop, "
               f"{label}", "Fig. 12", f"figures/fig12_mu_{preset}")))
    tasks.append(_task(lambda: df.fig_controller_bode(
        {"Hinf": specs["Hinf"], "MuReduced": specs["MuReduced"]}, omega, figures / f"fig13_controllers_{preset}",
        title=f"H∞ and reduced μ controllers ({label})"),
        Figure(f"Frequency responses of the H∞ and reduced μ controllers, {label}", "Fig. 13",
               f"figures/fig13_controllers_{preset}")))
    return _draw(tasks)


def _step_family(preset, sweep, table, figures, controller, channel, saturation, suffix, what, fig) -> Figure:
    from orchestrator.results import plots

    number = 9 if controller == "Hinf" else 11
    stem = f"fig{number}_{controller}_{channel}_sat{saturation}_{preset}{suffix}"
    plots.plot_step_family(sweep.results, controller, channel, figures / stem, saturation=saturation,
                           configs=sweep.configs, metrics=table, controller_title=CONTROLLER_TITLES[controller])
    return Figure(f"{CONTROLLER_TITLES[controller]}: {what} on {CHANNEL_SYMBOLS[channel]}, all {ROBOTS} robots, "
                  f"{_limit(saturation)}, {preset} preset", f"Fig. {number}{fig}", f"figures/{stem}")


def sweep_figure_set(preset: str, sweep, table, figures: Path) -> list[Figure]:
    """Figs. 9, 11 (steps and received commands of all 16 robots, ±1.5 rad and no saturation) and Fig. 14."""
    from orchestrator.results import plots

    from .analyses import reference_steps

    steps = reference_steps(sweep.results)
    tasks = [lambda c=controller, ch=channel, sat=saturation: _step_family(
                 preset, sweep, table, figures, c, ch, sat, "", f"{abs(steps.get(ch, 0.0)):g} rad step", "")
             for saturation in ("1.5", "none") for controller in ("Hinf", "MuReduced") for channel in ("phi", "gamma")]
    stem = f"fig14_pid_vs_mu_{preset}"
    tasks.append(_task(lambda: plots.plot_tracking_error_comparison(
        sweep.results, figures / stem, controllers=("PID", "MuReduced"), saturation=FIG14_SATURATION,
        configs=sweep.configs, metrics=table),
        Figure(f"Tracking error of PID against reduced μ, {_limit(FIG14_SATURATION)}, {preset} preset", "Fig. 14",
               f"figures/{stem}")))
    return _draw(tasks)


def settled_figure_set(preset: str, sweep, table, figures: Path) -> list[Figure]:
    """Figs. 9 and 11 again for the from-rest study: H∞ and reduced μ on φ, ±1.5 rad."""
    from .analyses import reference_steps

    step = abs(reference_steps(sweep.results).get("phi", 0.0))
    return _draw([lambda c=controller: _step_family(preset, sweep, table, figures, c, "phi", "1.5", "_settled",
                                                           f"{step:g} rad step from rest", ", from rest")
                         for controller in ("Hinf", "MuReduced")])


def large_step_figure_set(preset: str, sweep, table, figures: Path) -> list[Figure]:
    """Figs. 9 and 11 for the large-step study: H∞ and reduced μ, both channels, ±1.5 rad."""
    return _draw([lambda c=controller, ch=channel: _step_family(
                             preset, sweep, table, figures, c, ch, "1.5", "_large_step", "largest step from rest",
                             ", large step")
                         for controller in ("Hinf", "MuReduced") for channel in ("phi", "gamma")])
