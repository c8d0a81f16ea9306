"""The report a person reads: summary first, contents with working anchors, claims by the paper's
sections, a shared explanation printed once as a numbered note, paragraphs separated by blank lines."""
import json
import re

from orchestrator.study.claims import Claim
from orchestrator.study.report import SECTIONS, Figure, write_report

SHARED = "A shared explanation: the perturbed robots do not meet it, even from rest, which a long note explains."


def _claims():
    return [
        Claim("paper", "hinf_gamma", "H∞ optimal γ, channel φ (Sec. V)", "0.9987", "0.9987", "reproduced", "close"),
        Claim("paper", "step_specs_settled", "Hinf, saturation none: overshoot", "< 20 %", "27 %", "differs",
              "nominal 17 %", notes=(SHARED,)),
        Claim("paper", "step_specs_settled", "Hinf, saturation 1.5: overshoot", "< 20 %", "28 %", "differs",
              "nominal 18 %", notes=(SHARED,)),
        Claim("paper", "rp_sampled", "RP μ of every controller, channel φ", "—", "1.1 → 1.2", "ours", "sampled",
              {"sampled": {"Hinf": 1.2}}),
        Claim("paper", "pid_vs_mu", "reduced μ against PID, channel φ (Fig. 14)", "μ better", "PID better",
              "differs", "strong baseline"),
    ]


def _write(tmp_path):
    write_report(tmp_path, _claims(), [Figure("A figure", "Fig. 3", "figures/fig3")], title="T",
                 intro=["First paragraph.", "Second paragraph."], details=["A note.", "Another note."])
    return (tmp_path / "report.md").read_text(encoding="utf-8"), (tmp_path / "index.html").read_text(encoding="utf-8")


def test_summary_comes_first_and_counts_the_statuses(tmp_path):
    md, html = _write(tmp_path)
    assert md.index("## Summary") < md.index("## Contents") < md.index("## Sec. III")
    assert ("Claims by status — paper: 1 reproduced, 0 better, 3 differ from the paper, 0 differ because of "
            "the study's set-up, 1 ours.") in md
    assert html.index("Summary") < html.index("<table>")


def test_contents_links_resolve_to_anchors(tmp_path):
    md, html = _write(tmp_path)
    links = re.findall(r"\]\(#([\w-]+)\)", md)
    assert links and all(f'<a id="{a}"></a>' in md for a in links)
    hrefs = re.findall(r"href='#([\w-]+)'", html)
    assert hrefs and all(f"id='{a}'" in html for a in hrefs)


def test_claims_are_grouped_by_section_and_a_shared_reason_is_one_note(tmp_path):
    md, _ = _write(tmp_path)
    order = [md.index(f"## {title}") for _, title, kinds in SECTIONS
             if any(c.kind in kinds for c in _claims())]
    assert order == sorted(order)
    assert md.count(SHARED) == 1 and md.count("(note [1](#note-1))") == 2
    for c in _claims():
        assert c.claim in md and f"| **{c.status}** |" in md


def test_paragraphs_are_separated_by_blank_lines(tmp_path):
    md, _ = _write(tmp_path)
    assert "First paragraph.\n\nSecond paragraph." in md
    assert "A note.\n\nAnother note." in md


def test_claims_json_keeps_every_row(tmp_path):
    _write(tmp_path)
    rows = json.loads((tmp_path / "claims.json").read_text(encoding="utf-8"))
    assert [r["claim"] for r in rows] == [c.claim for c in _claims()]
