"""The paper end to end, and its report (`reproduce(out)`, the library behind ``eyecosim reproduce``).

Stages (each printed with its time): build the robot and saturation FMUs; design both presets
(`paper`: the printed models; `identified`: ours, identified on the robot FMU); build each preset's
controller FMUs; run the paper's sweep (`scenarios/paper.toml`) with each preset's controllers; draw
the figures; write ``DIR/report/`` (index.html, report.md, claims.json, figures/*.png|pdf).

Everything goes under DIR (fmus/, designs/, sweep/<preset>/, report/, and manifest.json listing every
file), nothing elsewhere: DIR is checked and locked before any work starts (a second command on it
is refused at once), everything is written into a staging folder beside it that replaces DIR in one
rename at the end, so a failed, interrupted or killed reproduction leaves DIR as it was.
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import sys
import time
from pathlib import Path

from fmibuild.paths import scenario_file

__all__ = ["reproduce", "ReproduceError", "PRESETS", "PAPER_SCENARIO",
           "SETTLED_SCENARIO", "LARGE_STEP_SCENARIO"]

PAPER_SCENARIO = scenario_file("paper.toml")  # the checkout's scenarios/, or the wheel's copy
SETTLED_SCENARIO = scenario_file("paper_settled.toml")
LARGE_STEP_SCENARIO = scenario_file("paper_large_step.toml")
PRESETS = ("paper", "identified")
_CONTROLLERS = ("Hinf", "MuFull", "MuReduced", "MuPaper", "PID")


class ReproduceError(RuntimeError):
    """A stage of the reproduction failed; the message names the stage and the cause."""


class _Stages:
    """Prints each stage with its wall time and keeps the times for the report."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.times: dict[str, float] = {}
        self.start = time.perf_counter()

    def run(self, name: str, fn):
        print(f"[reproduce] {name} ...", file=self.stream, flush=True)
        started = time.perf_counter()
        try:
            value = fn()
        except ReproduceError:
            raise
        except Exception as exc:  # every stage's own error, wrapped with the stage's name
            raise ReproduceError(f"stage '{name}' failed: {type(exc).__name__}: {exc}") from exc
        self.times[name] = time.perf_counter() - started
        print(f"[reproduce] {name}: done in {self.times[name]:.1f} s", file=self.stream, flush=True)
        return value


REPRODUCE_OUTPUTS = ("fmus", "designs", "sweep", "report", "manifest.json")


def _write_manifest(stage: Path, presets, started: float) -> None:
    """``manifest.json`` of the whole reproduction: versions, git, and every file of the set (last)."""
    import datetime

    from fmibuild.atomic import write_text

    from orchestrator.results.export import git_revision, package_versions
    from orchestrator.results.output_folder import list_files

    manifest = {
        "format": "eyecosim-reproduce-manifest", "format_version": 1,
        "created": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "presets": list(presets), "versions": package_versions(), "git": git_revision(),
        "wall_time_s": time.perf_counter() - started,
        "files": sorted([*list_files(stage), "manifest.json"]),
    }
    write_text(stage / "manifest.json", json.dumps(manifest, indent=2) + "\n")


def _build_plant(fmu_dir: Path) -> dict[str, Path]:
    """The robot and saturation FMUs: native in fmu_dir (pythonfmu flavour in fmu_dir/python)."""
    from controller_fmu.fmu_build import build_native_saturation_fmu, build_saturation_fmu
    from plant_fmu.build import build_native_plant_fmu, build_plant_fmu

    from orchestrator.fmu_build import build_default_flavour

    return {"DiamondRobot": build_default_flavour(build_plant_fmu, build_native_plant_fmu, fmu_dir),
            "Saturation": build_default_flavour(build_saturation_fmu, build_native_saturation_fmu, fmu_dir)}


def _gravity_drift(t_end: float = 3.0, h: float = 1e-3) -> tuple[float, str]:
    """The largest |y| after ``t_end`` with u = 0 over the plant variants, and which variant: the sag
    that the nominal-parameter IDC leaves on a perturbed robot (pure model, equal to the FMU)."""
    import dataclasses

    from plant_fmu.robot import Plant, PlantConfig
    from plant_fmu.variants import plant_variants

    worst, which = 0.0, "nominal"
    for name, parameters in plant_variants():
        plant = Plant(dataclasses.replace(PlantConfig(), **parameters))
        plant.reset()
        for _ in range(round(t_end / h)):
            plant.do_step(h, 0.0, 0.0, 0.0, 0.0)
        drift = max(abs(plant.y1), abs(plant.y2))
        if drift > worst:
            worst, which = drift, name
    return worst, which


