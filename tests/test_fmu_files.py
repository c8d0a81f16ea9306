"""FMU archive checks (orchestrator.cosim.fmu_files): every way an archive is refused, by table; describe; cache."""
from __future__ import annotations

import hashlib
import stat
import zipfile
from pathlib import Path

import pytest
from toy_fmus import build_toy_plant, rewrite_archive

from orchestrator.cosim import fmu_files
from orchestrator.cosim.fmu_files import FmuFileError, describe, extract_fmu, read_fmu_info, sha256_of


@pytest.fixture(scope="module")
def good_fmu(tmp_path_factory) -> Path:
    return build_toy_plant(tmp_path_factory.mktemp("fmus"), tag="Files")


def _md_edit(old: str, new: str):
    def edit(name, data):
        if name == "modelDescription.xml":
            text = data.decode()
            assert old in text
            return name, text.replace(old, new, 1).encode()
        return name, data
    return edit


def _drop(predicate):
    return lambda name, data: None if predicate(name) else (name, data)


def _add_entry(entry_name: str, symlink: bool = False):
    def make(src: Path, dest: Path) -> Path:
        rewrite_archive(src, dest, lambda n, d: (n, d))
        with zipfile.ZipFile(dest, "a") as archive:
            info = zipfile.ZipInfo(entry_name)
            if symlink:
                info.external_attr = (stat.S_IFLNK | 0o777) << 16
            archive.writestr(info, "/etc/passwd" if symlink else "pwned")
        return dest
    return make


def _not_a_zip(src: Path, dest: Path) -> Path:
    dest.write_text("this is not an FMU\n")
    return dest


def _edited(edit):
    return lambda src, dest: rewrite_archive(src, dest, edit)


BAD_ARCHIVES = [
    ("not_a_zip", _not_a_zip, r"not a zip archive"),
    ("no_model_description", _edited(_drop(lambda n: n == "modelDescription.xml")), r"no modelDescription\.xml"),
    ("fmi1", _edited(_md_edit('fmiVersion="2.0"', 'fmiVersion="1.0"')), r"FMI version 1\.0; expected 2\.0"),
    ("fmi3", _edited(_md_edit('fmiVersion="2.0"', 'fmiVersion="3.0"')), r"FMI version 3\.0; expected 2\.0"),
    ("model_exchange_only", _edited(_md_edit("<CoSimulation", "<ModelExchange")), r"model exchange only; expected a CoSimulation"),
    ("missing_binary", _edited(_drop(lambda n: n.startswith("binaries/linux64/"))),
     r"no binary for this platform: expected 'binaries/linux64/ToyPlantFiles\.so'; binaries present for: win64"),
    ("dotdot_entry", _add_entry("resources/../../escaped.txt"), r"member 'resources/\.\./\.\./escaped\.txt' contains '\.\.'"),
    ("absolute_entry", _add_entry("/tmp/eyecosim-absolute.txt"), r"member '/tmp/eyecosim-absolute\.txt' is an absolute path"),
    ("symlink_entry", _add_entry("resources/link", symlink=True), r"member 'resources/link' is a symbolic link"),
]


@pytest.mark.parametrize("case, make, message", BAD_ARCHIVES, ids=[row[0] for row in BAD_ARCHIVES])
def test_bad_archive_is_refused_with_its_reason(good_fmu, tmp_path, case, make, message):
    bad = make(good_fmu, tmp_path / f"{case}.fmu")
    with pytest.raises(FmuFileError, match=message) as info:
        read_fmu_info(bad)
    assert str(bad) in str(info.value)  # the message names the file


@pytest.mark.parametrize("case, make, message", BAD_ARCHIVES[-3:], ids=[row[0] for row in BAD_ARCHIVES[-3:]])
def test_path_escaping_entry_is_never_extracted(good_fmu, tmp_path, monkeypatch, case, make, message):
    cache = tmp_path / "deep" / "cache"
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(cache))
    bad = make(good_fmu, tmp_path / f"{case}.fmu")
    with pytest.raises(FmuFileError, match=message):
        extract_fmu(bad)
    assert not (tmp_path / "escaped.txt").exists() and not (tmp_path / "deep" / "escaped.txt").exists()
    assert not Path("/tmp/eyecosim-absolute.txt").exists()
    assert not cache.exists() or not any(cache.iterdir())  # nothing at all was written


def test_missing_file_is_named(tmp_path):
    with pytest.raises(FmuFileError, match=r"nowhere\.fmu': no such file"):
        read_fmu_info(tmp_path / "nowhere.fmu")


def test_describe_lists_value_references_causality_variability_type_unit_start(good_fmu):
    variables = {v.name: v for v in describe(good_fmu)}
    # the slave registers a, b, x0, nan_time, discard_time, fail_time, crash_time, u, y, last_time in order
    assert [v.value_reference for v in describe(good_fmu)] == list(range(10))
    assert variables["a"].causality == "parameter" and variables["a"].variability == "fixed"
    assert variables["a"].type == "Real" and variables["a"].start == 0.5
    assert variables["u"].causality == "input" and variables["u"].unit == "rad" and variables["u"].start == 0.0
    assert variables["y"].causality == "output" and variables["y"].unit == "rad" and variables["y"].start is None
    assert variables["last_time"].unit == "s"


def test_sha256_is_that_of_the_bytes(good_fmu):
    assert sha256_of(good_fmu) == hashlib.sha256(good_fmu.read_bytes()).hexdigest()
    assert read_fmu_info(good_fmu).sha256 == hashlib.sha256(good_fmu.read_bytes()).hexdigest()


def test_extraction_happens_once_into_a_folder_keyed_by_sha256(good_fmu, tmp_path, monkeypatch):
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(fmu_files, "_extracted", {})
    info, folder = extract_fmu(good_fmu)
    assert Path(folder) == tmp_path / "cache" / info.sha256 / "fmu"
    assert (Path(folder) / "binaries" / "linux64" / "ToyPlantFiles.so").is_file()
    marker = Path(folder) / "modelDescription.xml"
    before = marker.stat().st_mtime_ns
    calls = []
    monkeypatch.setattr(fmu_files, "_extract_members", lambda *a, **k: calls.append(a))
    monkeypatch.setattr(fmu_files, "_extracted", {})  # a new process: the folder on disk is reused
    assert extract_fmu(good_fmu)[1] == folder
    assert calls == [] and marker.stat().st_mtime_ns == before
    assert [p.name for p in (tmp_path / "cache").iterdir()] == [info.sha256]  # no staging left over


def test_variable_lookup_names_the_known_variables(good_fmu):
    with pytest.raises(FmuFileError, match=r"no variable 'nope'; it has: a, b, x0"):
        read_fmu_info(good_fmu).variable("nope")
