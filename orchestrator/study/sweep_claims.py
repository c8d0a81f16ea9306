"""The time-domain claims (Sec. V, Figs. 9, 11, 14): from a sweep's metrics rows on the 16 robots.

`step_spec_claims` checks the paper's specification (< 20 % overshoot, < 1 s 2 % settling) per
controller and saturation level and says why a row misses; `saturation_claims` how often our limits
clip; `sweep_claims` adds the control-effort and PID comparisons. Rows are `metrics.csv` rows
(`orchestrator.results.metrics.MetricsTable.rows()`: strings keyed by column).
"""
from __future__ import annotations

import math
import statistics
from typing import Iterable, Mapping, Sequence

from .claims import (
    NOTE_GRAVITY_START,
    NOTE_LIMITS,
    NOTE_PID_TUNING,
    NOTE_ROBUSTNESS,
    NOTE_WINDUP,
    SPEC_TEXT,
    SYMBOL,
    Claim,
)
from .paper import OVERSHOOT_LIMIT_PCT, ROBOTS, RP_MU_LIMIT, meets_step_spec

__all__ = ["step_spec_claims", "saturation_claims", "sweep_claims", "step_size_claims", "STUDIES"]

#: The step studies: kind of claim and how the claim text names the start.
STUDIES = {"paper": ("step_specs", ""), "settled": ("step_specs_settled", "from rest, "),
           "large": ("step_specs_large", "large steps from rest, ")}


def _f(row: Mapping, key: str) -> float:
    text = row.get(key, "")
    return float(text) if text not in ("", None) else math.nan


def _stepped(rows: Iterable[Mapping]) -> list[Mapping]:
    """Rows of the channel that the run steps (reference ``step_<channel>``)."""
    return [r for r in rows if r["reference"] == f"step_{r['channel']}"]


def _worst(rows: Sequence[Mapping], key: str) -> tuple[float, str]:
    """The largest value of ``key`` (NaN, i.e. never settled, counts as the worst) and its plant."""
    best_value, best_plant = -math.inf, ""
    for r in rows:
        v = _f(r, key)
        v = math.inf if math.isnan(v) else v
        if v > best_value:
            best_value, best_plant = v, r["plant"]
    return best_value, best_plant


def _labels(rows: Sequence[Mapping]) -> tuple[list[str], list[str]]:
    controllers = sorted({r["controller"] for r in rows})
    saturations = sorted({r["saturation"] for r in rows}, key=lambda s: (s != "none", s))
    return controllers, saturations


def _rp_failing(summary: Mapping | None, controller: str) -> str:
    """'φ 1.126 (1 kHz loop 1.163), γ …' for the channels where the controller's RP μ is above 1, or ''."""
    try:
        channels = summary["channels"]
    except (TypeError, KeyError):
        return ""
    parts = []
    for ch in ("phi", "gamma"):
        peak = float(channels[ch]["rp_peak_mu"].get(controller, math.nan))
        sampled = float(channels[ch].get("rp_peak_mu_sampled", {}).get(controller, math.nan))
        if peak >= RP_MU_LIMIT or sampled >= RP_MU_LIMIT:
            parts.append(f"{SYMBOL[ch]} {peak:.3f}" + ("" if math.isnan(sampled) else f" (1 kHz loop {sampled:.3f})"))
    return ", ".join(parts)


def _printed_cause(summary: Mapping | None, controller: str) -> str:
    """For MuPaper: the printed Cμ's overshoot on the linear nominal model when it already misses, or ''."""
    if controller != "MuPaper" or not summary:
        return ""
    parts = []
    for ch in ("phi", "gamma"):
        row = summary["channels"].get(ch, {}).get("printed", {})
        if float(row.get("overshoot_pct", 0.0)) >= OVERSHOOT_LIMIT_PCT:
            parts.append(f"the printed Cμ on {SYMBOL[ch]} overshoots {float(row['overshoot_pct']):.1f} % on the linear "
                         f"nominal model already (the printed-controller row)")
    return "; ".join(parts)


