"""The claim rows (orchestrator.study.design_claims, sweep_claims, summary): statuses that claim no more
than they show, one rule per quantity, the cause of every miss, and the summary computed from the rows."""
from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.study.claims import NOTE_IDENTIFIED, NOTE_WINDUP, Claim
from orchestrator.study.design_claims import design_claims, model_gain_claims, uncertainty_claims
from orchestrator.study.paper import CONTROLLER_NAMES, PAPER
from orchestrator.study.summary import sentences
from orchestrator.study.sweep_claims import saturation_claims, step_size_claims, step_spec_claims, sweep_claims


def test_claim_rejects_an_unknown_status_and_an_empty_reason():
    with pytest.raises(ValueError, match="status 'maybe'"):
        Claim("paper", "hinf_gamma", "c", "p", "o", "maybe", "r")
    with pytest.raises(ValueError, match="empty reason"):
        Claim("paper", "hinf_gamma", "c", "p", "o", "ours", "")


def _summary(wt: float = 0.458, sampled: bool = False, final: float = 0.85) -> dict:
    channel = {
        "hinf": {"gamma": PAPER["phi"]["gamma"], "wt_peak": wt},
        "mu": {"history": [1.1, final], "order_full": 14, "order_reduced": 4, "peak_reduced": 0.9, "peak_full": final},
        "printed": {"peak_mu": 0.9, "overshoot_pct": 2.0, "settling_time_s": 0.3, "notes": []},
        "rp_peak_mu": {"Hinf": 1.1, "MuReduced": 0.9, "PID": 1.05},
    }
    if sampled:
        channel.update({"rp_peak_mu_sampled": {"Hinf": 1.2, "MuReduced": 1.05, "PID": 1.1},
                        "max_pole_magnitude": {"Hinf": 1971.0, "MuReduced": 970.0, "PID": 60.0},
                        "nyquist_frequency": 3141.59})
    return {"channels": {"phi": channel, "gamma": dict(channel, hinf={"gamma": PAPER["gamma"]["gamma"], "wt_peak": wt})}}


@pytest.mark.parametrize("final, status", [(PAPER["phi"]["mu_final"] + 5e-4, "reproduced"), (0.85, "better"),
                                           (0.95, "differs")])
def test_mu_status_against_the_paper(final, status):
    claim = next(c for c in design_claims("paper", _summary(final=final)) if c.kind == "mu_history")
    assert claim.status == status and math.isclose(claim.values["final"], final)


@pytest.mark.parametrize("wt, status", [(0.458, "reproduced"), (0.308, "differs"), (0.55, "differs")])
def test_wt_peak_one_rule_for_both_channels(wt, status):
    # on gamma the paper prints no number ("very similar"): away from 0.45 it is ours, not a difference
    rows = [c for c in design_claims("paper", _summary(wt)) if c.kind == "wt_peak"]
    assert [c.status for c in rows] == [status, "ours" if status == "differs" else status]
    if status == "differs":
        assert "gives no number for γ" in rows[1].reason


def test_identified_rows_against_paper_numbers_are_ours_with_the_shared_note():
    claims = design_claims("identified", _summary())
    for c in claims:
        if c.kind in ("hinf_gamma", "wt_peak", "mu_history", "mu_order"):
            assert c.status == "ours" and NOTE_IDENTIFIED in c.notes, c.claim
            assert "tolerance" not in c.reason  # no tolerance against a number it is not compared with
    # the paper's qualitative claims (μ < 1, H∞ misses RP) are still checked
    assert {c.status for c in claims if c.kind in ("mu_reduced_rp", "hinf_rp")} == {"reproduced"}
    assert {c.status for c in claims if c.status == "better"} == set()


