"""`eyecosim design --tune-alpha`: the control weight alpha = W_u per channel chosen by co-simulation.

The paper chose alpha "through closed-loop simulations to avoid reaching the saturation limit" (Sec. III),
by hand. Here: a ladder of alphas (`DEFAULT_FACTORS` times the preset's), each rung a whole channel design
at that alpha (`controller_fmu.design.design_channel`: H-inf, D-K, the order-4 mu controller tuned for
max(continuous, sampled) RP mu, PID), the rungs in parallel processes. Each rung's MuReduced is built as
a controller FMU and co-simulated by the master (`orchestrator.cosim.master.simulate`) with the plant FMU
in the study's experiment, `scenarios/paper.toml`: the nominal and 15 perturbed robots, its step (0.1 rad
on one channel at a time, from rest at the operating point) through its smallest command limit
(+-1.5 rad), 1 kHz sampled loop. Measured per rung and channel over the 16 robots (the runs stepping
that channel): the peak |u| of the command before the limit, the largest share of samples clipped, and
the first command u(0+).

The rule: per channel, among the rungs whose command stays within the limit (or, with ``max_clipped``
> 0, whose clipped share is at most ``max_clipped``) and whose loops are stable with all 16 models, the
one with the largest robust-performance margin, i.e. the smallest RP mu (the larger of the continuous
and the sampled one, each for that rung's own alpha: a larger alpha asks for less effort, so the same
controller scores a larger mu). No rung admissible: the one with the least clipping, said in
``alpha_tuning[channel]["note"]``. The chosen rungs' channel designs are the design written: nothing is
designed twice.
"""
from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from controller_fmu.design import (
    DesignSettings,
    PresetDesign,
    assemble_design,
    design_channel,
    single_threaded_blas,
    with_pid,
)
from controller_fmu.problem import DesignProblem, SynthesisError

__all__ = ["DEFAULT_FACTORS", "SCENARIO", "tune_alpha", "ladder_table", "scenario_steps", "alpha_note"]

#: The rungs, as multiples of the preset's alpha (the paper's 0.018 / 0.02): the first is the paper's
#: own. The first command of a step is D * step and D comes down roughly as 1 / alpha (near pi/h the RP
#: mu is alpha |K_d S_d| with |S_d| = 1), so from D = 31 / 24 (paper preset) a 0.1 rad step needs about
#: twice alpha to stay within 1.5 rad.
DEFAULT_FACTORS: tuple[float, ...] = (1.0, 1.5, 2.0, 2.5)
#: The study's experiment whose step and smallest limit the command must meet.
SCENARIO = "paper.toml"
_CHANNEL_OF_REFERENCE = {"step_phi": ("phi", "controller.u1"), "step_gamma": ("gamma", "controller.u2")}


def _design_rung(channel, settings: DesignSettings | None):
    """One channel designed at its alpha without its PID (the chosen rung gets it after), on one BLAS
    thread (a worker process's task)."""
    with single_threaded_blas():
        return design_channel(channel, dataclasses.replace(settings or DesignSettings(), pid=False))


@contextlib.contextmanager
def _host_binary_only():
    """The rung FMUs are run here and then deleted: compile them for this host (linux64) only."""
    from fmibuild.native.platforms import PLATFORMS_ENV

    saved = os.environ.get(PLATFORMS_ENV)
    os.environ[PLATFORMS_ENV] = "linux64"
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop(PLATFORMS_ENV, None)
        else:
            os.environ[PLATFORMS_ENV] = saved


def _experiment(plant_fmu: Path | None):
    """The runs of `SCENARIO` with MuReduced under the smallest command limit, and that limit."""
    from fmibuild.paths import scenario_file
    from orchestrator.scenario import expand_runs, load_scenario

    scenario = load_scenario(scenario_file(SCENARIO))
    runs = [r for r in expand_runs(scenario) if r.labels.get("controller") == "MuReduced"
            and r.labels.get("reference") in _CHANNEL_OF_REFERENCE]
    limits = {float(c.block.upper) for r in runs for c in r.connections
              if c.block is not None and np.isfinite(c.block.upper)}
    if not limits:
        raise SynthesisError(f"--tune-alpha: scenario {SCENARIO} has no finite command limit")
    limit = min(limits)
    runs = [r for r in runs if any(c.block is not None and c.block.upper == limit for c in r.connections)]
    plants = [f.path for r in runs for f in r.fmus if f.name != "controller"]
    if plant_fmu is not None:
        runs = [_with_fmu(r, lambda name: name != "controller", str(plant_fmu)) for r in runs]
    elif not all(Path(p).is_file() for p in plants):
        raise SynthesisError(f"--tune-alpha co-simulates the robot: {plants[0]} is not built (run `eyecosim build`)")
    return runs, limit


