"""The shipped sources rebuild anywhere with the shipped numbers, and a missing platform is said.

* Every shipped .c carries the FP_CONTRACT pragmas, and they work: compiled with the flags that
  contract a*b+c into an FMA (x86-64 -mfma -ffp-contract=fast; the glue also aarch64 GNU mode), no FMA
  instruction is left -- while the same files without the pragmas do get FMAs (so the check sees).
* FMPy's build_platform_binary, with docs/interop.md's recipe, gives a binary that needs libm,
  exports only fmi2*, loads in our plain C host under `env -i` and gives the shipped binary's
  numbers bit for bit; linked without -lm (the recipe before) the host cannot load it.
* `eyecosim build` without a platform's cross compiler says so, and builds the rest.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import shutil
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from platform_hosts import Hosts, Script, skip_or_fail
from test_platforms import NAMES, Fmu, _open_loop

from fmibuild.native import binfmt
from fmibuild.native.build import FP_CONTRACT_PRAGMAS
from fmibuild.native.platforms import PLATFORMS, platform_compiler

FMA = {"x86_64": re.compile(r"\bvf(n?)m(add|sub)"), "aarch64": re.compile(r"\bf(n?)m(add|sub)\b")}
CONTRACTING = {"x86_64": ["-std=gnu99", "-O2", "-mfma", "-ffp-contract=fast"],
               "aarch64": ["-std=gnu99", "-O2", "-ffp-contract=fast"]}


@pytest.fixture(scope="module")
def shipped_sources(tmp_path_factory) -> dict[str, Path]:
    """Each shipped FMU's sources/ folder, extracted (fmus/, as `eyecosim build` writes it)."""
    from fmibuild.paths import fmu_dir

    missing = [n for n in NAMES if not (fmu_dir() / f"{n}.fmu").is_file()]
    if missing:
        skip_or_fail(f"{', '.join(missing)} not in {fmu_dir()} (run `eyecosim build`)")
    root = tmp_path_factory.mktemp("sources")
    for name in NAMES:
        with zipfile.ZipFile(fmu_dir() / f"{name}.fmu") as archive:
            archive.extractall(root / name, [m for m in archive.namelist() if m.startswith("sources/")])
    return {name: root / name / "sources" for name in NAMES}


def test_every_shipped_c_file_carries_the_fp_contract_pragmas(shipped_sources):
    for name, sources in shipped_sources.items():
        c_files = sorted(sources.glob("*.c"))
        assert c_files, name
        for path in c_files:
            text = path.read_text()
            assert "#pragma STDC FP_CONTRACT OFF" in text and '#pragma GCC optimize("fp-contract=off")' in text, \
                f"{name}: sources/{path.name}"