def test_a_sampled_mu_above_one_names_its_cause():
    # MuReduced: the old order-4 controller's terms at its sampled peak (issue 17): the plant's gain ~1e-8,
    # |S| = 1, the effort alpha |K_d S_d| is the peak; the older two-term mapping for the others
    details = {"MuReduced": {"peak_frequency": 2643.0, "nominal_performance": 1.05, "robust_stability": 0.3,
                             "hf_gain": 49.1, "robust": 1e-7, "performance": 0.04, "effort": 1.105,
                             "sensitivity": 1.0, "k_at_nyquist": 61.4, "k_continuous_at_nyquist": 47.6},
               "Hinf": {"peak_frequency": 9.3, "nominal_performance": 0.8, "robust_stability": 0.47, "hf_gain": 0.0},
               "PID": {"peak_frequency": 350.0, "nominal_performance": 1.1, "robust_stability": 0.4, "hf_gain": 49.1}}
    rows = [c for c in design_claims("paper", _summary(sampled=True), mu_details={"phi": details, "gamma": details})
            if c.kind == "rp_sampled"]
    assert len(rows) == 2 and all(c.status == "ours" for c in rows)
    assert "Hinf 1.100 → 1.200" in rows[0].ours and "1000 Hz" in rows[0].claim
    reason = rows[0].reason
    assert "MuReduced below 1 in continuous time, above in the 1 kHz loop (peak at 2.64e+03 rad/s" in reason
    assert "the control-effort term" in reason and "|K_d(e^{jπ})| 61.4 against |K(jπ/h)| 47.6" in reason
    assert "|S| 1.000" in reason and "lag" not in reason  # not the sample-and-hold's lag raising |S|
    assert "Hinf 1.100 already in continuous time (peak at 9.3 rad/s, in the performance term)" in reason
    assert "PID 1.050 already in continuous time" in reason and "tuned for IAE" in reason
    assert rows[0].values["max_pole"] == {"Hinf": 1971.0, "MuReduced": 970.0, "PID": 60.0}


def test_the_printed_g1_gain_is_marked_against_the_papers_own_eq1():
    (printed,) = model_gain_claims("paper", "phi", 25.86 / 32.32)
    assert printed.status == "differs" and "0.800" in printed.ours and "Eq. 1" in printed.reason
    (g2,) = model_gain_claims("paper", "gamma", 25.47 / 25.47)
    assert g2.status == "reproduced"
    (ours,) = model_gain_claims("identified", "phi", 0.9867)
    assert ours.status == "ours" and NOTE_IDENTIFIED in ours.notes


def test_uncertainty_bound_row_finds_where_the_weight_is_exceeded():
    omega = np.logspace(-3, 3, 61)
    weight = 0.5 * omega / (omega + 1.0)  # falls to 0 at low frequency
    profiles = np.vstack([np.full(omega.size, 0.2), np.full(omega.size, 0.1)])
    (row,) = uncertainty_claims("paper", "phi", omega, profiles, weight, dc_gain=0.8)
    # 0.5 w / (w + 1) = 0.2 at w = 2/3: exceeded below, bounded above
    assert row.status == "differs" and row.values["exceeded_below"] == pytest.approx(
        max(w for w in omega if w < 2 / 3), rel=1e-12)
    assert "DC gain is 0.800" in row.reason and "For the paper's design" in row.reason
    (ok,) = uncertainty_claims("paper", "gamma", omega, profiles, np.full(omega.size, 0.3))
    assert ok.status == "reproduced" and ok.values["exceeded_below"] is None
    (ours,) = uncertainty_claims("identified", "phi", omega, profiles, weight)
    assert ours.status == "ours"


def _rows(spec, study_channel="phi"):
    """metrics rows {controller: {(plant, saturation): overshoot}} with 0.5 s settling."""
    return [{"controller": c, "plant": p, "saturation": s, "channel": study_channel, "reference": f"step_{study_channel}",
             "overshoot_pct": str(v), "settling_time_s": "0.5", "saturated_fraction": "0.01", "peak_u": "3",
             "iae": "0.01", "u_total_variation": "1"}
            for c, values in spec.items() for (p, s), v in values.items()]


def test_a_missed_step_spec_names_its_cause():
    summary = _summary(sampled=True)
    summary["channels"]["gamma"]["printed"] = {"peak_mu": 1.6, "overshoot_pct": 28.6, "settling_time_s": 1.4,
                                               "notes": []}
    rows = _rows({"Hinf": {("nominal", "1.5"): 10.0, ("pert07", "1.5"): 27.0},
                  "MuPaper": {("nominal", "1.5"): 10.0, ("pert07", "1.5"): 30.0}})
    claims = {c.claim.split(",")[0]: c for c in step_spec_claims("paper", rows, study="settled", summary=summary)}
    assert claims["Hinf"].status == "differs"
    assert "robust-performance μ is above 1 (φ 1.100 (1 kHz loop 1.200)" in claims["Hinf"].reason
    assert "the printed Cμ on γ overshoots 28.6 %" in claims["MuPaper"].reason
    started = step_spec_claims("paper", rows, study="paper", summary=summary)
    assert all("the perturbed robots do not" in c.reason for c in started if c.claim.startswith("Hinf"))


