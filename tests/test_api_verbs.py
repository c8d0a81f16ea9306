"""One verb per job in the public API (issue 19 item 8): `simulate` and `run_sweep` at the top, the
sweep's steps one level down, one status type for a run and a sweep, no public name taken from an FMU
or a runtime class, `run_sweep` of a loaded and modified `Scenario`, every `SweepOptions` field
documented, and the documented `SweepOptions` example run."""
from __future__ import annotations

import ast
import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest

import orchestrator
from orchestrator.cosim.config import RunResult, Status
from orchestrator.sweep.run import SweepOptions, SweepReport

ROOT = Path(__file__).resolve().parent.parent
BUILT = ROOT / "fmus"
INTERFACES = ROOT / "docs" / "interfaces.md"
FMU_NAMES = ("DiamondRobot", "Hinf", "MuFull", "MuReduced", "MuPaper", "PID", "Saturation", "Reference")
#: where the classes live that run inside an FMU or a run (their names must not be public API names)
RUNTIME_ROOMS = ("plant_fmu/runtime", "controller_fmu/runtime", "orchestrator/reference_fmu",
                 "orchestrator/cosim/blocks.py", "orchestrator/cosim/signals.py")


def _needs_fmus():
    return pytest.mark.skipif(not all((BUILT / f"{n}.fmu").is_file() for n in ("DiamondRobot", "PID")),
                              reason="needs the built FMUs (eyecosim build)")


def test_one_verb_per_job_at_the_top_and_the_steps_one_level_down():
    import orchestrator.sweep
    from orchestrator.sweep import pipeline

    assert {"simulate", "run_sweep"} <= set(orchestrator.__all__)
    for step in ("prepare", "execute", "SweepResult", "run_safely"):
        assert step not in orchestrator.__all__
        with pytest.raises(AttributeError):
            getattr(orchestrator, step)
    for step in ("prepare", "execute", "SweepResult"):
        assert getattr(orchestrator.sweep, step) is getattr(pipeline, step)
    assert sorted(orchestrator.sweep.__all__) == ["SweepResult", "execute", "prepare"]


def _runtime_class_names() -> set[str]:
    names = set()
    for room in RUNTIME_ROOMS:
        path = ROOT / room
        for source in [path] if path.is_file() else sorted(path.rglob("*.py")):
            tree = ast.parse(source.read_text(encoding="utf-8"))
            names |= {node.name for node in ast.walk(tree) if isinstance(node, ast.ClassDef)}
    return names


def test_no_public_name_is_an_fmu_or_a_runtime_class():
    runtime = _runtime_class_names()
    assert {"Saturation", "SaturationBlock", "ReferenceSignal"} <= runtime  # the scan finds what it guards
    clashes = sorted(set(orchestrator.__all__) & (set(FMU_NAMES) | runtime))
    assert clashes == [], f"public names that are also an FMU or a runtime class: {clashes}"


def test_run_and_sweep_status_are_one_type():
    import typing

    from orchestrator.cosim.config import STATUSES
    from orchestrator.sweep import run

    # both annotated with the one name, bound to the one object
    assert RunResult.__annotations__["status"] == SweepReport.status.fget.__annotations__["return"] == "Status"
    assert run.Status is Status
    assert STATUSES == ("ok", "failed") == typing.get_args(Status)
    failed = RunResult("r", {}, "failed", error="boom")
    with pytest.raises(ValueError, match="run 'r': status 'done'; expected one of ok, failed"):
        RunResult("r", {}, "done")

    class _Sweep:  # what SweepReport reads of a SweepResult
        def __init__(self, failed):
            self.failed = failed

    good, bad = SweepReport(Path("out"), _Sweep([])), SweepReport(Path("out"), _Sweep([failed]))
    problem = SweepReport(Path("out"), _Sweep([]), problems=["metrics: no runs"])
    assert (good.status, bad.status, problem.status) == ("ok", "failed", "failed")
    assert {good.status, bad.status} == set(STATUSES)
    assert (good.exit_code, bad.exit_code, problem.exit_code) == (0, 1, 1)


def _documented_fields() -> list[str]:
    text = INTERFACES.read_text(encoding="utf-8")
    section = re.search(r"^### `SweepOptions`.*?\n\n(\|.*?)\n\n", text, re.S | re.M)
    assert section, "docs/interfaces.md has no `SweepOptions` table"
    rows = section.group(1).splitlines()[2:]
    return [re.match(r"\| `(\w+)` \|", row).group(1) for row in rows]


def test_every_sweep_options_field_is_documented_once():
    assert _documented_fields() == [f.name for f in dataclasses.fields(SweepOptions)]


@_needs_fmus()
def test_a_loaded_scenario_refuses_fmu_dir_and_is_marked_when_modified(tmp_path):
    from orchestrator import load_scenario, scenario_file
    from orchestrator.sweep import prepare

    scenario = load_scenario(scenario_file("paper.toml"))
    with pytest.raises(ValueError, match="is loaded already .* applies only to a scenario file"):
        prepare(scenario, fmu_dir=tmp_path)
    from_file = prepare(scenario_file("paper.toml"))
    as_loaded = prepare(scenario)
    assert as_loaded.scenario_text == from_file.scenario_text
    assert [r.run_id for r in as_loaded.runs] == [r.run_id for r in from_file.runs]
    modified = prepare(dataclasses.replace(scenario, stop_time=1.0))
    assert modified.scenario_text.startswith("# eyecosim: this scenario was modified in memory")
    assert modified.scenario_text.endswith(from_file.scenario_text)
    assert {r.stop_time for r in modified.runs} == {1.0} != {r.stop_time for r in from_file.runs}


@_needs_fmus()
def test_the_documented_sweep_options_example_runs(tmp_path):
    text = INTERFACES.read_text(encoding="utf-8")
    block = re.search(r"^### `SweepOptions`.*?^```python\n(.*?)^```", text, re.S | re.M).group(1)
    done = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "ok ['PID__nominal__satnone__step_phi.csv']"
    out = tmp_path / "results" / "pid_nominal"
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "metrics.csv", "results.h5", "runs", "store"]
