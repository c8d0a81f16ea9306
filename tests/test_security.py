"""Hostile FMU archives and cache folders (issue 11, items 3-5), all crafted in tmp_path.

* `validate` never writes outside its own temporary folder, whatever modelName and member names say.
* `validate` flags everything `run` refuses (one checker, `fmibuild.archive.inspect_fmu`), and an FMU
  that cannot be read at all (not a zip, ill-formed XML, a DTD / entity bomb) is one line; the next
  FMU is still checked.
* The size limit refuses a ~0.5 MB archive that expands to 500 MiB, without expanding it.
* The extraction cache is refused when another user could have written to it, and a cached copy
  that was changed is detected and extracted again.
"""
from __future__ import annotations

import os
import re
import stat
import tempfile
import time
import warnings
import zipfile
import zlib
from pathlib import Path

import pytest

from fmibuild import check_fmu as validate_findings
from fmibuild.archive import DEFAULT_MAX_FMU_BYTES, inspect_fmu, parse_byte_size
from orchestrator.cli.main import main
from orchestrator.cosim import fmu_files
from orchestrator.cosim.fmu_files import FmuCacheError, FmuCacheWarning, FmuFileError, extract_fmu, read_fmu_info

GUID = "1b4e28ba-2fa1-11d2-883f-0016d3cca427"
OTHER_GUID = "6fa459ea-ee8a-3ca4-894e-db77e160355e"

_MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="{version}" modelName="{model}" guid="{{{guid}}}" generationTool="eyecosim tests">
  <{interface} modelIdentifier="Crafted"/>
  <UnitDefinitions><Unit name="rad"/></UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="continuous" initial="exact"
                    description="the output">{typed}</ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1" dependencies=""/></Outputs></ModelStructure>
