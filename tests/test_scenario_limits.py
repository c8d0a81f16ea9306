"""Scenario checks bounded by construction (issue 20, item 4): at most MAX_PROBLEMS problems listed and
the rest counted, record and connection lists checked in linear time, and time grids that cannot be
simulated (too many steps, steps below float resolution, an output_interval longer than the run)
refused up front with one line naming the field."""
from __future__ import annotations

import re
import time
import tomllib

import pytest

from orchestrator.scenario import ScenarioError, check_against_model_descriptions, expand_runs, parse_scenario
from orchestrator.scenario.schema import MAX_PROBLEMS
from orchestrator.scenario.time_grid import MAX_RECORDED_POINTS, MAX_STEPS

_BASE = """
[simulation]
start_time = {start}
stop_time = {stop}
step_size = {step}
output_interval = {interval}
record = [{record}]
[fmus.plant]
fmu = "DiamondRobot"
[fmus.controller]
fmu = "MuReduced"
{connections}
"""


def _text(start=0.0, stop=1.0, step=0.001, interval=1, record='"plant.y1"', connections=""):
    return _BASE.format(start=start, stop=stop, step=step, interval=interval, record=record, connections=connections)


def _problems(text, tmp_path) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, tmp_path / "s.toml", check_files=False)
    return info.value


def test_a_million_duplicate_names_are_refused_in_linear_time_with_a_short_report(tmp_path):
    """10⁶ copies of one name took 49 s and gave a 135 MB report. The bound is relative to reading the
    TOML itself (tomllib, pure Python, linear): the checks may cost a few times that, never n² (10¹²)."""
    text = _text(record=", ".join(['"plant.y1"'] * 10 ** 6))
    started = time.perf_counter()
    tomllib.loads(text)
    reading = time.perf_counter() - started
    started = time.perf_counter()
    error = _problems(text, tmp_path)
    checking = time.perf_counter() - started
    assert checking < 4 * reading + 2.0, f"{checking:.1f} s to check, {reading:.1f} s to read"
    report = str(error)
    assert report.startswith(f"{10 ** 6 - 1} problems in scenario") and f"the first {MAX_PROBLEMS} listed" in report
    assert len(error.problems) == MAX_PROBLEMS and error.more == 10 ** 6 - 1 - MAX_PROBLEMS
    assert report.endswith(f"... and {error.more} more problem(s)")
    assert len(report.splitlines()) == MAX_PROBLEMS + 2 and len(report) < 300 * MAX_PROBLEMS
    assert "field 'simulation.record[1]': 'plant.y1' is listed twice" in report


def test_unknown_instances_in_a_long_record_are_counted_not_listed(tmp_path):
    error = _problems(_text(record=", ".join(f'"nobody.y{i}"' for i in range(10 ** 5))), tmp_path)
    assert len(error.problems) == MAX_PROBLEMS and error.more == 10 ** 5 - MAX_PROBLEMS
    assert "unknown instance 'nobody'" in error.problems[0][2]


def test_a_problem_message_is_bounded_whatever_the_value(tmp_path):
    error = _problems(_text(record='"plant.y1", "plant.y1", "' + "x" * 10 ** 6 + '"'), tmp_path)
    assert len(str(error)) < 10_000 and "characters in all" in str(error)


def test_a_long_connection_list_driving_one_input_is_checked_in_linear_time(tmp_path):
    block = '[[connections]]\nfrom = "plant.y1"\nto = "controller.y1"\n'
    started = time.perf_counter()
    error = _problems(_text(connections=block * 20_000), tmp_path)
    assert time.perf_counter() - started < 30  # 20 000 x 60 000 line lookups before
    assert len(error.problems) == MAX_PROBLEMS and error.more == 20_000 - 1 - MAX_PROBLEMS
    assert "already driven by connections[0]" in error.problems[0][2]


def test_unknown_variables_against_the_model_description_are_checked_in_linear_time(tmp_path):
    """3·10⁴ unknown names took 26 s (each problem listed every variable and asked difflib); now the
    first 20 are described, the rest counted."""
    scenario = parse_scenario(_text(record=", ".join(f'"plant.q{i}"' for i in range(10 ** 5))),
                              tmp_path / "s.toml", check_files=False)
    variables = {f"y{i}": ("output", "Real") for i in range(100)}
    started = time.perf_counter()
    with pytest.raises(ScenarioError) as info:
        check_against_model_descriptions(expand_runs(scenario), lambda path: variables)
    assert time.perf_counter() - started < 10
    assert len(info.value.problems) == MAX_PROBLEMS and info.value.more == 10 ** 5 - MAX_PROBLEMS
    assert "has no variable 'q0'" in info.value.problems[0][2]


def _one_line(error: ScenarioError, field: str) -> str:
    assert len(error.problems) == 1 and error.problems[0][0] == field, error.problems
    assert "\n" not in str(error)
    return str(error)


def test_too_many_steps_are_refused_up_front(tmp_path):
    """stop_time 1e9 at 1 ms: 10¹² steps, a 7.3 TiB time axis in the worker before."""
    message = _one_line(_problems(_text(stop=1e9), tmp_path), "simulation.step_size")
    assert re.search(r"= 1e\+12 communication steps; at most 1e\+08", message), message
    assert "s.toml" in message


def test_a_time_span_that_overflows_is_refused(tmp_path):
    message = _one_line(_problems(_text(start=-1e308, stop=1e308), tmp_path), "simulation.step_size")
    assert "= inf communication steps" in message


def test_a_grid_below_float_resolution_is_refused(tmp_path):
    """Near t = 1e15 doubles are 0.125 apart: steps of 0.1 s cannot be represented."""
    message = _one_line(_problems(_text(start=1e15, stop=1e15 + 1, step=0.1), tmp_path), "simulation.step_size")
    assert "below the float resolution" in message and "0.125 s apart" in message
    # the bound is relative: the same grid near 0, or 1 ms steps over a day, are fine
    parse_scenario(_text(start=0.0, stop=1.0, step=0.1), tmp_path / "s.toml", check_files=False)
    parse_scenario(_text(start=0.0, stop=86400.0, step=0.001, interval=10), tmp_path / "s.toml", check_files=False)


def test_an_output_interval_longer_than_the_run_is_refused(tmp_path):
    message = _one_line(_problems(_text(stop=1.0, step=0.1, interval=11), tmp_path), "simulation.output_interval")
    assert "must be <= the run's 10 communication step(s)" in message
    parse_scenario(_text(stop=1.0, step=0.1, interval=10), tmp_path / "s.toml", check_files=False)


def test_more_recorded_points_than_a_run_can_hold_are_refused(tmp_path):
    steps = MAX_STEPS // 2  # simulable, but every point recorded is too many
    message = _one_line(_problems(_text(stop=steps * 0.001), tmp_path), "simulation.output_interval")
    needed = -(-steps // (MAX_RECORDED_POINTS - 1))
    assert f"use an output_interval >= {needed}" in message
    parse_scenario(_text(stop=steps * 0.001, interval=needed), tmp_path / "s.toml", check_files=False)
