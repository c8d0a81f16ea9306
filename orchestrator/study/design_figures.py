"""The paper's design-side figures (Figs. 3, 4, 6, 8, 10, 12, 13): data in, PNG + PDF files out.

Each ``fig_*`` function takes computed data (identification results, design problems, controllers as
`control.StateSpace`) and writes ``path_stem.png`` and ``path_stem.pdf`` atomically through
`orchestrator.results.plots.save_figure`; it returns the written paths. Nothing here computes a design: the
analysis numbers come from `controller_fmu.loops` and `controller_fmu.mu`, the same functions the
design summary uses, so a figure and the summary cannot disagree.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from orchestrator.results.plots import save_figure

from .paper import CHANNEL_SYMBOLS as _SYMBOL
from .paper import CONTROLLER_TITLES

__all__ = [
    "fig_decoupling",
    "fig_uncertainty",
    "fig_controller_bode",
    "fig_closed_loop_gains",
    "fig_hankel",
    "fig_rp_mu",
]

_COLORS = {"Hinf": "tab:red", "MuFull": "tab:green", "MuReduced": "tab:blue", "MuPaper": "tab:purple",
           "PID": "tab:orange"}


def _figure(rows: int, cols: int = 1, height: float | None = None):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(7.0 if cols == 1 else 10.0, height or 3.0 * rows))
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, cols, squeeze=False)
    return figure, axes


def _finish(figure, path_stem) -> list[Path]:
    if figure.get_layout_engine() is None:
        figure.tight_layout()
    return save_figure(figure, path_stem)


def _panel_layout(figure, title: str) -> None:
    """Side-by-side channel panels: one figure title above them (the panels say only their channel),
    laid out by constrained layout, which makes room for the title and for legends below the axes."""
    figure.set_layout_engine("constrained")
    figure.suptitle(title)


def fig_decoupling(cross, path_stem) -> list[Path]:
    """Fig. 3: a sinusoid on channel 1 (u2 = 0) through the IDC inner loop; both outputs."""
    figure, axes = _figure(2, height=5.0)
    top, bottom = axes[0, 0], axes[1, 0]
    top.plot(cross.t, cross.u1, "k--", linewidth=1.0, label="u1 (command)")
    top.plot(cross.t, cross.y1, color="tab:blue", label="y1 = φ − φ0")
    top.set_ylabel("channel 1 (φ) [rad]")
    top.legend(loc="upper right")
    top.set_title(f"IDC + PD inner loop, {cross.variant} robot: sinusoid on channel 1")
    bottom.plot(cross.t, cross.y2, color="tab:red", label="y2 = γ − γ0")
    bottom.set_ylabel("channel 2 (γ) [rad]")
    bottom.set_xlabel("time [s]")
    bottom.legend(loc="upper right")
    bottom.text(0.01, 0.04, f"max|y2| / max|y1| = {cross.coupling_ratio:.2e}", transform=bottom.transAxes)
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    return _finish(figure, path_stem)


def fig_uncertainty(omega: np.ndarray, profiles: np.ndarray, weight_magnitude: np.ndarray, channel: str,
                    path_stem, *, title: str, weight_label: str) -> list[Path]:
    """Fig. 4: the multiplicative uncertainty profiles |G_p/G_o − 1| (Eq. 5) and the weight |W|."""
    figure, axes = _figure(1, height=4.0)
    ax = axes[0, 0]
    drawn = 0
    for row in np.atleast_2d(profiles):
        if np.all(row == 0):  # the nominal against itself
            continue
        ax.loglog(omega, row, color="0.5", linewidth=0.8)
        drawn += 1
    ax.loglog(omega, weight_magnitude, color="tab:red", linewidth=2.0, label=weight_label)
    # the models drawn are the preset's other identified models, the nominal robot's among them
    # when it is not the median (the old legend said "perturbed robots" for all of them)
    ax.plot([], [], color="0.5", linewidth=0.8, label=f"|G_p/G_o − 1| of the {drawn} other identified models")
    ax.set_xlabel("frequency ω [rad/s]")
    ax.set_ylabel("relative model error (1 = 100 %)")
    ax.set_title(f"{title}, channel {_SYMBOL.get(channel, channel)}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower right")
    return _finish(figure, path_stem)


def fig_controller_bode(controllers: Mapping[str, Sequence], omega: np.ndarray, path_stem, *,
                        title: str, channels: Sequence[str] = ("phi", "gamma")) -> list[Path]:
    """Figs. 6 and 13: Bode magnitude and phase of controllers (name -> one system per channel)."""
    from controller_fmu.loops import freqresp

    figure, axes = _figure(2, len(channels), height=6.0)
    _panel_layout(figure, title)
    for j, channel in enumerate(channels):
        mag_ax, phase_ax = axes[0, j], axes[1, j]
        for name, systems in controllers.items():
            response = freqresp(systems[j], omega)[:, 0, 0]
            color = _COLORS.get(name)
            label = CONTROLLER_TITLES.get(name, name)
            mag_ax.semilogx(omega, 20 * np.log10(np.abs(response)), color=color, label=label)
            phase_ax.semilogx(omega, np.degrees(np.unwrap(np.angle(response))), color=color, label=label)
        mag_ax.set_title(f"channel {_SYMBOL.get(channel, channel)}")
        mag_ax.set_ylabel("controller gain |K| [dB]")
        phase_ax.set_ylabel("controller phase ∠K [deg]")
        phase_ax.set_xlabel("frequency ω [rad/s]")
        for ax in (mag_ax, phase_ax):
            ax.grid(True, which="both", alpha=0.3)
        mag_ax.legend(loc="best")
    return _finish(figure, path_stem)


def fig_closed_loop_gains(channel_problem, controller, omega: np.ndarray, path_stem, *, a: float,
                          title: str) -> list[Path]:
    """Fig. 8: σ̄ of the mixed-sensitivity closed loop and its parts |W_s S|, |W_u K S|, |W T|."""
    from controller_fmu.loops import freqresp, loop_response
    from controller_fmu.weights import effort_weight, performance_weight

    loop = loop_response(channel_problem.G, controller, omega)
    ws = np.abs(freqresp(performance_weight(a), omega)[:, 0, 0] * loop.S)
    wu = np.abs(freqresp(effort_weight(channel_problem.alpha), omega)[:, 0, 0] * loop.KS)
    wt = np.abs(freqresp(channel_problem.W, omega)[:, 0, 0] * loop.T)
    sigma = np.sqrt(ws**2 + wu**2 + wt**2)  # the stacked column [W_s S; W_u K S; W T] is one column
    figure, axes = _figure(1, height=4.0)
    ax = axes[0, 0]
    ax.semilogx(omega, sigma, color="tab:blue", linewidth=2.0, label="σ̄ of the closed loop (Eq. 7)")
    ax.semilogx(omega, ws, "--", color="tab:red", label="|W_s S|: tracking performance")
    ax.semilogx(omega, wu, "-.", color="black", label="|W_u K S|: control effort")
    ax.semilogx(omega, wt, color="tab:green", label="|W T|: robust stability")
    ax.set_xlabel("frequency ω [rad/s]")
    ax.set_ylabel("weighted gain (H∞ bound γ ≈ 1)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best")
    return _finish(figure, path_stem)


def fig_hankel(hsv: Mapping[str, Sequence[float]], path_stem, *, reduced_order: int, title: str) -> list[Path]:
    """Fig. 10: Hankel singular values of the full-order μ controller per channel."""
    figure, axes = _figure(1, height=4.0)
    ax = axes[0, 0]
    width = 0.4
    for j, (channel, values) in enumerate(hsv.items()):
        index = np.arange(1, len(values) + 1) + (j - 0.5) * width
        ax.bar(index, values, width=width, label=f"channel {_SYMBOL.get(channel, channel)}")
    ax.axvline(reduced_order + 0.5, color="black", linestyle="--", linewidth=1.0,
               label=f"kept: order {reduced_order}")
    ax.set_yscale("log")
    ax.set_xlabel("state of the balanced full-order μ controller")
    ax.set_ylabel("Hankel singular value")
    ax.set_title(title)
    ax.grid(True, axis="y", which="both", alpha=0.3)
    ax.legend(loc="upper right")
    return _finish(figure, path_stem)


def fig_rp_mu(problem, controllers: Mapping[str, Sequence], omega: np.ndarray, path_stem, *,
              title: str, sample_time: float | None = None) -> list[Path]:
    """Fig. 12: robust-performance μ over frequency (W_s(a_mu)) for each controller and channel; with
    ``sample_time`` also the sampled loop's μ (dashed, ZOH controller and plant, up to π/h)."""
    from controller_fmu.mu import analyse_controller
    from controller_fmu.sampled import nyquist_frequency, sampled_grid, sampled_rp_mu

    figure, axes = _figure(1, len(problem.channels), height=5.5)
    _panel_layout(figure, title)
    for j, channel in enumerate(problem.channels):
        ax = axes[0, j]
        for name, systems in controllers.items():
            analysis = analyse_controller(channel, systems[j], omega=omega)
            label = CONTROLLER_TITLES.get(name, name)
            ax.semilogx(omega, analysis.mu, color=_COLORS.get(name), label=f"{label} (peak {analysis.peak_mu:.3f})")
            if sample_time:
                sampled = sampled_rp_mu(channel, systems[j], sample_time,
                                        omega=sampled_grid(sample_time, low=float(omega[0])))
                ax.semilogx(sampled.omega, sampled.mu, "--", color=_COLORS.get(name), linewidth=1.0,
                            label=f"{label}, 1 kHz loop (peak {sampled.peak_mu:.3f})")
        if sample_time:
            ax.axvline(nyquist_frequency(sample_time), color="0.4", linewidth=0.8, linestyle="-.",
                       label="π/h (Nyquist frequency)")
        ax.axhline(1.0, color="black", linewidth=0.8, linestyle=":")
        ax.set_title(f"channel {_SYMBOL.get(channel.name, channel.name)}")
        ax.set_xlabel("frequency ω [rad/s]")
        ax.set_ylabel("robust-performance μ (< 1: guaranteed)")
        ax.grid(True, which="both", alpha=0.3)
        # below the axes: inside, the legend hid the printed Cμ2's μ peak of 1.6 (the report's headline)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=7, ncol=1)
    return _finish(figure, path_stem)
