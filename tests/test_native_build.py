"""`eyecosim build --flavour` and the build without a C compiler (issue 10 item 1)."""
from __future__ import annotations

import zipfile

import pytest

from orchestrator.cli.main import main

pytestmark = pytest.mark.slow


def _names(folder):
    return sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []


@pytest.mark.parametrize("flavour, top, python", [
    ("native", ["Saturation.fmu"], []),
    ("python", ["python"], ["Saturation.fmu"]),
    ("both", ["Saturation.fmu", "python"], ["Saturation.fmu"]),
])
def test_flavour_selects_what_is_written(tmp_path, capsys, flavour, top, python):
    out = tmp_path / "fmus"
    assert main(["build", "--out", str(out), "--only", "Saturation", "--flavour", flavour]) == 0
    assert _names(out) == top and _names(out / "python") == python
    if "Saturation.fmu" in top:
        with zipfile.ZipFile(out / "Saturation.fmu") as archive:
            assert "sources/saturation_model.c" in archive.namelist()
    printed = capsys.readouterr().out
    assert printed.count("built ") == len([n for n in top if n.endswith(".fmu")]) + len(python)


def test_without_a_c_compiler_the_python_flavour_is_built_and_said_once(tmp_path, capsys, monkeypatch):
    import fmibuild.native
    import orchestrator.fmu_build

    # patched where it is defined and where the build looks it up (imported by name there, possibly
    # before this test by another one in the same process)
    for module in (fmibuild.native, orchestrator.fmu_build):
        monkeypatch.setattr(module, "c_compiler", lambda: None)
    out = tmp_path / "fmus"
    assert main(["build", "--out", str(out), "--only", "Saturation", "Reference"]) == 0
    assert _names(out) == ["python"] and _names(out / "python") == ["Reference.fmu", "Saturation.fmu"]
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "no C compiler found" in error and "python flavour only" in error


def test_a_failing_native_build_leaves_out_as_it_was(tmp_path, capsys, monkeypatch):
    """The C compiler fails on the second FMU: the build fails naming it, and --out keeps the
    previous set (nothing half built, also not the python flavour of the first FMU)."""
    import fmibuild.native.build as native_build

    out = tmp_path / "fmus"
    assert main(["build", "--out", str(out), "--only", "Saturation"]) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*.fmu")}
    flags = native_build.compile_flags()
    calls = []

    def failing_on_the_second():
        calls.append(1)
        return flags + (["-DEC_N_REAL=oops"] if len(calls) >= 2 else [])

    monkeypatch.setattr(native_build, "compile_flags", failing_on_the_second)
    assert main(["build", "--out", str(out), "--only", "Saturation", "Reference"]) == 1
    error = capsys.readouterr().err
    assert "FMU 'Reference': the C compiler failed" in error
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*.fmu")} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".fmus.staging")]
