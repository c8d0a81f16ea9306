"""The paper's figures from co-simulation results: data in, PNG + PDF files out (written atomically).

Analysis and drawing are separate (STYLE item 9): `select_step_family` and `select_tracking_errors`
pick and arrange the data (plain arrays, testable without drawing) and return objects whose
``.plot(path_stem)`` draws them; `plot_step_family` and `plot_tracking_error_comparison` do both in
one call. Figures are drawn on matplotlib's Agg canvas without pyplot, so nothing global changes.

- `plot_step_family`: one controller, one stepped channel, every plant variant: responses on top,
  control efforts below — the command the robot receives (after the saturation, `plant.u<i>` when
  recorded, with the limit drawn) — the paper's Figs. 9 (H-infinity) and 11 (reduced mu).
- `plot_tracking_error_comparison`: |e| = |r - y| of two controllers (PID against the reduced mu
  controller by default) on both channels, every plant variant — the paper's Fig. 14.
- `plot_tracking`: reference and output of both channels for runs that are not single steps
  (cones, CSV trajectories).
- `plot_sweep`: all of the above that a sweep's results allow, into one folder (used by
  ``eyecosim sweep``), the figures drawn in parallel by forked processes (`orchestrator.results.forked`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from orchestrator.cosim.config import RunConfig, RunResult
from .forked import in_processes
from .metrics import MetricsTable, has_plant, channel_signals
from orchestrator.cosim.signals import make_signal, step_info

__all__ = [
    "PlotError",
    "Curve",
    "StepFamily",
    "TrackingErrors",
    "select_step_family",
    "select_tracking_errors",
    "plot_step_family",
    "plot_tracking_error_comparison",
    "plot_tracking",
    "plot_sweep",
    "save_figure",
    "step_family_title",
]

_CHANNELS = ("phi", "gamma")
_SYMBOLS = {"phi": "φ", "gamma": "γ"}
_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange")


class PlotError(ValueError):
    """The results asked for are not there (no such controller, channel or signal)."""


def _channel_index(channel: str | int) -> int:
    if channel in (1, "1", "phi"):
        return 1
    if channel in (2, "2", "gamma"):
        return 2
    raise PlotError(f"channel {channel!r}; expected 'phi' (1) or 'gamma' (2)")


@dataclass(frozen=True)
class Curve:
    """One run's signals for one channel: t, output y, reference r, command u (may be None)."""

    run_id: str
    plant: str
    time: np.ndarray
    output: np.ndarray
    reference: np.ndarray
    command: np.ndarray | None
    received: np.ndarray | None = None  # the command after the saturation (plant.u<i>), if recorded

    @property
    def error(self) -> np.ndarray:
        """Tracking error r - y."""
        return self.reference - self.output


def _curve(result: RunResult, config: RunConfig | None, index: int) -> Curve:
    if result.status != "ok" or result.time is None:
        raise PlotError(f"run '{result.run_id}' has status '{result.status}'; nothing to plot")
    t = np.asarray(result.time, dtype=float)
    if config is not None:
        spec = channel_signals(config)[index - 1]
        output_key, command_key, reference = spec.output, spec.command, spec.reference
    else:
        output_key, command_key, reference = f"plant.y{index}", f"controller.u{index}", None
    if output_key not in result.signals:
        raise PlotError(f"run '{result.run_id}': signal '{output_key}' was not recorded; recorded: "
                        f"{', '.join(sorted(result.signals))}")
    reference_key = ".".join(reference.target) if reference is not None else f"controller.r{index}"
    if reference_key in result.signals:
        r = np.asarray(result.signals[reference_key], dtype=float)
    elif reference is not None:
        r = np.asarray(make_signal(reference)(t), dtype=float)
    else:
        raise PlotError(f"run '{result.run_id}': no reference for channel {index}: record "
                        f"'{reference_key}' or pass the run's RunConfig")
    u = result.signals.get(command_key) if command_key else None
    received = result.signals.get(f"plant.u{index}")
    return Curve(result.run_id, str(result.labels.get("plant", "")), t,
                 np.asarray(result.signals[output_key], dtype=float), r,
                 None if u is None else np.asarray(u, dtype=float),
                 None if received is None else np.asarray(received, dtype=float))