def _windup_cause(windup: Mapping | None, controller: str, saturation: str) -> str:
    """'linear nominal loop, ±1.5 rad: φ 32.7 % as shipped, 1.0 % with its slow modes held …' when the
    limit adds overshoot to the linear nominal loop, or ''."""
    if not windup or saturation == "none":
        return ""
    parts = []
    for ch in ("phi", "gamma"):
        w = windup.get((controller, ch, saturation))
        if w and w["clipped"] > w["free"]:
            parts.append(f"{SYMBOL[ch]} {w['clipped']:.1f} % as shipped, {w['held']:.1f} % with its slow modes held "
                         f"while clipped ({w['free']:.1f} % without a limit)")
    return f"windup — the linear nominal loop at ±{saturation} rad gives " + "; ".join(parts) if parts else ""


def _reason(study: str, nominal_ok: bool, controller: str, saturation: str, summary, windup) -> tuple[str, tuple]:
    """(reason, notes) of a row that misses the specification: whether the nominal robot meets it, then
    every cause that applies (windup under the limit, the printed controller, RP μ above 1)."""
    if study == "paper" and nominal_ok:
        return "the nominal robot meets both; the perturbed robots do not", (NOTE_GRAVITY_START,)
    causes, notes = [], ()
    windup_cause = _windup_cause(windup, controller, saturation)
    if windup_cause:
        causes.append(windup_cause)
        notes += (NOTE_WINDUP,)
    printed = _printed_cause(summary, controller)
    if printed:
        causes.append(printed)
    failing = _rp_failing(summary, controller)
    if failing and (nominal_ok or not causes):
        causes.append(f"its robust-performance μ is above 1 ({failing})")
        notes += (NOTE_ROBUSTNESS,)
    if nominal_ok:
        head = "the nominal robot meets both; the perturbed robots do not, even from rest"
        causes = causes or ["although its robust-performance μ is below 1 on every channel"]
    else:
        head = "the nominal robot misses too"
        causes = causes or ["in the 1 kHz loop (the Sampling note compares it with the continuous loop)"]
    return f"{head}: " + "; ".join(causes), notes


def step_spec_claims(preset: str, rows: Sequence[Mapping], source: str = "", *, study: str = "paper",
                     summary: Mapping | None = None, windup: Mapping | None = None) -> list[Claim]:
    """Overshoot < 20 % and 2 % settling < 1 s over all robots, per controller and saturation (Sec. V).

    ``study``: "paper" (`scenarios/paper.toml`, started at the operating point), "settled" (from rest,
    `paper_settled.toml`) or "large" (from rest, the largest steps, `paper_large_step.toml`).
    ``summary``: the preset's design summary (the controllers' RP μ); ``windup``: {(controller,
    channel, saturation): {"free", "clipped", "held"} overshoots [%]} of the linear nominal loop.
    Saturation levels with the same status and reason are folded into one row.
    """
    kind, start = STUDIES[study]
    claims: list[Claim] = []
    rows = _stepped(rows)
    controllers, saturations = _labels(rows)
    for controller in controllers:
        for saturation in saturations:
            group = [r for r in rows if r["controller"] == controller and r["saturation"] == saturation]
            if not group:
                continue
            os_worst, os_plant = _worst(group, "overshoot_pct")
            ts_worst, ts_plant = _worst(group, "settling_time_s")
            nominal = [r for r in group if r["plant"] == "nominal"]
            os_nom = max(_f(r, "overshoot_pct") for r in nominal) if nominal else math.nan
            ts_nom = max(_f(r, "settling_time_s") for r in nominal) if nominal else math.nan
            ok = meets_step_spec(os_worst, ts_worst)
            reason, notes = (("every robot meets both", ()) if ok else
                             _reason(study, meets_step_spec(os_nom, ts_nom), controller, saturation, summary, windup))
            claims.append(Claim(
                preset, kind, f"{controller}, saturation {saturation}: overshoot and 2 % settling over all {ROBOTS} "
                f"robots ({start}both channels)", f"{SPEC_TEXT} (claimed for H∞ and reduced μ)",
                f"worst {os_worst:.1f} % ({os_plant}), {ts_worst:.2f} s ({ts_plant}); nominal {os_nom:.1f} %, "
                f"{ts_nom:.2f} s", "reproduced" if ok else "differs", reason,
                {"overshoot_worst": os_worst, "settling_worst": ts_worst, "overshoot_nominal": os_nom,
                 "settling_nominal": ts_nom}, source, notes))
    return _fold_saturations(claims)


