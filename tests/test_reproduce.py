"""`eyecosim reproduce` and its report (issue: one command reproduces the paper).

The full reproduction takes a minute or two (docs/benchmarks.md gives the measured time); here it runs on a reduced
sweep (two robots, 1 s) of the paper scenario with the paper preset, which exercises every stage, and
the report is checked against the files it was built from.
"""
from __future__ import annotations

import csv
import json
import os
import re
from pathlib import Path

import pytest

from orchestrator.cli.main import main
from orchestrator.study import report as report_mod
from orchestrator.study.claims import CLAIM_KINDS, STATUSES
from orchestrator.study.design_claims import design_claims
from orchestrator.study.sweep_claims import step_spec_claims, sweep_claims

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
    for sweep in (reproduced / "sweep").iterdir():  # partners still get results.mat beside the store
        assert (sweep / "results.mat").stat().st_size > 0 and any((sweep / "store").glob("*.h5")), sweep
        assert (sweep / "results.h5").is_file() and (sweep / "metrics.csv").is_file(), sweep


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


def _per_level(rows) -> dict:
    """{(controller, saturation level): values} of step-specification rows, folded or not."""
    out = {}
    for row in rows:
        controller, rest = row["claim"].split(", saturation ", 1)
        levels = rest.split(":", 1)[0].split(" / ")
        for level in levels:
            out[(controller, level)] = row["values"] if len(levels) == 1 else row["values"][level]
    return out


def test_report_numbers_equal_the_summary_and_metrics(reproduced):
    """The claims are recomputed from the written files; the report's values equal them exactly."""
    summary_path = reproduced / "designs" / "paper" / "summary.json"
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    with (reproduced / "sweep" / "paper" / "metrics.csv").open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    claims = json.loads((reproduced / "report" / "claims.json").read_text(encoding="utf-8"))
    by_key = {(c["kind"], c["claim"]): c for c in claims}
    for c in design_claims("paper", summary):  # the sampled rows' "details" come from the problem, not the summary
        values = {k: v for k, v in by_key[(c.kind, c.claim)]["values"].items() if k != "details"}
        assert values == report_mod._finite({k: v for k, v in c.values.items() if k != "details"})
    for c in sweep_claims("paper", rows, summary=summary):
        assert by_key[(c.kind, c.claim)]["values"] == report_mod._finite(dict(c.values))
    for study, folder in (("settled", "paper_settled"), ("large", "paper_large_step")):
        with (reproduced / "sweep" / folder / "metrics.csv").open(newline="", encoding="utf-8") as handle:
            recomputed = step_spec_claims("paper", list(csv.DictReader(handle)), study=study)
        kind = recomputed[0].kind
        # the report folds levels by their reasons (which name causes from the design), so compare per level
        assert _per_level([c for c in claims if c["kind"] == kind]) == _per_level(
            [{"claim": c.claim, "values": report_mod._finite(dict(c.values))} for c in recomputed])
    # the sampled-loop RP mu rows carry the summary's numbers
    for c in claims:
        if c["kind"] == "rp_sampled":
            channel = "phi" if c["claim"].endswith("φ") else "gamma"
            assert 0 < c["values"]["details"]["Hinf"]["peak_frequency"] <= c["values"]["nyquist"]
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


def test_the_report_reads_as_issue_13_asks(reproduced):
    """Summary first (five sentences and the counts), every sweep named, each shared note printed once and
    every note a row points to printed, the Notes carry the sag, the from-rest start and the step size."""
    md = (reproduced / "report" / "report.md").read_text(encoding="utf-8")
    summary = md[md.index("## Summary"):md.index("## Contents")]
    assert "Claims by status" in summary and "On the paper's own models" in summary
    for folder in ("sweep/paper/", "sweep/paper_settled/", "sweep/paper_large_step/"):
        assert folder in summary
    notes = re.findall(r'<a id="note-(\d+)"></a>\[\d+\] (.*)', md)
    assert len({text for _, text in notes}) == len(notes)
    for number in re.findall(r"\]\(#note-(\d+)\)", md):
        assert f'<a id="note-{number}"></a>' in md
    for start in ("Gravity sag.", "From rest.", "Step size.", "Sampling (paper preset)"):
        assert f"\n{start}" in md, start
    # the sag note carries the plant library's numbers (the study computes no physics of its own)
    from plant_fmu.free_response import worst_corner

    assert f"γ {worst_corner(2).sag.y2:+.3f} rad with " in md