</fmiModelDescription>
"""


def model_description(*, model="Crafted", guid=GUID, version="2.0", interface="CoSimulation",
                      typed='<Real start="0" unit="rad"/>') -> bytes:
    return _MD.format(model=model, guid=guid, version=version, interface=interface, typed=typed).encode()


def binary_with(guid: str | None) -> bytes:
    """Stand-in bytes for a C binary that compiles its GUID in (None: holds no GUID, like pythonfmu's)."""
    from elf_stub import elf_exporting  # exports the fmi2 functions, as inspect_fmu checks

    token = f"{{{guid}}}".encode() if guid else b""
    return elf_exporting(tail=token + b"\x00")


def make_fmu(path: Path, *, md: bytes | None = None, binary: bytes | None = binary_with(GUID),
             extra=(), binary_name="binaries/linux64/Crafted.so") -> Path:
    """A small FMU archive: model description, one binary, and ``extra`` (ZipInfo or name, bytes) members."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # zipfile warns about a duplicate name: that is the point
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", model_description() if md is None else md)
            if binary is not None:
                archive.writestr(binary_name, binary)
            for name, data in extra:
                archive.writestr(name, data)
    return path


def _symlink(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


# ---- item 3: validate writes only inside its own temporary folder --------------------------------

@pytest.mark.parametrize("kind", ["relative", "absolute"])
def test_validate_never_writes_where_model_name_points(tmp_path, monkeypatch, capsys, kind):
    """modelName '../../x' (relative to validate's temporary folder) or an absolute path: the binary
    member that name selects is read into a fixed file name; nothing outside the temp folder appears."""
    temp_root = tmp_path / "temp" / "nested"
    temp_root.mkdir(parents=True)
    monkeypatch.setattr(tempfile, "tempdir", str(temp_root))
    (tmp_path / "abs").mkdir()
    model = "../../x" if kind == "relative" else str(tmp_path / "abs" / "x")
    fmu = make_fmu(tmp_path / "crafted.fmu", md=model_description(model=model),
                   extra=[(f"binaries/linux64/{model}.so", b"\x7fELF payload")])
    before = _tree(tmp_path)
    code = main(["validate", str(fmu)])
    assert code == 1
    assert _tree(tmp_path) == before  # no x.so next to the temp folder, in abs/, nor anywhere else
    assert not (tmp_path / "temp" / "x.so").exists() and not (tmp_path / "abs" / "x.so").exists()
    assert str(fmu) in capsys.readouterr().out


# ---- item 5: validate flags everything run refuses ------------------------------------------------

REFUSED = [
    ("zip_slip", dict(extra=[("resources/../../escaped.txt", b"pwned")]),
     r"member 'resources/\.\./\.\./escaped\.txt' contains '\.\.'"),
    ("absolute_member", dict(extra=[("/tmp/eyecosim-absolute.txt", b"pwned")]),
     r"member '/tmp/eyecosim-absolute\.txt' is an absolute path"),
    ("backslash_member", dict(extra=[("resources\\..\\x.txt", b"pwned")]), r"contains a backslash"),
    ("symlink_member", dict(extra=[(_symlink("resources/link"), b"/etc/passwd")]),
     r"member 'resources/link' is a symbolic link"),
    ("two_model_descriptions", dict(extra=[("modelDescription.xml", model_description(model="Other"))]),
     r"member 'modelDescription\.xml' occurs 2 times"),
    ("same_file_twice", dict(extra=[("resources/a.txt", b"1"), ("resources/./a.txt", b"2")]),
     r"member 'resources/a\.txt' occurs 2 times"),
    ("guid_mismatch", dict(binary=binary_with(OTHER_GUID)),
     rf"GUID mismatch: modelDescription\.xml declares '\{{{GUID}\}}' but the binary "
     rf"'binaries/linux64/Crafted\.so' holds {OTHER_GUID}"),
    ("model_exchange_only", dict(md=model_description(interface="ModelExchange")),
     r"model exchange only; expected a CoSimulation interface"),
    ("fmi3", dict(md=model_description(version="3.0")), r"FMI version 3\.0; expected 2\.0"),
    ("path_as_model_identifier", dict(md=model_description().replace(b'modelIdentifier="Crafted"',
                                                                    b'modelIdentifier="/tmp/evil"'),
                                      binary_name="binaries/linux64//tmp/evil.so"),
     r"modelIdentifier '/tmp/evil' is not a C identifier"),
    ("no_binary", dict(binary=None), r"no binary for this platform: expected 'binaries/linux64/Crafted\.so'"),
    ("untyped_variable", dict(md=model_description(typed="")), r"variable 'y' has no type element"),
    ("bad_start", dict(md=model_description(typed='<Real start="fast" unit="rad"/>')),
     r"variable 'y': could not convert string to float: 'fast'"),
]


@pytest.mark.parametrize("case, kwargs, message", REFUSED, ids=[row[0] for row in REFUSED])
def test_validate_flags_what_run_refuses(tmp_path, capsys, case, kwargs, message):
    fmu = make_fmu(tmp_path / f"{case}.fmu", **kwargs)
    with pytest.raises(FmuFileError, match=message) as refused:
        read_fmu_info(fmu)  # what `run` calls before anything is extracted
    assert f"FMU '{fmu}'" in str(refused.value)
    assert any(re.search(message, finding) for finding in validate_findings(fmu)), validate_findings(fmu)
    assert main(["validate", str(fmu)]) == 1
    assert re.search(message, capsys.readouterr().out)


def test_the_guid_compiled_into_the_binary_may_match(tmp_path):
    """Controls of the GUID check: the same GUID, or a binary that holds none, is no finding."""
    for name, binary in (("same", binary_with(GUID.upper())), ("none", binary_with(None))):
        report = inspect_fmu(make_fmu(tmp_path / f"{name}.fmu", binary=binary))
        assert report.findings == () and report.model_identifier == "Crafted", (name, report.findings)


_BILLION_LAUGHS = b"""<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol">""" + b"".join(
    f'<!ENTITY lol{i} "{("&lol%s;" % (i - 1 if i > 1 else "")) * 10}">'.encode() for i in range(1, 10)
) + b"""]>
<fmiModelDescription fmiVersion="2.0" modelName="&lol9;" guid="x"/>
"""
_EXTERNAL_ENTITY = b"""<?xml version="1.0"?>
<!DOCTYPE m [<!ENTITY secret SYSTEM "file:///etc/passwd">]>
<fmiModelDescription fmiVersion="2.0" modelName="&secret;" guid="x"/>
"""

UNREADABLE = [
    ("not_a_zip", lambda p: p.write_bytes(b"this is not an FMU\n"), r"not a zip archive"),
    ("truncated_zip", lambda p: p.write_bytes(make_fmu(p.with_suffix(".full")).read_bytes()[:-30]),
     r"not a zip archive|damaged"),
    ("ill_formed_xml", lambda p: make_fmu(p, md=b"<fmiModelDescription fmiVersion='2.0'><oops></fmiModelDescription>"),
     r"modelDescription\.xml is not well-formed XML \(mismatched tag: line 1"),
    ("billion_laughs", lambda p: make_fmu(p, md=_BILLION_LAUGHS),
     r"modelDescription\.xml has a DOCTYPE declaration \(DTDs and entities are refused\)"),
    ("external_entity", lambda p: make_fmu(p, md=_EXTERNAL_ENTITY), r"has a DOCTYPE declaration"),
    ("no_model_description", lambda p: _drop_md(p),
     r"no modelDescription\.xml at the top of the archive"),
]


def _drop_md(path: Path) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("resources/readme.txt", "no model description")
    return path


def test_unreadable_fmus_are_one_line_each_and_validate_goes_on(tmp_path, capsys):
    paths = []
    for case, make, _message in UNREADABLE:
        make(tmp_path / f"{case}.fmu")
        paths.append(tmp_path / f"{case}.fmu")
    good = make_fmu(tmp_path / "crafted_ok.fmu", binary=binary_with(None))
    started = time.perf_counter()
    code = main(["validate", *map(str, paths), str(good)])
    elapsed = time.perf_counter() - started
    assert code == 1
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    for (case, _make, message), path in zip(UNREADABLE, paths, strict=False):
        mine = [i for i, line in enumerate(lines) if line.startswith(f"{path}: ")]
        assert len(mine) == 1 and re.search(message, lines[mine[0]]), (case, lines)
        assert not lines[mine[0] + 1].startswith("  - ")  # one line: no list of problems follows
    assert any(line.startswith(f"{good}: ") for line in lines)  # checked after all the bad ones
    assert "Traceback" not in captured.out + captured.err
    assert f"{len(paths) + 1} of {len(paths) + 1} FMU(s) failed validation" in captured.err
    assert elapsed < 60  # generous: an expanded entity bomb would take far longer (and gigabytes)


@pytest.mark.parametrize("case, make, message", UNREADABLE, ids=[row[0] for row in UNREADABLE])
def test_run_refuses_unreadable_fmus_with_the_same_reason(tmp_path, case, make, message):
    path = tmp_path / f"{case}.fmu"
    make(path)
    with pytest.raises(FmuFileError, match=message):
        read_fmu_info(path)


# ---- item 5: the size limit -----------------------------------------------------------------------

def _zip_bomb(path: Path, expanded_mib: int) -> Path:
    """A valid FMU plus one member of ``expanded_mib`` MiB of zeros, deflated (~1 KB per MiB).

    The deflate stream is one full-flushed block repeated (identical bytes, as the compressor's
    state is reset by each Z_FULL_FLUSH), so the archive is made in milliseconds, not by compressing.
    """
    compressor = zlib.compressobj(9, zlib.DEFLATED, -15)
    mib = bytes(1 << 20)
    block = compressor.compress(mib) + compressor.flush(zlib.Z_FULL_FLUSH)
    stream = block * expanded_mib + compressor.flush(zlib.Z_FINISH)
    crc = 0
    for _ in range(expanded_mib):
        crc = zlib.crc32(mib, crc)
    size = expanded_mib << 20
    make_fmu(path, binary=binary_with(None))
    with zipfile.ZipFile(path, "a") as archive:  # append the member by hand: header, raw data, directory
        offset = archive.start_dir
        info = zipfile.ZipInfo("resources/padding.bin")
        info.compress_type, info.CRC, info.compress_size, info.file_size = zipfile.ZIP_DEFLATED, crc, len(stream), size
        info.header_offset = offset
        archive.fp.seek(offset)
        archive.fp.write(info.FileHeader(zip64=False) + stream)
        archive.start_dir = archive.fp.tell()
        archive.filelist.append(info)
        archive.NameToInfo[info.filename] = info
        archive._didModify = True
    return path


@pytest.fixture(scope="module")
def bomb(tmp_path_factory) -> Path:
    path = _zip_bomb(tmp_path_factory.mktemp("bomb") / "bomb.fmu", 500)
    with zipfile.ZipFile(path) as archive:  # a zip reader sees a 500 MiB member
        assert archive.getinfo("resources/padding.bin").file_size == 500 << 20
    return path


def test_a_small_archive_expanding_to_500_mib_is_refused_by_run_and_validate(bomb, tmp_path, monkeypatch, capsys):
    assert bomb.stat().st_size < 750_000
    monkeypatch.delenv("EYECOSIM_FMU_MAX_BYTES", raising=False)
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(tmp_path / "cache"))
    expected = rf"members expand to (\d+) bytes, over the limit of {DEFAULT_MAX_FMU_BYTES} bytes"
    with pytest.raises(FmuFileError, match=expected) as refused:
        extract_fmu(bomb)
    assert int(re.search(expected, str(refused.value)).group(1)) >= 500 << 20
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())
    assert main(["validate", str(bomb)]) == 1
    assert "over the limit" in capsys.readouterr().out


