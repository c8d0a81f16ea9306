"""The numbers the report's rows and notes need beyond the design summaries and sweep metrics, each a
call of the library that owns the physics: the robot's free sag (`plant_fmu.free_response`), RP μ of
the sampled loop (`controller_fmu.sampled`), the linear loops' step metrics (`controller_fmu.loops`)
and the windup check (`windup`)."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import control
import numpy as np

from controller_fmu.loops import as_ss, freqresp, step_metrics
from controller_fmu.sampled import sampled_peak_terms, sampled_rp_mu
from controller_fmu.spec import read_spec
from plant_fmu.free_response import SAG_TIME, gravity_sag, inner_loop_channels, worst_corner
from plant_fmu.runtime.robot import PlantConfig
from plant_fmu.variants import plant_variants

from .paper import CONTROLLER_NAMES
from .windup import windup_table

__all__ = ["gravity_sags", "nominal_channels", "model_gains", "weight_ratio", "sampled_mu_details", "high_frequency_gain",
           "continuous_overshoots", "reference_steps", "large_step_windup"]


def gravity_sags():
    """({robot: Sag} of the nominal and the sampled robots, {channel 1, 2: worst Corner of the box}, t_end)."""
    sags = {name: gravity_sag(dataclasses.replace(PlantConfig(), **factors)) for name, factors in plant_variants()}
    return sags, {channel: worst_corner(channel) for channel in (1, 2)}, SAG_TIME


def nominal_channels() -> dict[str, control.TransferFunction]:
    """{channel: the exact nominal inner loop Kp/(s² + Kd s + Kp)} of the robot's default parameters."""
    return {name: control.tf(list(num), list(den)) for name, (num, den) in zip(("phi", "gamma"), inner_loop_channels(), strict=False)}


def model_gains(problem) -> dict[str, float]:
    """{channel: DC gain of the preset's nominal model G_o}."""
    return {ch.name: float(np.real(freqresp(ch.G, np.array([0.0]))[0, 0, 0])) for ch in problem.channels}


def weight_ratio(problem) -> float | None:
    """|W_γ(∞)| / |W_φ(∞)| of the preset's uncertainty weights (their high-frequency gains), or None."""
    weights = {ch.name: as_ss(ch.W) for ch in problem.channels}
    if set(weights) != {"phi", "gamma"}:
        return None
    high = {name: abs(float(w.D[0, 0])) for name, w in weights.items()}
    return high["gamma"] / high["phi"] if high["phi"] > 0 else None


def _specs(designs: Path, preset: str) -> dict[str, list]:
    return {name: read_spec(designs / preset / f"{name}.json")[1] for name in CONTROLLER_NAMES}


def sampled_mu_details(problem, designs: Path, preset: str) -> dict[str, dict[str, dict[str, float]]]:
    """{channel: {controller: peak frequency [rad/s], its terms there (`sampled.sampled_peak_terms`:
    |W T_d|, |W_s S_d|, α|K_d S_d|, |S_d|), |K_d(e^{jπ})|, |K(jπ/h)|, D}} of the sampled loop's RP μ
    (the report says where and why a sampled μ exceeds 1)."""
    specs = _specs(designs, preset)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for index, channel in enumerate(problem.channels):
        out[channel.name] = {}
        for name, systems in specs.items():
            analysis = sampled_rp_mu(channel, systems[index])
            terms = sampled_peak_terms(channel, systems[index], analysis)
            out[channel.name][name] = {"peak_frequency": analysis.peak_frequency,
                                       "nominal_performance": analysis.nominal_performance,
                                       "robust_stability": analysis.robust_stability,
                                       "hf_gain": abs(float(as_ss(systems[index]).D[0, 0])), **terms,
                                       **high_frequency_gain(channel.G, systems[index], analysis.h)}
    return out


def high_frequency_gain(G, K, h: float) -> dict[str, float]:
    """The controller's gain at and above the nominal loop's crossover (|G K| = 1, the last one), up to
    π/h (Fig. 13): {crossover [rad/s], |K| there, max |K(jω)| over [crossover, π/h]}."""
    import numpy as np

    from controller_fmu.loops import freqresp
    from controller_fmu.sampled import nyquist_frequency

    omega = np.logspace(-2, np.log10(nyquist_frequency(h)), 800)
    k = np.abs(freqresp(K, omega)[:, 0, 0])
    loop = np.abs(freqresp(G, omega)[:, 0, 0]) * k
    above = np.nonzero(loop >= 1.0)[0]
    index = int(above[-1]) if above.size else 0
    return {"crossover": float(omega[index]), "k_at_crossover": float(k[index]),
            "k_above_crossover": float(np.max(k[index:]))}


def continuous_overshoots(designs: Path, preset: str) -> dict[tuple[str, str], float]:
    """{(controller, channel): overshoot [%] of the continuous loop with the exact nominal inner loop}."""
    plants = nominal_channels()
    return {(name, channel): step_metrics(G, systems[index]).overshoot_pct
            for name, systems in _specs(designs, preset).items()
            for index, (channel, G) in enumerate(plants.items())}


def reference_steps(results) -> dict[str, float]:
    """{channel: the step a sweep takes on it} (the stepped reference's final value in the first run
    that steps that channel)."""
    steps: dict[str, float] = {}
    for result in results:
        channel = result.labels.get("reference", "").removeprefix("step_")
        key = {"phi": "controller.r1", "gamma": "controller.r2"}.get(channel)
        if key and key in result.signals and channel not in steps:
            steps[channel] = float(np.asarray(result.signals[key])[-1])
    return steps


def large_step_windup(designs: Path, preset: str, steps: dict[str, float], limits, h: float) -> dict:
    """The windup check of every controller (`windup.windup_table`) on the exact nominal inner loop with
    the large-step study's steps and saturation levels."""
    specs = {name: {channel: systems[index] for index, channel in enumerate(("phi", "gamma")) if channel in steps}
             for name, systems in _specs(designs, preset).items()}
    return windup_table(nominal_channels(), specs, steps, limits, h)
