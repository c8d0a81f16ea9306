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
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from fmibuild.paths import scenario_file

from .paper import AUTHORS, CONTROLLER_NAMES, PRESETS, TITLE

__all__ = ["reproduce", "ReproduceError", "PRESETS", "PAPER_SCENARIO",
           "SETTLED_SCENARIO", "LARGE_STEP_SCENARIO"]

PAPER_SCENARIO = scenario_file("paper.toml")  # the checkout's scenarios/, or the wheel's copy
SETTLED_SCENARIO = scenario_file("paper_settled.toml")
LARGE_STEP_SCENARIO = scenario_file("paper_large_step.toml")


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
    from orchestrator.fmu_build import build_default_flavour
    from plant_fmu.build import build_native_plant_fmu, build_plant_fmu

    return {"DiamondRobot": build_default_flavour(build_plant_fmu, build_native_plant_fmu, fmu_dir),
            "Saturation": build_default_flavour(build_saturation_fmu, build_native_saturation_fmu, fmu_dir)}


def _start_designs(presets, plant_fmu: Path, tune_alpha: bool = False):
    """The presets' designs, started in the background (`presets.run_designs`: one process per preset
    up to the cores; with ``tune_alpha`` each preset's alpha chosen by co-simulation, `alpha.tune_alpha`,
    one preset after the other) so that Fig. 3 and the gravity sags are computed meanwhile; a future."""
    from .presets import load_problem, run_designs

    def tuned():
        from .alpha import tune_alpha as tune

        return {p: tune(load_problem(p, plant_fmu), plant_fmu=plant_fmu) for p in presets}

    pool = ThreadPoolExecutor(1, thread_name_prefix="designs")
    try:
        return pool.submit(tuned) if tune_alpha else pool.submit(run_designs, presets, plant_fmu=plant_fmu)
    finally:
        pool.shutdown(wait=False)


def _design(started, designs: Path) -> dict:
    """{preset: its design} of the started designs, each written to designs/<preset>/."""
    from controller_fmu.design import write_design

    results = started.result()
    for result in results.values():
        write_design(result, designs)
    return results


def _build_controllers(preset: str, designs: Path, fmu_dir: Path, shared: dict[str, Path]) -> Path:
    """The preset's controller FMUs in fmu_dir/<preset>/, next to links to the robot and saturation."""
    from controller_fmu.fmu_build import build_controller_fmu, build_native_controller_fmu
    from orchestrator.fmu_build import build_default_flavour

    target = fmu_dir / preset
    target.mkdir(parents=True, exist_ok=True)
    for _name, path in shared.items():
        link = target / path.name
        if link.exists() or link.is_symlink():
            link.unlink()
        try:
            os.link(path, link)
        except OSError:
            shutil.copy2(path, link)
    def build(name: str) -> Path:
        spec = designs / preset / f"{name}.json"
        return build_default_flavour(lambda folder: build_controller_fmu(spec, folder, name),
                                     lambda python_fmu, folder: build_native_controller_fmu(spec, python_fmu, folder, name),
                                     target)

    # two at a time: most of a build is the C compiler, a subprocess (each FMU has its own files)
    with ThreadPoolExecutor(2, thread_name_prefix="controller-fmus") as pool:
        list(pool.map(build, CONTROLLER_NAMES))
    return target


def _sweep(scenario: Path, fmu_dir: Path, out: Path, jobs: int | None):
    """One sweep of the reproduction, straight into ``out`` (inside the reproduction's staging folder):
    store/, results.h5 over it, results.mat (for partners), metrics.csv, manifest.json
    (`orchestrator.sweep.run.run_sweep`); a failed
    run or metrics step fails the stage."""
    from orchestrator.sweep.run import SweepOptions, run_sweep

    report = run_sweep(SweepOptions(scenario, out=out, fmu_dir=fmu_dir, jobs=jobs, store=False, csv=False, mat=True,
                                    plots=False, aggregate=False, atomic=False, command="reproduce"))
    sweep = report.sweep
    if sweep.failed:
        names = ", ".join(r.run_id for r in sweep.failed[:5])
        raise ReproduceError(f"{len(sweep.failed)} of {len(sweep.results)} runs failed ({names}…): "
                             f"{sweep.failed[0].error}")
    if report.problems:
        raise ReproduceError("; ".join(report.problems))
    return sweep, report.table