def test_the_size_limit_is_an_option(tmp_path, monkeypatch, capsys):
    fmu = _zip_bomb(tmp_path / "small_bomb.fmu", 3)
    monkeypatch.delenv("EYECOSIM_FMU_MAX_BYTES", raising=False)
    assert inspect_fmu(fmu).findings == ()  # 3 MiB is within the default
    assert main(["validate", "--max-fmu-bytes", "2M", str(fmu)]) == 1
    assert f"over the limit of {2 << 20} bytes" in capsys.readouterr().out
    monkeypatch.setenv("EYECOSIM_FMU_MAX_BYTES", "2MiB")
    with pytest.raises(FmuFileError, match=rf"over the limit of {2 << 20} bytes \(set EYECOSIM_FMU_MAX_BYTES"):
        read_fmu_info(fmu)
    monkeypatch.setenv("EYECOSIM_FMU_MAX_BYTES", "lots")
    with pytest.raises(FmuFileError, match=r"environment variable EYECOSIM_FMU_MAX_BYTES: 'lots' is not a positive size"):
        read_fmu_info(fmu)
    assert main(["validate", "--max-fmu-bytes", "0", str(fmu)]) == 2
    assert "--max-fmu-bytes: '0' is not a positive size" in capsys.readouterr().err


@pytest.mark.parametrize("text, expected", [("750000", 750000), ("300M", 300 << 20), ("1G", 1 << 30),
                                            ("64KiB", 64 << 10), (" 2 MB ", 2 << 20), ("10B", 10)])
