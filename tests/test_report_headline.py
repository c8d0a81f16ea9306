"""The five-minute report (issue 17 item 5): bullets, the headline table with links, split counts, revision."""
from orchestrator.study.claims import NOTE_GRAVITY_START, Claim
from orchestrator.study.report import write_report
from orchestrator.study.summary import counts


def _claims():
    return [
        Claim("paper", "hinf_gamma", "H∞ optimal γ, channel φ (Sec. V)", "0.9987", "0.99868", "reproduced", "ok"),
        Claim("paper", "mu_reduced_rp", "order-4 μ, channel φ", "< 1", "0.899", "reproduced", "ok"),
        Claim("paper", "step_specs", "MuReduced, saturation none: spec", "< 20 %", "31 %", "differs", "sag",
              notes=(NOTE_GRAVITY_START,)),
        Claim("paper", "printed_rp", "printed Cμ2, channel γ", "< 1", "1.6", "differs", "misprint"),
        Claim("identified", "hinf_gamma", "H∞ optimal γ, channel φ (Sec. V)", "0.9987", "0.99", "ours", "other"),
    ]


def test_counts_split_differs_into_the_paper_and_the_set_up():
    text = counts(_claims())
    assert "paper: 2 reproduced, 0 better, 1 differ from the paper, 1 differ because of the study's set-up" in text
    assert "identified: 0 reproduced" in text


def test_report_has_bullets_headline_table_with_links_and_the_revision(tmp_path):
    write_report(tmp_path, _claims(), [], revision="0123456789ab")
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    page = (tmp_path / "index.html").read_text(encoding="utf-8")
    assert md.count("\n- ") >= 5 and page.count("<li>") >= 5  # the verdict's five bullets (+ contents)
    headline = md.split("## Headline numbers", 1)[1].split("## Contents", 1)[0]
    # the paper preset's headline rows only, each linking to its section's anchor
    assert "| H∞ optimal γ, channel φ (Sec. V) | 0.9987 | 0.99868 | **reproduced** | [rows](#hinf-design) |" in headline
    assert "[rows](#step-responses)" in headline and "0.99 |" not in headline
    for anchor in ("hinf-design", "mu-design", "step-responses"):
        assert f'<a id="{anchor}"></a>' in md and f"id='{anchor}'" in page
    assert "Built from git revision 0123456789ab." in md and "0123456789ab" in page
