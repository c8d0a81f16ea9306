"""Every run isolated the same way (issue 11 items 13, 14): `eyecosim run` and a one-run `eyecosim
sweep` execute in a worker process, so an FMU that crashes its process gives a failed record and exit 1
(it was exit 139, nothing recorded); an FMU that hangs in fmi2DoStep is stopped at the run's time
limit (``--run-timeout``, ``simulation.run_timeout``, or the default from the run's length) with that
reason, and the other runs go on. Toy FMUs: tests/toy_fmus.py (ToyRobot's crash_time / hang_time)."""
from __future__ import annotations

import faulthandler
import json
import shutil
import time
from dataclasses import replace
from pathlib import Path

import pytest
from toy_fmus import build_toy_controller, build_toy_gain, build_toy_plant, build_toy_robot, isolated_fmu_cache

from orchestrator.cli.main import main
from orchestrator.cosim.config import Connection, FmuInstance, RunConfig
from orchestrator.sweep.executors import (
    DEFAULT_TIMEOUT_BASE_S,
    DEFAULT_TIMEOUT_PER_STEP_S,
    LocalExecutor,
    check_run_timeout,
    run_time_limit,
)

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

SCENARIO = """
[scenario]
name = "isolation"

[simulation]
stop_time = 0.2
step_size = 0.01
order = ["plant", "controller"]
record = ["plant.y1", "plant.y2", "plant.u1", "controller.u1", "controller.r1"]
{simulation_extra}

[fmus.plant]
fmu = "ToyRobotI.fmu"
parameters = {{ {plant_parameters} }}

[fmus.controller]
fmu = "ToyControllerI.fmu"

[[connections]]
from = "controller.u1"
to = "plant.u1"

[[connections]]
from = "controller.u2"
to = "plant.u2"

[[connections]]
from = "plant.y1"
to = "controller.y1"

[[connections]]
from = "plant.y2"
to = "controller.y2"

[references.step_phi]
"controller.r1" = {{ kind = "step", amplitude = 0.1 }}
"controller.r2" = {{ kind = "constant", value = 0.0 }}
{sweep}
"""


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    build_toy_robot(out, "I")
    build_toy_controller(out, "I")
    build_toy_plant(out, "I")
    build_toy_gain(out, "I")
    return out


@pytest.fixture(autouse=True)
def _quiet_faulthandler():
    """pytest's faulthandler would print the worker's segfault traceback (the worker is forked)."""
    enabled = faulthandler.is_enabled()
    faulthandler.disable()
    yield
    if enabled:
        faulthandler.enable()


def _scenario(tmp_path: Path, fmu_dir: Path, plant_parameters: str = "a = 0.9", simulation_extra: str = "",
              sweep: str = "") -> Path:
    for name in ("ToyRobotI.fmu", "ToyControllerI.fmu"):
        shutil.copy(fmu_dir / name, tmp_path / name)
    path = tmp_path / "isolation.toml"
    path.write_text(SCENARIO.format(plant_parameters=plant_parameters, simulation_extra=simulation_extra,
                                    sweep=sweep))
    return path


def _manifest_runs(out: Path) -> dict[str, dict]:
    manifest = json.loads((out / "manifest.json").read_text())
    return {run["run_id"]: run for run in manifest["runs"]}


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_crashing_fmu_is_a_failed_record_not_a_dead_command(tmp_path, fmu_dir, capsys, command):
    path = _scenario(tmp_path, fmu_dir, plant_parameters="crash_time = 0.05")
    out = tmp_path / "out"
    assert main([command, str(path), "--out", str(out), "--no-plots"]) == 1
    err = capsys.readouterr().err
    assert "FAILED run 'isolation': the worker process was killed by SIGSEGV during the run" in err, err
    runs = _manifest_runs(out)
    assert runs["isolation"]["status"] == "failed" and "SIGSEGV" in runs["isolation"]["error"]


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_hanging_fmu_fails_at_the_run_timeout_with_the_reason(tmp_path, fmu_dir, capsys, command):
    path = _scenario(tmp_path, fmu_dir, plant_parameters="hang_time = 0.05")
    out = tmp_path / "out"
    start = time.monotonic()
    assert main([command, str(path), "--out", str(out), "--no-plots", "--run-timeout", "2"]) == 1
    assert time.monotonic() - start < 60  # it did not wait for the hanging FMU
    err = capsys.readouterr().err
    assert ("FAILED run 'isolation': exceeded its time limit of 2 s (--run-timeout / "
            "simulation.run_timeout); an FMU did not return") in err, err
    assert _manifest_runs(out)["isolation"]["status"] == "failed"