def _with_fmu(run, which, path: str):
    fmus = tuple(dataclasses.replace(f, path=path) if which(f.name) else f for f in run.fmus)
    return dataclasses.replace(run, fmus=fmus)


def _build_rung_fmu(index: int, controllers: dict, preset: str, folder: Path, sample_time: float) -> Path:
    """The rung's MuReduced (both channels) as a controller FMU: native if a C compiler exists."""
    from controller_fmu import spec
    from controller_fmu.fmu_build import build_controller_fmu, build_native_controller_fmu
    from fmibuild.native import c_compiler

    rung = folder / f"rung{index}"
    rung.mkdir()
    path = spec.write_spec(rung / "MuReduced.json", "MuReduced", "lti", controllers,
                           f"alpha ladder rung {index} (eyecosim design --tune-alpha)", preset,
                           sample_time=sample_time)
    python_fmu = build_controller_fmu(path, rung / "python")
    if c_compiler() is None:
        return python_fmu
    return build_native_controller_fmu(path, python_fmu, rung)


def _measure(runs, fmu: Path, limit: float) -> dict[str, dict[str, float]]:
    """Per channel, over the runs stepping it: peak |u| before the limit, the largest clipped share, u(0+)."""
    from orchestrator.cosim.master import simulate

    out: dict[str, dict[str, float]] = {}
    for run in runs:
        channel, column = _CHANNEL_OF_REFERENCE[run.labels["reference"]]
        result = simulate(_with_fmu(run, lambda name: name == "controller", str(fmu)))
        if result.status != "ok":
            raise SynthesisError(f"--tune-alpha: co-simulation {run.run_id} failed: {result.error}")
        u = np.abs(np.asarray(result.signals[column], dtype=float))
        row = out.setdefault(channel, {"peak_u": 0.0, "clipped_fraction": 0.0, "u0": 0.0, "runs": 0})
        row["peak_u"] = max(row["peak_u"], float(np.max(u)))
        row["clipped_fraction"] = max(row["clipped_fraction"], float(np.mean(u > limit)))
        row["u0"] = max(row["u0"], float(u[0]))
        row["runs"] += 1
    return out


def _choose(ladder: Sequence[dict], limit: float, max_clipped: float) -> tuple[int, str]:
    """Index of the chosen rung of one channel's ladder and a note (empty when a rung is admissible)."""
    def admissible(rung: dict) -> bool:
        if not rung["stable"]:
            return False
        return rung["peak_u"] <= limit if max_clipped <= 0 else rung["clipped_fraction"] <= max_clipped

    fit = [i for i, rung in enumerate(ladder) if admissible(rung)]
    if fit:
        return min(fit, key=lambda i: (ladder[i]["rp_mu"], i)), ""
    best = min(range(len(ladder)), key=lambda i: (ladder[i]["clipped_fraction"], ladder[i]["peak_u"], i))
    return best, (f"no rung keeps the command within +-{limit:g} rad"
                  + (f" (clipped share <= {max_clipped:g})" if max_clipped > 0 else "")
                  + "; the one clipping least is shipped")


def _rung_row(factor: float, channel, design, measured: dict) -> dict[str, Any]:
    from controller_fmu.mu import analyse_controller
    from controller_fmu.sampled import sampled_rp_mu

    K = design.mu_reduced
    continuous = analyse_controller(channel, K)
    sampled = sampled_rp_mu(channel, K, DesignSettings().sample_time)
    return {"factor": factor, "alpha": channel.alpha, "rp_mu_continuous": float(continuous.peak_mu),
            "rp_mu_sampled": float(sampled.peak_mu), "rp_mu": float(max(continuous.peak_mu, sampled.peak_mu)),
            "stable": bool(continuous.all_stable and sampled.all_stable), "D": float(K.D[0, 0]), **measured}


