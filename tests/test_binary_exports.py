"""`validate` (and `run`, through `inspect_fmu`) check that each binary exports the fmi2 functions its
model description needs, reading the ELF/PE symbol tables as data (issue 20, item 7): a .so that is
really libz passed validate and failed run; a pythonfmu FMU, whose binary cannot check its GUID, gets a
warning (not a failure)."""
from __future__ import annotations

import ctypes.util
import random
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from toy_fmus import isolated_fmu_cache, rewrite_archive

from fmibuild import check_fmu
from fmibuild.archive import inspect_fmu
from fmibuild.binary_exports import FMI2_CO_SIMULATION, FMI2_COMMON, BinaryFormatError, exported_functions
from fmibuild.checks import check_fmu_warnings
from orchestrator.cosim.fmu_files import FmuFileError, read_fmu_info

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "fmus" / "Saturation.fmu"
PYTHON = ROOT / "fmus" / "python" / "Saturation.fmu"
NEEDED = set(FMI2_COMMON + FMI2_CO_SIMULATION)
_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)


def _need(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"no {path.relative_to(ROOT)} (run `eyecosim build`)")
    return path


def _members(fmu: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu) as archive:
        return {name: archive.read(name) for name in archive.namelist() if name.startswith("binaries/")
                and not name.endswith("/")}


def _libz() -> bytes:
    name = ctypes.util.find_library("z")
    for folder in ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/lib64", "/usr/lib64", "/lib", "/usr/lib"):
        if name and (Path(folder) / name).is_file():
            return (Path(folder) / name).read_bytes()
    pytest.skip("no libz on this machine")


def _with_binary(fmu: Path, member_suffix: str, data: bytes, out: Path) -> Path:
    return rewrite_archive(fmu, out, lambda name, old: (name, data if name.endswith(member_suffix) else old))


def test_every_binary_of_our_fmus_exports_what_its_model_description_needs():
    for fmu in [*sorted((ROOT / "fmus").glob("*.fmu")), *sorted((ROOT / "fmus" / "python").glob("*.fmu"))] or \
            [_need(NATIVE)]:
        for name, data in _members(fmu).items():
            assert NEEDED <= exported_functions(data), (fmu, name)


def test_a_library_that_is_really_libz_is_refused_by_run_and_validate(tmp_path):
    fmu = _with_binary(_need(NATIVE), "linux64/Saturation.so", _libz(), tmp_path / "Saturation.fmu")
    expected = "binary 'binaries/linux64/Saturation.so' does not export 34 of the 34 fmi2 functions"
    assert any(expected in finding for finding in inspect_fmu(fmu).findings)
    with pytest.raises(FmuFileError, match=f"FMU '{fmu}': {expected}"):
        read_fmu_info(fmu)
    done = subprocess.run([sys.executable, "-m", "orchestrator", "validate", str(fmu)], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 1 and expected in done.stdout, done.stdout


def test_another_platforms_binary_is_checked_by_validate(tmp_path):
    fmu = _with_binary(_need(PYTHON), "win64/Saturation.dll", _libz(), tmp_path / "Saturation.fmu")
    assert not any("win64" in f for f in inspect_fmu(fmu).findings)  # run on Linux does not load it
    problems = check_fmu(fmu)
    assert "binary 'binaries/win64/Saturation.dll' does not export 34 of the 34 fmi2 functions" in "\n".join(problems)


def test_a_truncated_library_cannot_be_read(tmp_path):
    data = _members(_need(NATIVE))["binaries/linux64/Saturation.so"]
    fmu = _with_binary(NATIVE, "linux64/Saturation.so", data[:600], tmp_path / "Saturation.fmu")
    assert any("cannot be read as a shared library (truncated" in f for f in inspect_fmu(fmu).findings)


def test_the_reader_never_fails_otherwise_on_damaged_files():
    """300 truncations and byte changes of an ELF and a PE library: a set of names or BinaryFormatError,
    never another exception or a read past the end (seeded)."""
    samples = [data for fmu in (NATIVE, PYTHON) if fmu.is_file() for data in _members(fmu).values()]
    if not samples:
        pytest.skip("no FMUs built")
    chooser = random.Random(20)
    for _ in range(300):
        data = bytearray(chooser.choice(samples))
        if chooser.random() < 0.3:
            del data[chooser.randrange(len(data)):]
        else:
            for _ in range(chooser.randrange(1, 8)):
                position = chooser.randrange(min(len(data), 4096)) if chooser.random() < 0.7 else \
                    chooser.randrange(len(data))
                data[position] = chooser.randrange(256)
        try:
            names = exported_functions(bytes(data))
        except BinaryFormatError:
            continue
        assert isinstance(names, frozenset)


def test_a_pythonfmu_fmu_gets_a_guid_warning_and_still_passes():
    warnings = check_fmu_warnings(_need(PYTHON))
    assert len(warnings) == 1 and "not check the GUID at fmi2Instantiate" in warnings[0]
    assert "binaries/linux64/Saturation.so" in warnings[0]
    assert check_fmu_warnings(_need(NATIVE)) == []
    done = subprocess.run([sys.executable, "-m", "orchestrator", "validate", str(PYTHON)], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.startswith(f"{PYTHON}: ok (1 warning(s))\n  warning: the pythonfmu binaries ")