def reproduce(out: Path, *, presets=PRESETS, jobs: int | None = None, scenario: Path = PAPER_SCENARIO,
              settled_scenario: Path | None = SETTLED_SCENARIO,
              large_step_scenario: Path | None = LARGE_STEP_SCENARIO, stream=None, tune_alpha: bool = False) -> Path:
    """Run the whole chain into ``out``; returns the report's index.html (``tune_alpha``: each preset's
    alpha chosen by co-simulation, `orchestrator.study.alpha`, its ladder in the report).

    ``out`` is checked and locked before any work starts; everything is written into a staging
    folder beside it that replaces it in one rename at the end (`orchestrator.results.output_folder`), so a
    failed, interrupted or killed reproduction leaves ``out`` as it was."""
    from orchestrator.results.output_folder import OutputFolder, OutputFolderError

    started = time.perf_counter()
    try:
        with OutputFolder(out, "reproduce", REPRODUCE_OUTPUTS) as folder:
            index = _reproduce_into(folder.stage, presets=presets, jobs=jobs, scenario=scenario,
                                    settled_scenario=settled_scenario, large_step_scenario=large_step_scenario,
                                    stream=stream, tune_alpha=tune_alpha)
            _write_manifest(folder.stage, presets, started)
            relative = index.relative_to(folder.stage)
            folder.commit()
    except OutputFolderError as exc:
        raise ReproduceError(str(exc)) from exc
    return Path(out) / relative


class _Report:
    """What the stages collect for the report: claims, figures, notes, the sweeps' names."""

    def __init__(self, out: Path, stream) -> None:
        self.out, self.stages = out, _Stages(stream)
        self.fmu_dir, self.designs, self.sweeps = out / "fmus", out / "designs", out / "sweep"
        self.figures = out / "report" / "figures"
        self.claims: list = []
        self.figure_list: list = []
        self.details: list[str] = []
        self.sweep_names: list[str] = []

    def rows(self, folder: Path) -> tuple[list[dict], str]:
        """The metrics rows a sweep wrote, and their file relative to the reproduction."""
        path = folder / "metrics.csv"
        with path.open(newline="", encoding="utf-8") as handle:
            return list(csv.DictReader(handle)), str(path.relative_to(self.out))


def _robot_notes(rep: _Report, shared: dict[str, Path]) -> None:
    """Fig. 3 (the IDC's decoupling on the robot FMU) and the gravity sag of the perturbed robots."""
    from orchestrator.study.identified import cross_coupling_response
    from plant_fmu.variants import plant_variants

    from . import design_figures as df
    from .analyses import gravity_sags
    from .notes import gravity_note
    from .report import Figure

    # a perturbed robot: on the nominal one the IDC cancels the coupling exactly (y2 = 0 to rounding),
    # which shows nothing; the first perturbed robot's coupling is what the inner loop leaves
    perturbed = plant_variants()[1]

    def cross():
        result = cross_coupling_response(str(shared["DiamondRobot"]), variant=perturbed)
        df.fig_decoupling(result, rep.figures / "fig3_decoupling")
        return result

    coupling = rep.stages.run("Fig. 3: IDC decoupling on the robot FMU", cross)
    rep.figure_list.append(Figure(f"Decoupling of the IDC + PD inner loop (perturbed robot {perturbed[0]}, robot FMU)",
                                  "Fig. 3", "figures/fig3_decoupling"))
    rep.details.append(f"Fig. 3: with a sinusoid on channel 1 of the perturbed robot {perturbed[0]} (its free "
                       f"response subtracted), max|y2| / max|y1| = {coupling.coupling_ratio:.2e} (the paper: "
                       f"\"totally decoupled\"; on the nominal robot the IDC cancels the coupling exactly).")
    sags, corners, t_end = rep.stages.run("gravity sag of the perturbed robots and the worst corners", gravity_sags)
    rep.details.append(gravity_note(sags, corners, t_end))