def test_byte_sizes(text, expected):
    assert parse_byte_size(text, "x") == expected


@pytest.mark.parametrize("text", ["", "-1", "0", "1.5G", "1T", "many"])
def test_bad_byte_sizes_name_the_option(text):
    with pytest.raises(ValueError, match=r"^--flag: .* is not a positive size"):
        parse_byte_size(text, "--flag")


def test_extraction_counts_bytes_whatever_the_headers_claim(tmp_path, monkeypatch):
    """Extraction stops at the limit even if check and extraction disagreed on the sizes."""
    fmu = make_fmu(tmp_path / "padded.fmu", binary=binary_with(None), extra=[("resources/pad.bin", bytes(4096))])
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(fmu_files, "_extracted", {})
    monkeypatch.setattr(fmu_files, "_max_bytes", lambda: 2048)  # as if the headers had claimed less
    monkeypatch.setattr(fmu_files, "read_fmu_info", lambda p: fmu_files.FmuInfo(str(p), "0" * 64, "m", "g", "Crafted", ()))
    with pytest.raises(FmuFileError, match=r"members expand past the limit of 2048 bytes"):
        extract_fmu(fmu)
    assert [p.name for p in (tmp_path / "cache").iterdir()] == []  # the staging folder is gone


# ---- item 4: the extraction cache -----------------------------------------------------------------

