"""Drawing the figures of `orchestrator.results.plots`: matplotlib's Agg canvas without pyplot (nothing
global changes), fixed margins, titles, and each file written atomically (`save_figure`).

The data arrive arranged (`plots.StepFamily`, `plots.TrackingErrors`, `plots.Curve`); nothing here
selects or computes them, so this module imports nothing of `plots`.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["save_figure", "step_family_title"]

_CHANNELS = ("phi", "gamma")
_SYMBOLS = {"phi": "φ", "gamma": "γ"}
_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange")


def _figure(height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # Fixed margins: a layout engine would redo the layout on every save (twice its cost here).
    figure = Figure(figsize=(7.0, height))
    figure.subplots_adjust(left=0.12, right=0.97, top=0.91, bottom=0.08, hspace=0.22)
    FigureCanvasAgg(figure)
    return figure


def save_figure(figure, path_stem: str | Path, formats: Sequence[str] = ("png", "pdf")) -> list[Path]:
    """Write ``figure`` as path_stem.<format> for each format, each atomically (temporary file
    in the same folder, then renamed)."""
    from fmibuild.atomic import atomic_path

    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        target = stem.parent / f"{stem.name}.{fmt}"
        with atomic_path(target, suffix=f".{fmt}") as temporary:  # the user's umask, not mkstemp's 0600
            figure.savefig(temporary, format=fmt, dpi=150)
        written.append(target)
    return written


def _style(curve) -> dict:  # a plots.Curve
    if curve.plant == "nominal":
        return {"color": "black", "linewidth": 1.6, "zorder": 3}
    return {"linewidth": 0.8, "alpha": 0.75}


_SUMMARY_WORDS = {"overshoot_pct": ("overshoot", "{:.1f} %"), "settling_time_s": ("2 % settling time", "{:.2f} s"),
                  "peak_u": ("peak |u|", "{:.2f} rad")}


def step_family_title(family, received: bool) -> str:  # a plots.StepFamily
    """The title of a step family: controller, step, saturation, and the worst numbers over the robots.

    When the lower panel draws the command the robot receives (``received``) under a limit, the peak
    of the controller's output is worded as what it is, the command before that limit (it can be far
    above the drawn curves)."""
    symbol = _SYMBOLS[family.channel]
    limited = family.saturation != "none"
    saturation = f"saturation ±{family.saturation} rad" if limited else "no saturation"
    title = f"{family.controller_title or family.controller}: step on {symbol}, {saturation}"
    words = []
    for key, value in family.summary.items():
        if math.isnan(value):
            continue
        if key == "peak_u" and received and limited:
            words.append(f"controller output up to {value:.2f} rad before the ±{family.saturation} rad limit")
        elif key in _SUMMARY_WORDS:
            words.append(f"{_SUMMARY_WORDS[key][0]} {_SUMMARY_WORDS[key][1].format(value)}")
        else:
            words.append(f"{key} {value:.3g}")
    if words:
        where = f"worst over the {len(family.curves)} robots" if len(family.curves) > 1 else "the robot"
        title += f"\n{where}: " + ", ".join(words)
    return title


#: Characters of a 9-pt title line that fit the 7-inch figure's axes width (~5 pt a character).
_TITLE_CHARS = 84


def _wrapped(title: str) -> str:
    """Every line of ``title`` wrapped at `_TITLE_CHARS` (a long second line ran off both edges)."""
    import textwrap

    return "\n".join(part for line in title.split("\n") for part in textwrap.wrap(line, _TITLE_CHARS) or [""])


def _draw_step_family(family, path_stem: str | Path) -> list[Path]:  # a plots.StepFamily
    figure = _figure(6.0)
    top, bottom = figure.subplots(2, 1, sharex=True)
    symbol = _SYMBOLS[family.channel]
    received = all(c.received is not None for c in family.curves)
    for curve in family.curves:
        label = "nominal" if curve.plant == "nominal" else None
        top.plot(curve.time, curve.output, label=label, **_style(curve))
        effort = curve.received if received else curve.command
        if effort is not None:
            bottom.plot(curve.time, effort, **_style(curve))
    reference = family.curves[0]
    top.plot(reference.time, reference.reference, "k--", linewidth=1.0, label="reference")
    perturbed = sum(c.plant != "nominal" for c in family.curves)
    if perturbed:
        top.plot([], [], color="0.5", linewidth=0.8, label=f"perturbed ({perturbed}, in colour)")
    top.set_ylabel(f"{symbol} − {symbol}0 [rad]")
    top.set_title(_wrapped(step_family_title(family, received)), fontsize=9)
    top.grid(True, alpha=0.3)
    top.legend(loc="lower right", fontsize=8)
    if family.saturation != "none":
        try:
            limit = float(family.saturation)
        except ValueError:
            limit = None
        if limit is not None:
            for sign in (1, -1):
                bottom.axhline(sign * limit, color="red", linestyle=":", linewidth=1.0,
                               label="saturation limit" if sign > 0 else None)
            bottom.legend(loc="upper right", fontsize=8)
    bottom.set_ylabel(f"command on {symbol}, " + ("received by the robot" if received else "controller output")
                      + " [rad]")
    bottom.set_xlabel("time [s]")
    bottom.grid(True, alpha=0.3)
    return save_figure(figure, path_stem)


_LINESTYLES = ("--", "-", ":", "-.")


def _draw_tracking_errors(errors, path_stem: str | Path) -> list[Path]:  # a plots.TrackingErrors
    figure = _figure(6.0)
    axes = figure.subplots(len(_CHANNELS), 1, sharex=True)
    for ax, name in zip(axes, _CHANNELS, strict=False):
        for color, style, controller in zip(_COLORS, _LINESTYLES, errors.controllers, strict=False):
            family = errors.curves[name][controller]
            for curve in family:
                nominal = curve.plant == "nominal"
                ax.plot(curve.time, np.abs(curve.error), color=color, linestyle=style,
                        linewidth=1.8 if nominal else 0.7, alpha=1.0 if nominal else 0.35)
            median = errors.summary.get(name, {}).get(controller)
            label = controller + (f" (median IAE over {len(family)} robots {median:.3g} rad·s)"
                                  if median is not None and not math.isnan(median) else "")
            ax.plot([], [], color=color, linestyle=style, linewidth=1.8, label=label)
        saturation = "no saturation" if errors.saturation == "none" else f"saturation ±{errors.saturation} rad"
        # log axis: on a linear one the overshoot region (|e| ~ 1e-3 of a 0.1 rad step) was squashed
        # into the bottom fifth by the step's own initial error
        ax.set_yscale("log")
        top = max((float(np.max(np.abs(c.error))) for f in errors.curves[name].values() for c in f), default=1.0)
        ax.set_ylim(max(top, 1e-12) * 1e-5, max(top, 1e-12) * 2.0)
        ax.set_ylabel(f"tracking error |r − y| on {_SYMBOLS[name]} [rad]", fontsize=8)
        ax.set_title(f"step on {_SYMBOLS[name]}, {saturation}; thick: nominal robot, thin: perturbed", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    return save_figure(figure, path_stem)