def test_a_large_step_miss_under_the_limit_is_windup_when_the_linear_loop_says_so():
    rows = _rows({"MuFull": {("nominal", "none"): 4.0, ("pert07", "none"): 12.0,
                             ("nominal", "1.5"): 25.5, ("pert07", "1.5"): 31.7}})
    windup = {("MuFull", "phi", "1.5"): {"free": 3.9, "clipped": 25.5, "held": 0.0},
              ("MuFull", "gamma", "1.5"): {"free": 5.9, "clipped": 12.8, "held": 4.9}}
    claims = step_spec_claims("paper", rows, study="large", summary=_summary(), windup=windup)
    limited = next(c for c in claims if "saturation 1.5" in c.claim)
    assert limited.status == "differs" and NOTE_WINDUP in limited.notes
    assert "φ 25.5 % as shipped, 0.0 % with its slow modes held while clipped (3.9 % without a limit)" in limited.reason
    assert next(c for c in claims if "saturation none" in c.claim).status == "reproduced"


def test_saturation_levels_with_the_same_result_share_one_row():
    rows = _rows({"MuReduced": {("nominal", "none"): 5.0, ("pert01", "none"): 5.0, ("nominal", "2.5"): 6.0,
                                ("pert01", "2.5"): 6.0, ("nominal", "1.5"): 30.0, ("pert01", "1.5"): 30.0}})
    claims = step_spec_claims("paper", rows, study="settled")
    assert [c.claim.split(":")[0] for c in claims] == ["MuReduced, saturation none / 2.5", "MuReduced, saturation 1.5"]
    assert claims[0].status == "reproduced" and claims[0].values["2.5"]["overshoot_worst"] == 6.0
    assert claims[1].status == "differs" and claims[1].values["overshoot_worst"] == 30.0


def test_saturation_row_is_ours_and_folds_every_controller():
    rows = [{"controller": c, "plant": p, "saturation": sat, "channel": "phi", "reference": "step_phi",
             "saturated_fraction": str(f), "peak_u": "1.5"}
            for c, f in (("Hinf", 0.01), ("MuReduced", 0.0)) for p in ("nominal", "pert01") for sat in ("none", "1.5")]
    claims = saturation_claims("paper", rows, study="large steps")
    assert len(claims) == 1 and claims[0].status == "ours"
    assert "Hinf 1–1 %" in claims[0].ours and "MuReduced 0–0 %" in claims[0].ours
    assert claims[0].values["Hinf"]["saturated_fraction_max"] == 0.01


def test_the_pid_rows_use_the_saturation_of_fig_14():
    spec = {c: {("nominal", s): 5.0 for s in ("none", "1.5")} for c in ("PID", "MuReduced", "Hinf")}
    rows = _rows(spec)
    for row in rows:
        row["iae"] = "0.02" if row["saturation"] == "1.5" else "0.01"
    (pid,) = [c for c in sweep_claims("paper", rows, pid_saturation="1.5") if c.kind == "pid_vs_mu"]
    assert pid.values["saturation"] == "1.5" and pid.values["pid"]["iae"] == 0.02 and "±1.5 rad limit" in pid.ours


def test_the_summary_is_five_sentences_computed_from_the_rows():
    claims = design_claims("paper", _summary(sampled=True)) + step_spec_claims(
        "paper", _rows({name: {("nominal", "none"): 5.0} for name in CONTROLLER_NAMES}), study="settled")
    text = sentences(claims)
    assert len(text) == 5 and all(s.endswith(".") for s in text)
    assert "started from rest, Hinf, MuFull, MuPaper, MuReduced and PID meet" in text[2]
    assert "only sampled" in text[3] and "MuReduced" in text[3]


def test_the_pid_sentence_reads_the_iae_of_the_rows():
    spec = {c: {("nominal", "1.5"): 5.0} for c in ("PID", "MuReduced")}
    rows = _rows(spec) + _rows(spec, "gamma")
    for row in rows:
        row["iae"] = "0.01" if row["controller"] == "PID" else "0.02"
    claims = sweep_claims("paper", rows) + design_claims("paper", _summary(sampled=True))
    assert "less error (median IAE, Fig. 14) than the reduced μ controller on φ and γ" in sentences(claims)[4]



def test_the_step_size_is_listed_as_our_deviation_from_the_unit_step():
    (row,) = step_size_claims("paper", {"phi": 0.1, "gamma": 0.1}, {"phi": 1.0, "gamma": -0.5}, ["1.5", "2.5"])
    assert row.kind == "step_size" and row.paper == "unit step" and row.status == "differs"
    assert "+0.1 rad on φ" in row.ours and "-0.5 rad on γ" in row.ours and "±1.5/2.5 rad" in row.reason
    (unit,) = step_size_claims("paper", {"phi": 1.0}, {"phi": 1.0}, ["1.5"])
    assert unit.status == "reproduced"
