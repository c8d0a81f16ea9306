"""--out holds one complete result set (orchestrator.results.output_folder): staging + swap, lock, checks.

A signal at any moment of the write phase (SIGKILL, SIGTERM, SIGINT) leaves --out with either the
previous result set or the new one, each with a manifest listing exactly its files; a second,
different study into a used --out leaves none of the first's files; a second command on the same
--out is refused at once; an --out that cannot be used is refused before anything runs. Every file
written honours the umask.
"""
from __future__ import annotations

import json
import os
import random
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from toy_fmus import build_toy_controller, build_toy_robot, isolated_fmu_cache, sigint_as_ctrl_c, toy_loop_scenario

from orchestrator.results.output_folder import (
    NAME_LIMIT,
    OutputFolder,
    OutputFolderError,
    check_output_folder,
    file_name,
    list_files,
)

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def studies(tmp_path_factory) -> dict[str, Path]:
    """Two different toy studies (other gains, so other run ids) next to their FMUs."""
    folder = tmp_path_factory.mktemp("studies")
    build_toy_robot(folder, "OF")
    build_toy_controller(folder, "OF")
    paths = {}
    for name, gains in (("A", (1.0, 2.0, 3.0)), ("B", (4.0, 5.0))):
        path = folder / f"study{name}.toml"
        path.write_text(toy_loop_scenario("OF", stop_time=2.0, step_size=0.001, gains=gains, output_interval=10))
        paths[name] = path
    return paths


def _command(scenario: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "orchestrator", "sweep", str(scenario), "--out", str(out), "-j", "1", *extra]


def _sweep(scenario: Path, out: Path, *extra: str, umask: int | None = None) -> subprocess.CompletedProcess:
    preexec = (lambda: os.umask(umask)) if umask is not None else None
    return subprocess.run(_command(scenario, out, *extra), capture_output=True, text=True, timeout=300, cwd=ROOT,
                          preexec_fn=preexec)


def _one_consistent_set(out: Path) -> dict:
    """The manifest of --out, after checking it lists exactly the files there (the store aside)."""
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert list_files(out) == manifest["files"]
    csvs = sorted(f"runs/{p.name}" for p in (out / "runs").glob("*.csv"))
    assert csvs == sorted(r["csv"] for r in manifest["runs"] if "csv" in r)  # the CSVs are on request (--csv)
    return manifest


def _scenario_sha(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_text(encoding="utf-8").encode("utf-8")).hexdigest()


@pytest.mark.slow
def test_a_second_different_study_replaces_the_first_wholly(studies, tmp_path):
    out = tmp_path / "out"
    first = _sweep(studies["A"], out, "--plots", "--csv")
    assert first.returncode == 0, first.stderr
    a = _one_consistent_set(out)
    assert len(a["runs"]) == 6 and (out / "plots").is_dir() and (out / "aggregate.csv").exists() is False
    second = _sweep(studies["B"], out, "--no-plots")
    assert second.returncode == 0, second.stderr
    b = _one_consistent_set(out)
    assert b["scenario"]["sha256"] == _scenario_sha(studies["B"]) and len(b["runs"]) == 4
    assert not (out / "plots").exists()  # the first study's plots went with it
    assert {r["run_id"] for r in a["runs"]}.isdisjoint(r["run_id"] for r in b["runs"])
    assert [p.name for p in tmp_path.iterdir() if ".staging-" in p.name or ".old-" in p.name] == []


def _wait_for(log: Path, text: str, process: subprocess.Popen, seconds: float = 120.0) -> None:
    deadline = time.monotonic() + seconds
    while text not in log.read_text(errors="replace"):
        assert process.poll() is None, f"ended before {text!r}: {log.read_text()}"
        assert time.monotonic() < deadline, f"no {text!r} within {seconds} s"
        time.sleep(0.01)


@pytest.mark.slow
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT], ids=lambda s: s.name)
def test_a_signal_at_a_random_moment_of_the_write_phase_leaves_one_consistent_set(studies, tmp_path, how):
    """The old study A is in --out; study B is stopped at random moments after its runs finished
    (from the first byte written to after the swap); each time --out is A or B, whole."""
    out = tmp_path / "out"
    assert _sweep(studies["A"], out, "--no-plots").returncode == 0
    old, new = _scenario_sha(studies["A"]), _scenario_sha(studies["B"])
    rng = random.Random(20261217 + int(how))
    seen = set()
    for attempt in range(4):
        log = tmp_path / f"stopped{attempt}.log"
        with open(log, "w") as stream:
            process = subprocess.Popen(_command(studies["B"], out, "--fresh"), cwd=ROOT, stdout=stream, stderr=stream,
                                       start_new_session=True, preexec_fn=sigint_as_ctrl_c)
        try:
            _wait_for(log, "runs 4/4 done", process)
            time.sleep(rng.uniform(0.0, 2.5))  # the write phase (HDF5, MAT, metrics, plots, swap) is in here
            process.send_signal(how)
            process.wait(timeout=60)
        finally:
            try:
                os.killpg(process.pid, signal.SIGKILL)  # this sweep's own process group only
            except ProcessLookupError:
                pass
            process.wait()
        manifest = _one_consistent_set(out)
        assert manifest["scenario"]["sha256"] in (old, new)
        seen.add(manifest["scenario"]["sha256"])
        if manifest["scenario"]["sha256"] == new:  # swapped in: put the old study back for the next try
            assert _sweep(studies["A"], out, "--no-plots").returncode == 0
    rerun = _sweep(studies["B"], out, "--no-plots")  # a stopped sweep is rerun: it resumes from the store
    assert rerun.returncode == 0, rerun.stderr
    assert _one_consistent_set(out)["scenario"]["sha256"] == new
    assert [p.name for p in tmp_path.iterdir() if ".staging-" in p.name or ".old-" in p.name] == []


