"""The design-side claims (Secs. II–IV, Figs. 4, 8, 12): from a preset's design summary and problem.

`design_claims(preset, summary)` reads ``designs/<preset>/summary.json``; `model_gain_claims` and
`uncertainty_claims` take the preset's models (the problem the design solved). Every number is ours,
computed in the run; the paper's come from `paper.PAPER` and appear only as references.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

from .claims import (
    NOTE_DSCALE_ORDER,
    NOTE_IDENTIFIED,
    NOTE_MUSYN_START,
    NOTE_PID_TUNING,
    NOTE_SAMPLED_HF,
    SPEC_TEXT,
    SYMBOL,
    Claim,
    fmt,
)
from .paper import PAPER, RP_MU_LIMIT, WT_PEAK_ABOUT, meets_step_spec

__all__ = ["design_claims", "model_gain_claims", "uncertainty_claims", "GAMMA_TOL", "MU_TOL", "WT_TOL"]

# Our tolerances against the paper's printed digits: γ_opt and μ are printed to 4 digits (0.9987, 0.892),
# so ±1e-3 is one unit of the last digit; "about 0.45" is read as ±0.05 (one unit of its last digit).
GAMMA_TOL = 1e-3
MU_TOL = 1e-3
WT_TOL = 0.05


def _compare(ours: float, paper: float, tol: float) -> str:
    """reproduced within tol, better when lower (γ, μ: the smaller the better), else differs."""
    if abs(ours - paper) <= tol:
        return "reproduced"
    return "better" if ours < paper else "differs"


def _wt_status(near: bool, name: str, paper_problem: bool) -> str:
    """‖WT‖∞'s status: compared with "about 0.45" on φ; on γ the paper prints no number ("very similar"),
    so a value away from 0.45 is ours, not a difference."""
    if not paper_problem:
        return "ours"
    return "reproduced" if near else ("ours" if name == "gamma" else "differs")


def _hinf_claims(preset: str, name: str, ch: Mapping, weight_ratio: float | None, source: str) -> list[Claim]:
    sym, ref, hinf = SYMBOL.get(name, name), PAPER[name], ch["hinf"]
    paper_problem = preset == "paper"
    notes = () if paper_problem else (NOTE_IDENTIFIED,)
    gamma = float(hinf["gamma"])
    out = [Claim(preset, "hinf_gamma", f"H∞ optimal γ, channel {sym} (Sec. V)", f"{ref['gamma']}", fmt(gamma, 5),
                 _compare(gamma, ref["gamma"], GAMMA_TOL) if paper_problem else "ours",
                 (f"|Δ| = {abs(gamma - ref['gamma']):.1e} (tolerance {GAMMA_TOL:g}, the paper's last digit)"
                  if paper_problem else "γ_opt of our identified problem"), {"gamma": gamma}, source, notes)]
    wt = float(hinf["wt_peak"])
    near = abs(wt - WT_PEAK_ABOUT) <= WT_TOL
    # One rule for both channels and presets: within ±WT_TOL of "about 0.45" (φ; γ "very similar").
    reason = (f"within ±{WT_TOL:g} of the paper's {WT_PEAK_ABOUT}" if near
              else f"more than ±{WT_TOL:g} from the paper's {WT_PEAK_ABOUT}")
    if not near and name == "gamma" and paper_problem:
        reason = "the paper gives no number for γ (its plot is \"very similar\"), so ours is not compared"
    if not near and name == "gamma" and weight_ratio is not None and paper_problem:
        reason += (f"; the printed W2 (Eq. 6) has {weight_ratio:.2f} times W1's high-frequency gain, so a smaller "
                   f"‖WT‖∞ on γ follows from the paper's own weights")
    out.append(Claim(preset, "wt_peak", f"‖W T‖∞ of the H∞ loop, channel {sym} (Fig. 8)",
                     f"about {WT_PEAK_ABOUT}" if name == "phi" else f"\"very similar\" to channel φ (about {WT_PEAK_ABOUT})",
                     fmt(wt), _wt_status(near, name, paper_problem),
                     reason + f"; robust stability margin 1/‖WT‖∞ = {fmt(1 / wt, 3)}", {"wt_peak": wt}, source, notes))
    hinf_rp = float(ch["rp_peak_mu"]["Hinf"])
    misses = hinf_rp > RP_MU_LIMIT
    out.append(Claim(preset, "hinf_rp", f"H∞ controller misses robust performance (μ > 1 somewhere), channel {sym} "
                     "(Fig. 12)", "μ > 1 at some frequencies", fmt(hinf_rp), "reproduced" if misses else "differs",
                     "RP μ with W_s(0.75), the μ design's performance weight" + (
                         "" if misses or paper_problem else "; with our identified models and weights the H∞ "
                         "design meets robust performance: the paper's statement is about its own W (Eq. 6)"),
                     {"peak_mu": hinf_rp}, source))
    return out


def _mu_claims(preset: str, name: str, ch: Mapping, source: str) -> list[Claim]:
    sym, ref, mu = SYMBOL.get(name, name), PAPER[name], ch["mu"]
    paper_problem = preset == "paper"
    history = [float(v) for v in mu["history"]]
    final = history[-1]
    out = [Claim(preset, "mu_history", f"μ-synthesis peak μ (D-K), channel {sym} (Sec. V)",
                 f"{ref['mu_initial']} → {ref['mu_final']} ({ref['mu_iterations']} iterations)",
                 " → ".join(f"{v:.3f}" for v in history),
                 _compare(final, ref["mu_final"], MU_TOL) if paper_problem else "ours",
                 f"peak μ {history[0]:.3f} → {final:.3f} over {len(history) - 1} D-K steps",
                 {"history": history, "final": final}, source,
                 (NOTE_MUSYN_START,) + (() if paper_problem else (NOTE_IDENTIFIED,)))]
    order_full, order_reduced = int(mu["order_full"]), int(mu["order_reduced"])
    same = order_full == ref["order_full"] and order_reduced == ref["order_reduced"]
    out.append(Claim(preset, "mu_order", f"order of the full / reduced μ controller, channel {sym} (Sec. V)",
                     f"{ref['order_full']} / {ref['order_reduced']}", f"{order_full} / {order_reduced}",
                     ("reproduced" if same else "differs") if paper_problem else "ours",
                     "same orders" if same else "the full controller's order follows from the D-scale fits",
                     {"order_full": order_full, "order_reduced": order_reduced}, source,
                     (NOTE_DSCALE_ORDER,) + (() if paper_problem else (NOTE_IDENTIFIED,))))
    peak_reduced, peak_full = float(mu["peak_reduced"]), float(mu["peak_full"])
    out.append(Claim(preset, "mu_reduced_rp", f"RP μ of the order-4 μ controller, channel {sym} (Fig. 12)", "< 1",
                     fmt(peak_reduced), "reproduced" if peak_reduced < RP_MU_LIMIT else "differs",
                     f"full-order controller {peak_full:.3f}; the reduction costs {peak_reduced - peak_full:+.3f}",
                     {"peak_reduced": peak_reduced}, source))
    printed = ch["printed"]
    peak_printed = float(printed["peak_mu"])
    overshoot, settling = float(printed["overshoot_pct"]), float(printed["settling_time_s"])
    ok = peak_printed < RP_MU_LIMIT and meets_step_spec(overshoot, settling)
    out.append(Claim(preset, "printed_rp", f"the printed Cμ (Eq. {'15' if name == 'phi' else '16'}): RP μ, overshoot, "
                     f"settling, channel {sym}", f"μ < 1, {SPEC_TEXT}",
                     f"μ {fmt(peak_printed)}, {fmt(overshoot, 3)} %, {fmt(settling, 3)} s",
                     "reproduced" if ok else "differs",
                     ("agrees with all three claims" if ok else "; ".join(printed["notes"]))
                     + " (linear loop with the preset's nominal model)",
                     {"peak_mu": peak_printed, "overshoot_pct": overshoot, "settling_time_s": settling}, source))
    return out


def _sampled_reason(controller: str, continuous: float, sampled: float, detail: Mapping | None,
                    nyquist: float) -> str:
    """Why one controller's sampled RP μ is above 1 (empty when it is not)."""
    if sampled < RP_MU_LIMIT:
        return ""
    where = f" ({_peak_terms(detail)})" if detail else ""
    if continuous >= RP_MU_LIMIT:
        if controller == "PID":
            return f"PID {continuous:.3f} already in continuous time{where}: tuned for IAE, not for RP μ"
        return f"{controller} {continuous:.3f} already in continuous time{where}"
    return f"{controller} below 1 in continuous time, above in the 1 kHz loop{where}"