def _fma_count(compiler: str, arch: str, source: Path, include: Path) -> int:
    done = subprocess.run([compiler, *CONTRACTING[arch], "-w", "-I", str(include), "-S", "-o", "-", str(source)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return len(FMA[arch].findall(done.stdout))


def test_the_pragmas_keep_fma_out_under_contracting_flags(shipped_sources, tmp_path):
    """Every distinct shipped .c, compiled to assembly with contracting flags (x86-64 -mfma
    -ffp-contract=fast; the glue also for aarch64 in GNU mode): 0 FMA instructions; the same files
    with our pragma block removed: FMAs appear (the controllers' and glue's a*b+c)."""
    compilers = {"x86_64": platform_compiler(PLATFORMS[0]), "aarch64": platform_compiler(PLATFORMS[2])}
    if compilers["aarch64"] is None:
        skip_or_fail("no aarch64-linux-gnu-gcc (scripts/setup.sh installs gcc-aarch64-linux-gnu)")
    distinct: dict[str, Path] = {}
    for sources in shipped_sources.values():
        for path in sorted(sources.glob("*.c")):
            distinct.setdefault(hashlib.sha256(path.read_bytes()).hexdigest(), path)
    # every file with x86-64 -mfma; the glue (in every FMU) also with the aarch64 compiler in GNU mode
    jobs = [("x86_64", compilers["x86_64"], path) for path in distinct.values()]
    jobs += [("aarch64", compilers["aarch64"], path) for path in distinct.values() if path.name == "eyecosim_fmi.c"]
    with ThreadPoolExecutor(max_workers=4) as pool:  # compilers in parallel: the machine's cores
        counts = list(pool.map(lambda job: _fma_count(job[1], job[0], job[2], job[2].parent), jobs))
    for (arch, _, path), count in zip(jobs, counts, strict=True):
        assert count == 0, f"{arch}: {path.parent.parent.name}/{path.name} has {count} FMA instructions"
    without = 0
    for path in distinct.values():
        text = path.read_text()
        if not without and text.startswith(FP_CONTRACT_PRAGMAS):  # the control, until one file shows FMAs
            bare = tmp_path / path.name  # outside the shared sources folder; -I finds its headers
            bare.write_text(text[len(FP_CONTRACT_PRAGMAS):])
            without += _fma_count(compilers["x86_64"], "x86_64", bare, path.parent)
    assert without > 0


def _rebuild_with_fmpy(unzipped: Path, build_dir: Path) -> Path:
    """docs/interop.md's recipe: FMPy's build_platform_binary with -ffp-contract=off, hidden
    visibility and libm (FMPy's CMake links no libm of its own)."""
    from fmpy.build import build_platform_binary

    build_dir.mkdir()
    build_platform_binary(str(unzipped.resolve()), build_dir=str(build_dir.resolve()), cmake_options={
        "CMAKE_C_FLAGS:STRING": "-ffp-contract=off -fvisibility=hidden",
        "CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
    return unzipped / "binaries" / "linux64" / f"{unzipped.name}.so"


def test_fmpy_rebuild_links_libm_exports_fmi2_only_and_gives_the_shipped_numbers(tmp_path):
    """MuReduced rebuilt from sources/ by FMPy + CMake: DT_NEEDED libm, only fmi2* exported, and in
    our C host under `env -i` (RTLD_NOW: every symbol resolved at load) the shipped numbers."""
    from fmibuild.paths import fmu_dir

    if shutil.which("cmake") is None:
        skip_or_fail("no cmake (pip install cmake, or the Debian package cmake)")
    archive = fmu_dir() / "MuReduced.fmu"
    if not archive.is_file():
        skip_or_fail(f"no {archive} (run `eyecosim build`)")
    fmu = Fmu(archive, tmp_path / "MuReduced")
    shipped = tmp_path / "shipped.so"
    shutil.move(fmu.library("linux64"), shipped)
    rebuilt = tmp_path / "rebuilt.so"
    shutil.move(_rebuild_with_fmpy(fmu.folder, tmp_path / "build"), rebuilt)
    info = binfmt.read_elf(rebuilt.read_bytes())
    assert "libm.so.6" in info.imports and info.exports and all(e.startswith("fmi2") for e in info.exports)

    hosts = Hosts(tmp_path / "host")
    outputs = {}
    for label, library in (("shipped", shipped), ("rebuilt", rebuilt)):
        shutil.copy(library, fmu.library("linux64"))
        script = Script("linux64")
        _open_loop(script, fmu, 300)
        done = subprocess.run(["env", "-i", *hosts.command("linux64")], input=script.text(), capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        outputs[label] = done.stdout
    assert outputs["rebuilt"] == outputs["shipped"] and outputs["shipped"].count("\n") > 300

    # the recipe before (no -lm): the binary cannot be loaded by a C host (undefined libm symbols)
    no_libm = tmp_path / "no_libm.so"
    sources = fmu.folder / "sources"
    c_files = [str(sources / f) for f in sorted(os.listdir(sources)) if f.endswith(".c")]
    subprocess.run([platform_compiler(PLATFORMS[0]), "-shared", "-fPIC", "-ffp-contract=off", "-I", str(sources),
                    "-o", str(no_libm), *c_files], check=True, capture_output=True, timeout=300)
    shutil.copy(no_libm, fmu.library("linux64"))
    done = subprocess.run(["env", "-i", *hosts.command("linux64")], input=script.text(), capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 2 and "undefined symbol" in done.stderr


def test_a_missing_cross_compiler_is_named_and_the_rest_is_built(tmp_path, capsys, monkeypatch):
    import fmibuild.native.platforms as platforms
    from orchestrator.cli.main import main

    patched = tuple(dataclasses.replace(p, compilers=("no-such-x86_64-w64-mingw32-gcc",)) if p.name == "win64"
                    else p for p in platforms.PLATFORMS)
    monkeypatch.setattr(platforms, "PLATFORMS", patched)
    out = tmp_path / "fmus"
    assert main(["build", "--out", str(out), "--only", "Saturation"]) == 0
    error = capsys.readouterr().out
    assert ("the native FMUs get no win64 binary: no no-such-x86_64-w64-mingw32-gcc on PATH; the Debian package "
            "gcc-mingw-w64-x86-64 installs it") in error
    with zipfile.ZipFile(out / "Saturation.fmu") as archive:
        binaries = sorted(n for n in archive.namelist() if n.startswith("binaries/"))
    expected = ["binaries/linux64/Saturation.so"]
    if platform_compiler(PLATFORMS[2]) is not None:
        expected.insert(0, "binaries/aarch64-linux/Saturation.so")
    assert binaries == expected


def test_an_unknown_platform_name_is_refused_naming_the_variable(monkeypatch):
    from fmibuild.errors import FmuBuildError
    from fmibuild.native.platforms import PLATFORMS_ENV, wanted_platforms

    monkeypatch.setenv(PLATFORMS_ENV, "linux64,win32")
    with pytest.raises(FmuBuildError, match=rf"{PLATFORMS_ENV}: unknown platform\(s\) win32"):
        wanted_platforms()


@pytest.mark.parametrize("reader", ["elf", "pe"])
def test_the_binary_readers_refuse_damaged_files_cleanly(reader, shipped_sources):
    """Every truncation and a few byte flips of a real binary: a BinaryFormatError or a result,
    never another exception."""
    from fmibuild.paths import fmu_dir

    member = "binaries/linux64/Saturation.so" if reader == "elf" else "binaries/win64/Saturation.dll"
    with zipfile.ZipFile(fmu_dir() / "Saturation.fmu") as archive:
        data = archive.read(member)
    read = binfmt.read_elf if reader == "elf" else binfmt.read_pe
    assert read(data).exports
    for cut in range(0, len(data), max(1, len(data) // 400)):
        try:
            read(data[:cut])
        except binfmt.BinaryFormatError:
            pass
    for position in range(0, 512, 3):
        damaged = bytearray(data)
        damaged[position] ^= 0xFF
        try:
            read(bytes(damaged))
        except binfmt.BinaryFormatError:
            pass


def test_the_build_description_validates_and_lists_the_sources_and_libm(shipped_sources):
    """sources/buildDescription.xml against FMI 3.0's schema (FMPy's copy): the model description's
    SourceFiles, each present, the include directory sources/ itself, and the library m."""
    from xml.etree import ElementTree

    from fmpy.model_description import read_build_description

    for name, sources in shipped_sources.items():
        description = sources / "buildDescription.xml"
        (configuration,) = read_build_description(str(description), validate=True)
        (file_set,) = configuration.sourceFileSets
        assert configuration.modelIdentifier == name and file_set.language == "C99"
        assert sorted(file_set.sourceFiles) == sorted(p.name for p in sources.glob("*.c"))
        assert file_set.includeDirectories == ["."]
        root = ElementTree.parse(description).getroot()
        assert [lib.get("name") for lib in root.iter("Library")] == ["m"]
        assert "-ffp-contract=off" in root.find(".//SourceFileSet").get("compilerOptions").split()