@pytest.mark.slow
def test_a_second_command_on_the_same_out_is_refused_at_once(studies, tmp_path):
    out = tmp_path / "out"
    with OutputFolder(out, "test"):  # held as a running sweep would hold it
        started = time.monotonic()
        refused = _sweep(studies["A"], out)
        assert refused.returncode == 2
        assert f"--out '{out}' is being written by another eyecosim command (eyecosim test, pid {os.getpid()})" \
            in refused.stderr
        assert "run(s) of" not in refused.stderr  # nothing ran
        assert time.monotonic() - started < 120  # not waiting for the holder (which never lets go here)
    assert not out.exists() or list_files(out) == []
    assert _sweep(studies["A"], out, "--no-plots").returncode == 0  # free again once released


def test_the_lock_is_per_folder_and_released_on_exit(tmp_path):
    with OutputFolder(tmp_path / "a", "first"):
        with pytest.raises(OutputFolderError, match=r"--out '.*a' is being written by another eyecosim command"):
            with OutputFolder(tmp_path / "a", "second"):
                pass
        with OutputFolder(tmp_path / "b", "other"):  # another folder beside it is free
            pass
    with OutputFolder(tmp_path / "a", "again") as folder:
        (folder.stage / "x.txt").write_text("x")
        folder.commit()
    assert list_files(tmp_path / "a") == ["x.txt"]


def _unwritable(tmp_path: Path) -> Path:
    if os.geteuid() == 0:  # root ignores permission bits: a folder that cannot have entries
        return Path("/proc/eyecosim-out")
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    return locked / "out"


@pytest.mark.parametrize("make, message", [
    (lambda t: (t / "file").write_text("x") and t / "file", r"--out '.*file' is an existing file; expected a folder"),
    (lambda t: (t / "file").write_text("x") and t / "file" / "out",
     r"--out '.*file/out' is not writable: '.*file' is a file, so the folder cannot be created"),
    (_unwritable, r"--out '.*' is not writable: cannot create files in"),
    (lambda t: (t / "home").mkdir() or (t / "home" / "thesis.tex").write_text("x") and t / "home",
     r"--out '.*home' holds files this command does not write \(thesis.tex\); it would replace them"),
    (lambda t: t / ("x" * (NAME_LIMIT + 1)), r"the folder name is 201 bytes long; expected at most 200"),
], ids=["file", "under-a-file", "not-writable", "foreign-files", "long-name"])
def test_an_unusable_out_is_refused_naming_it(tmp_path, make, message):
    out = make(tmp_path)
    with pytest.raises(OutputFolderError, match=message):
        check_output_folder(out, ("runs", "manifest.json"))


@pytest.mark.parametrize("argv", [
    ["sweep", "{scenario}", "--out", "{file}"],
    ["run", "{scenario}", "--out", "{file}"],
    ["design", "--out", "{file}"],
    ["build", "--out", "{file}", "--only", "Saturation"],
    ["reproduce", "--out", "{file}"],
], ids=lambda argv: argv[0])
def test_every_command_refuses_a_file_as_out_before_any_work(tmp_path, argv):
    """One line, exit 1 or 2, in far less time than any design, build or run takes (the commands
    are started as processes; the bound is the interpreter start plus imports, generously)."""
    blocker = tmp_path / "file"
    blocker.write_text("mine")
    scenario = ROOT / "scenarios" / "paper.toml"
    command = [sys.executable, "-m", "orchestrator", *(a.format(scenario=scenario, file=blocker) for a in argv)]
    started = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode in (1, 2), done.stderr
    assert "Traceback" not in done.stderr
    assert f"'{blocker}" in done.stderr and ("existing file" in done.stderr or "is a file" in done.stderr)
    assert blocker.read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == ["file"]
    assert time.monotonic() - started < 60


def test_long_names_are_shortened_distinctly():
    long_a, long_b = "a" * 300, "a" * 299 + "b"
    names = {file_name(long_a, ".csv"), file_name(long_b, ".csv"), file_name("short", ".csv")}
    assert len(names) == 3 and "short.csv" in names
    assert all(len(n.encode()) <= NAME_LIMIT and n.endswith(".csv") for n in names)
    assert len(file_name("é" * 300, ".png").encode()) <= NAME_LIMIT  # cut on a character boundary