def test_the_scenario_s_run_timeout_applies_and_the_other_runs_go_on(tmp_path, fmu_dir, capsys):
    """Two runs: the one whose plant hangs fails at simulation.run_timeout, the other is ok."""
    path = _scenario(tmp_path, fmu_dir, simulation_extra="run_timeout = 10.0",
                     sweep='[sweep]\n"plant.hang_time" = [1e300, 0.05]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--no-plots", "-j", "2"]) == 1
    err = capsys.readouterr().err
    runs = _manifest_runs(out)
    assert [r["status"] for r in runs.values()] == ["ok", "failed"], runs
    assert "exceeded its time limit of 10 s" in err


@pytest.mark.parametrize("argument, message", [
    ("0", r"--run-timeout 0.0; expected a finite number of seconds > 0"),
    ("-3", r"--run-timeout -3.0; expected a finite number of seconds > 0"),
    ("inf", r"--run-timeout inf; expected a finite number of seconds > 0"),
])
def test_a_bad_run_timeout_is_an_argument_error(tmp_path, fmu_dir, capsys, argument, message):
    import re

    path = _scenario(tmp_path, fmu_dir)
    with pytest.raises(SystemExit) as info:
        main(["run", str(path), "--out", str(tmp_path / "out"), "--run-timeout", argument])
    assert info.value.code == 2
    assert re.search(message, capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


def test_a_bad_scenario_run_timeout_names_the_field(tmp_path, fmu_dir, capsys):
    path = _scenario(tmp_path, fmu_dir, simulation_extra="run_timeout = -1.0")
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "field 'simulation.run_timeout': must be > 0; got -1.0" in capsys.readouterr().err


# ------------------------------------------------------------------------------ the executor itself

def _loop(plant: str, gain: str, index: int, **faults) -> RunConfig:
    return RunConfig(
        run_id=f"r{index}", labels={"index": str(index)},
        fmus=(FmuInstance("ctrl", gain, {"g": 0.5 + 0.1 * index, "r": 1.0}),
              FmuInstance("plant", plant, {"a": 0.9, "b": 0.2, **faults})),
        connections=(Connection(("plant", "y"), ("ctrl", "y")), Connection(("ctrl", "u"), ("plant", "u"))),
        references=(), start_time=0.0, stop_time=0.2, step_size=0.01, order=("ctrl", "plant"))


def test_the_default_time_limit_grows_with_the_run_s_length(fmu_dir):
    config = _loop(str(fmu_dir / "ToyPlantI.fmu"), str(fmu_dir / "ToyGainI.fmu"), 0)
    assert run_time_limit(config) == DEFAULT_TIMEOUT_BASE_S + DEFAULT_TIMEOUT_PER_STEP_S * 20
    paper_like = replace(config, stop_time=3.0, step_size=0.001)
    assert run_time_limit(paper_like) == pytest.approx(DEFAULT_TIMEOUT_BASE_S + 3000 * DEFAULT_TIMEOUT_PER_STEP_S)
    assert run_time_limit(paper_like, 7.5) == 7.5
    for bad in (0, -1.0, float("nan"), True, "5"):
        with pytest.raises(ValueError, match=r"run_timeout .*expected a finite number of seconds > 0"):
            check_run_timeout(bad, "run_timeout")


def _robot_loop(fmu_dir: Path, index: int, **faults) -> RunConfig:
    return RunConfig(
        run_id=f"robot{index}", labels={"index": str(index)},
        fmus=(FmuInstance("plant", str(fmu_dir / "ToyRobotI.fmu"), dict(faults)),
              FmuInstance("controller", str(fmu_dir / "ToyControllerI.fmu"), {"g": 1.0 + index})),
        connections=(Connection(("controller", "u1"), ("plant", "u1")),
                     Connection(("plant", "y1"), ("controller", "y1"))),
        references=(), start_time=0.0, stop_time=0.2, step_size=0.01, order=("plant", "controller"))


def test_local_executor_kills_a_run_over_its_limit_and_finishes_the_others(fmu_dir):
    """Four runs on two workers, the second hangs in fmi2DoStep: it fails at the 10 s limit (far above
    a healthy run's ~0.1 s, so a slow machine passes too) with the
    reason, its worker is replaced, the three others are ok and equal to runs without the hang."""
    configs = [_robot_loop(fmu_dir, i, **({"hang_time": 0.05} if i == 1 else {})) for i in range(4)]
    start = time.monotonic()
    results = LocalExecutor(jobs=2, run_timeout=10.0).run(configs)
    assert time.monotonic() - start < 60
    assert [r.status for r in results] == ["ok", "failed", "ok", "ok"], [r.error for r in results]
    assert results[1].error.startswith("run 'robot1': exceeded its time limit of 10 s (--run-timeout")
    healthy = LocalExecutor(jobs=1).run([configs[i] for i in (0, 2, 3)])
    for result, expected in zip([results[i] for i in (0, 2, 3)], healthy, strict=False):
        assert result.signals.keys() == expected.signals.keys()
        assert all(result.signals[n].tobytes() == expected.signals[n].tobytes() for n in expected.signals)


def test_local_executor_records_a_crash_among_healthy_runs(fmu_dir):
    plant, gain = str(fmu_dir / "ToyPlantI.fmu"), str(fmu_dir / "ToyGainI.fmu")
    configs = [_loop(plant, gain, i, **({"crash_time": 0.05} if i == 1 else {})) for i in range(3)]
    results = LocalExecutor(jobs=1).run(configs)
    assert [r.status for r in results] == ["ok", "failed", "ok"], [r.error for r in results]
    assert results[1].error == "run 'r1': the worker process was killed by SIGKILL during the run"


# ------------------------------------------------------------------------------ exit codes (item 12)

@pytest.mark.slow
def test_thirty_consecutive_run_processes_all_exit_zero(tmp_path, fmu_dir):
    """About 11 % of `eyecosim run` processes exited 134 (`corrupted double-linked list`) after
    writing their results, more often with plots drawn. 30 processes of `python -m orchestrator run`
    on the toy loop with plots (two at a time) must all exit 0 with nothing on stderr about the heap.
    At an 11 % failure rate, 30 clean runs happen with probability 0.89^30 = 3 %."""
    import subprocess
    import sys

    path = _scenario(tmp_path, fmu_dir)
    root = Path(__file__).resolve().parent.parent
    codes, problems = [], []
    for batch in range(15):
        processes = [subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(path), "--out",
                                       str(tmp_path / f"out{batch}_{k}")], cwd=root,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                     for k in range(2)]
        for process in processes:
            _, err = process.communicate(timeout=300)
            codes.append(process.returncode)
            if process.returncode != 0 or "corrupted" in err or "double free" in err:
                problems.append(err[-500:])
    assert codes == [0] * 30 and not problems, (codes, problems[:1])


@pytest.mark.interop
def test_dask_executor_kills_a_run_over_its_limit_and_finishes_the_others(fmu_dir):
    """The same on a Dask cluster: the hanging run's child process is killed at the limit; the Dask
    workers survive and run the rest."""
    from dask_cluster import local_cluster

    from orchestrator.sweep.dask_executor import DaskExecutor

    configs = [_robot_loop(fmu_dir, i, **({"hang_time": 0.05} if i == 1 else {})) for i in range(3)]
    cluster = local_cluster()
    client = next(cluster)
    try:
        workers_before = set(client.scheduler_info()["workers"])
        results = DaskExecutor(client, run_timeout=10.0, ship_fmus=False).run(configs)
        assert [r.status for r in results] == ["ok", "failed", "ok"], [r.error for r in results]
        assert results[1].error.startswith("run 'robot1': exceeded its time limit of 10 s")
        assert set(client.scheduler_info()["workers"]) == workers_before
    finally:
        cluster.close()
