"""The report's Notes: paragraphs that explain the rows, each written from numbers computed in the run
(the robot's free sag, the from-rest start, the 1 kHz loop against the continuous one, the step size)."""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from plant_fmu.free_response import Corner, Sag
from plant_fmu.runtime.datasheet import load_datasheet
from plant_fmu.runtime.factors import FACTORS
from plant_fmu.runtime.kinematics import workspace_limits
from plant_fmu.runtime.robot import PlantConfig

from .paper import OVERSHOOT_LIMIT_PCT, ROBOTS

__all__ = ["gravity_note", "from_rest_motion", "from_rest_note", "sampling_note", "large_step_note"]

_SYMBOL = ("φ", "γ")


def _corner_text(corner: Corner) -> str:
    """'every factor at 1.1' or 'the mass and CoM of proximal link 2 at 0.9, every other factor at 1.1'."""
    values = corner.factors
    common = max(set(values.values()), key=list(values.values()).count)
    odd = [factor for factor in FACTORS if values.get(factor.name, common) != common]
    if not odd:
        return f"every factor at {common:g}"
    words = {"mass": "mass", "com": "CoM", "inertia": "inertia"}
    by_link: dict[str, list[str]] = {}
    for factor in odd:
        by_link.setdefault(factor.link.replace("_", " link "), []).append(words[factor.kind])
    parts = [f"the {' and '.join(kinds)} of {link}" for link, kinds in by_link.items()]
    return "; ".join(parts) + f" at {values[odd[0].name]:g}, every other factor at {common:g}"


def gravity_note(sags: Mapping[str, Sag], corners: Mapping[int, Corner], t_end: float) -> str:
    """The free sag with u = 0 from rest (`plant_fmu.free_response`): the sampled robots' largest per
    channel and the worst corners of the ±10 % box, with how that corner was found."""
    parts = []
    for index in (0, 1):
        name = max(sags, key=lambda n: abs(sags[n][index]))
        parts.append(f"{_SYMBOL[index]} {sags[name][index]:+.3f} rad ({name})")
    corner_parts = [f"{_SYMBOL[c - 1]} {corners[c].sag[c - 1]:+.3f} rad with {_corner_text(corners[c])}"
                    for c in sorted(corners)]
    runs = sum(c.simulations for c in corners.values())
    return (f"Gravity sag. With u = 0 from rest at the operating point the perturbed robots do not stay there: the "
            f"IDC uses the nominal parameters, so the gravity residual moves the pose (largest |y| within "
            f"{t_end:g} s, PD inner loop alone): over the {len(sags) - 1} sampled robots up to "
            + " and ".join(parts) + "; over the whole ±10 % box up to " + "; and ".join(corner_parts)
            + f". The corners were found from the signs of each factor's gravity sensitivity and checked against "
            f"their 12 neighbours ({runs} free runs; docs/model.md). The 0.1 rad step of scenarios/paper.toml is small "
            f"against that sag, which is why the robots started at the operating point overshoot more than the "
            f"nominal one; the from-rest and large-step studies remove that start.")


def from_rest_motion(results: Sequence) -> dict[str, float | str]:
    """From the from-rest sweep's runs: the largest |y| before the step (over both channels), its run, and
    the largest |y| left when the step comes (the step time is where the stepped reference leaves 0)."""
    moved, moved_run, left = 0.0, "", 0.0
    for result in results:
        if getattr(result, "status", "ok") != "ok" or result.time is None:
            continue
        refs = [np.asarray(result.signals[k]) for k in ("controller.r1", "controller.r2") if k in result.signals]
        outputs = [np.asarray(result.signals[k]) for k in ("plant.y1", "plant.y2") if k in result.signals]
        if not refs or not outputs:
            continue
        active = np.flatnonzero(np.any([np.abs(r) > 0.0 for r in refs], axis=0))
        if active.size == 0 or active[0] == 0:
            continue
        k = int(active[0])
        before = max(float(np.max(np.abs(y[:k]))) for y in outputs)
        if before > moved:
            moved, moved_run = before, result.run_id
        left = max(left, max(abs(float(y[k - 1])) for y in outputs))
    return {"moved": moved, "run": moved_run, "left": left}


def from_rest_note(motion: Mapping[str, float | str]) -> str:
    """What "from rest" does, in numbers (`from_rest_motion`)."""
    return (f"From rest. Each robot starts at y = 0 (the operating point, not its own equilibrium) with zero rates "
            f"and the loop closed; the controller takes up the gravity residual, so before the step the robots "
            f"move by up to {motion['moved']:.3f} rad ({motion['run']}) and are within {motion['left']:.4f} rad of "
            f"y = 0 when the step comes.")