@pytest.fixture
def plain_fmu(tmp_path) -> Path:
    return make_fmu(tmp_path / "plain.fmu", binary=binary_with(None),
                    extra=[("resources/data/table.txt", b"1 2 3\n"), ("documentation/index.html", b"<p/>")])


@pytest.fixture
def fresh(monkeypatch):
    monkeypatch.setattr(fmu_files, "_extracted", {})  # every extract_fmu call acts as a new process


def test_the_default_cache_is_in_the_users_cache_folder(tmp_path, monkeypatch):
    monkeypatch.delenv("EYECOSIM_FMU_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert fmu_files.cache_root() == tmp_path / "xdg" / "eyecosim" / "fmu"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/is/ignored")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert fmu_files.cache_root() == tmp_path / "home" / ".cache" / "eyecosim" / "fmu"


@pytest.mark.parametrize("umask", [0o000, 0o022, 0o077])
def test_the_cache_folder_is_created_0700(tmp_path, monkeypatch, plain_fmu, fresh, umask):
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(tmp_path / "new" / "cache"))
    old = os.umask(umask)
    try:
        _info, folder = extract_fmu(plain_fmu)
    finally:
        os.umask(old)
    for created in (tmp_path / "new", tmp_path / "new" / "cache"):  # missing parents too (XDG)
        st = created.stat()
        assert stat.S_IMODE(st.st_mode) == 0o700 and st.st_uid == os.getuid()
    extracted = Path(folder) / "resources" / "data" / "table.txt"
    assert extracted.read_bytes() == b"1 2 3\n"
    if not umask & 0o600:  # files we write honour the umask
        assert stat.S_IMODE(extracted.stat().st_mode) == 0o666 & ~umask


def _owned_by_another_user(folder: Path) -> None:
    folder.mkdir(parents=True, mode=0o700)
    os.chown(folder, 12345, 12345)


def _world_writable(folder: Path) -> None:
    folder.mkdir(parents=True)
    folder.chmod(0o777)


def _group_writable(folder: Path) -> None:
    folder.mkdir(parents=True)
    folder.chmod(0o770)


def _symlink_to_ours(folder: Path) -> None:
    real = folder.parent / "elsewhere"
    real.mkdir(parents=True, mode=0o700)
    folder.symlink_to(real)


def _a_file(folder: Path) -> None:
    folder.parent.mkdir(parents=True)
    folder.write_text("not a folder")


def _in_a_world_writable_folder(folder: Path) -> None:
    folder.parent.mkdir(parents=True)
    folder.parent.chmod(0o777)  # no sticky bit: anyone could rename our folder and put theirs in place


UNTRUSTED = [
    ("other_owner", _owned_by_another_user, r"is owned by uid 12345, not by you"),
    ("mode_0777", _world_writable, r"is writable by group or others \(mode 0777; expected 0700\)"),
    ("mode_0770", _group_writable, r"is writable by group or others \(mode 0770"),
    ("symlink", _symlink_to_ours, r"is a symbolic link"),
    ("a_file", _a_file, r"is not a folder"),
    ("world_writable_parent", _in_a_world_writable_folder, r"lies in '.*', writable by everyone without the sticky bit"),
]


@pytest.mark.skipif(os.getuid() != 0, reason="chown to another uid needs root (the test machine runs as root)")
@pytest.mark.parametrize("case, prepare, message", UNTRUSTED, ids=[row[0] for row in UNTRUSTED])
def test_an_untrusted_cache_folder_is_refused(tmp_path, monkeypatch, plain_fmu, fresh, case, prepare, message):
    cache = tmp_path / "shared" / "cache"
    prepare(cache)
    before = _tree(tmp_path / "shared")
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(cache))
    with pytest.raises(FmuCacheError, match=rf"^FMU cache folder '{re.escape(str(cache))}' {message}.*EYECOSIM_FMU_CACHE"):
        extract_fmu(plain_fmu)
    assert _tree(tmp_path / "shared") == before  # nothing extracted into it