def _fold_saturations(claims: list[Claim]) -> list[Claim]:
    """One row for the saturation levels of a controller that give the same result (status, reason and
    notes): claim "X, saturation none / 2.5: ...", ours per level, values {level: values}."""
    groups: dict[tuple, list[Claim]] = {}
    for c in claims:
        controller = c.claim.split(", saturation ", 1)[0]
        groups.setdefault((controller, c.status, c.reason, c.notes), []).append(c)
    out: list[Claim] = []
    for (controller, *_), group in groups.items():
        if len(group) == 1:
            out.append(group[0])
            continue
        levels = [c.claim.split(", saturation ", 1)[1].split(":", 1)[0] for c in group]
        first = group[0]
        out.append(Claim(first.preset, first.kind, f"{controller}, saturation {' / '.join(levels)}:"
                         + first.claim.split(":", 1)[1], first.paper,
                         "; ".join(f"{level}: {c.ours}" for level, c in zip(levels, group, strict=False)), first.status,
                         first.reason, {level: dict(c.values) for level, c in zip(levels, group, strict=False)}, first.source,
                         first.notes))
    return out


def saturation_claims(preset: str, rows: Sequence[Mapping], source: str = "", *, study: str = "") -> list[Claim]:
    """How much the tightest saturation clips each controller's command — ours, not the paper's claim
    (one row for all controllers, status ``ours``); ``study`` names a study other than the paper's sweep
    (its row is of kind ``saturation_active_large``)."""
    rows = _stepped(rows)
    controllers, saturations = _labels(rows)
    tightest = min((s for s in saturations if s != "none"), key=float, default=None)
    if tightest is None:
        return []
    parts, values = [], {}
    for controller in controllers:
        group = [r for r in rows if r["controller"] == controller and r["saturation"] == tightest]
        fractions = [_f(r, "saturated_fraction") for r in group]
        if not fractions:
            continue
        low, high = min(fractions), max(fractions)
        peak = max(_f(r, "peak_u") for r in group)
        parts.append(f"{controller} {100 * low:.2g}–{100 * high:.2g} % (controller output up to {peak:.3g} rad before the limit)")
        values[controller] = {"saturated_fraction_min": low, "saturated_fraction_max": high, "peak_u_max": peak}
    label = f" ({study})" if study else ""
    return [Claim(
        preset, "saturation_active_large" if study else "saturation_active",
        f"how often our ±{tightest} rad saturation clips the command{label}",
        "no limit given; α chosen \"to avoid reaching the saturation limit\" (Sec. III)",
        f"share of samples clipped, over the {ROBOTS} robots: " + "; ".join(parts), "ours",
        "what the limit does in this study, not a claim of the paper", values, source, (NOTE_LIMITS,))]


def _effort_claim(preset: str, rows: Sequence[Mapping], channel: str, source: str) -> list[Claim]:
    tv = {}
    for controller in ("Hinf", "MuReduced"):
        values = [_f(r, "u_total_variation") for r in rows
                  if r["controller"] == controller and r["saturation"] == "none" and r["channel"] == channel]
        tv[controller] = statistics.median(values) if values else math.nan
    if any(math.isnan(v) for v in tv.values()):
        return []
    smoother = tv["MuReduced"] < tv["Hinf"]
    return [Claim(
        preset, "effort_hf", f"control effort: μ without the H∞ high-frequency oscillation, channel {SYMBOL[channel]} "
        "(Figs. 9, 11)", "μ smoother than H∞",
        f"total variation of u (median of {ROBOTS}, no limit): H∞ {tv['Hinf']:.3g}, μ {tv['MuReduced']:.3g} rad",
        "reproduced" if smoother else "differs",
        ("the reduced μ command varies less than the H∞ command" if smoother else
         "our H∞ command varies less than our reduced μ command on the robot: the H∞ design's oscillatory control "
         "effort that the paper reports is not seen with our controllers"),
        {"tv_hinf": tv["Hinf"], "tv_mu": tv["MuReduced"]}, source)]