@pytest.mark.slow
def test_a_long_scenario_name_gives_short_file_names_not_a_traceback(studies, tmp_path):
    text = studies["A"].read_text().replace('name = "toy"', f'name = "{"n" * 300}"').replace(
        '"controller.g" = [1.0, 2.0, 3.0]', "")
    scenario = studies["A"].parent / "long.toml"
    scenario.write_text(text.replace("saturation = [\"none\", 0.1]", "saturation = [0.1]"))
    done = _sweep(scenario, tmp_path / "out", "--no-plots")
    assert done.returncode == 0, done.stderr
    assert "cannot write" not in done.stderr and "Traceback" not in done.stderr
    manifest = _one_consistent_set(tmp_path / "out")
    assert len(manifest["runs"]) == 1 and len(list((tmp_path / "out" / "store").glob("*.h5"))) == 1
    assert all(len(p.name.encode()) <= NAME_LIMIT for p in (tmp_path / "out").rglob("*"))


def _modes(folder: Path) -> dict[str, int]:
    modes = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = Path(root) / name
            modes[str(path.relative_to(folder))] = stat.S_IMODE(path.lstat().st_mode)
    return modes


@pytest.mark.slow
def test_with_umask_022_every_file_of_a_sweep_a_report_and_a_build_is_0644(studies, tmp_path):
    out = tmp_path / "sweep"
    done = _sweep(studies["A"], out, umask=0o022)
    assert done.returncode == 0, done.stderr
    built = subprocess.run([sys.executable, "-m", "orchestrator", "build", "--out", str(tmp_path / "fmus"),
                            "--only", "Saturation"], capture_output=True, text=True, timeout=300, cwd=ROOT,
                           preexec_fn=lambda: os.umask(0o022))
    assert built.returncode == 0, built.stderr
    report = tmp_path / "report"
    script = ("import sys; from pathlib import Path; from orchestrator.study import report; from orchestrator.results import plots; import matplotlib.figure;"
              "report.write_report(Path(sys.argv[1]), [], [], title='t', intro=['i']);"
              "f = matplotlib.figure.Figure(); f.add_subplot().plot([0, 1]);"
              "plots.save_figure(f, Path(sys.argv[1]) / 'figures' / 'fig')")
    drawn = subprocess.run([sys.executable, "-c", script, str(report)], capture_output=True, text=True, timeout=120,
                           cwd=ROOT, preexec_fn=lambda: os.umask(0o022))
    assert drawn.returncode == 0, drawn.stderr
    for folder in (out, tmp_path / "fmus", report):
        modes = _modes(folder)
        files = {k: v for k, v in modes.items() if not (folder / k).is_dir()}
        dirs = {k: v for k, v in modes.items() if (folder / k).is_dir()}
        assert files and all(mode == 0o644 for mode in files.values()), {k: oct(v) for k, v in files.items()}
        assert all(mode == 0o755 for mode in dirs.values()), {k: oct(v) for k, v in dirs.items()}
        assert stat.S_IMODE(folder.stat().st_mode) == 0o755
    assert any(k.endswith(".png") for k in _modes(report)) and any(k.endswith(".fmu") for k in _modes(tmp_path / "fmus"))
    assert any(k.startswith("store/") for k in _modes(out)) and "results.h5" in _modes(out)


def test_an_out_that_is_a_link_to_a_folder_keeps_the_link(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "real" / "manifest.json").write_text("{}")
    (tmp_path / "link").symlink_to(tmp_path / "real")
    with OutputFolder(tmp_path / "link", "test", names=("manifest.json", "new.txt")) as folder:
        (folder.stage / "new.txt").write_text("new")
        folder.commit()
    assert (tmp_path / "link").is_symlink() and list_files(tmp_path / "real") == ["new.txt"]


@pytest.mark.slow
def test_a_failed_build_leaves_out_as_it_was_and_a_partial_build_keeps_the_rest(tmp_path, capsys):
    """`eyecosim build` stages: a bad spec after a good FMU leaves --out untouched (no new FMU, the
    old bytes); building one FMU keeps every other entry of --out (hard links in the stage)."""
    from orchestrator.cli.main import main

    out = tmp_path / "fmus"
    out.mkdir()
    (out / "Saturation.fmu").write_bytes(b"old")
    (out / "notes.txt").write_text("mine")
    designs = tmp_path / "designs"
    (designs / "paper").mkdir(parents=True)
    (designs / "paper" / "Hinf.json").write_text('{"format": "eyecosim-controller", "name": "Hinf"}')
    assert main(["build", "--designs", str(designs), "--out", str(out), "--no-design",
                 "--only", "Saturation", "Hinf"]) == 1
    assert "Hinf" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["Saturation.fmu", "notes.txt"]
    assert (out / "Saturation.fmu").read_bytes() == b"old"  # the Saturation built before the failure is not in
    assert main(["build", "--out", str(out), "--only", "Saturation"]) == 0
    assert (out / "notes.txt").read_text() == "mine" and (out / "Saturation.fmu").read_bytes()[:2] == b"PK"
    assert [p.name for p in tmp_path.iterdir() if ".staging-" in p.name] == []
