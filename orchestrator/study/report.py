"""The reproduction report: the paper's claims beside our computed numbers, and the figures.

`design_claims(preset, summary)` and `sweep_claims(preset, rows)` turn a design summary
(`designs/<preset>/summary.json`) and a sweep's metrics (`metrics.csv` rows) into `Claim`s: one row per
claim of the paper, with the paper's value (a reference only), ours (computed, with the numbers it
rests on in ``values``), and a status — ``reproduced``, ``better`` or ``differs`` — with the reason.
`write_report` writes ``report.md``, ``index.html`` and ``claims.json`` into a report folder whose
figures live in ``figures/``. The numbers are read from the files the report is built from, so the report
and those files cannot disagree (a test checks it).
"""
from __future__ import annotations

import html
import json
import math
import statistics
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from orchestrator.results.export import atomic_open

__all__ = [
    "STATUSES",
    "STATUS_MEANING",
    "CLAIM_KINDS",
    "Claim",
    "Figure",
    "design_claims",
    "step_spec_claims",
    "saturation_claims",
    "uncertainty_claims",
    "sweep_claims",
    "SECTIONS",
    "write_report",
]

STATUSES = ("reproduced", "better", "differs", "ours")
#: What each status means (the report prints this legend).
STATUS_MEANING = {
    "reproduced": "ours agrees with the paper within the stated tolerance",
    "better": "ours is better by the paper's own measure, on the paper's problem",
    "differs": "ours disagrees with the paper; the row says why",
    "ours": "a number of ours that the paper has no counterpart for, or one on a different problem "
            "(the identified preset's own models and weights): not compared",
}
#: Every kind of claim the report must carry (the report tests check each has a row per preset).
CLAIM_KINDS = ("hinf_gamma", "wt_peak", "mu_history", "mu_order", "mu_reduced_rp", "printed_rp",
               "hinf_rp", "uncertainty_bound", "rp_sampled", "step_specs", "step_specs_settled", "step_specs_large", "saturation_active", "effort_hf",
               "pid_vs_mu")
_SYMBOL = {"phi": "φ", "gamma": "γ"}

# The paper's statements, as references only (Sec. V, Figs. 8-14; Eq. 15-16).
_PAPER = {
    "phi": {"gamma": 0.9987, "mu_initial": 1.197, "mu_final": 0.892, "mu_iterations": 3, "order_full": 27},
    "gamma": {"gamma": 0.9953, "mu_initial": 1.072, "mu_final": 0.833, "mu_iterations": 4, "order_full": 24},
}
_GAMMA_TOL = 1e-3
_MU_TOL = 1e-3
_WT_ABOUT, _WT_TOL = 0.45, 0.05  # "about 0.45": within ±0.05


@dataclass(frozen=True)
class Claim:
    """One row of the report's table."""

    preset: str
    kind: str
    claim: str
    paper: str
    ours: str
    status: str
    reason: str
    values: Mapping[str, object] = field(default_factory=dict)  # the numbers ``ours`` shows, unrounded
    source: str = ""  # the file the numbers come from

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"claim {self.claim!r}: status {self.status!r}; expected one of {STATUSES}")


@dataclass(frozen=True)
class Figure:
    """A figure of the report: its title, what the paper's figure is, and the file stem under figures/."""

    title: str
    paper_figure: str
    stem: str  # relative to the report folder, without extension (e.g. "figures/fig12_mu_paper")


def _g(x: float, digits: int = 4) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}g}"


def _compare(ours: float, paper: float, tol: float, lower_is_better: bool = True) -> str:
    if abs(ours - paper) <= tol:
        return "reproduced"
    if (ours < paper) == lower_is_better:
        return "better"
    return "differs"


