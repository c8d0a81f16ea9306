"""The result is the store (issue 18): ``results.h5`` links the run files of ``store/``; MAT and CSV
files are exports made when asked — by ``sweep --mat --csv`` or later by ``eyecosim export`` — and
the two give the same bytes; an export of a folder written by another version is refused naming
both; a full disk names the file and leaves the previous results whole (issue 20 item 5); the
README's h5py and MATLAB (scipy.io.loadmat) examples run on a sweep folder."""
from __future__ import annotations

import errno
import json
import re
import shutil
import struct
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io
from toy_fmus import build_toy_controller, build_toy_robot, isolated_fmu_cache, toy_loop_scenario

from orchestrator.cli.main import main

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

ROOT = Path(__file__).resolve().parent.parent
FMUS = ROOT / "fmus"


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("store")
    build_toy_robot(folder, "ST")
    build_toy_controller(folder, "ST")
    path = folder / "toy.toml"
    path.write_text(toy_loop_scenario("ST", stop_time=0.5, step_size=0.01, gains=(1.0, 2.0)))
    return path


def _elements(path: Path) -> list[bytes]:
    """A MAT 5 file's decompressed elements (the header, with its creation time, left out)."""
    data, elements, at = path.read_bytes(), [], 128
    while at < len(data):
        _, size = struct.unpack_from("=II", data, at)
        elements.append(zlib.decompress(data[at + 8:at + 8 + size]))
        at += 8 + size
    return elements


def test_results_h5_is_the_store_and_export_writes_what_the_sweep_flags_write(scenario, tmp_path, capsys):
    flagged, plain = tmp_path / "flagged", tmp_path / "plain"
    assert main(["sweep", str(scenario), "--out", str(flagged), "-j", "2", "--csv", "--mat"]) == 0
    assert main(["sweep", str(scenario), "--out", str(plain), "-j", "2"]) == 0
    assert not (plain / "results.mat").exists() and not (plain / "runs").exists()  # on request only
    with h5py.File(plain / "results.h5") as h5:
        for run in h5["runs"]:
            link = h5["runs"].get(run, getlink=True)
            assert isinstance(link, h5py.ExternalLink) and link.filename.startswith("store/")
            assert (plain / link.filename).is_file()  # the signals are written once, in the store
            assert h5["runs"][run]["plant.y1"].attrs["unit"] == "rad" and len(h5["runs"][run]["time"]) == 51
    assert main(["export", str(plain), "--mat", "--csv"]) == 0
    manifest = json.loads((plain / "manifest.json").read_text())
    assert "results.mat" in manifest["files"] and all("csv" in r for r in manifest["runs"])
    assert len(list((plain / "runs").glob("*.csv"))) == 4
    kept = tmp_path / "kept"  # what sweep --csv --mat wrote; export of the same folder must write the same
    shutil.copytree(flagged, kept)
    (flagged / "results.mat").unlink()
    shutil.rmtree(flagged / "runs")
    assert main(["export", str(flagged), "--mat", "--csv"]) == 0
    names = sorted(p.name for p in (kept / "runs").glob("*.csv"))
    assert len(names) == 4 and names == sorted(p.name for p in (flagged / "runs").glob("*.csv"))
    for name in names:
        assert (kept / "runs" / name).read_bytes() == (flagged / "runs" / name).read_bytes()
    assert _elements(kept / "results.mat") == _elements(flagged / "results.mat")
    assert (kept / "results.mat").read_bytes()[116:128] == (flagged / "results.mat").read_bytes()[116:128]
    capsys.readouterr()


def test_an_export_of_another_version_s_folder_is_refused_naming_both(scenario, tmp_path, capsys):
    from orchestrator.results.run_file import eyecosim_version

    out = tmp_path / "out"
    assert main(["sweep", str(scenario), "--out", str(out), "-j", "2"]) == 0
    with h5py.File(out / "results.h5", "r+") as h5:
        h5.attrs["eyecosim"] = "0.0.1"
    capsys.readouterr()
    assert main(["export", str(out), "--mat"]) == 2
    err = capsys.readouterr().err
    assert "written by eyecosim 0.0.1" in err and f"this is eyecosim {eyecosim_version()}" in err
    assert not (out / "results.mat").exists()