def _sampling_note(preset: str, designs: Path, rows: list[dict]) -> str:
    """How much the 1 kHz sampled-data loop changes each controller's overshoot on the nominal robot:
    the continuous loop with the robot's exact nominal channel Kp/(s² + Kd s + Kp) against the sweep's
    nominal, unsaturated run."""
    import control

    from controller_fmu.loops import step_metrics
    from controller_fmu.spec import read_spec
    from plant_fmu.robot import PlantConfig

    cfg = PlantConfig()
    plants = {"phi": control.tf([cfg.Kp1], [1.0, cfg.Kd1, cfg.Kp1]),
              "gamma": control.tf([cfg.Kp2], [1.0, cfg.Kd2, cfg.Kp2])}
    parts = []
    for name in _CONTROLLERS:
        systems = read_spec(designs / preset / f"{name}.json")[1]
        for (channel, G), K in zip(plants.items(), systems):
            continuous = step_metrics(G, K).overshoot_pct
            sampled = [float(r["overshoot_pct"]) for r in rows
                       if r["controller"] == name and r["plant"] == "nominal" and r["saturation"] == "none"
                       and r["channel"] == channel and r["reference"] == f"step_{channel}"]
            if sampled:
                parts.append(f"{name} {channel} {continuous:.1f} → {sampled[0]:.1f} %")
    return (f"Sampling ({preset} preset): overshoot of the continuous loop with the robot's exact nominal "
            f"channel Kp/(s² + Kd s + Kp) → the 1 kHz sampled-data loop on the nominal robot FMU (no "
            f"saturation): " + "; ".join(parts) + ".")


def _design(preset: str, designs: Path, plant_fmu: Path):
    from controller_fmu.design import run_design, write_design

    result = run_design(preset, plant_fmu=plant_fmu)
    write_design(result, designs)
    return result


def _build_controllers(preset: str, designs: Path, fmu_dir: Path, shared: dict[str, Path]) -> Path:
    """The preset's controller FMUs in fmu_dir/<preset>/, next to links to the robot and saturation."""
    from controller_fmu.fmu_build import build_controller_fmu, build_native_controller_fmu

    from orchestrator.fmu_build import build_default_flavour

    target = fmu_dir / preset
    target.mkdir(parents=True, exist_ok=True)
    for name, path in shared.items():
        link = target / path.name
        if link.exists() or link.is_symlink():
            link.unlink()
        try:
            os.link(path, link)
        except OSError:
            shutil.copy2(path, link)
    for name in _CONTROLLERS:
        spec = designs / preset / f"{name}.json"
        build_default_flavour(lambda folder: build_controller_fmu(spec, folder, name),
                              lambda python_fmu, folder: build_native_controller_fmu(spec, python_fmu, folder, name),
                              target)
    return target


def _sweep(scenario: Path, fmu_dir: Path, out: Path, jobs: int | None):
    from orchestrator.sweep.executors import LocalExecutor, Progress, default_jobs
    from orchestrator.sweep.pipeline import execute, prepare

    prepared = prepare(str(scenario), str(fmu_dir))
    runs = list(prepared.runs)
    executor = LocalExecutor(jobs or default_jobs())
    sweep = execute(prepared, runs, executor, Progress(len(runs), stream=sys.stderr), jobs=executor.jobs)
    if sweep.failed:
        names = ", ".join(r.run_id for r in sweep.failed[:5])
        raise ReproduceError(f"{len(sweep.failed)} of {len(runs)} runs failed ({names}…): "
                             f"{sweep.failed[0].error}")
    out.mkdir(parents=True, exist_ok=True)
    sweep.to_hdf5(out / "results.h5")
    sweep.to_mat(out / "results.mat")
    table = sweep.metrics()
    table.to_csv(out / "metrics.csv")
    from orchestrator.results.output_folder import list_files

    sweep.write_manifest(out / "manifest.json", files=[*list_files(out), "manifest.json"])
    return sweep, table