def design_claims(preset: str, summary: Mapping, source: str = "") -> list[Claim]:
    """The design-side claims (γ, ‖WT‖∞, μ history and order, RP μ of the reduced, printed and H∞
    controllers) of one preset's summary."""
    claims: list[Claim] = []
    other = "" if preset == "paper" else (" Our identified models and weights are not the paper's "
                                          "(Eq. 3, 6): a different problem, not compared.")

    def versus(status: str) -> str:
        """A status against the paper's number: only on the paper's problem; else 'ours'."""
        return status if preset == "paper" else "ours"

    for name in [n for n in _PAPER if n in summary["channels"]]:
        ch = summary["channels"][name]
        sym = _SYMBOL.get(name, name)
        ref = _PAPER[name]
        hinf, mu = ch["hinf"], ch["mu"]
        gamma = float(hinf["gamma"])
        status = versus(_compare(gamma, ref["gamma"], _GAMMA_TOL))
        claims.append(Claim(
            preset, "hinf_gamma", f"H∞ optimal γ, channel {sym} (Sec. V)", f"{ref['gamma']}", _g(gamma, 5),
            status, (f"|Δ| = {abs(gamma - ref['gamma']):.1e} (tolerance {_GAMMA_TOL:g})" + other),
            {"gamma": gamma}, source))
        wt = float(hinf["wt_peak"])
        # One rule for both channels: the paper gives about 0.45 for φ and calls γ's plot "very similar".
        near = abs(wt - _WT_ABOUT) <= _WT_TOL
        if near:
            reason = f"within ±{_WT_TOL:g} of the paper's 0.45"
        elif name == "phi":
            reason = f"more than ±{_WT_TOL:g} from the paper's 0.45"
        else:
            reason = (f"the paper calls channel γ's plot \"very similar\" to φ's (about 0.45); ours is more than "
                      f"±{_WT_TOL:g} from it. The printed W2 (Eq. 6) has 0.56 times W1's high-frequency gain, so a "
                      f"smaller ‖WT‖∞ on γ follows from the paper's own weights")
        claims.append(Claim(
            preset, "wt_peak", f"‖W T‖∞ of the H∞ loop, channel {sym} (Fig. 8)",
            "about 0.45" if name == "phi" else "\"very similar\" to channel φ (about 0.45)", _g(wt),
            versus("reproduced" if near else "differs"),
            reason + "; robust stability margin 1/‖WT‖∞ = " + _g(1 / wt, 3) + other, {"wt_peak": wt}, source))
        history = [float(v) for v in mu["history"]]
        final = history[-1]
        status = versus(_compare(final, ref["mu_final"], _MU_TOL))
        reason = (f"peak μ {history[0]:.3f} → {final:.3f} over {len(history) - 1} D-K steps "
                  f"(paper {ref['mu_initial']} → {ref['mu_final']} in {ref['mu_iterations']} iterations); "
                  "the first value is the H∞ design at a = 0.75, which the paper's MATLAB musyn may start "
                  "differently")
        claims.append(Claim(
            preset, "mu_history", f"μ-synthesis peak μ (D-K), channel {sym} (Sec. V)",
            f"{ref['mu_initial']} → {ref['mu_final']}", " → ".join(f"{v:.3f}" for v in history), status,
            reason + other, {"history": history, "final": final}, source))
        order_full, order_reduced = int(mu["order_full"]), int(mu["order_reduced"])
        claims.append(Claim(
            preset, "mu_order", f"order of the full / reduced μ controller, channel {sym} (Sec. V)",
            f"{ref['order_full']} / 4", f"{order_full} / {order_reduced}",
            versus("reproduced" if order_full == ref["order_full"] and order_reduced == 4 else "differs"),
            ("our D-scales are fitted by order-4 rational functions (plant 2 + weights 4 + 2 × 4 = 14 states); "
             "the paper's higher order comes from MATLAB musyn's D fits. Ours reaches a lower μ with fewer "
             "states" if order_full < ref["order_full"] else "order of the D-scale fits differs") + other,
            {"order_full": order_full, "order_reduced": order_reduced}, source))
        peak_reduced = float(mu["peak_reduced"])
        claims.append(Claim(
            preset, "mu_reduced_rp", f"RP μ of the order-4 μ controller, channel {sym} (Fig. 12)", "< 1",
            _g(peak_reduced), "reproduced" if peak_reduced < 1 else "differs",
            f"full-order controller {float(mu['peak_full']):.3f}; the reduction costs "
            f"{peak_reduced - float(mu['peak_full']):+.3f}", {"peak_reduced": peak_reduced}, source))
        printed = ch["printed"]
        peak_printed = float(printed["peak_mu"])
        eq = "15" if name == "phi" else "16"
        claims.append(Claim(
            preset, "printed_rp", f"the printed Cμ (Eq. {eq}): RP μ, overshoot, settling, channel {sym}",
            "μ < 1, overshoot < 20 %, settling < 1 s",
            f"μ {_g(peak_printed)}, {_g(float(printed['overshoot_pct']), 3)} %, "
            f"{_g(float(printed['settling_time_s']), 3)} s",
            "reproduced" if (peak_printed < 1 and float(printed["overshoot_pct"]) < 20
                             and float(printed["settling_time_s"]) < 1) else "differs",
            "; ".join(printed["notes"]) + " (linear loop with the preset's nominal model)",
            {"peak_mu": peak_printed, "overshoot_pct": float(printed["overshoot_pct"]),
             "settling_time_s": float(printed["settling_time_s"])}, source))
        hinf_rp = float(ch["rp_peak_mu"]["Hinf"])
        claims.append(Claim(
            preset, "hinf_rp", f"H∞ controller misses robust performance (μ > 1 somewhere), channel {sym} (Fig. 12)",
            "μ > 1 at some frequencies", _g(hinf_rp), "reproduced" if hinf_rp > 1 else "differs",
            "RP μ with W_s(0.75), the μ design's performance weight", {"peak_mu": hinf_rp}, source))
        sampled = ch.get("rp_peak_mu_sampled")
        if sampled:
            continuous = {k: float(v) for k, v in ch["rp_peak_mu"].items()}
            sampled = {k: float(v) for k, v in sampled.items()}
            poles = {k: float(v) for k, v in ch.get("max_pole_magnitude", {}).items()}
            nyquist = float(ch.get("nyquist_frequency", math.nan))
            h = math.pi / nyquist if nyquist > 0 else math.nan
            claims.append(Claim(
                preset, "rp_sampled",
                f"RP μ of every controller, continuous and in the {1 / h:.0f} Hz sampled loop, channel {sym}",
                "continuous-time analysis only",
                "; ".join(f"{k} {continuous[k]:.3f} → {sampled[k]:.3f}" for k in continuous if k in sampled),
                "ours",
                (f"sampled: ZOH controller with the ZOH plant at h = {h * 1e3:g} ms, grid up to π/h = "
                 f"{nyquist:.0f} rad/s; every shipped controller has all its modes below π/h (largest "
                 + ", ".join(f"{k} {poles[k]:.0f}" for k in poles) + " rad/s)"),
                {"continuous": continuous, "sampled": sampled, "max_pole": poles, "nyquist": nyquist}, source))
    return claims


