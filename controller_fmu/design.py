"""The design pipeline of a preset: H-infinity, mu by D-K, reduction, the printed controllers, PID.

`run_design(problem)` runs every stage for both channels of a `DesignProblem` (which preset's problem
it is, and how it is identified from the robot FMU, is the orchestrator's study: `orchestrator.study.presets`)
and `write_design(result, out_dir)` writes, into ``out_dir/<preset>/``, one controller spec per controller (`Hinf`, `MuFull`, `MuReduced`, `MuPaper`,
`PID`; docs/interfaces.md) and `summary.json`. Every stage is deterministic (fixed grids, fixed
starts, no randomness), so two runs give identical files except for the one field `created`, which
holds the UTC time and the wall time of each stage. The folder is written as a whole: all files go to
a temporary sibling folder that replaces the old one only when everything succeeded.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .dk import DKResult, dk_iteration, scaled_plant
from .hinf import DigitalController, MixedSensitivityDesign, augmented_plant, design_hinf, digital_controller
from .loops import StateSpaceData, step_metrics
from .mu import analyse_controller
from .names import CONTROLLER_NAMES, PRESETS
from .printed import PAPER_CLAIMS, PrintedAnalysis, analyse_printed
from .problem import DesignProblem, SynthesisError
from .reduction import fast_modes, hankel_singular_values, modal_realization, residualize_fast_modes
from .runtime.spec import PID_GAINS
from .sampled import DESIGN_SAMPLE_TIME, nyquist_frequency, sampled_peak_terms, sampled_rp_mu
from .spec_fields import METHODS, spec_design
from .tuning import best_tuned_reduction, tuning_peak
from .weights import effort_weight, performance_weight

__all__ = ["PRESETS", "CONTROLLER_NAMES", "PAPER_REFERENCE", "DesignSettings", "ChannelDesign", "design_channel",
           "PresetDesign", "assemble_design", "with_pid", "run_design", "run_designs", "single_threaded_blas", "write_design"]


#: The paper's numbers, only to compare with (Sec. V): gamma_opt, the D-K history ends, orders.
PAPER_REFERENCE: dict[str, dict[str, Any]] = {
    "phi": {"gamma": 0.9987, "mu_initial": 1.197, "mu_final": 0.892, "order_full": 27, "wt_peak_about": 0.45},
    "gamma": {"gamma": 0.9953, "mu_initial": 1.072, "mu_final": 0.833, "order_full": 24},
}


@dataclass(frozen=True)
class DesignSettings:
    """Knobs of the pipeline (the defaults are what `eyecosim design` uses)."""

    dscale_order: int = 4
    max_dk_iterations: int = 8
    reduced_order: int = 4
    tune_evaluations: int = 1500
    #: Nelder-Mead budget of the order-4 tuning for max(continuous, sampled) RP mu (tuning.best_tuned_reduction)
    sampled_tune_evaluations: int = 2000
    #: the sample time [s] of the loop the controllers run in: no shipped mode above pi/sample_time
    sample_time: float = DESIGN_SAMPLE_TIME
    #: False: no PID (`with_pid` adds it later; the alpha ladder's rungs skip it)
    pid: bool = True


@dataclass
class ChannelDesign:
    """Everything designed for one channel, plus per-stage wall times [s]."""

    name: str
    hinf: MixedSensitivityDesign  # the optimal design (gamma_opt, the paper's Sec. V numbers)
    hinf_digital: DigitalController  # the shipped H-infinity controller (every mode below pi/h)
    dk: DKResult
    mu_full_digital: DigitalController  # the best D-K iterate's K step, fit for the sampled loop
    mu_full: StateSpaceData
    mu_reduced: StateSpaceData
    reduced_from: dict
    peak_reduced_untuned: float
    printed: PrintedAnalysis
    pid: Any  # pid_tuning.PidTuning (its gains: runtime.spec.PidGains)
    pid_rule: dict
    hsv: np.ndarray
    times: dict = field(default_factory=dict)


def _timed(times: dict, stage: str, fn: Callable[[], Any]) -> Any:
    start = time.perf_counter()
    value = fn()
    times[stage] = times.get(stage, 0.0) + time.perf_counter() - start
    return value


def _pid(channel, reference: StateSpaceData) -> tuple[Any, dict]:
    """PID with the budget of ``reference`` (the reduced mu controller, which Fig. 14 compares it with):
    its Ms and ||alpha K S||_inf as bounds, and ||W T||_inf <= 1. Falls back to the default budget
    (Ms <= 2, ||alpha K S|| <= 1) if no PID meets that one, and says so."""
    from .pid_tuning import PidTuningError, controller_budget, tune_pid

    budget = controller_budget(channel.G, reference.to_control(), channel.alpha)
    try:
        gains = tune_pid(channel.G, channel.alpha, channel.perturbed, ms_bound=budget.ms,
                         effort_bound=budget.effort_norm, weight=channel.W)
        rule = {"budget": "MuReduced", "ms_bound": budget.ms, "effort_bound": budget.effort_norm,
                "wt_bound": 1.0}
    except PidTuningError as exc:
        gains = tune_pid(channel.G, channel.alpha, channel.perturbed)
        rule = {"budget": "default", "ms_bound": 2.0, "effort_bound": 1.0,
                "note": f"no PID within the MuReduced budget: {exc}"}
    return gains, rule


#: Magnitude band [rad/s] of the order-4 controller's zeros and poles; the upper end is pi/h at design time.
REDUCED_ROOT_BAND_LOW: float = 1e-4
#: The D-scale fit's corners stay below this fraction of pi/h: a D-scale pole becomes a mode of the mu
#: controller (at the band's edge it would sit at the Nyquist frequency), and the scales matter near
#: the mu peak (10-20 rad/s), far below.
DSCALE_BAND_TOP: float = 0.5


def _digital_iterates(channel, dk: DKResult, sample_time: float) -> list[DigitalController | None]:
    """Every D-K iterate's K step solved again with `hinf.digital_controller` (no mode above pi/h);
    None for an iterate that has no such controller within the gamma ladder."""
    P = augmented_plant(channel.G, performance_weight(dk.a), effort_weight(channel.alpha), channel.W,
                        uncertainty_input=True, channel=channel.name)
    out: list[DigitalController | None] = []
    for it in dk.iterates:
        Pd = P if it.dscale is None else scaled_plant(P, it.dscale)
        try:
            out.append(digital_controller(Pd, it.gamma, sample_time, channel=channel.name))
        except SynthesisError:
            out.append(None)  # this iterate has no controller fit for the loop; the others may
    if all(d is None for d in out):
        raise SynthesisError(f"channel {channel.name!r}: no D-K iterate has a controller with every mode "
                             f"below pi/h = {nyquist_frequency(sample_time):.6g} rad/s")
    return out


def design_channel(channel, settings: DesignSettings | None = None) -> ChannelDesign:
    """All controllers of one channel (stages timed: hinf, dk, reduction, printed, pid).

    Every LTI controller shipped has all its modes below pi/h (h = ``settings.sample_time``): the H-inf
    and full mu controllers are the K steps a little above the optimal gamma (`hinf.digital_controller`),
    the order-4 mu controller is reduced from those and tuned for the larger of the continuous and the
    sampled-loop (ZOH at h) RP mu, with its poles and zeros below pi/h and every loop stable, continuous
    and sampled (docs/design.md).
    """
    settings = settings or DesignSettings()
    h = settings.sample_time
    nyquist = nyquist_frequency(h)
    times: dict[str, float] = {}
    hinf = _timed(times, "hinf", lambda: design_hinf(channel))
    hinf_digital = _timed(times, "hinf", lambda: digital_controller(
        augmented_plant(channel.G, performance_weight(channel.a_hinf), effort_weight(channel.alpha), channel.W,
                        channel=channel.name), hinf.gamma, h, channel=channel.name))
    dk = _timed(times, "dk", lambda: dk_iteration(
        channel, dscale_order=settings.dscale_order, max_iterations=settings.max_dk_iterations,
        dscale_band=(1e-3, DSCALE_BAND_TOP * nyquist)))
    digital = _timed(times, "dk", lambda: _digital_iterates(channel, dk, h))
    # the shipped full-order mu controller: the best iterate's digital K step (or the best one that has one)
    fit = [(analyse_controller(channel, d.K).peak_mu, i) for i, d in enumerate(digital) if d is not None]
    best_digital = digital[dk.best_index] if digital[dk.best_index] is not None else digital[min(fit)[1]]

    def reduce() -> tuple:
        band = (REDUCED_ROOT_BAND_LOW, nyquist * (1 - 1e-6))
        candidate, tuned, tuned_peak = best_tuned_reduction(
            channel, [d.K if d is not None else None for d in digital], order=settings.reduced_order,
            max_evaluations=settings.tune_evaluations, root_band=band, sample_time=h,
            sampled_evaluations=settings.sampled_tune_evaluations)
        # the untuned candidate may carry a mode above pi/h (truncation keeps what it keeps): remove it
        untuned = residualize_fast_modes(candidate.K, nyquist)
        untuned_peak, untuned_stable = tuning_peak(channel, untuned, sample_time=h)
        # keep the tuned controller only if it is better (continuous and sampled) and stable in both loops
        tuned_stable = tuning_peak(channel, tuned, sample_time=h)[1]
        better = tuned_stable and (tuned_peak < untuned_peak or not untuned_stable)
        chosen = tuned if better else untuned
        if fast_modes(chosen, nyquist).size:
            raise SynthesisError(f"channel {channel.name!r}: the order-{settings.reduced_order} mu controller has "
                                 f"modes above pi/h = {nyquist:.6g} rad/s")
        hsv = hankel_singular_values(best_digital.K)
        source = {"iterate": candidate.source_iterate, "method": candidate.method, "tuned": chosen is tuned,
                  "criterion": "max(continuous, sampled ZOH at h) RP mu", "sample_time": h}
        return chosen, source, untuned_peak, hsv

    reduced, reduced_from, untuned_peak, hsv = _timed(times, "reduction", reduce)
    printed = _timed(times, "printed", lambda: analyse_printed(channel))
    pid, pid_rule = _timed(times, "pid", lambda: _pid(channel, reduced)) if settings.pid else (None, {})
    return ChannelDesign(
        name=channel.name,
        hinf=hinf,
        hinf_digital=hinf_digital,
        dk=dk,
        mu_full_digital=best_digital,
        mu_full=modal_realization(best_digital.K),
        mu_reduced=reduced,
        reduced_from=reduced_from,
        peak_reduced_untuned=untuned_peak,
        printed=printed,
        pid=pid,
        pid_rule=pid_rule,
        hsv=hsv,
        times=times,
    )


def with_pid(channel, design: ChannelDesign) -> ChannelDesign:
    """``design`` with its PID (designed for ``channel`` against its MuReduced), if it has none."""
    if design.pid is not None:
        return design
    times = dict(design.times)
    pid, rule = _timed(times, "pid", lambda: _pid(channel, design.mu_reduced))
    return dataclasses.replace(design, pid=pid, pid_rule=rule, times=times)


def _controllers(design: ChannelDesign) -> dict[str, Any]:
    out = {
        "Hinf": modal_realization(design.hinf_digital.K),
        "MuFull": design.mu_full,
        "MuReduced": design.mu_reduced,
        "MuPaper": design.printed.K,
    }
    if design.pid is not None:
        out["PID"] = modal_realization(design.pid.transfer_function())
    return out


def _round(value: float, digits: int = 12) -> float:
    """Numbers in the summary to 12 significant digits (identical text for identical computations)."""
    return float(f"{float(value):.{digits}g}")


def _controller_rows(channel, controllers: dict[str, Any], sample_time: float) -> dict[str, dict[str, Any]]:
    """Per summary field ({rp_peak_mu, rp_peak_mu_sampled, ...}) the value of every controller."""
    rows: dict[str, dict[str, Any]] = {key: {} for key in (
        "rp", "rs", "nominal", "stable", "rp_sampled", "sampled_peak", "stable_sampled", "pole_max", "step")}
    for name in (n for n in CONTROLLER_NAMES if n in controllers):
        K = controllers[name]
        analysis = analyse_controller(channel, K)
        sampled = sampled_rp_mu(channel, K, sample_time)
        poles = np.linalg.eigvals(K.A) if K.order else np.zeros(0)
        metrics = step_metrics(channel.G, K)
        for key, value in (("rp", _round(analysis.peak_mu)), ("rs", _round(analysis.robust_stability)),
                           ("nominal", _round(analysis.nominal_performance)), ("stable", bool(analysis.all_stable)),
                           ("rp_sampled", _round(sampled.peak_mu)), ("stable_sampled", bool(sampled.all_stable)),
                           ("sampled_peak", {k: _round(v) for k, v in sampled_peak_terms(channel, K, sampled).items()}),
                           ("pole_max", _round(float(np.max(np.abs(poles))) if poles.size else 0.0)),
                           ("step", {"overshoot_pct": _round(metrics.overshoot_pct, 6),
                                     "settling_time_s": _round(metrics.settling_time, 6),
                                     "peak_effort": _round(metrics.peak_effort, 6)})):
            rows[key][name] = value
    return rows


def _channel_summary(channel, design: ChannelDesign, sample_time: float = DESIGN_SAMPLE_TIME) -> dict[str, Any]:
    controllers = _controllers(design)
    rows = _controller_rows(channel, controllers, sample_time)
    rp, rs, nominal, stable = rows["rp"], rows["rs"], rows["nominal"], rows["stable"]
    rp_sampled, sampled_peak, stable_sampled = rows["rp_sampled"], rows["sampled_peak"], rows["stable_sampled"]
    pole_max, step = rows["pole_max"], rows["step"]
    hinf_at_1 = analyse_controller(channel, controllers["Hinf"], a=channel.a_hinf)
    paper = PAPER_REFERENCE[channel.name]
    summary = {
        "hinf": {
            "gamma": _round(design.hinf.gamma),
            "wt_peak": _round(design.hinf.wt_peak),
            "ws_s_peak": _round(design.hinf.ws_s_peak),
            "wu_ks_peak": _round(design.hinf.wu_ks_peak),
            "order": int(design.hinf.K.order),
            "rp_mu_at_a_hinf": _round(hinf_at_1.peak_mu),
            "a": channel.a_hinf,
            "alpha": channel.alpha,
            "shipped": _digital_summary(design.hinf_digital),
        },
        "mu": {
            "history": [_round(v) for v in design.dk.history],
            "iterate_peaks": [_round(it.peak_mu) for it in design.dk.iterates],
            "iterate_gammas": [_round(it.gamma) for it in design.dk.iterates],
            "best_iterate": int(design.dk.best_index),
            "order_full": int(design.mu_full.order),
            "order_reduced": int(design.mu_reduced.order),
            "peak_full": _round(rp["MuFull"]),
            "peak_reduced": _round(rp["MuReduced"]),
            "peak_reduced_before_tuning": _round(design.peak_reduced_untuned),
            "reduced_from": design.reduced_from,
            "hankel_singular_values": [_round(v, 8) for v in design.hsv],
            "a": channel.a_mu,
            "alpha": channel.alpha,
            "dscale_order": int(design.dk.iterates[-1].dscale.order) if design.dk.iterates[-1].dscale else 0,
            "full_shipped": _digital_summary(design.mu_full_digital),
        },
        "rp_peak_mu": rp,
        "rp_peak_mu_sampled": rp_sampled,
        "sampled_peak": sampled_peak,
        "stable_with_all_models_sampled": stable_sampled,
        "max_pole_magnitude": pole_max,
        "nyquist_frequency": _round(nyquist_frequency(sample_time)),
        "rs_peak_wt": rs,
        "np_peak": nominal,
        "stable_with_all_models": stable,
        "perturbed_models": len(channel.perturbed),
        "step_nominal": step,
        "printed": {
            "peak_mu": _round(design.printed.peak_mu),
            "overshoot_pct": _round(design.printed.overshoot_pct, 6),
            "settling_time_s": _round(design.printed.settling_time, 6),
            "claims": PAPER_CLAIMS,
            "notes": list(design.printed.disagreements) or [
                "agrees with the paper's claims (RP mu < 1, overshoot < 20 %, settling < 1 s)"],
        },
        "paper": paper,
    }
    if design.pid is not None:
        summary["pid"] = {**{k: _round(getattr(design.pid.gains, k)) for k in PID_GAINS},
                          **{k: _round(getattr(design.pid, k)) for k in ("iae", "ms", "effort_norm")}}
        summary["pid"]["rule"] = {k: (_round(v) if isinstance(v, float) else v) for k, v in design.pid_rule.items()}
    return summary


def _digital_summary(digital: DigitalController) -> dict[str, Any]:
    """How a shipped K step was made fit for the sampled loop (gamma above the optimum, modes removed)."""
    return {"gamma": _round(digital.gamma), "gamma_above_optimum": _round(digital.ladder_step),
            "closed_loop_norm": _round(digital.norm),
            "residualized_poles": [_round(v) for v in digital.residualized],
            "order": int(digital.K.order)}


@dataclass
class PresetDesign:
    """The computed (not yet written) design of a preset: problem, channel designs, summaries, times."""

    preset: str
    problem: DesignProblem
    channels: dict  # name -> ChannelDesign
    summaries: dict  # name -> per-channel summary
    stage_times: dict  # stage -> seconds
    started: float  # perf_counter at the start (for the total time)
    sample_time: float = DESIGN_SAMPLE_TIME  # [s], stated in every spec
    #: how alpha was chosen (`orchestrator.study.alpha`, `eyecosim design --tune-alpha`); in summary.json if set
    alpha_tuning: dict | None = None


@contextlib.contextmanager
def single_threaded_blas():
    """Every loaded BLAS (numpy's, scipy's, slycot's OpenBLAS builds) limited to one thread inside the
    block, its thread count restored after (threadpoolctl, which finds them on every platform).

    The design's matrices are small (order <= 35), where OpenBLAS's extra threads only spin (the paper
    preset took 31 s CPU for 16 s of work on 2 cores) and where the thread count changes the rounding
    of LAPACK results (the paper MuFull's RP mu moved by 3e-4 between 1 and 2 threads); with one
    thread a design's numbers do not depend on the machine's core count.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def run_design(problem: DesignProblem, settings: DesignSettings | None = None, *,
               problem_seconds: float = 0.0) -> PresetDesign:
    """Every stage of ``problem`` (its preset: ``problem.preset``) for both channels, in memory (see
    `write_design`), on one BLAS thread. ``problem_seconds``: the time it took to make the problem
    (the summary's "problem" stage, counted in its total)."""
    with single_threaded_blas():
        return _run_design(problem, settings, problem_seconds)


def run_designs(problems, settings: DesignSettings | None = None, *,
                jobs: int | None = None) -> dict[str, PresetDesign]:
    """`run_design` of every problem (one per preset), in parallel processes (at most ``jobs``; default
    one per problem, up to the core count); same results as one after the other (each design is
    deterministic and single-threaded). A failure raises the first failing preset's error."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    problems = tuple(problems)
    jobs = max(1, min(len(problems), jobs or os.cpu_count() or 1))
    if jobs == 1:
        return {p.preset: run_design(p, settings) for p in problems}
    # spawn: a fresh interpreter per worker (forking a process whose BLAS or FMU threads run is unsafe)
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {p.preset: pool.submit(run_design, p, settings) for p in problems}
        return {preset: future.result() for preset, future in futures.items()}


def _run_design(problem: DesignProblem, settings: DesignSettings | None, problem_seconds: float) -> PresetDesign:
    started = time.perf_counter() - problem_seconds
    stage_times: dict[str, float] = {"problem": problem_seconds}
    designs = {}
    for channel in problem.channels:
        designs[channel.name] = design_channel(channel, settings)
        for stage, seconds in designs[channel.name].times.items():
            stage_times[f"{channel.name}.{stage}"] = seconds
    return assemble_design(problem, designs, stage_times, started, (settings or DesignSettings()).sample_time)


def assemble_design(problem: DesignProblem, designs: dict, stage_times: dict, started: float,
                    sample_time: float = DESIGN_SAMPLE_TIME, alpha_tuning: dict | None = None) -> PresetDesign:
    """The `PresetDesign` of channel designs already made (``designs``: name -> `ChannelDesign`, each
    designed for the channel of ``problem`` with the same name, its alpha included): the summaries
    computed here ("analysis" stage)."""
    summaries = _timed(stage_times, "analysis", lambda: {
        ch.name: _channel_summary(ch, designs[ch.name], sample_time) for ch in problem.channels})
    return PresetDesign(problem.preset, problem, designs, summaries, stage_times, started, sample_time,
                        alpha_tuning)


def write_design(result: PresetDesign, out_dir: str | os.PathLike[str] = "designs") -> dict[str, Any]:
    """Write the specs and summary.json of ``result`` to ``out_dir/<preset>/`` as a whole; the summary."""
    from . import spec

    preset, problem, designs = result.preset, result.problem, result.channels
    stage_times = dict(result.stage_times)
    created = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    target = Path(out_dir) / preset
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{preset}.", dir=target.parent))
    try:
        write_start = time.perf_counter()
        per_channel = {ch.name: _controllers(designs[ch.name]) for ch in problem.channels}
        for name in CONTROLLER_NAMES:
            if not all(name in per_channel[ch.name] for ch in problem.channels):
                continue
            if name == "PID":
                channels = {ch.name: designs[ch.name].pid.gains for ch in problem.channels}
                kind = "pid"
            else:
                channels = {ch.name: per_channel[ch.name][name].to_control() for ch in problem.channels}
                kind = "lti"
            spec.write_spec(staging / f"{name}.json", name, kind, channels, METHODS[name], preset,
                            {ch.name: spec_design(name, ch, designs[ch.name]) for ch in problem.channels},
                            created=created, sample_time=result.sample_time)
        stage_times["write"] = time.perf_counter() - write_start
        stage_times["total"] = time.perf_counter() - result.started
        summary = {
            "format": "eyecosim-design-summary",
            "format_version": 1,
            "preset": preset,
            "sample_time": result.sample_time,
            "source": _jsonable(problem.source),
            "channels": result.summaries,
            "controllers": [n for n in CONTROLLER_NAMES if (staging / f"{n}.json").exists()],
            **({"alpha_tuning": _jsonable(result.alpha_tuning)} if result.alpha_tuning else {}),
            "created": {"utc": created,
                        "stage_seconds": {k: round(v, 4) for k, v in sorted(stage_times.items())}},
        }
        text = json.dumps(summary, indent=2, sort_keys=True, allow_nan=False) + "\n"
        (staging / "summary.json").write_text(text, encoding="utf-8")
        from fmibuild.atomic import current_umask

        staging.chmod(0o777 & ~current_umask())  # mkdtemp makes 0700; its files have the umask already
        _replace_dir(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return summary


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str, sort_keys=True))


def _replace_dir(staging: Path, target: Path) -> None:
    """Swap the finished staging folder in for ``target`` (`fmibuild.atomic.swap_dir`: one atomic
    exchange where the system offers it; the old one is removed)."""
    from fmibuild.atomic import swap_dir

    swap_dir(staging, target)