def _design_figures(preset: str, design, designs: Path, figures: Path) -> list:
    """Figs. 4, 6, 8, 10, 12, 13 of one preset (from its problem, summary and written specs)."""
    import numpy as np

    from controller_fmu.loops import default_grid
    from controller_fmu.loops import freqresp
    from controller_fmu.spec import read_spec

    from . import design_figures as df
    from .report import Figure

    problem = design.problem
    summary = json.loads((designs / preset / "summary.json").read_text(encoding="utf-8"))
    specs = {name: read_spec(designs / preset / f"{name}.json")[1] for name in _CONTROLLERS}
    omega = default_grid(400, 1e-3, 1e5)
    out: list = []
    label = "paper's models (Eq. 3, 6)" if preset == "paper" else "our identified models"
    for channel in problem.channels:
        stem = f"fig4_uncertainty_{preset}_{channel.name}"
        g0 = freqresp(channel.G, omega)[:, 0, 0]
        profiles = np.array([np.abs(freqresp(gp, omega)[:, 0, 0] / g0 - 1.0) for gp in channel.perturbed])
        df.fig_uncertainty(omega, profiles, np.abs(freqresp(channel.W, omega)[:, 0, 0]), channel.name,
                           figures / stem, title=f"Uncertainty profiles, {label}",
                           weight_label="|W| (" + ("Eq. 6" if preset == "paper" else "fitted") + ")")
        out.append(Figure(f"Multiplicative uncertainty profiles and weight, {preset} preset, channel {channel.name}",
                          "Fig. 4", f"figures/{stem}"))
    df.fig_controller_bode({"Hinf": specs["Hinf"]}, omega, figures / f"fig6_hinf_bode_{preset}",
                           title=f"H∞ controllers ({preset})")
    out.append(Figure(f"Bode plot of the H∞ controllers, {preset} preset", "Fig. 6", f"figures/fig6_hinf_bode_{preset}"))
    first = problem.channels[0]
    df.fig_closed_loop_gains(first, specs["Hinf"][0], omega, figures / f"fig8_singular_values_{preset}",
                             a=first.a_hinf, title=f"H∞ closed loop, channel φ ({preset}), a = {first.a_hinf:g}, "
                                                   f"W_u = {first.alpha:g}")
    out.append(Figure(f"Closed-loop singular values of the H∞ design, {preset} preset, channel φ", "Fig. 8",
                      f"figures/fig8_singular_values_{preset}"))
    hsv = {name: ch["mu"]["hankel_singular_values"] for name, ch in summary["channels"].items()}
    df.fig_hankel(hsv, figures / f"fig10_hankel_{preset}", reduced_order=4,
                  title=f"Hankel singular values of the full μ controllers ({preset})")
    out.append(Figure(f"Hankel singular values of the μ controllers, {preset} preset", "Fig. 10",
                      f"figures/fig10_hankel_{preset}"))
    df.fig_rp_mu(problem, {"Hinf": specs["Hinf"], "MuReduced": specs["MuReduced"], "MuPaper": specs["MuPaper"]},
                 omega, figures / f"fig12_mu_{preset}", title=f"RP μ ({preset})")
    out.append(Figure(f"Robust-performance μ of the H∞, reduced μ and printed μ controllers, {preset} preset",
                      "Fig. 12", f"figures/fig12_mu_{preset}"))
    df.fig_controller_bode({"Hinf": specs["Hinf"], "MuReduced": specs["MuReduced"]}, omega,
                           figures / f"fig13_controllers_{preset}", title=f"H∞ and reduced μ ({preset})")
    out.append(Figure(f"Frequency responses of the H∞ and reduced μ controllers, {preset} preset", "Fig. 13",
                      f"figures/fig13_controllers_{preset}"))
    return out


def _sweep_figures(preset: str, sweep, table, figures: Path) -> list:
    """Figs. 9, 11 (steps and efforts of all 16 robots, saturation ±1.5 rad and none) and Fig. 14."""
    from orchestrator.results import plots
    from .report import Figure

    out = []
    for saturation in ("1.5", "none"):
        for controller, number in (("Hinf", 9), ("MuReduced", 11)):
            for channel in ("phi", "gamma"):
                fig = f"Fig. {number}"
                stem = f"fig{number}_{controller}_{channel}_sat{saturation}_{preset}"
                plots.plot_step_family(sweep.results, controller, channel, figures / stem, saturation=saturation,
                                       configs=sweep.configs, metrics=table)
                out.append(Figure(f"{controller}: step on {channel}, all 16 robots, saturation {saturation}, "
                                  f"{preset} preset", fig, f"figures/{stem}"))
    stem = f"fig14_pid_vs_mu_{preset}"
    plots.plot_tracking_error_comparison(sweep.results, figures / stem, controllers=("PID", "MuReduced"),
                                         saturation="1.5", configs=sweep.configs, metrics=table)
    out.append(Figure(f"Tracking error of PID against reduced μ, saturation 1.5, {preset} preset", "Fig. 14",
                      f"figures/{stem}"))
    return out


