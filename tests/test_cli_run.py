"""``eyecosim run`` and ``eyecosim sweep`` in process (orchestrator.cli.main.main), on toy two-channel FMUs."""
from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from toy_fmus import build_toy_controller, build_toy_robot, isolated_fmu_cache

from orchestrator.cli.main import main

SCENARIO = """
[scenario]
name = "toy"

[simulation]
stop_time = 0.5
step_size = 0.01
order = ["plant", "controller"]
record = ["plant.y1", "plant.y2", "plant.u1", "controller.u1", "controller.r1"]

[fmus.plant]
fmu = "ToyRobotC.fmu"
{plant_parameters}

[fmus.controller]
fmu = "ToyControllerC.fmu"

[[connections]]
from = "controller.u1"
to = "plant.u1"
saturation = "sweep"

[[connections]]
from = "controller.u2"
to = "plant.u2"

[[connections]]
from = "plant.{y1}"
to = "controller.y1"

[[connections]]
from = "plant.y2"
to = "controller.y2"

[references.step_phi]
"controller.r1" = {{ kind = "step", amplitude = 0.1 }}
"controller.r2" = {{ kind = "constant", value = 0.0 }}

[sweep]
saturation = ["none", 0.1]
"controller.g" = [1.0, 3.0]
{extra_axis}
"""


_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    build_toy_robot(out, "C")
    build_toy_controller(out, "C")
    return out


def scenario(tmp_path: Path, fmu_dir: Path, extra_axis: str = "", y1: str = "y1", plant_parameters: str = "") -> Path:
    for name in ("ToyRobotC.fmu", "ToyControllerC.fmu"):
        shutil.copy(fmu_dir / name, tmp_path / name)
    path = tmp_path / "toy.toml"
    path.write_text(SCENARIO.format(extra_axis=extra_axis, y1=y1, plant_parameters=plant_parameters))
    return path


def _no_temporary_files(folder: Path) -> bool:
    return not [p for p in folder.rglob("*") if p.name.startswith(".") or p.suffix == ".tmp"]


def test_sweep_writes_every_output_and_exits_zero(tmp_path, fmu_dir, capsys):
    path = scenario(tmp_path, fmu_dir)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "-j", "2", "--no-plots", "--csv", "--mat"]) == 0
    captured = capsys.readouterr()
    ids = ["satnone__g=1", "satnone__g=3", "sat0.1__g=1", "sat0.1__g=3"]
    assert sorted(p.stem for p in (out / "runs").glob("*.csv")) == sorted(ids)
    with open(out / "runs" / "sat0.1__g=3.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["time [s]", "plant.y1 [rad]", "plant.y2 [rad]", "plant.u1 [rad]", "controller.u1 [rad]", "controller.r1 [rad]"]
    u_applied = np.array([float(r[3]) for r in rows[1:]])
    assert np.abs(u_applied).max() == 0.1  # the swept saturation level reached the plant
    with h5py.File(out / "results.h5") as h5:
        assert sorted(h5["runs"]) == sorted(ids)
        assert h5["runs/sat0.1__g=3"].attrs["label.saturation"] == "0.1"
        np.testing.assert_array_equal(h5["runs/sat0.1__g=3/plant.u1"][()], u_applied)
    manifest = json.loads((out / "manifest.json").read_text())
    assert [r["status"] for r in manifest["runs"]] == ["ok"] * 4 and manifest["jobs"] == 2
    assert manifest["scenario"]["text"] == path.read_text()
    assert set(manifest["fmus"]) == {str((tmp_path / n).resolve()) for n in ("ToyRobotC.fmu", "ToyControllerC.fmu")}
    with open(out / "metrics.csv", newline="") as handle:
        metric_rows = list(csv.DictReader(handle))
    assert len(metric_rows) == 8 and {r["run"] for r in metric_rows} == set(ids)  # two channels per run
    assert "4 of 4 run(s) ok" in captured.out and "4 ok, 0 failed" in captured.err  # the summary
    assert "full tables: " in captured.out and "satnone__g=3" not in captured.out  # not every run's rows
    assert (out / "results.mat").is_file() and _no_temporary_files(out)


def test_a_failed_run_is_named_the_others_complete_and_the_exit_code_is_nonzero(tmp_path, fmu_dir, capsys):
    path = scenario(tmp_path, fmu_dir, extra_axis='"plant.nan_time" = [1e300, 0.25]')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "-j", "2", "--no-plots", "--csv", "--mat"]) == 1
    err = capsys.readouterr().err
    failed_ids = ["satnone__g=1__nan_time=0.25", "satnone__g=3__nan_time=0.25", "sat0.1__g=1__nan_time=0.25", "sat0.1__g=3__nan_time=0.25"]
    for run_id in failed_ids:
        assert f"FAILED run '{run_id}': NonFiniteValueError: plant.y1 = nan at t = {26 * 0.01!r} s" in err
    written = sorted(p.stem for p in (out / "runs").glob("*.csv"))
    assert len(written) == 4 and not set(written) & set(failed_ids)  # no output for a failed run
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["summary"] == {"runs": 8, "failed": 4}
    assert _no_temporary_files(out)