def _design_stage(rep: _Report, preset: str, design, shared: dict[str, Path]):
    """One preset's design: its claims, its controller FMUs, its design figures."""
    from .analyses import model_gains, sampled_mu_details, weight_ratio
    from .design_claims import design_claims, model_gain_claims
    from .figure_sets import design_figure_set

    summary_path = rep.designs / preset / "summary.json"
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    source = str(summary_path.relative_to(rep.out))
    gains = model_gains(design.problem)
    details = rep.stages.run(f"sampled-loop RP μ details ({preset})",
                             lambda: sampled_mu_details(design.problem, rep.designs, preset))
    for channel, gain in gains.items():
        rep.claims += model_gain_claims(preset, channel, gain, source=f"designs/{preset} (problem)")
    rep.claims += design_claims(preset, summary, source=source, weight_ratio=weight_ratio(design.problem),
                                mu_details=details)
    fmus = rep.stages.run(f"build controller FMUs ({preset})",
                          lambda: _build_controllers(preset, rep.designs, rep.fmu_dir, shared))
    rep.figure_list += rep.stages.run(f"design figures ({preset})",
                                      lambda: design_figure_set(preset, design, rep.designs, rep.figures))
    rep.claims += _uncertainty_claims(preset, design, gains)
    from .alpha import alpha_note, scenario_steps
    from .noise import noise_claims, noise_table
    from .readable import controller_notes

    rep.details += controller_notes(rep.designs, preset, summary, scenario_steps(LARGE_STEP_SCENARIO))
    rep.details.append(alpha_note(preset, summary))
    table = rep.stages.run(f"sensor noise through the 1 kHz loop ({preset})",
                           lambda: noise_table(design.problem, rep.designs, preset))
    rep.claims += noise_claims(preset, table, source)
    return summary, fmus


def _uncertainty_claims(preset: str, design, gains: dict[str, float]) -> list:
    """Eq. 5 against the preset's W: the perturbed models' profiles |G_p/G_o − 1| on the Fig. 4 grid."""
    import numpy as np

    from controller_fmu.loops import default_grid, freqresp

    from .design_claims import uncertainty_claims

    omega = default_grid(400, 1e-3, 1e5)
    out = []
    for channel in design.problem.channels:
        g0 = freqresp(channel.G, omega)[:, 0, 0]
        profiles = np.array([np.abs(freqresp(gp, omega)[:, 0, 0] / g0 - 1.0) for gp in channel.perturbed])
        out += uncertainty_claims(preset, channel.name, omega, profiles, np.abs(freqresp(channel.W, omega)[:, 0, 0]),
                                  source=f"designs/{preset} (problem)", dc_gain=gains.get(channel.name))
    return out


def _size(sweep) -> str:
    axes = {key: sorted({c.labels.get(key, "") for c in sweep.configs})
            for key in ("controller", "plant", "saturation", "reference")}
    return (f"{len(sweep.configs)} runs: {len(axes['controller'])} controllers × {len(axes['plant'])} robots × "
            f"{len(axes['saturation'])} saturation levels × {len(axes['reference'])} references")


def _paper_sweep_stage(rep: _Report, preset: str, summary, fmus: Path, scenario: Path, jobs):
    """The paper's sweep (started at the operating point) with one preset's controllers: (its metrics rows,
    the sweep)."""
    from .analyses import continuous_overshoots
    from .figure_sets import FIG14_SATURATION, sweep_figure_set
    from .notes import sampling_note
    from .sweep_claims import sweep_claims

    sweep, table = rep.stages.run(f"paper sweep ({preset})", lambda: _sweep(scenario, fmus, rep.sweeps / preset, jobs))
    rep.sweep_names.append(f"{scenario.name}, started at the operating point, with the {preset} controllers "
                           f"(sweep/{preset}/; {_size(sweep)})")
    rows, source = rep.rows(rep.sweeps / preset)
    rep.claims += sweep_claims(preset, rows, source=source, summary=summary, pid_saturation=FIG14_SATURATION)
    rep.details.append(sampling_note(preset, continuous_overshoots(rep.designs, preset), rows))
    rep.figure_list += rep.stages.run(f"sweep figures ({preset})",
                                      lambda: sweep_figure_set(preset, sweep, table, rep.figures))
    return rows, sweep


def _settled_stage(rep: _Report, preset: str, summary, fmus: Path, scenario: Path, jobs) -> None:
    """The paper's sweep from rest: the claims, what "from rest" does in numbers, the figures."""
    from .figure_sets import settled_figure_set
    from .notes import from_rest_motion, from_rest_note
    from .sweep_claims import step_spec_claims

    folder = rep.sweeps / f"{preset}_settled"
    sweep, table = rep.stages.run(f"settled sweep ({preset})", lambda: _sweep(scenario, fmus, folder, jobs))
    rows, source = rep.rows(folder)
    rep.claims += step_spec_claims(preset, rows, source=source, study="settled", summary=summary)
    rep.details.append(from_rest_note(from_rest_motion(sweep.results)))
    rep.figure_list += rep.stages.run(f"settled sweep figures ({preset})",
                                      lambda: settled_figure_set(preset, sweep, table, rep.figures))
    rep.sweep_names.append(f"{scenario.name}, from rest, with the {preset} controllers "
                           f"(sweep/{preset}_settled/; {_size(sweep)})")


