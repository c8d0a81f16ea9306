"""`eyecosim reproduce` and its report (issue: one command reproduces the paper).

The full reproduction takes minutes (benchmarks/reproduce.py measures it); here it runs on a reduced
sweep (two robots, 1 s) of the paper scenario with the paper preset, which exercises every stage, and
the report is checked against the files it was built from.
"""
from __future__ import annotations

import csv
import json
import math
import os
import re
from pathlib import Path

import pytest

from orchestrator.study import report as report_mod
from orchestrator.cli.main import main
from orchestrator.study.report import CLAIM_KINDS, STATUSES, design_claims, step_spec_claims, sweep_claims

ROOT = Path(__file__).resolve().parent.parent
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _small_scenario(tmp: Path, name: str = "paper") -> Path:
    """``scenarios/<name>.toml`` on two robots, cut to 1 s after the step."""
    text = (ROOT / "scenarios" / f"{name}.toml").read_text(encoding="utf-8")
    text = text.replace('plant = "all"', 'plant = ["nominal", "pert03"]')
    text = re.sub(r"stop_time = 3\.0", "stop_time = 1.0", text)
    text = re.sub(r"stop_time = 4\.5", "stop_time = 2.5", text)
    path = tmp / f"{name}_small.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("reproduce")
    out = tmp / "out"
    code = main(["reproduce", "--out", str(out), "--presets", "paper", "-j", "2",
                 "--scenario", str(_small_scenario(tmp)),
                 "--settled-scenario", str(_small_scenario(tmp, "paper_settled")),
                 "--large-step-scenario", str(_small_scenario(tmp, "paper_large_step"))])
    assert code == 0
    return out


pytestmark = pytest.mark.slow


def test_report_files_exist(reproduced):
    report = reproduced / "report"
    for name in ("index.html", "report.md", "claims.json"):
        assert (report / name).stat().st_size > 0
    html = (report / "index.html").read_text(encoding="utf-8")
    for src in re.findall(r"src='([^']+)'", html):
        assert (report / src).is_file(), src


def test_every_claim_kind_has_a_row_with_a_status(reproduced):
    claims = json.loads((reproduced / "report" / "claims.json").read_text(encoding="utf-8"))
    kinds = {c["kind"] for c in claims}
    assert set(CLAIM_KINDS) <= kinds
    assert all(c["status"] in STATUSES and c["reason"] for c in claims)
    md = (reproduced / "report" / "report.md").read_text(encoding="utf-8")
    for c in claims:  # every row is in the markdown table with its status
        assert f"| **{c['status']}** |" in md
        assert c["claim"] in md