def _pid_claim(preset: str, rows: Sequence[Mapping], channel: str, saturation: str, summary, source) -> list[Claim]:
    stats = {}
    for controller in ("PID", "MuReduced"):
        group = [r for r in rows if r["controller"] == controller and r["saturation"] == saturation
                 and r["channel"] == channel]
        if group:
            stats[controller] = {"iae": statistics.median(_f(r, "iae") for r in group),
                                 "overshoot": _worst(group, "overshoot_pct")[0],
                                 "settling": _worst(group, "settling_time_s")[0]}
    if len(stats) < 2:
        return []
    p, m = stats["PID"], stats["MuReduced"]
    mu_wins = [k for k in ("iae", "overshoot", "settling") if m[k] < p[k]]
    rp = _rp_failing(summary, "PID")
    limit = "no limit" if saturation == "none" else f"±{saturation} rad limit"
    return [Claim(
        preset, "pid_vs_mu", f"reduced μ against PID: tracking error, overshoot, settling, channel {SYMBOL[channel]} "
        "(Fig. 14)", "μ much better in all three",
        (f"{limit}: median IAE over the {ROBOTS} robots PID {p['iae']:.3g} / μ {m['iae']:.3g} rad·s; worst overshoot "
         f"{p['overshoot']:.1f} / {m['overshoot']:.1f} %; worst settling {p['settling']:.2f} / {m['settling']:.2f} s"),
        "reproduced" if len(mu_wins) == 3 else "differs",
        ("μ better in all three" if len(mu_wins) == 3 else
         (f"μ better in {', '.join(mu_wins)} only" if mu_wins else "PID better in all three"))
        + (f"; by robust-performance μ the reduced μ controller is better (PID above 1: {rp})" if rp else ""),
        {"pid": p, "mu": m, "saturation": saturation}, source, (NOTE_PID_TUNING,))]


def sweep_claims(preset: str, rows: Sequence[Mapping], source: str = "", summary: Mapping | None = None, *,
                 pid_saturation: str = "1.5") -> list[Claim]:
    """The time-domain claims of a paper-scenario sweep: the specification (started at the operating
    point), the saturation's activity, the control effort, and the PID comparison at
    ``pid_saturation`` (the saturation of the Fig. 14 the report draws, so figure and row agree)."""
    claims = step_spec_claims(preset, rows, source, summary=summary)
    rows = _stepped(rows)
    claims += saturation_claims(preset, rows, source)
    for channel in ("phi", "gamma"):
        claims += _effort_claim(preset, rows, channel, source)
        claims += _pid_claim(preset, rows, channel, pid_saturation, summary, source)
    return claims


def step_size_claims(preset: str, paper_steps: Mapping[str, float], large_steps: Mapping[str, float],
                     limits: Sequence[str], source: str = "") -> list[Claim]:
    """The step the experiment takes: the paper's "unit step" against ours ({channel: rad} of the paper
    sweep and of the large-step study) — a deviation of ours, listed as one."""
    def text(steps):
        return ", ".join(f"{value:+g} rad on {SYMBOL[ch]}" for ch, value in steps.items())

    unit = all(abs(abs(v) - 1.0) < 1e-12 for v in paper_steps.values())
    return [Claim(
        preset, "step_size", "the step of the experiment (Sec. V, captions of Figs. 9, 11, 14)", "unit step",
        f"paper.toml and paper_settled.toml: {text(paper_steps)}; paper_large_step.toml: {text(large_steps)}",
        "reproduced" if unit else "differs",
        ("the paper's step" if unit else
         "ours is smaller: a unit step on γ from the operating point would pass the singularity, and the small step "
         f"keeps the ±{'/'.join(limits)} rad limits nearly idle, which the paper's α was chosen for; the large-step "
         "study takes the largest steps the workspace allows (the Step size note says which the paper most likely "
         "shows)"),
        {"paper": dict(paper_steps), "large": dict(large_steps)}, source, (NOTE_LIMITS,))]
