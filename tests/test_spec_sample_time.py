"""The optional top-level spec field `sample_time`: written by the design side, checked by the runtime."""
import json

import control
import pytest

from controller_fmu.runtime.spec import SpecError, validate_spec
from controller_fmu.spec import spec_to_json

LAG = control.tf([2.0], [1.0, 3.0])


def _spec(**extra) -> dict:
    data = json.loads(spec_to_json("K", "lti", {"phi": LAG, "gamma": LAG}, "m", "paper", created="2026-01-01T00:00:00Z"))
    data.update(extra)
    return data


def test_sample_time_is_written_and_read_back():
    text = spec_to_json("K", "lti", {"phi": LAG, "gamma": LAG}, "m", "paper", sample_time=0.001)
    data = json.loads(text)
    assert data["sample_time"] == 0.001
    assert validate_spec(data).sample_time == 0.001


def test_sample_time_is_optional():
    data = _spec()
    assert "sample_time" not in data
    assert validate_spec(data).sample_time is None


@pytest.mark.parametrize("value, pattern", [
    (0, r"field 'sample_time' is 0\.0; expected a finite number > 0 \(seconds\)"),
    (-0.001, r"field 'sample_time' is -0\.001; expected a finite number > 0"),
    ("1 ms", r"field 'sample_time' is a string '1 ms'; expected a number"),
    (True, r"field 'sample_time' is a boolean True; expected a number"),
    (None, r"field .sample_time. is null None; expected a number"),
])
def test_bad_sample_time_is_rejected_naming_the_field(value, pattern):
    with pytest.raises(SpecError, match=r"controller spec 'K' \(x\.json\): " + pattern):
        validate_spec(_spec(sample_time=value), source="x.json")


def test_writer_refuses_a_bad_sample_time():
    with pytest.raises(SpecError, match="field 'sample_time' is -1.0"):
        spec_to_json("K", "lti", {"phi": LAG, "gamma": LAG}, "m", "paper", sample_time=-1.0)