def sampling_note(preset: str, continuous: Mapping[tuple[str, str], float], rows: Sequence[Mapping]) -> str:
    """How much the 1 kHz sampled-data loop changes each controller's overshoot on the nominal robot:
    ``continuous`` {(controller, channel): overshoot [%] of the continuous loop with the exact nominal
    channel} against the sweep's nominal, unsaturated run."""
    parts = []
    for (name, channel), value in continuous.items():
        sampled = [float(r["overshoot_pct"]) for r in rows
                   if r["controller"] == name and r["plant"] == "nominal" and r["saturation"] == "none"
                   and r["channel"] == channel and r["reference"] == f"step_{channel}"]
        if sampled:
            parts.append(f"{name} {_SYMBOL[0] if channel == 'phi' else _SYMBOL[1]} {value:.1f} → {sampled[0]:.1f} %")
    return (f"Sampling ({preset} preset): overshoot of the continuous loop with the robot's exact nominal channel "
            f"Kp/(s² + Kd s + Kp) → the 1 kHz sampled-data loop on the nominal robot FMU (no saturation): "
            + "; ".join(parts) + ".")


def large_step_note(small_rows: Sequence[Mapping], large_rows: Sequence[Mapping], windup: Mapping,
                    steps: Mapping[str, float], paper_step: float = 0.1) -> str:
    """Which steps the paper's Figs. 9 and 11 most likely show: how much the tightest limit acts and what it
    does to the overshoot with the paper sweep's step (``paper_step`` rad) and with the large ``steps``
    {channel: rad} (H∞ and reduced μ, all robots), and what holding the slow modes while clipped does on the
    linear nominal loop (``windup``)."""
    spec = ("Hinf", "MuReduced")

    def pick(rows, saturation):
        return [r for r in rows if r["reference"] == f"step_{r['channel']}" and r["saturation"] == saturation
                and r["controller"] in spec]

    def worst(rows, key, scale=1.0):
        values = [float(r[key]) for r in rows if r.get(key) not in ("", None)]
        return scale * max(values) if values else math.nan

    limit = min((r["saturation"] for r in large_rows if r["saturation"] != "none"), key=float)
    small_clip = worst(pick(small_rows, limit), "saturated_fraction", 100)
    small_os = worst(pick(small_rows, limit), "overshoot_pct")
    large_clip = worst(pick(large_rows, limit), "saturated_fraction", 100)
    large_os = worst(pick(large_rows, limit), "overshoot_pct")
    free_os = worst(pick(large_rows, "none"), "overshoot_pct")
    free_peak = worst(pick(large_rows, "none"), "peak_u")
    held = [w["held"] for (name, _, label), w in windup.items() if label == limit and name in spec]
    clipped = [w["clipped"] for (name, _, label), w in windup.items() if label == limit and name in spec]
    windup_text = (f"; on the linear nominal loop the same limit gives up to {max(clipped):.1f} % as shipped and "
                   f"{max(held):.1f} % with the controllers' slow modes held while the command is clipped"
                   if held else "")
    sheet = load_datasheet()
    gamma0 = math.degrees(PlantConfig().gamma0)
    singular = math.degrees(workspace_limits(sheet.proximal_arc, sheet.distal_arc)[1])
    taken = ", ".join(f"{value:+g} rad on {_SYMBOL[0] if ch == 'phi' else _SYMBOL[1]}" for ch, value in steps.items())
    return (f"Step size. The paper's Sec. V and the captions of Figs. 9, 11 and 14 say unit step; scenarios/paper.toml "
            f"steps by {paper_step:g} rad, and the ±{limit} rad limit then clips at most {small_clip:.2g} % of the H∞ and "
            f"reduced-μ samples (worst overshoot {small_os:.1f} %). With the largest steps the workspace allows "
            f"({taken}; scenarios/paper_large_step.toml) it clips up to {large_clip:.2g} % and the worst overshoot "
            f"over the {ROBOTS} robots is {large_os:.1f} %, against {free_os:.1f} % without a limit, where the command "
            f"reaches {free_peak:.3g} rad{windup_text}: windup (the large-step rows). The paper claims "
            f"< {OVERSHOOT_LIMIT_PCT:g} % with its saturation block in place and says α was chosen \"to avoid "
            f"reaching the saturation limit\"; so its figures most likely show the unit step on φ as written (on γ "
            f"a unit step from {gamma0:.0f}° would pass the singularity at {singular:.0f}°) with a limit that the "
            f"command hardly reaches — a limit as tight as our ±{limit} rad with that step would show the windup "
            f"overshoot above.")
