"""fmibuild.paths: the order in which the FMU and designs folders are found, the shipped data, and
the hand-over of a reproduction's FMUs to the default FMU folder (issue 13 item 9)."""
from __future__ import annotations

import os
import tomllib
from pathlib import Path

import pytest

from fmibuild import paths
from orchestrator.scenario import parse_scenario

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def empty_cwd(tmp_path, monkeypatch):
    """An empty current folder, no EYECOSIM_* variable set, not run from a checkout (as a wheel)."""
    monkeypatch.setattr(paths, "checkout_root", lambda: None)
    monkeypatch.delenv(paths.ENV_FMU_DIR, raising=False)
    monkeypatch.delenv(paths.ENV_DESIGNS_DIR, raising=False)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    return work


@pytest.mark.parametrize("function, variable, name", [
    (paths.fmu_dir, paths.ENV_FMU_DIR, "fmus"),
    (paths.designs_dir, paths.ENV_DESIGNS_DIR, "designs"),
])
def test_folder_order_explicit_then_environment_then_current_folder_then_checkout(
        empty_cwd, monkeypatch, tmp_path, function, variable, name):
    checkout = tmp_path / "checkout"
    (checkout / name).mkdir(parents=True)
    monkeypatch.setattr(paths, "checkout_root", lambda: checkout)
    assert function() == checkout / name  # nothing here, no variable: the checkout's folder
    (empty_cwd / name).mkdir()
    assert function() == Path(name)  # ./<name> of the current folder wins over the checkout
    monkeypatch.setenv(variable, str(tmp_path / "from_env"))
    assert function() == tmp_path / "from_env"  # the variable wins over the current folder
    assert function(tmp_path / "given") == tmp_path / "given"  # an explicit folder wins over all
    monkeypatch.setenv(variable, "")
    assert function() == Path(name)  # an empty variable counts as unset


def test_no_checkout_and_nothing_here_means_the_current_folder(empty_cwd):
    assert paths.fmu_dir() == Path("fmus")
    assert paths.designs_dir() == Path("designs")


def test_shipped_data_is_the_package_data():
    assert paths.checkout_root() == ROOT  # the tests run from this checkout (editable install or sys.path)
    with paths.datasheet_file().open("rb") as handle:
        sheet = tomllib.load(handle)
    assert "geometry" in sheet
    for name in ("paper.toml", "paper_settled.toml", "paper_large_step.toml"):
        assert paths.scenario_file(name) == ROOT / "scenarios" / name
    assert paths.import_root() == ROOT


def _reproduction(root: Path, preset: str = "paper") -> Path:
    """The layout `eyecosim reproduce` leaves: DIR/fmus/<preset>/ with the robot, the saturation and
    the controllers, and DIR/fmus/<preset>/python/ with the pythonfmu flavour (dummy bytes here)."""
    folder = root / "fmus" / preset
    (folder / "python").mkdir(parents=True)
    for name in ("DiamondRobot", "Saturation", "PID", "MuReduced"):
        (folder / f"{name}.fmu").write_bytes(name.encode())
    (folder / "python" / "PID.fmu").write_bytes(b"python PID")
    return folder


@pytest.mark.parametrize("where", ["installed, empty folder", "fresh checkout"])
def test_a_reproduction_becomes_the_default_fmus_when_there_are_none(empty_cwd, monkeypatch, tmp_path, where):
    expected = Path("fmus")
    if where == "fresh checkout":  # fmus/ of the checkout exists but holds no FMU yet
        expected = tmp_path / "checkout" / "fmus"
        expected.mkdir(parents=True)
        monkeypatch.setattr(paths, "checkout_root", lambda: tmp_path / "checkout")
    source = _reproduction(empty_cwd / "results")
    adopted = paths.adopt_fmus(source)
    assert adopted == expected
    assert sorted(p.name for p in adopted.glob("*.fmu")) == ["DiamondRobot.fmu", "MuReduced.fmu", "PID.fmu",
                                                           "Saturation.fmu"]
    assert (adopted / "python" / "PID.fmu").read_bytes() == b"python PID"
    assert os.path.samefile(adopted / "PID.fmu", source / "PID.fmu")  # linked, not a second copy
    # `eyecosim run` (parse_scenario without --fmu-dir) now finds them
    text = ('[scenario]\nname = "t"\n[simulation]\nstop_time = 0.01\nstep_size = 0.001\n'
            '[fmus.plant]\nfmu = "DiamondRobot"\n[fmus.controller]\nfmu = "PID"\n')
    scenario = parse_scenario(text, empty_cwd / "t.toml")
    assert {f.name: Path(f.path) for f in scenario.fmus} == {
        "plant": (expected / "DiamondRobot.fmu").resolve(), "controller": (expected / "PID.fmu").resolve()}


@pytest.mark.parametrize("case", ["target has an FMU", "source has none"])
def test_an_existing_build_is_never_replaced(empty_cwd, case):
    target = empty_cwd / "fmus"
    target.mkdir()
    if case == "target has an FMU":
        source = _reproduction(empty_cwd / "results")
        (target / "PID.fmu").write_bytes(b"my own build")
    else:
        source = empty_cwd / "results" / "fmus" / "paper"
        source.mkdir(parents=True)
    before = sorted(p.relative_to(target) for p in target.rglob("*"))
    assert paths.adopt_fmus(source) is None
    assert sorted(p.relative_to(target) for p in target.rglob("*")) == before
    if case == "target has an FMU":
        assert (target / "PID.fmu").read_bytes() == b"my own build"


def test_adopt_follows_the_environment_variable(empty_cwd, monkeypatch, tmp_path):
    monkeypatch.setenv(paths.ENV_FMU_DIR, str(tmp_path / "elsewhere"))
    source = _reproduction(empty_cwd / "results")
    assert paths.adopt_fmus(source) == tmp_path / "elsewhere"
    assert (tmp_path / "elsewhere" / "DiamondRobot.fmu").is_file()
    assert not (empty_cwd / "fmus").exists()