def _steps_channel(result: RunResult, config: RunConfig | None, index: int) -> bool:
    """Whether the run steps channel ``index`` (and only it): from the config's references when
    given, else from the recorded references (one varies, the other is constant)."""
    if config is not None:
        specs = channel_signals(config)
        stepped = [s.reference is not None and step_info(s.reference) is not None for s in specs]
        return stepped[index - 1] and sum(stepped) == 1
    varying = []
    for i in (1, 2):
        r = result.signals.get(f"controller.r{i}")
        varying.append(r is not None and float(np.ptp(np.asarray(r, dtype=float))) > 0)
    return varying[index - 1] and sum(varying) == 1


def _has_controller(result: RunResult, config: RunConfig | None) -> bool:
    """Whether something drives the plant's inputs (a connection into plant.u<i>: a controller's command),
    from the config when given, else from the recorded signals; an open-loop run has no step figure."""
    if config is not None:
        return any(spec.command is not None for spec in channel_signals(config))
    return any(f"controller.u{i}" in result.signals for i in (1, 2))


def _plant_order(curves: list[Curve]) -> list[Curve]:
    return sorted(curves, key=lambda c: (c.plant != "nominal", c.plant, c.run_id))


def _configs_by_id(configs: Iterable[RunConfig] | None) -> dict[str, RunConfig]:
    return {} if configs is None else {c.run_id: c for c in configs}


def _filter(results: Iterable[RunResult], **labels: str | None) -> list[RunResult]:
    return [r for r in results if r.status == "ok" and all(
        value is None or str(r.labels.get(key, "")) == str(value) for key, value in labels.items())]


# --------------------------------------------------------------------------------------------
# analysis


@dataclass(frozen=True)
class StepFamily:
    """Step responses and efforts of one controller on one stepped channel, nominal plant first."""

    controller: str
    channel: str
    saturation: str
    curves: tuple[Curve, ...]
    summary: Mapping[str, float] = field(default_factory=dict)  # worst case over the plants
    controller_title: str | None = None  # the controller in words for the title (default: its label)

    def plot(self, path_stem: str | Path) -> list[Path]:
        """Draw (responses on top, efforts below) to ``path_stem``.png and .pdf."""
        return _draw_step_family(self, path_stem)


@dataclass(frozen=True)
class TrackingErrors:
    """|r - y| per controller and stepped channel: {channel: {controller: curves}}."""

    controllers: tuple[str, ...]
    saturation: str
    curves: Mapping[str, Mapping[str, tuple[Curve, ...]]]
    summary: Mapping[str, Mapping[str, float]] = field(default_factory=dict)  # median IAE by ch/ctrl

    def plot(self, path_stem: str | Path) -> list[Path]:
        """Draw one panel per channel to ``path_stem``.png and .pdf."""
        return _draw_tracking_errors(self, path_stem)


def _single_saturation(results: list[RunResult], saturation: str | None, what: str) -> str:
    levels = sorted({str(r.labels.get("saturation", "none")) for r in results})
    if saturation is not None:
        return str(saturation)
    if len(levels) > 1:
        raise PlotError(f"{what}: the results have saturation levels {', '.join(levels)}; "
                        f"choose one with saturation=")
    return levels[0] if levels else "none"


def select_step_family(results: Iterable[RunResult], controller: str, channel: str | int,
                       saturation: str | None = None, configs: Iterable[RunConfig] | None = None,
                       metrics: MetricsTable | None = None) -> StepFamily:
    """The runs of ``controller`` that step ``channel`` (at one saturation level), one curve per
    plant variant; ``metrics`` adds the worst overshoot and settling time over the plants."""
    index = _channel_index(channel)
    name = _CHANNELS[index - 1]
    results = list(results)
    by_id = _configs_by_id(configs)
    mine = _filter(results, controller=controller)
    if not mine:
        known = sorted({str(r.labels.get("controller", "")) for r in results})
        raise PlotError(f"no successful runs of controller {controller!r}; controllers: "
                        f"{', '.join(known) or 'none'}")
    level = _single_saturation(mine, saturation, f"controller {controller!r}")
    chosen = [r for r in _filter(mine, saturation=level)
              if _steps_channel(r, by_id.get(r.run_id), index)]
    if not chosen:
        raise PlotError(f"no run of controller {controller!r} at saturation {level!r} steps "
                        f"channel '{name}' alone")
    curves = _plant_order([_curve(r, by_id.get(r.run_id), index) for r in chosen])
    summary: dict[str, float] = {}
    if metrics is not None:
        rows = [row for row in metrics.rows
                if row["run"] in {c.run_id for c in curves} and row["channel"] == name]
        for key in ("overshoot_pct", "settling_time_s", "peak_u"):
            values = [float(row[key]) for row in rows]
            summary[key] = max(values) if values and not all(math.isnan(v) for v in values) \
                else math.nan
    return StepFamily(controller, name, level, tuple(curves), summary)


