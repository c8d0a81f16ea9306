"""Issue 17 item 5: every figure beside the claims it supports, not all at the end of the report."""
from orchestrator.study.claims import Claim
from orchestrator.study.report import Figure, figure_section, write_report

CLAIMS = [
    Claim("paper", "mu_reduced_rp", "reduced μ RP, channel φ", "< 1", "0.899", "reproduced", "order 4"),
    Claim("paper", "step_specs", "MuReduced, saturation 1.5: overshoot", "< 20 %", "3 %", "reproduced", "ok"),
    Claim("paper", "step_specs_settled", "MuReduced from rest: overshoot", "< 20 %", "4 %", "reproduced", "ok"),
    Claim("paper", "pid_vs_mu", "reduced μ against PID (Fig. 14)", "μ better", "PID better", "differs", "x"),
]
FIGURES = [
    Figure("RP mu", "Fig. 12", "figures/fig12_mu_paper"),
    Figure("Step of MuReduced", "Fig. 11", "figures/fig11_MuReduced_phi_sat1.5_paper"),
    Figure("Step from rest", "Fig. 11, from rest", "figures/fig11_MuReduced_phi_sat1.5_paper_settled"),
    Figure("Uncertainty", "Fig. 4", "figures/fig4_uncertainty_paper_phi"),  # its section has no claim here
]


def test_figures_go_to_their_sections():
    assert [figure_section(f) for f in FIGURES] == ["mu-design", "step-responses", "from-rest", "uncertainty"]
    assert figure_section(Figure("x", "Fig. 9, large step", "figures/fig9_Hinf_phi_sat1.5_paper_large_step")) \
        == "large-steps"
    assert figure_section(Figure("x", "Table", "figures/other")) is None


def test_each_figure_follows_its_sections_table_and_precedes_the_next(tmp_path):
    write_report(tmp_path, CLAIMS, FIGURES, title="T")
    for name, heading in (("report.md", '<a id="{}"></a>'), ("index.html", "<h2 id='{}'>")):
        text = (tmp_path / name).read_text(encoding="utf-8")
        at = {key: text.index(heading.format(anchor)) for key, anchor in (
            ("mu", "mu-design"), ("steps", "step-responses"), ("rest", "from-rest"), ("pid", "pid"),
            ("figures", "figures"))}
        assert at["mu"] < text.index("fig12_mu_paper.png") < at["steps"]
        assert at["steps"] < text.index("fig11_MuReduced_phi_sat1.5_paper.png") < at["rest"]
        assert at["rest"] < text.index("fig11_MuReduced_phi_sat1.5_paper_settled.png") < at["pid"]
        # only the figure whose section has no claim is left for the closing list
        assert at["figures"] < text.index("fig4_uncertainty_paper_phi.png")
        assert text.count(".png") == len(FIGURES)
