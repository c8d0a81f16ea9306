"""``simulation.record_interval`` [s] (issue 18 item 3): a whole multiple of the step records every
n-th point; 0, a negative value, one that is not a multiple of the step, or one given together with
output_interval is the scenario's usual error naming the file, line and field."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from orchestrator.scenario import ScenarioError, load_scenario

PAPER = Path(__file__).resolve().parent.parent / "scenarios" / "paper.toml"


def _with(tmp_path: Path, line: str, drop_output_interval: bool = True) -> Path:
    text = PAPER.read_text()
    if drop_output_interval:
        text = re.sub(r"(?m)^output_interval = .*\n", "", text)
    text = text.replace("step_size = 0.001\n", f"step_size = 0.001\n{line}\n", 1)
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_a_multiple_of_the_step_records_every_nth_point(tmp_path):
    assert load_scenario(_with(tmp_path, "record_interval = 0.01"), fmu_dir=PAPER.parent.parent / "fmus").output_interval == 10
    assert load_scenario(_with(tmp_path, "record_interval = 0.001"), fmu_dir=PAPER.parent.parent / "fmus").output_interval == 1


@pytest.mark.parametrize("value, message", [
    ("0", r"must be > 0; got 0"),
    ("-0.01", r"must be > 0; got -0.01"),
    ("0.0015", r"must be a whole multiple of step_size \(0.001 s\); got 0.0015 s = 1.5"),
    ("0.0005", r"must be a whole multiple of step_size"),
])
def test_a_bad_record_interval_names_file_line_and_field(tmp_path, value, message):
    path = _with(tmp_path, f"record_interval = {value}")
    line = path.read_text().splitlines().index(f"record_interval = {value}") + 1
    with pytest.raises(ScenarioError, match=rf"'{re.escape(str(path))}', line {line}: field 'simulation.record_interval': {message}"):
        load_scenario(path, fmu_dir=PAPER.parent.parent / "fmus")


def test_record_interval_and_output_interval_together_are_refused(tmp_path):
    path = _with(tmp_path, "record_interval = 0.01", drop_output_interval=False)
    with pytest.raises(ScenarioError, match=r"field 'simulation.record_interval': give record_interval \[s\] or output_interval"):
        load_scenario(path, fmu_dir=PAPER.parent.parent / "fmus")