def uncertainty_claims(preset: str, channel: str, omega: Sequence[float], profiles: Sequence[Sequence[float]],
                       weight: Sequence[float], source: str = "") -> list[Claim]:
    """Does |W(jω)| bound the perturbed models' profiles |G_p/G_o − 1| at every frequency (Eq. 5, Fig. 4)?

    ``profiles`` has one row per perturbed model on ``omega``; ``weight`` is |W| there.
    """
    import numpy as np

    omega = np.asarray(omega, dtype=float)
    ratio = np.max(np.asarray(profiles, dtype=float), axis=0) / np.asarray(weight, dtype=float)
    above = omega[ratio > 1.0]
    sym = _SYMBOL.get(channel, channel)
    label = "the printed W (Eq. 6)" if preset == "paper" else "our fitted W"
    if above.size == 0:
        ours, status = f"bounded at every frequency (largest profile / |W| = {np.max(ratio):.3g})", "reproduced"
        reason = "Eq. 5 holds for every perturbed model on the grid"
    else:
        low = float(np.max(above))
        profile_low = float(np.max(np.asarray(profiles)[:, 0]))
        ours = (f"exceeded below {low:.3g} rad/s (largest profile / |W| = {np.max(ratio):.3g}; at "
                f"{omega[0]:.0e} rad/s profiles up to {profile_low:.2g}, |W| {float(weight[0]):.2g})")
        status = "differs" if preset == "paper" else "ours"
        cause = ("the printed G1 has DC gain 0.800 where an exact nominal IDC gives 1 (our robots: "
                 "Kp/(s² + Kd s + Kp)), and " if preset == "paper" and channel == "phi" else "")
        reason = (cause + "the gravity residual changes each perturbed robot's DC gain, so the profiles stay "
                  "flat at low frequency while |W| falls towards its zero: W was fitted to other perturbed "
                  "models (the paper's), and with ours μ < 1 does not guarantee robust stability and "
                  "performance at low frequency — every closed loop with them is still stable (stability checks)")
    return [Claim(preset, "uncertainty_bound", f"{label} bounds the perturbed models' uncertainty profiles, "
                  f"channel {sym} (Eq. 5, Fig. 4)", "|W| ≥ every profile at all ω (\"least upper bound\")",
                  ours, status, reason,
                  {"max_ratio": float(np.max(ratio)), "exceeded_below": float(np.max(above)) if above.size else None},
                  source)]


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