def test_every_paper_figure_is_a_valid_png_and_pdf(reproduced):
    figures = reproduced / "report" / "figures"
    wanted = ["fig3_", "fig4_", "fig6_", "fig8_", "fig9_", "fig10_", "fig11_", "fig12_", "fig13_", "fig14_"]
    names = [p.name for p in figures.iterdir()]
    for prefix in wanted:
        stems = {n.rsplit(".", 1)[0] for n in names if n.startswith(prefix)}
        assert stems, f"no figure {prefix}*"
        for stem in stems:
            assert (figures / f"{stem}.png").read_bytes()[:8] == PNG_MAGIC
            assert (figures / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"


def test_report_numbers_equal_the_summary_and_metrics(reproduced):
    """The claims are recomputed from the written files; the report's values equal them exactly."""
    summary_path = reproduced / "designs" / "paper" / "summary.json"
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    with (reproduced / "sweep" / "paper" / "metrics.csv").open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    claims = json.loads((reproduced / "report" / "claims.json").read_text(encoding="utf-8"))
    by_key = {(c["kind"], c["claim"]): c for c in claims}
    for c in design_claims("paper", summary):
        assert by_key[(c.kind, c.claim)]["values"] == report_mod._finite(dict(c.values))
    for c in sweep_claims("paper", rows, summary=summary):
        assert by_key[(c.kind, c.claim)]["values"] == report_mod._finite(dict(c.values))
    with (reproduced / "sweep" / "paper_settled" / "metrics.csv").open(newline="", encoding="utf-8") as handle:
        settled = list(csv.DictReader(handle))
    for c in step_spec_claims("paper", settled, settled=True):
        assert by_key[(c.kind, c.claim)]["values"] == report_mod._finite(dict(c.values))
    with (reproduced / "sweep" / "paper_large_step" / "metrics.csv").open(newline="", encoding="utf-8") as handle:
        large = list(csv.DictReader(handle))
    for c in step_spec_claims("paper", large, settled=True, large=True):
        assert by_key[(c.kind, c.claim)]["values"] == report_mod._finite(dict(c.values))
    # the sampled-loop RP mu rows carry the summary's numbers
    for c in claims:
        if c["kind"] == "rp_sampled":
            channel = "phi" if c["claim"].endswith("φ") else "gamma"
            assert c["values"]["sampled"] == summary["channels"][channel]["rp_peak_mu_sampled"]
            assert c["values"]["continuous"] == summary["channels"][channel]["rp_peak_mu"]
    gamma = {c["claim"]: c["values"]["gamma"] for c in claims if c["kind"] == "hinf_gamma"}
    assert gamma["H∞ optimal γ, channel φ (Sec. V)"] == summary["channels"]["phi"]["hinf"]["gamma"]
    # a metrics number, traced by hand: the worst overshoot of MuReduced without saturation
    stepped = [r for r in rows if r["controller"] == "MuReduced" and r["saturation"] == "none"
               and r["reference"] == f"step_{r['channel']}"]
    worst = max(float(r["overshoot_pct"]) for r in stepped)
    claim = next(c for c in claims if c["kind"] == "step_specs" and c["claim"].startswith("MuReduced, saturation none"))
    values = claim["values"].get("none", claim["values"])  # levels with the same result share one row
    assert values["overshoot_worst"] == worst


def test_unwritable_out_fails_clearly_and_writes_nothing(tmp_path, capsys):
    if os.geteuid() == 0:
        # root ignores permission bits: use a path below a regular file instead
        blocker = tmp_path / "file"
        blocker.write_text("x")
        out = blocker / "out"
    else:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        out = locked / "out"
    before = sorted(p.name for p in ROOT.iterdir())
    code = main(["reproduce", "--out", str(out), "--presets", "paper"])
    assert code == 1
    err = capsys.readouterr().err
    assert "not writable" in err and str(out) in err
    assert sorted(p.name for p in ROOT.iterdir()) == before
    expected = ["file"] if os.geteuid() == 0 else ["locked"]
    assert sorted(p.name for p in tmp_path.iterdir()) == expected


def test_claim_rejects_an_unknown_status():
    with pytest.raises(ValueError, match="status 'maybe'"):
        report_mod.Claim("paper", "hinf_gamma", "c", "p", "o", "maybe", "r")


@pytest.mark.parametrize("final, status", [(0.8925, "reproduced"), (0.85, "better"), (0.95, "differs")])
def test_mu_status_against_the_paper(final, status):
    summary = {"channels": {"phi": {
        "hinf": {"gamma": 0.9987, "wt_peak": 0.45},
        "mu": {"history": [1.1, final], "order_full": 14, "order_reduced": 4, "peak_reduced": 0.9,
               "peak_full": final},
        "printed": {"peak_mu": 0.9, "overshoot_pct": 2.0, "settling_time_s": 0.3, "notes": []},
        "rp_peak_mu": {"Hinf": 1.1},
    }}}
    claim = next(c for c in design_claims("paper", summary) if c.kind == "mu_history")
    assert claim.status == status
    assert math.isclose(claim.values["final"], final)


def _summary(wt: float, sampled: bool = False) -> dict:
    channel = {
        "hinf": {"gamma": 0.9987, "wt_peak": wt},
        "mu": {"history": [1.1, 0.85], "order_full": 14, "order_reduced": 4, "peak_reduced": 0.9, "peak_full": 0.85},
        "printed": {"peak_mu": 0.9, "overshoot_pct": 2.0, "settling_time_s": 0.3, "notes": []},
        "rp_peak_mu": {"Hinf": 1.1, "MuReduced": 0.9},
    }
    if sampled:
        channel.update({"rp_peak_mu_sampled": {"Hinf": 1.2, "MuReduced": 1.05},
                        "max_pole_magnitude": {"Hinf": 1971.0, "MuReduced": 970.0}, "nyquist_frequency": 3141.59})
    return {"channels": {"phi": channel, "gamma": dict(channel, hinf={"gamma": 0.9953, "wt_peak": wt})}}


@pytest.mark.parametrize("wt, status", [(0.458, "reproduced"), (0.308, "differs"), (0.55, "differs")])
def test_wt_peak_one_rule_for_both_channels(wt, status):
    rows = [c for c in design_claims("paper", _summary(wt)) if c.kind == "wt_peak"]
    assert [c.status for c in rows] == [status, status]


def test_identified_preset_rows_against_paper_numbers_are_ours():
    claims = design_claims("identified", _summary(0.458))
    for c in claims:
        if c.kind in ("hinf_gamma", "wt_peak", "mu_history", "mu_order"):
            assert c.status == "ours", c.claim
            assert "not compared" in c.reason
    # absolute criteria (mu < 1, mu > 1) keep their verdicts
    assert {c.status for c in claims if c.kind in ("mu_reduced_rp", "hinf_rp")} == {"reproduced"}


def test_sampled_rows_carry_both_numbers_and_the_largest_poles():
    rows = [c for c in design_claims("paper", _summary(0.458, sampled=True)) if c.kind == "rp_sampled"]
    assert len(rows) == 2 and all(c.status == "ours" for c in rows)
    assert "Hinf 1.100 → 1.200" in rows[0].ours and "1000 Hz" in rows[0].claim
    assert rows[0].values["max_pole"] == {"Hinf": 1971.0, "MuReduced": 970.0}


def test_saturation_row_is_ours_and_folds_every_controller():
    rows = [{"controller": c, "plant": p, "saturation": sat, "channel": "phi", "reference": "step_phi",
             "saturated_fraction": str(f), "peak_u": "1.5"}
            for c, f in (("Hinf", 0.01), ("MuReduced", 0.0)) for p in ("nominal", "pert01") for sat in ("none", "1.5")]
    claims = report_mod.saturation_claims("paper", rows, study="large steps")
    assert len(claims) == 1 and claims[0].status == "ours"
    assert "Hinf 1–1 %" in claims[0].ours and "MuReduced 0–0 %" in claims[0].ours
    assert claims[0].values["Hinf"]["saturated_fraction_max"] == 0.01


def test_uncertainty_bound_row_finds_where_the_weight_is_exceeded():
    import numpy as np

    omega = np.logspace(-3, 3, 61)
    weight = 0.5 * omega / (omega + 1.0)  # falls to 0 at low frequency
    profiles = np.vstack([np.full(omega.size, 0.2), np.full(omega.size, 0.1)])
    (row,) = report_mod.uncertainty_claims("paper", "phi", omega, profiles, weight)
    # 0.5 w / (w + 1) = 0.2 at w = 2/3: exceeded below, bounded above
    assert row.status == "differs" and row.values["exceeded_below"] == pytest.approx(
        max(w for w in omega if w < 2 / 3), rel=1e-12)
    (ok,) = report_mod.uncertainty_claims("paper", "gamma", omega, profiles, np.full(omega.size, 0.3))
    assert ok.status == "reproduced" and ok.values["exceeded_below"] is None
    (ours,) = report_mod.uncertainty_claims("identified", "phi", omega, profiles, weight)
    assert ours.status == "ours"


def test_a_missed_step_spec_names_its_cause():
    summary = _summary(0.458, sampled=True)
    summary["channels"]["gamma"]["printed"] = {"peak_mu": 1.6, "overshoot_pct": 28.6, "settling_time_s": 1.4,
                                               "notes": []}
    rows = []
    for controller, overshoot in (("Hinf", 27.0), ("MuPaper", 30.0)):
        for plant, value in (("nominal", 10.0), ("pert07", overshoot)):
            rows.append({"controller": controller, "plant": plant, "saturation": "1.5", "channel": "phi",
                         "reference": "step_phi", "overshoot_pct": str(value), "settling_time_s": "0.5"})
    claims = {c.claim.split(",")[0]: c for c in step_spec_claims("paper", rows, settled=True, summary=summary)}
    assert claims["Hinf"].status == "differs"
    assert "robust-performance μ is above 1 (φ 1.100 (1 kHz loop 1.200)" in claims["Hinf"].reason
    assert "the printed Cμ on γ overshoots 28.6 %" in claims["MuPaper"].reason


def test_saturation_levels_with_the_same_result_share_one_row():
    rows = [{"controller": "MuReduced", "plant": p, "saturation": sat, "channel": "phi", "reference": "step_phi",
             "overshoot_pct": str(v), "settling_time_s": "0.5"}
            for sat, v in (("none", 5.0), ("2.5", 6.0), ("1.5", 30.0)) for p in ("nominal", "pert01")]
    claims = step_spec_claims("paper", rows, settled=True)
    assert [c.claim.split(":")[0] for c in claims] == ["MuReduced, saturation none / 2.5", "MuReduced, saturation 1.5"]
    assert claims[0].status == "reproduced" and claims[0].values["2.5"]["overshoot_worst"] == 6.0
    assert claims[1].status == "differs" and claims[1].values["overshoot_worst"] == 30.0
