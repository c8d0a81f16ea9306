"""An open-loop run (a robot and no controller) exits 0 without the step and tracking figures, which
show a controller's command against its reference (issue 20, item 5); closed loops keep theirs."""
from __future__ import annotations

import pytest
from toy_fmus import build_toy_controller, build_toy_robot, isolated_fmu_cache, toy_loop_scenario

from orchestrator.cli.main import main

_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    path = tmp_path_factory.mktemp("open_loop")
    build_toy_robot(path, "OL")
    build_toy_controller(path, "OL")
    return path


OPEN_LOOP = """
[scenario]
name = "open"
[simulation]
stop_time = 0.1
step_size = 0.01
[fmus.plant]
fmu = "ToyRobotOL.fmu"
"""


@pytest.mark.parametrize("references", ["", '[references.step]\n"plant.u1" = { kind = "step", amplitude = 0.1 }\n'
                                            '"plant.u2" = { kind = "constant", value = 0.0 }\n'])
def test_an_open_loop_run_exits_0_without_step_figures(folder, tmp_path, references, capsys):
    """Before: with no reference the tracking figure failed ("no reference for channel 1") and the
    command exited 1."""
    scenario = tmp_path / "open.toml"
    scenario.write_text(OPEN_LOOP.replace('"ToyRobotOL.fmu"', f'"{folder / "ToyRobotOL.fmu"}"') + references)
    assert main(["run", str(scenario), "--out", str(tmp_path / "out")]) == 0, capsys.readouterr().err
    assert "plots:" not in capsys.readouterr().err
    assert (tmp_path / "out" / "metrics.csv").is_file()
    assert not list((tmp_path / "out").glob("plots/*"))


def test_a_closed_loop_keeps_its_step_figures(folder, tmp_path):
    scenario = tmp_path / "loop.toml"
    scenario.write_text(toy_loop_scenario("OL", stop_time=0.2, step_size=0.01, gains=(1.0,)))
    (tmp_path / "ToyRobotOL.fmu").symlink_to(folder / "ToyRobotOL.fmu")
    (tmp_path / "ToyControllerOL.fmu").symlink_to(folder / "ToyControllerOL.fmu")
    assert main(["run", str(scenario), "--out", str(tmp_path / "out")]) == 0
    assert [p.name for p in (tmp_path / "out" / "plots").glob("step_*.png")]