def _sorted_labels(rows: Sequence[Mapping]) -> tuple[list[str], list[str]]:
    controllers = sorted({r["controller"] for r in rows})
    saturations = sorted({r["saturation"] for r in rows}, key=lambda s: (s != "none", s))
    return controllers, saturations


def _rp_cause(summary: Mapping | None, controller: str) -> str:
    """' Its RP μ is ... > 1 ...' for a controller whose robust performance fails on a channel, else ''."""
    try:
        channels = summary["channels"]
        peaks = {ch: float(channels[ch]["rp_peak_mu"].get(controller, math.nan)) for ch in ("phi", "gamma")}
        sampled = {ch: float(channels[ch].get("rp_peak_mu_sampled", {}).get(controller, math.nan))
                   for ch in ("phi", "gamma")}
    except (TypeError, KeyError):
        return ""
    failing = [ch for ch in peaks if peaks[ch] >= 1]
    printed = []
    if controller == "MuPaper":
        for ch in ("phi", "gamma"):
            row = channels[ch].get("printed", {})
            if float(row.get("overshoot_pct", 0.0)) >= 20:
                printed.append(f"the printed Cμ on {_SYMBOL[ch]} overshoots {float(row['overshoot_pct']):.1f} % on "
                               f"the linear nominal model already (the printed-controller row)")
    if printed:
        return "; the cause: " + "; ".join(printed)
    if not failing:
        return ""
    parts = ", ".join(f"{_SYMBOL[ch]} {peaks[ch]:.3f}" + ("" if math.isnan(sampled[ch]) else f" (1 kHz loop {sampled[ch]:.3f})")
                      for ch in failing)
    return (f"; the cause: its robust-performance μ is above 1 ({parts}), so the design does not guarantee "
            f"the performance over the uncertainty set, as the paper's Fig. 12 shows for H∞")


def step_spec_claims(preset: str, rows: Sequence[Mapping], source: str = "", *, settled: bool = False,
                     summary: Mapping | None = None, large: bool = False) -> list[Claim]:
    """Overshoot < 20 % and 2 % settling < 1 s over all robots, per controller and saturation (Sec. V).

    ``settled``: the rows come from `scenarios/paper_settled.toml`, where each robot starts at rest at
    the operating point with the loop closed, the controller first takes up its gravity residual and
    the step follows at 1.5 s; kind ``step_specs_settled``. ``summary`` (the preset's design summary)
    lets a row that misses name the controller's RP μ when that is above 1. ``large``: the rows come
    from `scenarios/paper_large_step.toml` (from rest, the largest steps the workspace allows); kind
    ``step_specs_large``.
    """
    claims: list[Claim] = []
    rows = _stepped(rows)
    controllers, saturations = _sorted_labels(rows)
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
            ok = os_worst < 20 and ts_worst < 1
            nominal_ok = os_nom < 20 and ts_nom < 1
            if ok:
                reason = "every robot meets both"
            elif nominal_ok and not settled:
                reason = (f"the nominal robot meets both (overshoot {os_nom:.1f} %, settling {ts_nom:.2f} s); "
                          f"the perturbed robots do not: their IDC uses nominal parameters, so the gravity "
                          f"residual pulls the pose away from the operating point from t = 0 and the "
                          f"outer loop has to remove that sag while it tracks the step (see the settled rows)")
            elif nominal_ok:
                reason = (f"the nominal robot meets both (overshoot {os_nom:.1f} %, settling {ts_nom:.2f} s); "
                          f"the perturbed robots do not, even from rest: robustness, not the start"
                          + _rp_cause(summary, controller))
            else:
                reason = (f"the nominal robot gives overshoot {os_nom:.1f} %, settling {ts_nom:.2f} s "
                          f"on the nonlinear robot under this saturation"
                          + (_rp_cause(summary, controller) or "; the nominal loop itself misses, and the "
                             "Sampling note shows how much the 1 kHz loop adds to the continuous loop's overshoot"))
            start = "large steps from rest, " if large else ("from rest, " if settled else "")
            claims.append(Claim(
                preset, "step_specs_large" if large else ("step_specs_settled" if settled else "step_specs"),
                f"{controller}, saturation {saturation}: overshoot and 2 % settling over all 16 robots "
                f"({start}both channels)",
                "< 20 %, < 1 s (claimed for H∞ and reduced μ)",
                f"worst {os_worst:.1f} % ({os_plant}), {ts_worst:.2f} s ({ts_plant}); nominal {os_nom:.1f} %, {ts_nom:.2f} s",
                "reproduced" if ok else "differs", reason,
                {"overshoot_worst": os_worst, "settling_worst": ts_worst, "overshoot_nominal": os_nom,
                 "settling_nominal": ts_nom}, source))
    return _fold_saturations(claims)