@pytest.mark.parametrize("target", ["results.h5", "metrics.csv", "manifest.json"])
def test_a_full_disk_names_the_file_and_keeps_the_previous_results(scenario, tmp_path, capsys, monkeypatch, target):
    """Issue 20 item 5: the write raising OSError(ENOSPC) -> exit 2, one line naming the file and its
    folder; ``--out`` still holds the previous set, every file of it readable and unchanged."""
    import fmibuild.atomic as atomic

    out = tmp_path / "out"
    assert main(["sweep", str(scenario), "--out", str(out), "-j", "2"]) == 0
    before = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    original = atomic.atomic_path

    def full(path, *args, **kwargs):
        if Path(path).name == target:
            raise OSError(errno.ENOSPC, "No space left on device")
        return original(path, *args, **kwargs)

    for module in ("fmibuild.atomic", "orchestrator.results.result_file", "orchestrator.results.export"):
        monkeypatch.setattr(f"{module}.atomic_path", full, raising=False)
    capsys.readouterr()
    assert main(["sweep", str(scenario), "--out", str(out), "-j", "2"]) == 2  # resumed, then the write fails
    err = capsys.readouterr().err
    assert f"cannot write '{out / target}': No space left on device (folder '{out}')" in err
    assert "previous results are unchanged" in err and "Traceback" not in err
    after = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before  # the previous set, whole, the store included
    with h5py.File(out / "results.h5") as h5:
        assert all(len(h5["runs"][r]["time"]) == 51 for r in h5["runs"])
    assert [p.name for p in tmp_path.iterdir() if ".staging-" in p.name] == []


def _readme_example(language: str) -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text[text.index("Reading results without our Python environment:"):]
    lines = [line[4:] for line in block.splitlines()[1:40] if line.startswith("    ")]
    start = next(i for i, line in enumerate(lines) if language in line)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith(("%", "#"))), len(lines))
    return "\n".join(lines[start:end])


@pytest.mark.skipif(not all((FMUS / f"{n}.fmu").is_file() for n in ("DiamondRobot", "MuReduced", "Reference",
                                                                     "Saturation")),
                    reason="fmus/ is not built (eyecosim build)")
def test_the_readme_h5py_and_matlab_examples_run(tmp_path, capsys, monkeypatch):
    """The README's two examples, as printed, on a sweep of the paper's run they name (MATLAB's
    ``load`` and field access done by scipy.io.loadmat, Octave not being installed)."""
    text = (ROOT / "scenarios" / "paper.toml").read_text()
    text = re.sub(r"(?m)^controller = \[.*\]$", 'controller = ["MuReduced"]', text)
    text = re.sub(r'(?m)^plant = "all".*$', 'plant = ["nominal"]', text)
    text = re.sub(r"(?m)^saturation = \[.*\].*$", "saturation = [1.5]", text)
    text = re.sub(r"(?m)^reference = \[.*\]$", 'reference = ["step_phi"]', text)
    scenario = tmp_path / "paper.toml"
    scenario.write_text(text)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "results" / "sweep" / "paper"
    assert main(["sweep", str(scenario), "--out", str(out), "--fmu-dir", str(FMUS), "--mat"]) == 0
    capsys.readouterr()
    python = _readme_example("import h5py")
    namespace: dict = {}
    exec(compile(python, "README.md (h5py example)", "exec"), namespace)
    assert namespace["unit"] == "rad" and len(namespace["y1"]) == 3001
    matlab = _readme_example("% MATLAB")
    struct_name = re.search(r"r = S\.(\w+);", matlab).group(1)
    mat_path = re.search(r"load\('([^']+)'\)", matlab).group(1)
    field = re.search(r"r\.signals\.(\w+)\)", matlab).group(1)
    loaded = scipy.io.loadmat(mat_path, simplify_cells=True)
    r = loaded[struct_name]
    assert r["time"].shape == r["signals"][field].shape == (3001,)
    np.testing.assert_array_equal(r["signals"][field], namespace["y1"])  # the two files hold the same run
    shutil.rmtree(tmp_path / "results")


def test_signals_none_keeps_the_numbers_resumes_from_them_and_a_full_sweep_runs_again(scenario, tmp_path, capsys):
    """``--signals none``: the run files hold no signals but each run's metric rows, so a rerun
    resumes every run with the same metrics.csv; a sweep that wants the signals runs them again."""
    full, none = tmp_path / "full", tmp_path / "none"
    assert main(["sweep", str(scenario), "--out", str(full), "-j", "2"]) == 0
    assert main(["sweep", str(scenario), "--out", str(none), "-j", "2", "--signals", "none"]) == 0
    reference = (full / "metrics.csv").read_bytes()
    assert (none / "metrics.csv").read_bytes() == reference  # computed from the full-rate signals
    with h5py.File(none / "results.h5") as h5:
        assert all("time" not in h5["runs"][r] for r in h5["runs"])
    capsys.readouterr()
    assert main(["export", str(none), "--csv"]) == 2  # nothing to export: said in one line
    assert "was written with --signals none" in capsys.readouterr().err
    assert main(["sweep", str(scenario), "--out", str(none), "-j", "2", "--signals", "none"]) == 0
    assert "resumed 4 of 4 run(s)" in capsys.readouterr().err
    assert (none / "metrics.csv").read_bytes() == reference  # the stored numbers
    assert main(["sweep", str(scenario), "--out", str(none), "-j", "2"]) == 0
    err = capsys.readouterr().err
    assert "resumed" not in err and "runs 4/4 done" in err  # no signals stored: every run again
    assert (none / "metrics.csv").read_bytes() == reference
    with h5py.File(none / "results.h5") as h5:
        assert all(len(h5["runs"][r]["time"]) == 51 for r in h5["runs"])
