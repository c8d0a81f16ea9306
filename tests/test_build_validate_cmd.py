"""`eyecosim build` and `eyecosim validate`, called in process through `orchestrator.cli.main.main`."""
from __future__ import annotations

import json
import re
import sys
import zipfile
from pathlib import Path

import pytest

from orchestrator.cli.main import main


def _lti_spec(name: str) -> dict:
    channels = [{"name": ch, "A": [[-4.0]], "B": [[1.0]], "C": [[3.0]], "D": [[0.5]]}
                for ch in ("phi", "gamma")]
    return {"format": "eyecosim-controller", "format_version": 1, "name": name, "kind": "lti",
            "method": "test", "preset": "paper", "channels": channels, "design": {},
            "package_version": "0.1.0", "created": "2026-12-13T06:00:00Z"}


def _pid_spec() -> dict:
    channels = [{"name": ch, "A": [[0.0]], "B": [[1.0]], "C": [[2.0]], "D": [[1.0]],
                 "kp": 1.0, "ki": 2.0, "kd": 0.0, "tf": 1.0} for ch in ("phi", "gamma")]
    return {**_lti_spec("PID"), "name": "PID", "kind": "pid", "channels": channels}


@pytest.fixture
def designs(tmp_path) -> Path:
    root = tmp_path / "designs"
    (root / "paper").mkdir(parents=True)
    for name in ("Hinf", "MuFull", "MuReduced", "MuPaper"):
        (root / "paper" / f"{name}.json").write_text(json.dumps(_lti_spec(name)))
    (root / "paper" / "PID.json").write_text(json.dumps(_pid_spec()))
    return root


@pytest.mark.slow
def test_build_then_validate(designs, tmp_path, capsys):
    out = tmp_path / "fmus"
    code = main(["build", "--designs", str(designs), "--out", str(out),
                 "--only", "Saturation", "MuReduced", "PID"])
    assert code == 0
    names = ["MuReduced.fmu", "PID.fmu", "Saturation.fmu"]
    assert sorted(p.name for p in out.iterdir()) == names + ["python"]  # native at the top
    assert sorted(p.name for p in (out / "python").iterdir()) == names  # the pythonfmu reference
    with zipfile.ZipFile(out / "python" / "MuReduced.fmu") as archive:
        assert json.loads(archive.read("resources/controller.json"))["name"] == "MuReduced"
    with zipfile.ZipFile(out / "MuReduced.fmu") as archive:
        assert "sources/ec_controller_spec.h" in archive.namelist()
        assert "resources/controller.json" not in archive.namelist()
    capsys.readouterr()
    built = sorted(out.glob("*.fmu")) + sorted((out / "python").glob("*.fmu"))
    assert main(["validate", *map(str, built)]) == 0
    printed = capsys.readouterr().out
    assert printed.count(": ok") == 6


def test_missing_designs_are_named(designs, tmp_path, capsys):
    (designs / "paper" / "MuFull.json").unlink()
    (designs / "paper" / "PID.json").unlink()
    out = tmp_path / "fmus"
    code = main(["build", "--designs", str(designs), "--out", str(out), "--no-design",
                 "--only", "MuFull", "PID", "Hinf"])
    assert code == 1
    error = capsys.readouterr().err
    assert "missing controller design file(s)" in error
    assert "MuFull.json" in error and "PID.json" in error and "Hinf.json" not in error
    assert not any(p.suffix == ".fmu" and p.name != "DiamondRobot.fmu" for p in out.glob("*"))


def test_bad_spec_fails_the_build_naming_it(designs, tmp_path, capsys):
    spec = _lti_spec("Hinf")
    spec["channels"][0]["B"] = [[1.0], [2.0]]
    (designs / "paper" / "Hinf.json").write_text(json.dumps(spec))
    code = main(["build", "--designs", str(designs), "--out", str(tmp_path / "fmus"),
                 "--only", "Hinf"])
    assert code == 1
    assert "controller spec 'Hinf'" in capsys.readouterr().err
    assert not (tmp_path / "fmus" / "Hinf.fmu").exists()


def test_huge_spec_entry_fails_the_build_naming_spec_and_field(designs, tmp_path, capsys):
    spec = _lti_spec("Hinf")
    spec["channels"][1]["C"] = [[1e300]]
    (designs / "paper" / "Hinf.json").write_text(json.dumps(spec))
    code = main(["build", "--designs", str(designs), "--out", str(tmp_path / "fmus"), "--only", "Hinf"])
    assert code == 1
    error = capsys.readouterr().err
    assert error.count("\n") == 1, error  # one line
    assert re.search(r"controller spec 'Hinf' \(.*Hinf\.json\), channel 2 'gamma': matrix C entry \[0\]\[0\] "
                     r"is 1e\+300; expected a magnitude ≤ 1e\+100", error), error
    assert not (tmp_path / "fmus").exists()