def _fold_saturations(claims: list[Claim]) -> list[Claim]:
    """One row for the saturation levels of a controller that give the same result (status and reason):
    claim "X, saturation none / 2.5: ...", ours per level, values {level: values}."""
    out: list[Claim] = []
    groups: dict[tuple, list[Claim]] = {}
    order: list[tuple] = []
    for c in claims:
        controller, rest = c.claim.split(", saturation ", 1)
        key = (controller, c.status, c.reason)
        if key not in groups:
            groups[key] = []
            order.append(key)
        groups[key].append(c)
    for key in order:
        group = groups[key]
        if len(group) == 1:
            out.append(group[0])
            continue
        levels = [c.claim.split(", saturation ", 1)[1].split(":", 1)[0] for c in group]
        tail = group[0].claim.split(":", 1)[1]
        first = group[0]
        out.append(Claim(first.preset, first.kind, f"{key[0]}, saturation {' / '.join(levels)}:{tail}", first.paper,
                         "; ".join(f"{level}: {c.ours}" for level, c in zip(levels, group)), first.status,
                         first.reason, {level: dict(c.values) for level, c in zip(levels, group)}, first.source))
    return out


def saturation_claims(preset: str, rows: Sequence[Mapping], source: str = "", *, study: str = "") -> list[Claim]:
    """How much the tightest saturation clips each controller's command — ours, not the paper's claim.

    The paper gives no saturation limit and chose α "to avoid reaching the saturation limit" (Sec. III);
    the ±1.5 / ±2.5 rad limits are ours. One row for all controllers (status ``ours``).
    """
    rows = _stepped(rows)
    controllers, saturations = _sorted_labels(rows)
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
        parts.append(f"{controller} {100 * low:.2g}–{100 * high:.2g} % (peak |u| {peak:.3g} rad)")
        values[controller] = {"saturated_fraction_min": low, "saturated_fraction_max": high, "peak_u_max": peak}
    label = f" ({study})" if study else ""
    return [Claim(
        preset, "saturation_active", f"how often our ±{tightest} rad saturation clips the command{label}",
        "no limit given; α chosen \"to avoid reaching the saturation limit\" (Sec. III)",
        "share of samples clipped, over the 16 robots: " + "; ".join(parts), "ours",
        "the limits ±1.5 / ±2.5 rad are ours (the paper prints none): how much they act depends on the step size",
        values, source)]