def _large_step_stage(rep: _Report, preset: str, summary, fmus: Path, scenario: Path, jobs, paper_rows,
                      paper_sweep) -> None:
    """The from-rest study with the largest steps: the claims with the windup check, the note, the figures."""
    from controller_fmu.sampled import DESIGN_SAMPLE_TIME

    from .analyses import large_step_windup, reference_steps
    from .figure_sets import large_step_figure_set
    from .notes import large_step_note
    from .sweep_claims import saturation_claims, step_size_claims, step_spec_claims

    folder = rep.sweeps / f"{preset}_large_step"
    sweep, table = rep.stages.run(f"large-step sweep ({preset})", lambda: _sweep(scenario, fmus, folder, jobs))
    rows, source = rep.rows(folder)
    limits = sorted({r["saturation"] for r in rows} - {"none"}, key=float)
    steps = reference_steps(sweep.results)
    windup = rep.stages.run(f"windup check, linear nominal loop ({preset})", lambda: large_step_windup(
        rep.designs, preset, steps, limits, DESIGN_SAMPLE_TIME))
    rep.claims += step_spec_claims(preset, rows, source=source, study="large", summary=summary, windup=windup)
    rep.claims += saturation_claims(preset, rows, source=source, study="large steps from rest")
    paper_steps = reference_steps(paper_sweep.results)
    rep.claims += step_size_claims(preset, paper_steps, steps, limits, source=source)
    rep.details.append(large_step_note(paper_rows, rows, windup, steps,
                                       max((abs(v) for v in paper_steps.values()), default=0.0)))
    rep.figure_list += rep.stages.run(f"large-step sweep figures ({preset})",
                                      lambda: large_step_figure_set(preset, sweep, table, rep.figures))
    rep.sweep_names.append(f"{scenario.name}, from rest with the largest steps, with the {preset} controllers "
                           f"(sweep/{preset}_large_step/; {_size(sweep)})")


def _reproduce_into(out: Path, *, presets, jobs, scenario, settled_scenario, stream,
                    large_step_scenario=None, tune_alpha: bool = False) -> Path:
    """The whole chain into the (staging) folder ``out``; returns the report's index.html."""
    from .report import write_report

    rep = _Report(out, stream)
    shared = rep.stages.run("build robot and saturation FMUs", lambda: _build_plant(rep.fmu_dir))
    started = _start_designs(presets, shared["DiamondRobot"], tune_alpha)
    _robot_notes(rep, shared)
    designed = rep.stages.run(f"design ({', '.join(presets)}; in parallel, the time after the robot notes)",
                              lambda: _design(started, rep.designs))
    for preset in presets:
        summary, fmus = _design_stage(rep, preset, designed[preset], shared)
        paper_rows, paper_sweep = _paper_sweep_stage(rep, preset, summary, fmus, Path(scenario), jobs)
        if settled_scenario is not None and preset == presets[0]:
            _settled_stage(rep, preset, summary, fmus, Path(settled_scenario), jobs)
        if large_step_scenario is not None and preset == presets[0]:
            _large_step_stage(rep, preset, summary, fmus, Path(large_step_scenario), jobs, paper_rows, paper_sweep)
    total = time.perf_counter() - rep.stages.start
    intro = [f"{AUTHORS}: {TITLE} — reproduced by eyecosim. Every number of ours is computed in this run; the "
             f"paper's appear only as references.",
             f"Presets: {', '.join(presets)}. Sweeps: " + "; ".join(rep.sweep_names) + ". Each sweep folder holds "
             "metrics.csv, results.h5, results.mat and manifest.json; designs: designs/<preset>/; FMUs: "
             "fmus/<preset>/."]
    rep.details.append("Stage times: " + "; ".join(f"{name}: {seconds:.1f} s" for name, seconds in rep.stages.times.items())
                       + f"; total {total:.1f} s.")
    from orchestrator.results.export import git_revision

    git = git_revision()
    revision = None if git is None else git["revision"][:12] + (" (with uncommitted changes)" if git["dirty"] else "")
    written = write_report(out / "report", rep.claims, rep.figure_list, intro=intro, details=rep.details,
                           revision=revision)
    print(f"[reproduce] report: report/index.html ({len(rep.claims)} claims, {len(rep.figure_list)} figures, "
          f"{total:.0f} s)", file=stream or sys.stderr)
    return written[1]
