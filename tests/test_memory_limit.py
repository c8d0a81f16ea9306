"""Each worker runs under a memory limit (RLIMIT_AS): a leaking FMU fails its own run with a reason that
names the limit, the other runs go on; the limit comes from --memory-limit, simulation.memory_limit,
$EYECOSIM_MEMORY_LIMIT or the default (issue 20, item 4)."""
from __future__ import annotations

import pytest
from leak_fmus import build_leak_plant
from toy_fmus import isolated_fmu_cache

from orchestrator.cosim.config import FmuInstance, RunConfig
from orchestrator.scenario import ScenarioError, parse_scenario
from orchestrator.sweep.executors import LocalExecutor
from orchestrator.sweep.memory_limit import (
    DEFAULT_MEMORY_LIMIT,
    MEMORY_LIMIT_ENV,
    default_memory_limit,
    memory_limit,
    parse_memory_limit,
)

_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)


@pytest.fixture(scope="module")
def leak_plant(tmp_path_factory):
    return str(build_leak_plant(tmp_path_factory.mktemp("leak")))


def _run(plant: str, run_id: str, leak_time: float) -> RunConfig:
    """32 steps; from leak_time on, 1 GiB of address space more at every step (32 GiB in all)."""
    return RunConfig(run_id=run_id, fmus=(FmuInstance("plant", plant, {"leak_time": leak_time, "leak_mib": 1024.0}),),
                     connections=(), references=(), start_time=0.0, stop_time=0.032, step_size=0.001)


def test_a_leaking_fmu_fails_its_run_under_the_default_limit_and_the_others_go_on(leak_plant, monkeypatch):
    """Without a limit the 32 GiB mapped (never touched: no RAM is used) would succeed; the default is at
    most 8 GiB, so the leaking run fails, and says what to raise."""
    monkeypatch.delenv(MEMORY_LIMIT_ENV, raising=False)
    executor = LocalExecutor(2)
    assert 0 < executor.memory_limit <= DEFAULT_MEMORY_LIMIT
    healthy, leaking = executor.run([_run(leak_plant, "healthy", 1e9), _run(leak_plant, "leaking", 0.0)])
    assert healthy.status == "ok", healthy.error
    assert leaking.status == "failed"
    assert "memory limit of" in leaking.error and "--memory-limit" in leaking.error, leaking.error


def test_the_limit_given_is_the_one_in_force(leak_plant):
    """A 2 GiB limit: the leaking run stops at it and the message names 2 GiB."""
    [result] = LocalExecutor(1, memory_limit=2 << 30).run([_run(leak_plant, "leaking", 0.0)])
    assert result.status == "failed" and "memory limit of 2 GiB" in result.error, result.error


def test_where_the_limit_comes_from(monkeypatch):
    monkeypatch.delenv(MEMORY_LIMIT_ENV, raising=False)
    assert memory_limit(None, 2) == default_memory_limit(2)
    assert 1 << 30 <= default_memory_limit(10 ** 6) <= default_memory_limit(1) <= DEFAULT_MEMORY_LIMIT
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "3G")
    assert memory_limit(None) == 3 << 30
    assert memory_limit(512 << 20) == 512 << 20  # the option or the scenario before the environment
    assert memory_limit(0) == 0  # none
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "lots")
    with pytest.raises(ValueError, match=MEMORY_LIMIT_ENV):
        memory_limit(None)
    assert parse_memory_limit("none", "--memory-limit") == 0
    assert parse_memory_limit("1536M", "--memory-limit") == 1536 << 20
    with pytest.raises(ValueError, match="--memory-limit: '-1'"):
        parse_memory_limit("-1", "--memory-limit")


_SCENARIO = """
[simulation]
stop_time = 1.0
step_size = 0.01
{line}
[fmus.plant]
fmu = "DiamondRobot"
"""


@pytest.mark.parametrize("line, expected", [("", None), ('memory_limit = "512M"', 512 << 20),
                                            ("memory_limit = 1073741824", 1 << 30), ('memory_limit = "none"', 0)])
def test_the_scenario_field(tmp_path, line, expected):
    scenario = parse_scenario(_SCENARIO.format(line=line), tmp_path / "s.toml", check_files=False)
    assert scenario.memory_limit == expected


def test_a_bad_scenario_field_is_named(tmp_path):
    with pytest.raises(ScenarioError, match=r"line 5: field 'simulation.memory_limit': expected a size"):
        parse_scenario(_SCENARIO.format(line='memory_limit = "lots"'), tmp_path / "s.toml", check_files=False)


def test_a_bad_option_is_a_usage_error(capsys):
    from orchestrator.cli.main import main

    with pytest.raises(SystemExit) as info:
        main(["run", "scenarios/paper.toml", "--memory-limit", "lots"])
    assert info.value.code == 2
    assert "--memory-limit: 'lots' is not a memory limit" in capsys.readouterr().err