def sweep_claims(preset: str, rows: Sequence[Mapping], source: str = "",
                 summary: Mapping | None = None) -> list[Claim]:
    """The time-domain claims (Sec. V, Figs. 9, 11, 14) from a paper-scenario sweep's metrics rows
    (``summary``, the preset's design summary, adds the controllers' RP μ to the PID comparison)."""
    claims = step_spec_claims(preset, rows, source, summary=summary)
    rows = _stepped(rows)
    controllers, saturations = _sorted_labels(rows)
    claims += saturation_claims(preset, rows, source)
    for channel in ("phi", "gamma"):
        sym = _SYMBOL[channel]
        tv = {}
        for controller in ("Hinf", "MuReduced"):
            values = [_f(r, "u_total_variation") for r in rows
                      if r["controller"] == controller and r["saturation"] == "none" and r["channel"] == channel]
            tv[controller] = statistics.median(values) if values else math.nan
        if not any(math.isnan(v) for v in tv.values()):
            claims.append(Claim(
                preset, "effort_hf", f"control effort: μ without the H∞ high-frequency oscillation, channel {sym} (Figs. 9, 11)",
                "μ smoother than H∞",
                f"total variation of u (median of 16): H∞ {tv['Hinf']:.3g}, μ {tv['MuReduced']:.3g} rad",
                "reproduced" if tv["MuReduced"] < tv["Hinf"] else "differs",
                ("the reduced μ command varies less than the H∞ command" if tv["MuReduced"] < tv["Hinf"] else
                 "our H∞ command varies less than our reduced μ command on the robot: the H∞ design's "
                 "oscillatory control effort that the paper reports is not seen with our controllers"),
                {"tv_hinf": tv["Hinf"], "tv_mu": tv["MuReduced"]}, source))
        stats = {}
        for controller in ("PID", "MuReduced"):
            group = [r for r in rows if r["controller"] == controller and r["saturation"] == "none"
                     and r["channel"] == channel]
            if group:
                stats[controller] = {
                    "iae": statistics.median(_f(r, "iae") for r in group),
                    "overshoot": _worst(group, "overshoot_pct")[0],
                    "settling": _worst(group, "settling_time_s")[0],
                }
        if len(stats) == 2:
            p, m = stats["PID"], stats["MuReduced"]
            mu_wins = [k for k in ("iae", "overshoot", "settling") if m[k] < p[k]]
            claims.append(Claim(
                preset, "pid_vs_mu", f"reduced μ against PID: tracking error, overshoot, settling, channel {sym} (Fig. 14)",
                "μ much better in all three",
                (f"median IAE PID {p['iae']:.3g} / μ {m['iae']:.3g} rad·s; worst overshoot {p['overshoot']:.1f} / "
                 f"{m['overshoot']:.1f} %; worst settling {p['settling']:.2f} / {m['settling']:.2f} s"),
                "reproduced" if len(mu_wins) == 3 else "differs",
                ("μ better in all three" if len(mu_wins) == 3 else
                 (f"μ better in {', '.join(mu_wins)} only. " if mu_wins else "PID better in all three. ") +
                 "The paper does not say how its PID was tuned; ours minimizes the nominal step IAE "
                 "within the reduced μ controller's own budget (its sensitivity peak and ‖W_u K S‖∞) with "
                 "‖W T‖∞ ≤ 1, which makes it a strong baseline" + _rp_note(summary, channel)),
                {"pid": p, "mu": m}, source))
    return claims


def _rp_note(summary: Mapping | None, channel: str) -> str:
    """'; RP μ: PID x, reduced μ y' from a design summary, or nothing without one."""
    try:
        peaks = summary["channels"][channel]["rp_peak_mu"]
        return f"; robust-performance μ: PID {float(peaks['PID']):.3f}, reduced μ {float(peaks['MuReduced']):.3f}"
    except (TypeError, KeyError):
        return ""