def _change_binary(folder: Path) -> None:
    (folder / "binaries" / "linux64" / "Crafted.so").write_bytes(b"\x7fELF evil code")


def _add_file(folder: Path) -> None:
    (folder / "binaries" / "linux64" / "libextra.so").write_bytes(b"\x7fELF preloaded")


def _remove_file(folder: Path) -> None:
    (folder / "resources" / "data" / "table.txt").unlink()


def _link_file(folder: Path) -> None:
    table = folder / "resources" / "data" / "table.txt"
    table.unlink()
    table.symlink_to("/etc/hostname")


def _forge_content(folder: Path) -> None:
    (folder.parent / "content.json").write_text("{}")


TAMPERED = [
    ("changed_binary", _change_binary, r"'binaries/linux64/Crafted\.so' differs from the extracted file's SHA-256"),
    ("added_file", _add_file, r"files added or removed: binaries/linux64/libextra\.so"),
    ("removed_file", _remove_file, r"files added or removed: resources/data/table\.txt"),
    ("symlinked_file", _link_file, r"'resources/data/table\.txt' is a symbolic link"),
    ("forged_content_file", _forge_content, r"content\.json is unreadable"),
]


@pytest.mark.parametrize("case, tamper, message", TAMPERED, ids=[row[0] for row in TAMPERED])
def test_a_tampered_cached_copy_is_detected_and_extracted_again(tmp_path, monkeypatch, plain_fmu, fresh,
                                                                case, tamper, message):
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(tmp_path / "cache"))
    _info, folder = extract_fmu(plain_fmu)
    originals = {p.relative_to(folder): p.read_bytes() for p in Path(folder).rglob("*") if p.is_file()}
    tamper(Path(folder))
    monkeypatch.setattr(fmu_files, "_extracted", {})
    with pytest.warns(FmuCacheWarning, match=rf"was changed \({message}\); discarded and extracted again"):
        _info, again = extract_fmu(plain_fmu)
    assert again == folder
    now = {p.relative_to(folder): p.read_bytes() for p in Path(folder).rglob("*") if p.is_file() or p.is_symlink()}
    assert now == originals
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == [_info.sha256]  # no trash left over


def test_a_cache_entry_that_stays_wrong_is_refused(tmp_path, monkeypatch, plain_fmu, fresh):
    """If the copy differs right after our own extraction (someone rewrites it as we go) it is refused."""
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(tmp_path / "cache"))
    real_extract = fmu_files._extract_entry

    def extract_then_tamper(info, root, entry):
        real_extract(info, root, entry)
        _change_binary(entry / "fmu")

    monkeypatch.setattr(fmu_files, "_extract_entry", extract_then_tamper)
    with pytest.raises(FmuCacheError, match=r"holds an entry for '.*plain\.fmu' that differs from the archive "
                                            r"\('binaries/linux64/Crafted\.so' differs"):
        extract_fmu(plain_fmu)


def test_the_content_file_is_not_an_archive_member(tmp_path, monkeypatch, fresh):
    """An archive member named like our hash file cannot overwrite it: members go into fmu/."""
    fmu = make_fmu(tmp_path / "sneaky.fmu", binary=binary_with(None), extra=[("content.json", b'{"files": {}}')])
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(tmp_path / "cache"))
    info, folder = extract_fmu(fmu)
    assert (Path(folder) / "content.json").read_bytes() == b'{"files": {}}'
    assert fmu_files._content_problem(Path(folder).parent, info.sha256) is None


def test_nothing_of_a_zip_slip_archive_reaches_the_disk(tmp_path, monkeypatch, fresh):
    fmu = make_fmu(tmp_path / "slip.fmu", extra=[("../../../slipped.txt", b"pwned")])
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(tmp_path / "a" / "b" / "cache"))
    with pytest.raises(FmuFileError, match=r"contains '\.\.'"):
        extract_fmu(fmu)
    assert not list(tmp_path.rglob("slipped.txt"))