def tune_alpha(problem: DesignProblem, *, factors: Sequence[float] = DEFAULT_FACTORS, max_clipped: float = 0.0,
               settings: DesignSettings | None = None, plant_fmu: str | os.PathLike[str] | None = None,
               jobs: int | None = None, problem_seconds: float = 0.0) -> PresetDesign:
    """The design of ``problem`` with alpha per channel chosen on the ladder ``factors`` x its alpha
    (module docstring); its ``alpha_tuning`` holds the ladder, each rung's RP mu and peak |u|, the rule."""
    factors = tuple(float(f) for f in factors)
    if not factors or any(not (np.isfinite(f) and f > 0) for f in factors) or len(set(factors)) != len(factors):
        raise SynthesisError(f"--tune-alpha: the ladder's factors must be distinct finite positive numbers; "
                             f"got {list(factors)}")
    if not (np.isfinite(max_clipped) and 0 <= max_clipped < 1):
        raise SynthesisError(f"--tune-alpha: the clipped share must be in [0, 1); got {max_clipped!r}")
    started = time.perf_counter() - problem_seconds
    stage_times: dict[str, float] = {"problem": problem_seconds}
    runs, limit = _experiment(Path(plant_fmu) if plant_fmu is not None else None)
    rung_channels = [[dataclasses.replace(ch, alpha=ch.alpha * f) for ch in problem.channels] for f in factors]
    tasks = [ch for rung in rung_channels for ch in rung]
    clock = time.perf_counter()
    jobs = max(1, min(len(tasks), jobs or os.cpu_count() or 1))
    if jobs == 1:
        designs = [_design_rung(ch, settings) for ch in tasks]
    else:  # spawn: a fresh interpreter per worker (forking a process whose BLAS threads run is unsafe)
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            designs = list(pool.map(_design_rung, tasks, [settings] * len(tasks)))
    stage_times["alpha.designs"] = time.perf_counter() - clock
    n = len(problem.channels)
    rung_designs = [designs[i * n:(i + 1) * n] for i in range(len(factors))]
    sample_time = (settings or DesignSettings()).sample_time
    clock = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="eyecosim-alpha-") as tmp:
        with _host_binary_only(), ThreadPoolExecutor(max(1, min(2, os.cpu_count() or 1))) as pool:
            fmus = list(pool.map(lambda i: _build_rung_fmu(
                i, {d.name: d.mu_reduced.to_control() for d in rung_designs[i]}, problem.preset, Path(tmp),
                sample_time), range(len(factors))))
        stage_times["alpha.build"] = time.perf_counter() - clock
        clock = time.perf_counter()
        measured = [_measure(runs, fmu, limit) for fmu in fmus]
    stage_times["alpha.cosim"] = time.perf_counter() - clock
    tuning: dict[str, Any] = {"scenario": SCENARIO, "limit": limit, "max_clipped": max_clipped,
                              "controller": "MuReduced", "robots": len({r.labels.get("plant") for r in runs}),
                              "step": _steps(runs), "channels": {}}
    chosen: dict[str, Any] = {}
    for c, channel in enumerate(problem.channels):
        ladder = [_rung_row(f, rung_channels[i][c], rung_designs[i][c], measured[i][channel.name])
                  for i, f in enumerate(factors)]
        index, note = _choose(ladder, limit, max_clipped)
        tuning["channels"][channel.name] = {"ladder": ladder, "chosen": index, "alpha": ladder[index]["alpha"],
                                            "note": note}
        chosen[channel.name] = (rung_channels[index][c], rung_designs[index][c])
    clock = time.perf_counter()
    with single_threaded_blas():
        chosen = {name: (ch, with_pid(ch, d)) for name, (ch, d) in chosen.items()}
    stage_times["alpha.pid"] = time.perf_counter() - clock
    source = dict(problem.source)
    source["alpha"] = (f"eyecosim design --tune-alpha: per channel the largest RP margin on the ladder "
                       f"{list(factors)} x the preset's alpha whose MuReduced command stays within "
                       f"+-{limit:g} rad on the 16 robots ({SCENARIO})")
    tuned = DesignProblem(problem.preset, tuple(chosen[ch.name][0] for ch in problem.channels), source)
    for name, (_, design) in chosen.items():
        for stage, seconds in design.times.items():
            stage_times[f"{name}.{stage}"] = seconds
    with single_threaded_blas():
        return assemble_design(tuned, {name: d for name, (_, d) in chosen.items()}, stage_times, started,
                               sample_time, tuning)


def _steps(runs) -> dict[str, float]:
    """The step amplitude [rad] of each channel in the runs."""
    out = {}
    for run in runs:
        channel, _ = _CHANNEL_OF_REFERENCE[run.labels["reference"]]
        for ref in run.references:
            if ref.kind == "step" and ref.target[1] == ("r1" if channel == "phi" else "r2"):
                out[channel] = float(ref.params.get("amplitude", 0.0))
    return out