def _peak_terms(detail: Mapping) -> str:
    """Where the sampled μ peaks and which term makes it: |W T_d|, |W_s S_d| or the control effort
    α|K_d S_d| (with |S_d| and the ZOH controller's gain at π/h against the continuous one)."""
    if "effort" not in detail:  # an older details mapping: the two terms only
        term = "performance" if detail["nominal_performance"] >= detail["robust_stability"] else "robust-stability"
        return f"peak at {detail['peak_frequency']:.3g} rad/s, in the {term} term"
    terms = {"|W T|": detail["robust"], "|W_s S|": detail["performance"], "α|K S|": detail["effort"]}
    largest = max(terms, key=terms.get)
    text = (f"peak at {detail['peak_frequency']:.3g} rad/s: " + ", ".join(f"{k} {v:.3f}" for k, v in terms.items())
            + f", |S| {detail['sensitivity']:.3f}")
    if largest == "α|K S|":
        text += (f"; the control-effort term: the ZOH controller's gain at π/h is |K_d(e^{{jπ}})| "
                 f"{detail['k_at_nyquist']:.3g} against |K(jπ/h)| {detail['k_continuous_at_nyquist']:.3g}")
    return text


def _sampled_claim(preset: str, name: str, ch: Mapping, details: Mapping | None, source: str) -> list[Claim]:
    sampled = ch.get("rp_peak_mu_sampled")
    if not sampled:
        return []
    sym = SYMBOL.get(name, name)
    continuous = {k: float(v) for k, v in ch["rp_peak_mu"].items()}
    sampled = {k: float(v) for k, v in sampled.items()}
    poles = {k: float(v) for k, v in ch.get("max_pole_magnitude", {}).items()}
    nyquist = float(ch.get("nyquist_frequency", math.nan))
    h = math.pi / nyquist if nyquist > 0 else math.nan
    causes = [c for c in (_sampled_reason(k, continuous[k], sampled[k], (details or {}).get(k), nyquist)
                          for k in continuous if k in sampled) if c]
    notes = ((NOTE_SAMPLED_HF,) if any("below 1 in continuous" in c for c in causes) else ()) + (
        (NOTE_PID_TUNING,) if any(c.startswith("PID") for c in causes) else ())
    return [Claim(
        preset, "rp_sampled", f"RP μ of every controller, continuous → {1 / h:.0f} Hz sampled loop, channel {sym}",
        "continuous-time analysis only",
        "; ".join(f"{k} {continuous[k]:.3f} → {sampled[k]:.3f}" for k in continuous if k in sampled), "ours",
        (f"sampled: ZOH controller with the ZOH plant at h = {h * 1e3:g} ms, grid up to π/h = {nyquist:.0f} rad/s; "
         "every shipped controller has all its modes below π/h (largest "
         + ", ".join(f"{k} {poles[k]:.0f}" for k in poles) + " rad/s)"
         + ("; above 1: " + "; ".join(causes) if causes else "")),
        {"continuous": continuous, "sampled": sampled, "max_pole": poles, "nyquist": nyquist,
         "details": dict(details or {})}, source, notes)]