# ---- the GUID check on a real compiled binary -------------------------------------------------------

@pytest.fixture(scope="module")
def native_saturation(tmp_path_factory) -> Path:
    """The native C Saturation.fmu, whose fmi2Instantiate checks the GUID compiled in as EC_GUID."""
    from controller_fmu.fmu_build import build_native_saturation_fmu, build_saturation_fmu
    from fmibuild.native import c_compiler

    if c_compiler() is None:
        pytest.skip("no C compiler")
    python_flavour = build_saturation_fmu(tmp_path_factory.mktemp("python-flavour"))
    return build_native_saturation_fmu(python_flavour, tmp_path_factory.mktemp("native"))


@pytest.mark.slow
def test_a_native_fmu_whose_model_description_has_another_guid_is_refused(native_saturation, tmp_path, capsys):
    with zipfile.ZipFile(native_saturation) as archive:
        md = archive.read("modelDescription.xml")
    guid = re.search(rb'guid="([^"]+)"', md).group(1).decode()
    assert main(["validate", str(native_saturation)]) == 0  # the native flavour meets its own rules
    assert inspect_fmu(native_saturation).findings == ()
    edited = tmp_path / "Saturation.fmu"
    with zipfile.ZipFile(native_saturation) as src, zipfile.ZipFile(edited, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            data = src.read(info)
            dst.writestr(info.filename, data.replace(guid.encode(), OTHER_GUID.encode())
                         if info.filename == "modelDescription.xml" else data)
    message = rf"GUID mismatch: modelDescription\.xml declares '{OTHER_GUID}' but the binary '.*Saturation\.so' holds {guid}"
    with pytest.raises(FmuFileError, match=message):
        read_fmu_info(edited)
    capsys.readouterr()
    assert main(["validate", str(edited)]) == 1
    assert re.search(message, capsys.readouterr().out)


# ---- the other caches of ours: shipped FMUs (Dask workers), SSP extraction, Reference.fmu -----------

def test_a_shipped_fmu_goes_to_the_private_cache_and_a_changed_copy_is_rewritten(tmp_path, monkeypatch):
    import hashlib

    from orchestrator.sweep.dask_executor import shipped_fmu_path

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    data = b"PK fmu bytes"
    digest = hashlib.sha256(data).hexdigest()
    path = shipped_fmu_path(digest, "X.fmu", data)
    assert path == tmp_path / "xdg" / "eyecosim" / "shipped-fmus" / digest / "X.fmu"
    assert stat.S_IMODE(path.parent.parent.stat().st_mode) == 0o700
    path.write_bytes(b"someone else's code")
    assert shipped_fmu_path(digest, "X.fmu", data).read_bytes() == data
    (tmp_path / "xdg" / "eyecosim" / "shipped-fmus").chmod(0o777)
    with pytest.raises(FmuCacheError, match=r"shipped-FMU folder '.*shipped-fmus' is writable by group or others"):
        shipped_fmu_path(digest, "X.fmu", data)


def test_ssp_extraction_and_reference_fmu_use_private_folders(tmp_path, monkeypatch):
    from fmibuild import build as fmibuild_build
    from orchestrator.interop import ssp_load as ssp
    from orchestrator.reference_fmu import build as reference_build

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    archive = tmp_path / "a.ssp"
    archive.write_bytes(b"any bytes")
    folder = ssp._extract_dir(archive, None)
    assert folder.parent == tmp_path / "xdg" / "eyecosim" / "ssp"
    assert stat.S_IMODE(folder.parent.stat().st_mode) == 0o700
    built = []
    monkeypatch.setattr(fmibuild_build, "build_fmu", lambda source, out_dir: built.append(Path(out_dir)) or Path(out_dir))
    reference_build.build_reference_fmu()
    assert built[0].parent == tmp_path / "xdg" / "eyecosim" / "reference-fmu"
    (tmp_path / "xdg" / "eyecosim" / "ssp").chmod(0o757)
    with pytest.raises(FmuCacheError, match=r"SSP extraction folder .* is writable by group or others \(mode 0757"):
        ssp._extract_dir(archive, None)


@pytest.mark.slow
def test_run_and_sweep_take_the_size_limit_as_a_flag(tmp_path, monkeypatch, capsys):
    from toy_fmus import build_toy_controller, build_toy_robot, toy_loop_scenario

    build_toy_robot(tmp_path, "Lim")
    build_toy_controller(tmp_path, "Lim")
    scenario = tmp_path / "toy.toml"
    scenario.write_text(toy_loop_scenario("Lim", stop_time=0.02, step_size=0.01, gains=[1.0]))
    # main sets the variable (for worker processes); set it here first so that monkeypatch removes it after
    monkeypatch.setenv("EYECOSIM_FMU_MAX_BYTES", str(DEFAULT_MAX_FMU_BYTES))
    monkeypatch.setenv("EYECOSIM_FMU_CACHE", str(tmp_path / "cache"))
    for command in ("run", "sweep"):
        code = main([command, str(scenario), "--out", str(tmp_path / "out"), "--no-plots", "--max-fmu-bytes", "64K"])
        assert code == 2
        assert "over the limit of 65536 bytes" in capsys.readouterr().err  # toy FMUs expand to ~0.8 MB
        assert not (tmp_path / "out").exists()
    with pytest.raises(SystemExit) as usage:
        main(["run", str(scenario), "--out", str(tmp_path / "out"), "--max-fmu-bytes", "huge"])
    assert usage.value.code == 2 and "--max-fmu-bytes: 'huge' is not a positive size" in capsys.readouterr().err
    monkeypatch.setenv("EYECOSIM_FMU_MAX_BYTES", str(DEFAULT_MAX_FMU_BYTES))
    assert main(["run", str(scenario), "--out", str(tmp_path / "out"), "--no-plots"]) == 0  # the default limit


_SSD = """<?xml version="1.0" encoding="UTF-8"?>{doctype}
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="s">
  <ssd:System name="s"><ssd:Elements>
    <ssd:Component name="plant" source="resources/Big.fmu" type="application/x-fmu-sharedlibrary"/>
  </ssd:Elements></ssd:System>
</ssd:SystemStructureDescription>
"""


def test_an_ssp_with_a_dtd_or_an_oversized_fmu_is_refused(tmp_path, monkeypatch):
    from orchestrator.interop.ssp import SspError
    from orchestrator.interop.ssp_load import load_ssp

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    bomb = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(bomb, "w") as archive:
        archive.writestr("SystemStructure.ssd", _SSD.format(doctype='\n<!DOCTYPE x [<!ENTITY a "aaaa">]>'))
    with pytest.raises(SspError, match=r"bomb\.ssp:SystemStructure\.ssd: has a DOCTYPE declaration"):
        load_ssp(bomb)
    big = tmp_path / "big.ssp"
    with zipfile.ZipFile(big, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", _SSD.format(doctype=""))
        archive.writestr("resources/Big.fmu", bytes(64 << 10))
    monkeypatch.setenv("EYECOSIM_FMU_MAX_BYTES", "32K")
    with pytest.raises(SspError, match=rf"its FMU 'resources/Big\.fmu' expands to {64 << 10} bytes, over the limit of {32 << 10}"):
        load_ssp(big)
    assert not list((tmp_path / "xdg").rglob("Big.fmu"))  # nothing written


def test_an_ssp_whose_fmu_has_a_dtd_is_refused_before_fmpy_reads_it(tmp_path, monkeypatch):
    from orchestrator.interop.ssp import SspError
    from orchestrator.interop.ssp_load import load_ssp

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    inner = make_fmu(tmp_path / "Big.fmu", md=_BILLION_LAUGHS)
    path = tmp_path / "laughs.ssp"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("SystemStructure.ssd", _SSD.format(doctype=""))
        archive.write(inner, "resources/Big.fmu")
    with pytest.raises(SspError, match=r"<ssd:Component> 'plant': FMU '.*Big\.fmu': modelDescription\.xml has a DOCTYPE declaration"):
        load_ssp(path)