def ladder_table(tuning: dict) -> str:
    """The ladder as text: per channel and rung alpha, RP mu (continuous, 1 kHz), peak |u|, u(0+), clipped share."""
    steps = ", ".join(f"{name} {step:g} rad" for name, step in _ordered(tuning["step"]))
    lines = [f"alpha ladder ({tuning['controller']} on {tuning['robots']} robots, {tuning['scenario']}, "
             f"limit +-{tuning['limit']:g} rad, step {steps}):"]
    for name, ch in _ordered(tuning["channels"]):
        lines.append(f"  channel {name}:")
        for i, rung in enumerate(ch["ladder"]):
            mark = "  <- chosen" if i == ch["chosen"] else ""
            lines.append(f"    alpha {rung['alpha']:.4g} (x{rung['factor']:g})  RP mu {rung['rp_mu_continuous']:.4f} "
                         f"(1 kHz {rung['rp_mu_sampled']:.4f})  peak |u| {rung['peak_u']:.3f} rad  u(0+) "
                         f"{rung['u0']:.3f} rad  clipped {100 * rung['clipped_fraction']:.2f} %"
                         f"{'' if rung['stable'] else '  (unstable!)'}{mark}")
        if ch["note"]:
            lines.append(f"    note: {ch['note']}")
    return "\n".join(lines)


def scenario_steps(path) -> dict[str, float]:
    """The step amplitude [rad] of each channel in the scenario file ``path`` (its step references)."""
    from orchestrator.scenario import expand_runs, load_scenario

    runs = [r for r in expand_runs(load_scenario(path, check_files=False))
            if r.labels.get("reference") in _CHANNEL_OF_REFERENCE]
    return _steps(runs)


def alpha_note(preset: str, summary: dict) -> str:
    """The report's paragraph on alpha: the ladder when the design tuned it, else which alpha and why."""
    from .claims import SYMBOL

    tuning = summary.get("alpha_tuning")
    channels = _ordered(summary["channels"])
    if not tuning:
        used = ", ".join(f"{SYMBOL[name]} {ch['mu']['alpha']:g}" for name, ch in channels)
        first = ", ".join(f"{SYMBOL[name]} {_first_command(ch) * 0.1:.3g} rad" for name, ch in channels)
        return (f"Control weight α ({preset} preset): {used} — the paper's values (Sec. III), kept so that the "
                f"design is the paper's problem (and the identified preset's the same weights on our models). "
                f"With them MuReduced's first command of the study's 0.1 rad step is {first}, beyond the ±1.5 rad "
                f"limit for that first sample: `eyecosim design --tune-alpha` (or `eyecosim reproduce "
                f"--tune-alpha`, which puts its ladder here) chooses α per channel by co-simulating the 16 robots "
                f"under the limit (docs/design.md).")
    parts = []
    for name, ch in _ordered(tuning["channels"]):
        rungs = "; ".join(
            f"α {r['alpha']:.4g}: RP μ {r['rp_mu_continuous']:.4f} (1 kHz {r['rp_mu_sampled']:.4f}), peak |u| "
            f"{r['peak_u']:.3f} rad, u(0+) {r['u0']:.3f} rad, clipped {100 * r['clipped_fraction']:.2f} %"
            + (" ← chosen" if i == ch["chosen"] else "") for i, r in enumerate(ch["ladder"]))
        parts.append(f"{SYMBOL[name]}: {rungs}" + (f" ({ch['note']})" if ch["note"] else ""))
    rule = ("the command within the limit" if tuning["max_clipped"] <= 0
            else f"at most {100 * tuning['max_clipped']:g} % of the samples clipped")
    return (f"Control weight α ({preset} preset) chosen by co-simulation (`--tune-alpha`): per channel the "
            f"smallest RP μ (largest robust-performance margin) on the ladder whose {tuning['controller']} keeps "
            f"{rule} on the {tuning['robots']} robots ({tuning['scenario']}, steps "
            + ", ".join(f"{SYMBOL[n]} {v:g} rad" for n, v in _ordered(tuning["step"])) + ", limit "
            f"±{tuning['limit']:g} rad, 1 kHz); RP μ for that rung's own α. " + " | ".join(parts) + ".")


def _ordered(per_channel: dict) -> list[tuple[str, Any]]:
    """(name, value) in channel order, phi then gamma (summary.json sorts its keys)."""
    order = ("phi", "gamma")
    return sorted(per_channel.items(), key=lambda item: order.index(item[0]) if item[0] in order else len(order))


def _first_command(channel_summary: dict) -> float:
    """MuReduced's u(0+) per radian of step (D), from the summary's sampled-peak terms."""
    return float(channel_summary["sampled_peak"].get("MuReduced", {}).get("first_command_per_rad", float("nan")))
