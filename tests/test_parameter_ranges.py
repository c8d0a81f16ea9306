"""Parameter ranges (issue 11 items 7 and 8): a scenario value outside the FMI Integer range (it would
wrap at 32 bits: substeps = 4294967297 ran as 1) or outside the variable's declared min/max (phi0 =
1e17 froze the response) is refused when the scenario is read, naming the field, parameter and range;
DiamondRobot.fmu declares a min/max for every Real parameter and refuses the values itself too."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from fmibuild.archive import inspect_fmu
from orchestrator.scenario import ScenarioError
from orchestrator.sweep.pipeline import prepare
from plant_fmu.build import build_plant_fmu
from plant_fmu.runtime.robot import PARAMETER_INFO

SCENARIO = '''\
[scenario]
name = "ranges"

[simulation]
start_time = 0.0
stop_time = 0.01
step_size = 0.001
record = ["plant.y1"]

[fmus.plant]
fmu = "DiamondRobot"
parameters = {{ {parameters} }}
'''


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("fmus")
    build_plant_fmu(folder)
    return folder


def test_the_model_description_declares_every_range_of_the_plant(fmu_dir):
    variables = {v.name: v for v in inspect_fmu(fmu_dir / "DiamondRobot.fmu").variables}
    for name, info in PARAMETER_INFO.items():
        if info.type == "Boolean":
            continue
        assert (variables[name].minimum, variables[name].maximum) == (info.min, info.max), name
        if info.type == "Real":
            assert variables[name].minimum is not None and variables[name].maximum is not None, name


@pytest.mark.parametrize("parameters, message", [
    ("substeps = 4294967297", r"parameter 'substeps' = 4294967297 is outside the FMI Integer range "
                              r"\[-2147483648, 2147483647\] \(it would wrap at 32 bits\)"),
    ("input_mode = 4294967296", r"parameter 'input_mode' = 4294967296 is outside the FMI Integer range"),
    ("substeps = -9223372036854775808", r"parameter 'substeps' = -9223372036854775808 is outside the FMI"),
    ("substeps = 1001", r"parameter 'substeps' = 1001 is outside its declared range \[1, 1000\]"),
    ("input_mode = 2", r"parameter 'input_mode' = 2 is outside its declared range \[0, 1\]"),
    ("phi0 = 1e17", r"parameter 'phi0' = 1e\+17 is outside its declared range \[-6.28319, 6.28319\]"),
    ("Kp1 = -1.0", r"parameter 'Kp1' = -1.0 is outside its declared range \[0, 1e\+06\]"),
    ("mass_factor_distal_1 = 20", r"parameter 'mass_factor_distal_1' = 20 is outside its declared range "
                                  r"\[0.1, 10\]"),
])  # nan and inf are refused by the schema check already ("must be a finite number")
def test_an_out_of_range_parameter_is_refused_when_the_scenario_is_read(fmu_dir, tmp_path, parameters,
                                                                        message):
    path = tmp_path / "ranges.toml"
    path.write_text(SCENARIO.format(parameters=parameters))
    with pytest.raises(ScenarioError) as info:
        prepare(path, fmu_dir)
    text = str(info.value)
    name = parameters.split(" =")[0]
    assert str(path) in text and f"field 'fmus.plant.parameters.{name}'" in text, text
    assert "instance 'plant' (FMU 'DiamondRobot.fmu')" in text and re.search(message, text), text
    assert len(text.splitlines()) <= 2, text  # one problem, one line (plus the file's header line)


def test_a_sweep_axis_value_out_of_range_names_the_axis(fmu_dir, tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text(SCENARIO.format(parameters="Kp1 = 32.32") + '\n[sweep]\n"plant.substeps" = [1, 4294967297]\n')
    with pytest.raises(ScenarioError, match=r"field 'sweep.\"plant.substeps\"'.*parameter 'substeps' = "
                                            r"4294967297 is outside the FMI Integer range"):
        prepare(path, fmu_dir)


def test_in_range_values_pass(fmu_dir, tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(SCENARIO.format(parameters="phi0 = -6.283, substeps = 1000, input_mode = 1, "
                                               "Kp1 = 1e6, viscous1 = 10.0"))
    assert len(prepare(path, fmu_dir).runs) == 1