def design_claims(preset: str, summary: Mapping, source: str = "", *, weight_ratio: float | None = None,
                  mu_details: Mapping[str, Mapping] | None = None) -> list[Claim]:
    """The design-side claims of one preset's summary: γ_opt, ‖WT‖∞, H∞'s RP μ, the D-K history and
    orders, the order-4 and printed μ controllers, RP μ continuous and sampled.

    ``weight_ratio``: |W2(∞)| / |W1(∞)| of the preset's weights (explains ‖WT‖∞ on γ);
    ``mu_details``: {channel: {controller: {peak_frequency, nominal_performance, robust_stability,
    hf_gain}}} of the sampled loop (says where and why a sampled μ exceeds 1)."""
    claims: list[Claim] = []
    for name in [n for n in PAPER if n in summary["channels"]]:
        ch = summary["channels"][name]
        claims += _hinf_claims(preset, name, ch, weight_ratio, source)
        claims += _mu_claims(preset, name, ch, source)
        claims += _sampled_claim(preset, name, ch, (mu_details or {}).get(name), source)
        claims += _hf_gain_claim(preset, name, (mu_details or {}).get(name), source)
    return claims


def _hf_gain_claim(preset: str, name: str, details: Mapping | None, source: str) -> list[Claim]:
    """Fig. 13: "H∞ has more high-frequency gain than μ, hence more oscillation" — max |K| from the
    nominal loop's crossover up to π/h, and |K_d(e^{jπ})| of the ZOH controller, per controller."""
    order = [k for k in ("Hinf", "MuFull", "MuReduced", "MuPaper")
             if details and "k_above_crossover" in details.get(k, {})]
    if "Hinf" not in order or len(order) < 2:
        return []
    hinf = details["Hinf"]["k_above_crossover"]
    louder = [k for k in ("MuFull", "MuReduced") if k in order and details[k]["k_above_crossover"] >= hinf]
    ours = "; ".join(f"{k} {details[k]['k_above_crossover']:.3g} (|K_d(e^{{jπ}})| {details[k]['k_at_nyquist']:.3g})"
                     for k in order)
    hinf_d = details["Hinf"]["k_at_nyquist"]
    louder_d = [k for k in ("MuFull", "MuReduced") if k in order and details[k]["k_at_nyquist"] > hinf_d]
    values = ", ".join(f"{details[k]['k_at_nyquist']:.3g}" for k in louder_d)
    sampled_note = ("" if not louder_d else
                    f"; in the 1 kHz loop the ZOH {' and '.join(louder_d)} gain at π/h exceeds H∞'s ({values} "
                    f"against {hinf_d:.3g}): the ZOH of the order-4 controller's lead mode adds to its feedthrough "
                    "at z = −1")
    return [Claim(
        preset, "hf_gain", f"controller gain at and above crossover up to π/h, channel {SYMBOL.get(name, name)} "
        "(Fig. 13)", "H∞ has more high-frequency gain than μ",
        "max |K(jω)| from crossover to π/h: " + ours,
        ("reproduced" if not louder else "differs") if preset == "paper" else "ours",
        ("H∞'s gain above crossover is the largest of the designed controllers" if not louder else
         f"{' and '.join(louder)} reach{'es' if len(louder) == 1 else ''} at least H∞'s gain above crossover: "
         "our μ controllers keep a high-frequency gain near 1/α, the control weight's bound "
         "(the printed Cμ, strictly proper, has less)") + sampled_note,
        {k: dict(details[k]) for k in order}, source)]