def test_run_executes_the_first_run_or_the_one_asked_for(tmp_path, fmu_dir, capsys):
    path = scenario(tmp_path, fmu_dir)
    assert main(["run", str(path), "--out", str(tmp_path / "first"), "--no-plots"]) == 0
    assert [p.stem for p in (tmp_path / "first" / "runs").glob("*.csv")] == ["satnone__g=1"]
    assert main(["run", str(path), "--out", str(tmp_path / "chosen"), "--run", "sat0.1__g=3", "--no-plots", "--no-csv"]) == 0
    with h5py.File(tmp_path / "chosen" / "results.h5") as h5:
        assert list(h5["runs"]) == ["sat0.1__g=3"]
    assert not (tmp_path / "chosen" / "runs").exists()
    with pytest.raises(SystemExit) as info:
        main(["run", str(path), "--run", "sat0.1__g=4", "--no-plots"])
    assert info.value.code == 2
    assert "--run 'sat0.1__g=4': no such run among the scenario's 4 runs" in capsys.readouterr().err


@pytest.mark.parametrize("change, message", [
    ({"y1": "phi"}, r"connections\[2\]\.from.*instance 'plant' \(FMU 'ToyRobotC\.fmu'.*has no variable 'phi'"),
    ({"plant_parameters": 'parameters = { a = "fast" }'}, r"fmus\.plant\.parameters\.a.*parameter 'a' is of type Real; got 'fast'"),
])
def test_invalid_scenario_names_the_field_and_runs_nothing(tmp_path, fmu_dir, capsys, change, message):
    path = scenario(tmp_path, fmu_dir, **change)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "-j", "1", "--no-plots"]) == 2
    import re

    assert re.search(message, capsys.readouterr().err)
    assert not out.exists()


def test_a_broken_fmu_archive_is_named_before_anything_runs(tmp_path, fmu_dir, capsys):
    path = scenario(tmp_path, fmu_dir)
    (tmp_path / "ToyControllerC.fmu").write_text("truncated download")
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--no-plots"]) == 2
    assert f"FMU '{(tmp_path / 'ToyControllerC.fmu').resolve()}': not a zip archive" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_one_and_two_workers_write_identical_data(tmp_path, fmu_dir):
    path = scenario(tmp_path, fmu_dir)
    for jobs in ("1", "2"):
        assert main(["sweep", str(path), "--out", str(tmp_path / f"j{jobs}"), "-j", jobs, "--no-plots", "--no-csv"]) == 0
    with h5py.File(tmp_path / "j1" / "results.h5") as one, h5py.File(tmp_path / "j2" / "results.h5") as two:
        for run_id in one["runs"]:
            for name in one["runs"][run_id]:
                assert one["runs"][run_id][name][()].tobytes() == two["runs"][run_id][name][()].tobytes()


def test_bad_job_count_is_an_argument_error(tmp_path, fmu_dir, capsys):
    path = scenario(tmp_path, fmu_dir)
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(path), "-j", "0", "--out", str(tmp_path / "out")])
    assert info.value.code == 2 and "-j/--jobs 0; expected an integer >= 1" in capsys.readouterr().err


PAPER = Path(__file__).resolve().parent.parent / "scenarios" / "paper.toml"
BUILT = Path(__file__).resolve().parent.parent / "fmus"


@pytest.mark.slow
@pytest.mark.skipif(not all((BUILT / f"{n}.fmu").is_file() for n in ("DiamondRobot", "PID", "Hinf", "MuFull", "MuReduced", "MuPaper")),
                    reason="the FMUs are not built (eyecosim build)")
def test_run_on_the_paper_scenario_with_the_built_fmus(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["run", str(PAPER), "--out", str(out), "--no-plots"]) == 0
    captured = capsys.readouterr()
    assert "PID__nominal__satnone__step_phi" in captured.out  # the metrics table
    with h5py.File(out / "results.h5") as h5:
        group = h5["runs/PID__nominal__satnone__step_phi"]
        y1, r1 = group["plant.y1"][()], group["controller.r1"][()]
        assert group["plant.y1"].attrs["unit"] == "rad" and len(y1) == 3001
    assert abs(y1[-1] - r1[-1]) < 0.01 * abs(r1[-1])  # the PID loop tracks the 0.1 rad step
    manifest = json.loads((out / "manifest.json").read_text())
    import hashlib

    used = {str((BUILT / f"{n}.fmu").resolve()) for n in ("DiamondRobot", "PID", "Hinf", "MuFull", "MuReduced", "MuPaper")}
    assert set(manifest["fmus"]) == used  # every FMU the scenario's runs use, fingerprinted
    assert all(digest == hashlib.sha256(Path(path).read_bytes()).hexdigest() for path, digest in manifest["fmus"].items())


def test_interrupted_sweep_writes_nothing(tmp_path, fmu_dir, capsys, monkeypatch):
    from orchestrator.sweep import executors

    def interrupted(self, configs, progress=None):
        raise KeyboardInterrupt
    monkeypatch.setattr(executors.LocalExecutor, "run", interrupted)
    path = scenario(tmp_path, fmu_dir)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "-j", "2", "--no-plots"]) == 130
    assert "interrupted; nothing was written" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_manifest_seeds_come_from_the_variants_and_the_scenario():
    from orchestrator.sweep.pipeline import scenario_seeds
    from plant_fmu.variants import VARIANT_SEED as default

    assert scenario_seeds('[sweep]\nplant = ["nominal", "monte_carlo:20:7", "monte_carlo:5:99"]\n') == {
        "plant_variants": default, "monte_carlo": [7, 99]}
    assert scenario_seeds('[sweep]\nplant = "all"\n') == {"plant_variants": default}