def _settled_figures(preset: str, sweep, table, figures: Path) -> list:
    """Fig. 11 again for the settled study: reduced μ and H∞ on φ, saturation ±1.5 rad."""
    from orchestrator.results import plots
    from .report import Figure

    out = []
    for controller, number in (("Hinf", 9), ("MuReduced", 11)):
        stem = f"fig{number}_{controller}_phi_sat1.5_{preset}_settled"
        plots.plot_step_family(sweep.results, controller, "phi", figures / stem, saturation="1.5",
                               configs=sweep.configs, metrics=table)
        out.append(Figure(f"{controller}: step on phi at 1.5 s from rest, all 16 robots, saturation 1.5, "
                          f"{preset} preset", f"Fig. {number}, settled start", f"figures/{stem}"))
    return out


def _uncertainty_claims(preset: str, design) -> list:
    """Eq. 5 against the preset's W: the perturbed models' profiles |G_p/G_o − 1| on the Fig. 4 grid."""
    import numpy as np

    from controller_fmu.loops import default_grid, freqresp

    from .report import uncertainty_claims

    omega = default_grid(400, 1e-3, 1e5)
    out = []
    for channel in design.problem.channels:
        g0 = freqresp(channel.G, omega)[:, 0, 0]
        profiles = np.array([np.abs(freqresp(gp, omega)[:, 0, 0] / g0 - 1.0) for gp in channel.perturbed])
        out += uncertainty_claims(preset, channel.name, omega, profiles, np.abs(freqresp(channel.W, omega)[:, 0, 0]),
                                  source=f"designs/{preset} (problem)")
    return out


def _large_step_figures(preset: str, sweep, table, figures: Path) -> list:
    """Figs. 9 and 11 for the large-step study: H∞ and reduced μ, both channels, saturation ±1.5 rad."""
    from orchestrator.results import plots
    from .report import Figure

    out = []
    for controller, number in (("Hinf", 9), ("MuReduced", 11)):
        for channel in ("phi", "gamma"):
            stem = f"fig{number}_{controller}_{channel}_sat1.5_{preset}_large_step"
            plots.plot_step_family(sweep.results, controller, channel, figures / stem, saturation="1.5",
                                   configs=sweep.configs, metrics=table)
            out.append(Figure(f"{controller}: large step on {channel} at 1.5 s from rest, all 16 robots, "
                              f"saturation ±1.5 rad, {preset} preset", f"Fig. {number}, large step",
                              f"figures/{stem}"))
    return out


def _large_step_note(small_rows: list[dict], large_rows: list[dict]) -> str:
    """Which steps the paper's Figs. 9 and 11 most likely show, from the numbers: how much the ±1.5 rad
    limit acts and what it does to the overshoot, with the 0.1 rad step and with the large steps (H∞ and
    reduced μ, all robots), and how large |u| gets without a limit."""
    def pick(rows, saturation):
        return [r for r in rows if r["reference"] == f"step_{r['channel']}" and r["saturation"] == saturation
                and r["controller"] in ("Hinf", "MuReduced")]

    def worst(rows, key, scale=1.0):
        values = [float(r[key]) for r in rows if r.get(key) not in ("", None)]
        return scale * max(values) if values else float("nan")

    small_clip = worst(pick(small_rows, "1.5"), "saturated_fraction", 100)
    small_os = worst(pick(small_rows, "1.5"), "overshoot_pct")
    large_clip = worst(pick(large_rows, "1.5"), "saturated_fraction", 100)
    large_os = worst(pick(large_rows, "1.5"), "overshoot_pct")
    free_os = worst(pick(large_rows, "none"), "overshoot_pct")
    free_peak = worst(pick(large_rows, "none"), "peak_u")
    return (f"Step size. The paper's Sec. V and the captions of Figs. 9, 11 and 14 say unit step; "
            f"scenarios/paper.toml steps by 0.1 rad, and the ±1.5 rad limit then clips at most {small_clip:.2g} % "
            f"of the H∞ and reduced-μ samples (worst overshoot {small_os:.1f} %). With the largest steps the "
            f"workspace allows (1 rad on φ, −0.5 rad on γ; scenarios/paper_large_step.toml) it clips up to "
            f"{large_clip:.2g} % and the worst overshoot is {large_os:.1f} % (the controllers' slow, integrating modes "
            f"wind up while the command is clipped), against {free_os:.1f} % without a limit, where |u| reaches {free_peak:.3g} rad. "
            f"The paper claims < 20 % with its saturation block in place and says α was chosen \"to avoid "
            f"reaching the saturation limit\"; so its figures most likely show the unit step on φ as written "
            f"(on γ a unit step from 50° would pass the singularity at 90°) with a limit that the command "
            f"hardly reaches — a limit as tight as our ±1.5 rad with that step would show the windup "
            f"overshoot above.")