def select_tracking_errors(results: Iterable[RunResult],
                           controllers: Sequence[str] = ("PID", "MuReduced"),
                           saturation: str | None = None,
                           configs: Iterable[RunConfig] | None = None,
                           metrics: MetricsTable | None = None) -> TrackingErrors:
    """For each channel, the tracking errors of each controller on the runs that step it."""
    results = list(results)
    by_id = _configs_by_id(configs)
    wanted = [r for r in results if str(r.labels.get("controller", "")) in controllers]
    level = _single_saturation(_filter(wanted), saturation, "tracking errors")
    curves: dict[str, dict[str, tuple[Curve, ...]]] = {}
    summary: dict[str, dict[str, float]] = {}
    for index, name in enumerate(_CHANNELS, start=1):
        curves[name] = {}
        summary[name] = {}
        for controller in controllers:
            chosen = [r for r in _filter(results, controller=controller, saturation=level)
                      if _steps_channel(r, by_id.get(r.run_id), index)]
            if not chosen:
                raise PlotError(f"no run of controller {controller!r} at saturation {level!r} "
                                f"steps channel '{name}' alone")
            family = _plant_order([_curve(r, by_id.get(r.run_id), index) for r in chosen])
            curves[name][controller] = tuple(family)
            if metrics is not None:
                ids = {c.run_id for c in family}
                values = [float(row["iae"]) for row in metrics.rows
                          if row["run"] in ids and row["channel"] == name]
                # the median over the robots: the statistic the report's Fig. 14 claim rows use
                summary[name][controller] = float(np.median(values)) if values else math.nan
    return TrackingErrors(tuple(controllers), level, curves, summary)


# --------------------------------------------------------------------------------------------
# drawing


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


def _style(curve: Curve) -> dict:
    if curve.plant == "nominal":
        return {"color": "black", "linewidth": 1.6, "zorder": 3}
    return {"linewidth": 0.8, "alpha": 0.75}


_SUMMARY_WORDS = {"overshoot_pct": ("overshoot", "{:.1f} %"), "settling_time_s": ("2 % settling time", "{:.2f} s"),
                  "peak_u": ("peak |u|", "{:.2f} rad")}


def step_family_title(family: StepFamily, received: bool) -> str:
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


def _draw_step_family(family: StepFamily, path_stem: str | Path) -> list[Path]:
    figure = _figure(6.0)
    top, bottom = figure.subplots(2, 1, sharex=True)
    symbol = _SYMBOLS[family.channel]
    index = _CHANNELS.index(family.channel) + 1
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


def _draw_tracking_errors(errors: TrackingErrors, path_stem: str | Path) -> list[Path]:
    figure = _figure(6.0)
    axes = figure.subplots(len(_CHANNELS), 1, sharex=True)
    for ax, name in zip(axes, _CHANNELS):
        for color, style, controller in zip(_COLORS, _LINESTYLES, errors.controllers):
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


def plot_step_family(results: Iterable[RunResult], controller: str, channel: str | int,
                     path_stem: str | Path, *, saturation: str | None = None,
                     configs: Iterable[RunConfig] | None = None,
                     metrics: MetricsTable | None = None, controller_title: str | None = None) -> list[Path]:
    """Figs. 9/11: responses and efforts of ``controller`` on every plant for a step on
    ``channel``; writes path_stem.png and path_stem.pdf and returns their paths. ``controller_title``:
    the controller in words for the title (e.g. "reduced μ (order 4)"; default: its label)."""
    family = select_step_family(results, controller, channel, saturation, configs, metrics)
    if controller_title:
        family = dataclasses.replace(family, controller_title=controller_title)
    return family.plot(path_stem)


def plot_tracking_error_comparison(results: Iterable[RunResult], path_stem: str | Path, *,
                                   controllers: Sequence[str] = ("PID", "MuReduced"),
                                   saturation: str | None = None,
                                   configs: Iterable[RunConfig] | None = None,
                                   metrics: MetricsTable | None = None) -> list[Path]:
    """Fig. 14: |tracking error| of ``controllers`` on both channels and every plant; writes
    path_stem.png and path_stem.pdf and returns their paths."""
    return select_tracking_errors(results, controllers, saturation, configs, metrics).plot(path_stem)


