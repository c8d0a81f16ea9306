"""The paper's figures from co-simulation results: data in, PNG + PDF files out (written atomically).

Analysis and drawing are separate (STYLE item 9): `select_step_family` and `select_tracking_errors`
pick and arrange the data (plain arrays, testable without drawing) and return objects whose
``.plot(path_stem)`` draws them; `plot_step_family` and `plot_tracking_error_comparison` do both in
one call. Figures are drawn on matplotlib's Agg canvas without pyplot, so nothing global changes
(`orchestrator.results.figures`: the drawing and saving).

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
from orchestrator.cosim.signals import make_signal, step_info

from .figures import _CHANNELS, _draw_step_family, _draw_tracking_errors, _figure, save_figure, step_family_title
from .forked import in_processes
from .metrics import MetricsTable, channel_signals, has_plant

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
# drawing and selecting in one call (the drawing itself: orchestrator.results.figures)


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
        for curve, ax in zip(curves, axes[:2], strict=False):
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