def test_unstable_controller_is_refused_unless_allowed(designs, tmp_path, capsys):
    spec = _lti_spec("Hinf")
    spec["channels"][0]["A"] = [[4.0]]  # K(s) = 3/(s − 4) + 0.5
    (designs / "paper" / "Hinf.json").write_text(json.dumps(spec))
    out = tmp_path / "fmus"
    command = ["build", "--designs", str(designs), "--out", str(out), "--only", "Hinf", "--flavour", "python"]
    assert main(command) == 1
    error = capsys.readouterr().err
    assert re.search(r"^eyecosim build: controller spec 'Hinf' \(.*Hinf\.json\), channel 1 'phi': unstable, "
                     r"pole\(s\) 4\+0j rad/s in the right half-plane; pass --allow-unstable to build it anyway\n$",
                     error), error
    assert not out.exists()
    assert main(command + ["--allow-unstable"]) == 0
    assert (out / "python" / "Hinf.fmu").is_file()


def test_integrator_is_not_unstable(designs):
    from orchestrator.fmu_build import unstable_poles

    assert unstable_poles(designs / "paper" / "PID.json") is None  # A = [[0]]: marginal, as every PID


def test_unknown_fmu_name_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["build", "--only", "Robot"])
    assert exit_info.value.code == 2
    assert "invalid choice: 'Robot'" in capsys.readouterr().err


def test_validate_reports_each_problem(tmp_path, capsys):
    from pythonfmu.builder import FmuBuilder

    script = tmp_path / "stock_slave.py"
    script.write_text(
        "from pythonfmu import Fmi2Slave, Real, Fmi2Causality, Fmi2Variability\n"
        "class Stock(Fmi2Slave):\n"
        "    def __init__(self, **kw):\n"
        "        super().__init__(**kw)\n"
        "        self.y = 0.0\n"
        "        self.register_variable(Real('y', causality=Fmi2Causality.output,\n"
        "                               variability=Fmi2Variability.continuous))\n"
        "    def do_step(self, t, h):\n"
        "        return True\n")
    stock = FmuBuilder.build_FMU(script, dest=tmp_path / "out")
    sys.modules.pop("stock_slave", None)
    code = main(["validate", str(stock), str(tmp_path / "absent.fmu")])
    assert code == 1
    captured = capsys.readouterr()
    assert f"{stock}: " in captured.out and "no unit" in captured.out
    assert "InitialUnknowns" in captured.out  # FMPy's own complaint about pythonfmu's output
    assert f"no such file {tmp_path / 'absent.fmu'}" in captured.out
    assert "2 of 2 FMU(s) failed validation" in captured.err


def test_missing_designs_run_the_design_pipeline_once(tmp_path, monkeypatch, capsys):
    """Without --no-design, missing specs are produced by `design_preset` (here a stand-in that
    writes hand-made specs, so the test does not run the minute-long synthesis) called once with the
    freshly built robot FMU."""
    import orchestrator.study.presets as design

    calls = []

    def fake_design_preset(preset, out_dir, settings=None, *, plant_fmu=None):
        calls.append((preset, Path(out_dir), Path(plant_fmu)))
        target = Path(out_dir) / preset
        target.mkdir(parents=True, exist_ok=True)
        for name in ("Hinf", "MuFull", "MuReduced", "MuPaper"):
            (target / f"{name}.json").write_text(json.dumps(_lti_spec(name)))
        (target / "PID.json").write_text(json.dumps(_pid_spec()))
        return {}

    monkeypatch.setattr(design, "design_preset", fake_design_preset)
    out, designs_root = tmp_path / "fmus", tmp_path / "designs"
    assert main(["build", "--designs", str(designs_root), "--out", str(out), "--only", "Hinf"]) == 0
    # the robot FMU (pythonfmu flavour) built a moment before, in the staging folder that becomes
    # --out (orchestrator.results.output_folder)
    assert [(p, d, f.name, f.parent.name, f.parent.parent.parent) for p, d, f in calls] == [
        ("paper", designs_root, "DiamondRobot.fmu", "python", tmp_path)]
    assert (out / "python" / "DiamondRobot.fmu").is_file() and (out / "Hinf.fmu").is_file()
    assert (out / "python" / "Hinf.fmu").is_file()
    assert "running the 'paper' design pipeline" in capsys.readouterr().out