def plot_tracking(results: Iterable[RunResult], path_stem: str | Path,
                  configs: Iterable[RunConfig] | None = None) -> list[Path]:
    """Reference (dashed) and output of both channels for each run given, plus |e| below."""
    results = [r for r in results if r.status == "ok"]
    if not results:
        raise PlotError("no successful runs to plot")
    by_id = _configs_by_id(configs)
    figure = _figure(7.0)
    axes = figure.subplots(3, 1, sharex=True)
    for k, result in enumerate(results):
        color = f"C{k % 10}"
        curves = [_curve(result, by_id.get(result.run_id), index) for index in (1, 2)]
        for curve, ax in zip(curves, axes[:2]):
            ax.plot(curve.time, curve.output, color=color, linewidth=1.0,
                    label=result.run_id if ax is axes[0] else None)
            ax.plot(curve.time, curve.reference, color=color, linestyle="--", linewidth=0.8)
        axes[2].plot(curves[0].time, np.hypot(curves[0].error, curves[1].error), color=color,
                     linewidth=1.0)
    axes[0].set_ylabel("φ − φ0 [rad]")
    axes[1].set_ylabel("γ − γ0 [rad]")
    axes[2].set_ylabel("|(e_φ, e_γ)| [rad]")
    axes[2].set_xlabel("t [s]")
    axes[0].set_title("tracking: output (solid) and reference (dashed)")
    axes[0].legend(loc="upper right", fontsize=7)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return save_figure(figure, path_stem)


def _file_part(text: str) -> str:
    from .output_folder import file_name  # shortened (with a hash) when too long for a file name

    return file_name("".join(ch if ch.isalnum() or ch in "._=+-" else "_" for ch in text), ".png")[:-4]


def plot_sweep(results: Iterable[RunResult], configs: Iterable[RunConfig] | None,
               out_dir: str | Path, metrics: MetricsTable | None = None) -> list[Path]:
    """Every figure the results allow, into ``out_dir``: a step family per controller, saturation
    level and stepped channel (``step_<controller>_<channel>_sat<level>``), the PID-vs-MuReduced
    tracking errors per level (``tracking_error_PID_vs_MuReduced_sat<level>``) when both ran, and a
    tracking plot per controller for the runs that are not single steps. Returns the files."""
    from .metrics import compute_metrics

    configs = list(configs) if configs is not None else None
    by_id = _configs_by_id(configs)
    # only runs with a plant have channels to draw (a sweep of other FMUs gives no figures), and only
    # closed-loop ones: every figure shows a controller's command against its reference
    results = [r for r in results if r.status == "ok" and (
        has_plant(by_id[r.run_id]) if r.run_id in by_id else "plant.y1" in r.signals)
        and _has_controller(r, by_id.get(r.run_id))]
    if metrics is None and configs is not None:
        metrics = compute_metrics(results, configs)
    out_dir = Path(out_dir)
    tasks = []  # one figure each, drawn in parallel (orchestrator.results.forked)
    controllers = sorted({str(r.labels.get("controller", "")) for r in results})
    levels = sorted({str(r.labels.get("saturation", "none")) for r in results})
    for controller in controllers:
        for level in levels:
            for index, name in enumerate(_CHANNELS, start=1):
                if any(_steps_channel(r, by_id.get(r.run_id), index)
                       for r in _filter(results, controller=controller, saturation=level)):
                    stem = out_dir / _file_part(f"step_{controller}_{name}_sat{level}")
                    tasks.append(lambda c=controller, n=name, s=stem, lv=level: plot_step_family(
                        results, c, n, s, saturation=lv, configs=configs, metrics=metrics))
        others = [r for r in _filter(results, controller=controller)
                  if not any(_steps_channel(r, by_id.get(r.run_id), i) for i in (1, 2))]
        if others:
            stem = out_dir / _file_part(f"tracking_{controller or 'runs'}")
            tasks.append(lambda o=others, s=stem: plot_tracking(o, s, configs=configs))
    if {"PID", "MuReduced"} <= set(controllers):
        for level in levels:
            try:
                errors = select_tracking_errors(results, ("PID", "MuReduced"), level, configs, metrics)
            except PlotError:
                continue  # not both channels stepped by both controllers at this level
            stem = out_dir / _file_part(f"tracking_error_PID_vs_MuReduced_sat{level}")
            tasks.append(lambda e=errors, s=stem: e.plot(s))
    return [path for paths in in_processes(tasks) for path in paths]