def _finite(value):
    """JSON has no inf/NaN: write them as null (a metric that never settled, or is undefined)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


#: The report's sections of claims, in the paper's order: (anchor, title, claim kinds).
SECTIONS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("uncertainty", "Sec. II: models and uncertainty", ("uncertainty_bound",)),
    ("hinf-design", "Sec. III and V: the H∞ design", ("hinf_gamma", "wt_peak", "hinf_rp")),
    ("mu-design", "Sec. IV and V: μ-synthesis, reduction, the printed controllers",
     ("mu_history", "mu_order", "mu_reduced_rp", "printed_rp")),
    ("digital-loop", "The 1 kHz digital loop (ours: the paper analyses continuous time only)", ("rp_sampled",)),
    ("step-responses", "Sec. V, Figs. 9 and 11: step responses on the 16 robots",
     ("step_specs", "step_specs_settled", "step_specs_large", "saturation_active", "effort_hf")),
    ("pid", "Sec. V, Fig. 14: reduced μ against PID", ("pid_vs_mu",)),
)
_FOOTNOTE_MIN_LENGTH = 60


def _footnotes(claims: Sequence[Claim]) -> dict[str, int]:
    """Explanations shared by several rows, numbered in order of first use (each printed once)."""
    counts: dict[str, int] = {}
    for c in claims:
        counts[c.reason] = counts.get(c.reason, 0) + 1
    shared = [r for r in dict.fromkeys(c.reason for c in claims)
              if counts[r] > 1 and len(r) >= _FOOTNOTE_MIN_LENGTH]
    return {reason: i for i, reason in enumerate(shared, start=1)}


def _why(c: Claim, notes: Mapping[str, int]) -> str:
    return f"see note [{notes[c.reason]}]" if c.reason in notes else c.reason


def _grouped(claims: Sequence[Claim]) -> list[tuple[str, str, list[Claim]]]:
    """(anchor, title, claims) per section; kinds no section names go to a last 'Other' section."""
    known = {k for _, _, kinds in SECTIONS for k in kinds}
    groups = [(anchor, title, [c for c in claims if c.kind in kinds]) for anchor, title, kinds in SECTIONS]
    rest = [c for c in claims if c.kind not in known]
    if rest:
        groups.append(("other", "Other claims", rest))
    return [g for g in groups if g[2]]


def _markdown_table(claims: Sequence[Claim], notes: Mapping[str, int] | None = None) -> str:
    notes = notes or {}
    lines = ["| preset | claim | paper | ours | status | why |", "|---|---|---|---|---|---|"]
    for c in claims:
        cells = [c.preset, c.claim, c.paper, c.ours, f"**{c.status}**", _why(c, notes)]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(lines)


def _html_table(claims: Sequence[Claim], notes: Mapping[str, int] | None = None) -> str:
    notes = notes or {}
    head = "".join(f"<th>{h}</th>" for h in ("preset", "claim", "paper", "ours", "status", "why"))
    rows = []
    for c in claims:
        why = (f"see <a href='#note-{notes[c.reason]}'>note [{notes[c.reason]}]</a>" if c.reason in notes
               else html.escape(c.reason))
        cells = [html.escape(x) for x in (c.preset, c.claim, c.paper, c.ours)]
        tds = "".join(f"<td>{x}</td>" for x in cells)
        rows.append(f"<tr>{tds}<td class='{c.status}'>{html.escape(c.status)}</td><td>{why}</td></tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _counts(claims: Sequence[Claim]) -> str:
    return "; ".join(
        f"{preset}: " + ", ".join(f"{sum(1 for c in claims if c.preset == preset and c.status == st)} {st}"
                                  for st in STATUSES)
        for preset in dict.fromkeys(c.preset for c in claims))


def _verdict(claims: Sequence[Claim]) -> list[str]:
    """The summary at the top: five sentences computed from the claims, then the counts."""
    def of(kind: str, preset: str = "paper") -> list[Claim]:
        return [c for c in claims if c.kind == kind and c.preset == preset]

    design = [c for kind in ("hinf_gamma", "wt_peak", "hinf_rp", "mu_history", "mu_order", "mu_reduced_rp")
              for c in of(kind)]
    agree = sum(1 for c in design if c.status in ("reproduced", "better"))
    printed_bad = [c.claim for c in of("printed_rp") if c.status == "differs"]

    def meeting(kind: str) -> str:
        rows = of(kind)
        if not rows:
            return "not run"
        controllers = list(dict.fromkeys(c.claim.split(",")[0] for c in rows))
        ok = [name for name in controllers
              if all(c.status == "reproduced" for c in rows if c.claim.split(",")[0] == name)]
        return (", ".join(ok) if ok else "none") + f" (of {', '.join(controllers)})"

    sampled = of("rp_sampled")
    worst_sampled = []
    for c in sampled:
        values = c.values.get("sampled", {})
        over = sorted(name for name, v in values.items() if v >= 1)
        worst_sampled.append(f"{c.claim.rsplit(' ', 1)[-1]}: {', '.join(over) if over else 'none'}")
    pid = of("pid_vs_mu")
    return [
        f"Design (paper preset): {agree} of {len(design)} design claims reproduced or better "
        f"(γ_opt, ‖WT‖∞, H∞ and reduced-μ RP μ, D-K history, orders).",
        ("The printed controllers: " + ("; ".join(printed_bad) + " disagree with the paper" if printed_bad
                                        else "both agree with the paper") + "."),
        f"< 20 % overshoot and < 1 s settling on all 16 robots at every saturation level, from rest: "
        f"{meeting('step_specs_settled')}; with the largest steps: {meeting('step_specs_large')}; started "
        f"at the operating point as the experiment is written: {meeting('step_specs')}.",
        ("In the 1 kHz sampled loop, controllers whose RP μ exceeds 1 — " + "; ".join(worst_sampled) + "."
         if sampled else "The sampled loop was not analysed."),
        ("Reduced μ against PID (Fig. 14): " + "; ".join(f"{_channel_of(c.claim)} {c.status}" for c in pid)
         + "." if pid else "No PID comparison."),
        f"Claims by status — {_counts(claims)}.",
    ]


def _channel_of(claim: str) -> str:
    """'channel φ' out of a claim's text (the claim names its channel), else the whole claim."""
    words = claim.replace("(", " ").split()
    for word, following in zip(words, words[1:]):
        if word == "channel":
            return f"channel {following.rstrip(',;:')}"
    return claim


