"""The README quotes no computed result (issue 13): its findings section may name scenario inputs
(the 0.1 rad step, the ±1.5 / ±2.5 rad limits, the step at 1.5 s) but no number a run computes —
those live in the report's claims.json, recomputed by every run, so the README cannot drift from them."""
import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"
SCENARIO_INPUTS = {"0.1", "1.5", "2.5"}


def _findings() -> str:
    text = README.read_text(encoding="utf-8")
    start = text.index("## What reproduces and what differs")
    return text[start:text.index("\n## ", start + 1)]


def test_findings_quote_no_computed_number():
    decimals = set(re.findall(r"\d+\.\d+", _findings()))
    assert decimals <= SCENARIO_INPUTS, sorted(decimals - SCENARIO_INPUTS)


def test_findings_point_to_the_report():
    assert "claims.json" in _findings()