def reproduce(out: Path, *, presets=PRESETS, jobs: int | None = None, scenario: Path = PAPER_SCENARIO,
              settled_scenario: Path | None = SETTLED_SCENARIO,
              large_step_scenario: Path | None = LARGE_STEP_SCENARIO, stream=None) -> Path:
    """Run the whole chain into ``out``; returns the report's index.html.

    ``out`` is checked and locked before any work starts; everything is written into a staging
    folder beside it that replaces it in one rename at the end (`orchestrator.results.output_folder`), so a
    failed, interrupted or killed reproduction leaves ``out`` as it was."""
    from orchestrator.results.output_folder import OutputFolder, OutputFolderError

    started = time.perf_counter()
    try:
        with OutputFolder(out, "reproduce", REPRODUCE_OUTPUTS) as folder:
            index = _reproduce_into(folder.stage, presets=presets, jobs=jobs, scenario=scenario,
                                    settled_scenario=settled_scenario, large_step_scenario=large_step_scenario,
                                    stream=stream)
            _write_manifest(folder.stage, presets, started)
            relative = index.relative_to(folder.stage)
            folder.commit()
    except OutputFolderError as exc:
        raise ReproduceError(str(exc)) from exc
    return Path(out) / relative


def _reproduce_into(out: Path, *, presets, jobs, scenario, settled_scenario, stream,
                    large_step_scenario=None) -> Path:
    """The whole chain into the (staging) folder ``out``; returns the report's index.html."""
    from . import design_figures as df
    from .report import Figure, design_claims, saturation_claims, step_spec_claims, sweep_claims, write_report

    stages = _Stages(stream)
    fmu_dir, designs, sweeps = out / "fmus", out / "designs", out / "sweep"
    report_dir = out / "report"
    figures = report_dir / "figures"
    shared = stages.run("build robot and saturation FMUs", lambda: _build_plant(fmu_dir))
    claims, figure_list, details = [], [], []
    sweep_names: list[str] = []

    def _cross():
        from orchestrator.study.identified import cross_coupling_response

        cross = cross_coupling_response(str(shared["DiamondRobot"]))
        df.fig_decoupling(cross, figures / "fig3_decoupling")
        return cross

    cross = stages.run("Fig. 3: IDC decoupling on the robot FMU", _cross)
    figure_list.append(Figure("Decoupling of the IDC + PD inner loop (nominal robot FMU)", "Fig. 3",
                              "figures/fig3_decoupling"))
    details.append(f"Fig. 3: with a sinusoid on channel 1 of the nominal robot, max|y2| / max|y1| = "
                   f"{cross.coupling_ratio:.2e} (the paper: \"totally decoupled\").")
    drift, drift_variant = stages.run("gravity drift of the perturbed robots", _gravity_drift)
    details.append(f"With u = 0 the perturbed robots do not stay at the operating point: the IDC uses the "
                   f"nominal parameters, so the gravity residual moves the pose by up to {drift:.3f} rad "
                   f"({drift_variant}, after 3 s with the PD inner loop alone). The 0.1 rad step of "
                   f"scenarios/paper.toml is small against that, which is why its worst overshoot over the 16 "
                   f"robots exceeds the nominal robot's; the from-rest and large-step studies remove that start.")
    for preset in presets:
        design = stages.run(f"design ({preset})", lambda p=preset: _design(p, designs, shared["DiamondRobot"]))
        summary_path = designs / preset / "summary.json"
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
        claims += design_claims(preset, summary, source=str(summary_path.relative_to(out)))
        preset_fmus = stages.run(f"build controller FMUs ({preset})",
                                 lambda p=preset: _build_controllers(p, designs, fmu_dir, shared))
        figure_list += stages.run(f"design figures ({preset})",
                                  lambda p=preset, d=design: _design_figures(p, d, designs, figures))
        claims += _uncertainty_claims(preset, design)
        sweep, table = stages.run(f"paper sweep ({preset})",
                                  lambda p=preset, f=preset_fmus: _sweep(Path(scenario), f, sweeps / p, jobs))
        axes = {key: sorted({c.labels.get(key, "") for c in sweep.configs})
                for key in ("controller", "plant", "saturation", "reference")}
        sweep_size = (f"{len(sweep.configs)} runs: {len(axes['controller'])} controllers × {len(axes['plant'])} "
                      f"robots × {len(axes['saturation'])} saturation levels × {len(axes['reference'])} references")
        sweep_names.append(f"{Path(scenario).name} with the {preset} controllers (sweep/{preset}/; {sweep_size})")
        metrics_path = sweeps / preset / "metrics.csv"
        with metrics_path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
        claims += sweep_claims(preset, rows, source=str(metrics_path.relative_to(out)), summary=summary)
        details.append(_sampling_note(preset, designs, rows))
        figure_list += stages.run(f"sweep figures ({preset})",
                                  lambda p=preset, s=sweep, t=table: _sweep_figures(p, s, t, figures))
        if settled_scenario is not None and preset == presets[0]:
            settled, settled_table = stages.run(
                f"settled sweep ({preset})",
                lambda f=preset_fmus: _sweep(Path(settled_scenario), f, sweeps / f"{preset}_settled", jobs))
            settled_path = sweeps / f"{preset}_settled" / "metrics.csv"
            with settled_path.open(newline="", encoding="utf-8") as handle:
                claims += step_spec_claims(preset, list(csv.DictReader(handle)),
                                           source=str(settled_path.relative_to(out)), settled=True,
                                           summary=summary)
            figure_list += stages.run(f"settled sweep figures ({preset})",
                                      lambda p=preset, s=settled, t=settled_table: _settled_figures(p, s, t, figures))
            sweep_names.append(f"{Path(settled_scenario).name}, from rest, with the {preset} controllers "
                               f"(sweep/{preset}_settled/; {len(settled.configs)} runs)")
        if large_step_scenario is not None and preset == presets[0]:
            large, large_table = stages.run(
                f"large-step sweep ({preset})",
                lambda f=preset_fmus: _sweep(Path(large_step_scenario), f, sweeps / f"{preset}_large_step", jobs))
            large_path = sweeps / f"{preset}_large_step" / "metrics.csv"
            with large_path.open(newline="", encoding="utf-8") as handle:
                large_rows = list(csv.DictReader(handle))
            claims += step_spec_claims(preset, large_rows, source=str(large_path.relative_to(out)), settled=True,
                                       large=True, summary=summary)
            claims += saturation_claims(preset, large_rows, source=str(large_path.relative_to(out)),
                                        study="large steps from rest")
            details.append(_large_step_note(rows, large_rows))
            figure_list += stages.run(f"large-step sweep figures ({preset})",
                                      lambda p=preset, s=large, t=large_table: _large_step_figures(p, s, t, figures))
            sweep_names.append(f"{Path(large_step_scenario).name}, from rest with the largest steps, with the "
                               f"{preset} controllers (sweep/{preset}_large_step/; {len(large.configs)} runs)")
    stage_lines = [f"{name}: {seconds:.1f} s" for name, seconds in stages.times.items()]
    total = time.perf_counter() - stages.start
    intro = [
        "Bataleblu, Motaharifar, Abedlu, Taghirad: Robust H∞ Control of a 2RT Parallel Robot For Eye Surgery — "
        "reproduced by eyecosim. Every number of ours is computed in this run; the paper's appear only as "
        "references. Status: reproduced (within tolerance), better (ours is better by the paper's own "
        "measure), differs (with the reason).",
        f"Presets: {', '.join(presets)}. Sweeps: " + "; ".join(sweep_names) + ". Each sweep folder holds "
        f"metrics.csv, results.h5, results.mat and manifest.json; designs: designs/<preset>/; FMUs: fmus/.",
    ]
    details += ["Stage times: " + "; ".join(stage_lines) + f"; total {total:.1f} s."]
    written = write_report(report_dir, claims, figure_list, title="eyecosim: reproduction of the paper",
                           intro=intro, details=details)
    print(f"[reproduce] report: report/index.html ({len(claims)} claims, {len(figure_list)} figures, "
          f"{total:.0f} s)", file=stream or sys.stderr)
    return written[1]