def _anchor(text: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in text.lower()).strip("-")


_CSS = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #ccc;padding:4px 6px;vertical-align:top}
th{background:#eee}td.reproduced{background:#dfd}td.better{background:#dff}td.differs{background:#fdd}
td.ours{background:#eef}
figure{margin:1.5em 0}img{max-width:100%}figcaption{font-size:0.9em;color:#555}"""


def write_report(report_dir: str | Path, claims: Sequence[Claim], figures: Sequence[Figure], *,
                 title: str, intro: Sequence[str], details: Sequence[str] = ()) -> list[Path]:
    """Write report.md, index.html and claims.json into ``report_dir`` (each atomically).

    Layout: title, summary (the verdict computed from the claims, then ``intro``), a table of contents
    with anchors, the claims grouped by the paper's sections (an explanation shared by several rows is
    a numbered note printed once below the tables), the notes (``details``), the figures.
    """
    report_dir = Path(report_dir)
    report_dir.mkdir(parents=True, exist_ok=True)
    summary = _verdict(claims)
    legend = "Statuses: " + "; ".join(f"{k} — {v}" for k, v in STATUS_MEANING.items()) + "."
    notes = _footnotes(claims)
    groups = _grouped(claims)
    toc = [("summary", "Summary")] + [(anchor, title_) for anchor, title_, _ in groups]
    toc += [("shared-notes", "Notes shared by several claims")] if notes else []
    toc += [("notes", "Notes")] if details else []
    toc += [("figures", "Figures")] if figures else []
    md = [f"# {title}", "", '<a id="summary"></a>', "", "## Summary", ""]
    for paragraph in (*summary, *intro, legend):
        md += [paragraph, ""]
    md += ["## Contents", ""] + [f"- [{t}](#{a})" for a, t in toc] + [""]
    for anchor, heading, rows in groups:
        md += [f'<a id="{anchor}"></a>', "", f"## {heading}", "", _markdown_table(rows, notes), ""]
    if notes:
        md += ['<a id="shared-notes"></a>', "", "## Notes shared by several claims", ""]
        for reason, number in notes.items():
            md += [f'<a id="note-{number}"></a>[{number}] {reason}', ""]
    if details:
        md += ['<a id="notes"></a>', "", "## Notes", ""]
        for paragraph in details:
            md += [paragraph, ""]
    if figures:
        md += ['<a id="figures"></a>', "", "## Figures", ""]
    for fig in figures:
        md += [f"### {fig.title} ({fig.paper_figure})", "", f"![{fig.title}]({fig.stem}.png)", "",
               f"[PDF]({fig.stem}.pdf)", ""]
    body = [f"<h1>{html.escape(title)}</h1>", "<h2 id='summary'>Summary</h2>",
            *(f"<p>{html.escape(p)}</p>" for p in (*summary, *intro, legend)),
            "<h2>Contents</h2><ul>" + "".join(f"<li><a href='#{a}'>{html.escape(t)}</a></li>" for a, t in toc)
            + "</ul>"]
    for anchor, heading, rows in groups:
        body += [f"<h2 id='{anchor}'>{html.escape(heading)}</h2>", _html_table(rows, notes)]
    if notes:
        body.append("<h2 id='shared-notes'>Notes shared by several claims</h2>")
        body += [f"<p id='note-{n}'>[{n}] {html.escape(r)}</p>" for r, n in notes.items()]
    if details:
        body += ["<h2 id='notes'>Notes</h2>", *(f"<p>{html.escape(p)}</p>" for p in details)]
    if figures:
        body.append("<h2 id='figures'>Figures</h2>")
    for fig in figures:
        body.append(f"<figure id='{_anchor(fig.stem)}'><img src='{fig.stem}.png' alt='{html.escape(fig.title)}'>"
                    f"<figcaption>{html.escape(fig.title)} ({html.escape(fig.paper_figure)}) — "
                    f"<a href='{fig.stem}.pdf'>PDF</a></figcaption></figure>")
    page = (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{_CSS}</style></head><body>{''.join(body)}</body></html>\n")
    written = []
    for name, text in (("report.md", "\n".join(md) + "\n"), ("index.html", page),
                       ("claims.json", json.dumps([_finite(asdict(c)) for c in claims], indent=1, allow_nan=False) + "\n")):
        with atomic_open(report_dir / name, "w", encoding="utf-8") as handle:
            handle.write(text)
        written.append(report_dir / name)
    return written