def model_gain_claims(preset: str, channel: str, dc_gain: float, ideal_gain: float = 1.0,
                      source: str = "") -> list[Claim]:
    """The nominal model's DC gain against what an exact nominal IDC gives (``ideal_gain``: the inner
    loop Kp/(s² + Kd s + Kp), gain 1) and what the paper's own Eq. 1 (ωn²/(s² + 2ζωn s + ωn²)) implies."""
    sym = SYMBOL.get(channel, channel)
    same = abs(dc_gain - ideal_gain) <= 5e-4  # the printed numerators have 4 digits
    if preset == "paper":
        status = "reproduced" if same else "differs"
        reason = ("Eq. 1 and the exact nominal IDC both give gain 1" if same else
                  f"Eq. 3's numerator is not ωn² although Eq. 1–2 fit ωn²/(s² + 2ζωn s + ωn²), whose gain is 1, and an "
                  f"exact nominal IDC gives {ideal_gain:g}: a misprint (the numerator is {dc_gain:.3f} ωn²) or "
                  f"the static gain of the perturbed model the paper picked as the median; the paper preset designs "
                  f"for the model as printed")
        claim = f"DC gain of the printed nominal model G{1 if channel == 'phi' else 2}, channel {sym} (Eq. 3)"
        paper = "1 by Eq. 1 (the model is fitted as ωn²/(s² + 2ζωn s + ωn²))"
        ours = f"printed: {dc_gain:.3f}; exact nominal IDC: {ideal_gain:g}"
    else:
        status, reason = "ours", (f"the median of our 16 robots' identified responses; the exact nominal robot "
                                  f"gives {ideal_gain:g}, the perturbed robots' gains spread around it (gravity residual)")
        claim, paper, ours = f"DC gain of our identified nominal model, channel {sym}", "—", f"{dc_gain:.4f}"
    return [Claim(preset, "model_gain", claim, paper, ours, status, reason,
                  {"dc_gain": dc_gain, "ideal_gain": ideal_gain}, source,
                  () if preset == "paper" else (NOTE_IDENTIFIED,))]


def uncertainty_claims(preset: str, channel: str, omega: Sequence[float], profiles: Sequence[Sequence[float]],
                       weight: Sequence[float], source: str = "", *, dc_gain: float | None = None) -> list[Claim]:
    """Does |W(jω)| bound the perturbed models' profiles |G_p/G_o − 1| at every frequency (Eq. 5, Fig. 4)?

    ``profiles`` has one row per perturbed model on ``omega``; ``weight`` is |W| there; ``dc_gain`` the
    nominal model's (named in the reason when it is not 1)."""
    import numpy as np

    omega = np.asarray(omega, dtype=float)
    ratio = np.max(np.asarray(profiles, dtype=float), axis=0) / np.asarray(weight, dtype=float)
    above = omega[ratio > 1.0]
    sym = SYMBOL.get(channel, channel)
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
        cause = (f"the nominal model's DC gain is {dc_gain:.3f} where an exact nominal IDC gives 1, and "
                 if dc_gain is not None and abs(dc_gain - 1.0) > 5e-4 else "")
        reason = (cause + "the gravity residual changes each perturbed robot's DC gain, so the profiles stay flat at "
                  "low frequency while |W| falls towards its zero: W was fitted to other perturbed models (the "
                  "paper's). For the paper's design this means μ < 1 does not guarantee robust stability and "
                  "performance for our robots at low frequency; every closed loop with them is still stable "
                  "(stability checks)")
    return [Claim(preset, "uncertainty_bound", f"{label} bounds the perturbed models' uncertainty profiles, "
                  f"channel {sym} (Eq. 5, Fig. 4)", "|W| ≥ every profile at all ω (\"least upper bound\")",
                  ours, status, reason,
                  {"max_ratio": float(np.max(ratio)), "exceeded_below": float(np.max(above)) if above.size else None},
                  source)]
