"""The shipped native FMUs (fmus/, as `eyecosim build` writes them) on every platform they carry.

Each FMU has binaries/linux64, win64 and aarch64-linux; each binary is checked (format, machine,
imports, exports; the DLL's import table also read with objdump -p, an independent reader), and
run: our C host (tests/fmi_host.c), compiled for each platform, drives every FMU through its inputs
(a staircase on every input, then a NaN input, which must be refused) and five closed loops
(robot + Saturation + controller + a cone Reference, 0.3 s at 1 ms), one host process per platform
(win64 under wine, aarch64 under qemu-aarch64), every number printed as its 64 bits.

The same C, compiled with -ffp-contract=off (no FMA contraction on any target), does the same
IEEE-754 operations everywhere; only the libm differs. aarch64-linux uses glibc's, as linux64: its
outputs must equal linux64's bit for bit (and since aarch64 has fused multiply-add in every core, a
contraction to FMA anywhere would show there). win64 does not: MinGW-w64 links its own sin, cos and
pow statically (libmingwex: the x87 fsin/fcos and an x87 log2/exp2 pow, each within 1 ulp of the
exact value) and takes acos, exp, expm1 and log2 from msvcrt.dll (wine's, or Microsoft's on Windows);
glibc's are also within 1 ulp, so one call differs by at most 2 ulp. Hence on win64:

* what calls none of them -- Saturation -- is bit-identical;
* the rest is within a bound from that error model: the controllers call exp/expm1/log2 once, when
  they discretize (the matrix exponential of the ZOH, PID's filter decay exp(-h/tf)), the robot and
  Reference's sine and cone call sin/cos/acos/pow every step. Each step adds at most C = 16
  ulp-sized errors (a few such results, each <= 2 ulp, through O(1) sensitivities; a discretization
  error of 2 ulp in a stable filter's coefficients enters each output once per step at most), and a
  stable loop at worst accumulates them linearly, so after n steps
  |win64 - linux64| <= n * C * eps * max(1, |x|) (n = 200 and 300 here: 7e-13 and 1.1e-12 for O(1)
  values). Observed: 5.3e-15 (2026-12-24); PID's exp(-h/tf) differs by 1 ulp for the shipped gains,
  so its outputs differ in the last bit.

In CI (CI=true) a platform that cannot run is a failure, not a skip.
"""
from __future__ import annotations

import math
import subprocess
import zipfile
from pathlib import Path

import pytest
from platform_hosts import Hosts, Script, from_bits, skip_or_fail, unavailable

from fmibuild.native.platforms import PLATFORMS, binary_member, binary_problems

NAMES = ("DiamondRobot", "Hinf", "MuFull", "MuReduced", "MuPaper", "PID", "Saturation", "Reference")
CONTROLLERS = ("Hinf", "MuFull", "MuReduced", "MuPaper", "PID")
OTHER_PLATFORMS = ("win64", "aarch64-linux")
H = 1e-3


class Fmu:
    """One extracted shipped FMU: its GUID and variables (name -> (vr, causality))."""

    def __init__(self, archive: Path, folder: Path):
        from fmpy import read_model_description

        self.archive = archive
        self.folder = folder
        with zipfile.ZipFile(archive) as z:
            z.extractall(folder)
        md = read_model_description(str(folder))
        self.name = md.coSimulation.modelIdentifier
        self.guid = md.guid
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.inputs = [v.name for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]

    def library(self, platform_name: str) -> Path:
        platform = next(p for p in PLATFORMS if p.name == platform_name)
        return self.folder / binary_member(platform, self.name)


@pytest.fixture(scope="module")
def shipped(tmp_path_factory) -> dict[str, Fmu]:
    from fmibuild.paths import fmu_dir

    folder = fmu_dir()
    missing = [n for n in NAMES if not (folder / f"{n}.fmu").is_file()]
    if missing:
        skip_or_fail(f"{', '.join(missing)} not in {folder} (run `eyecosim build`)")
    root = tmp_path_factory.mktemp("shipped")
    return {n: Fmu(folder / f"{n}.fmu", root / n) for n in NAMES}


@pytest.fixture(scope="module")
def hosts(tmp_path_factory):
    hosts = Hosts(tmp_path_factory.mktemp("hosts"))
    yield hosts
    hosts.close()


def _staircase(k: int, j: int) -> float:
    """Input j at step k: steps of 0.02 rad every 40 steps, each input its own pattern."""
    return 0.02 * (j + 1) * (((k // 40) + j) % 5 - 2)


def _reference_signals() -> list[dict[str, object]]:
    """A cone and a sine as Reference.fmu's typed parameters."""
    from orchestrator.cosim.config import ReferenceConfig
    from orchestrator.reference_fmu.parameters import fmu_parameters

    cone = ReferenceConfig(("ctrl", "r1"), "cone", {"channel": "gamma", "half_angle_deg": 5.0, "period": 0.25})
    sine = ReferenceConfig(("ctrl", "r1"), "sine", {"amplitude": 0.1, "frequency_hz": 7.0, "phase_deg": 30.0})
    return [fmu_parameters(cone), fmu_parameters(sine)]


def _set_parameters(script: Script, slot: int, fmu: "Fmu", parameters: dict[str, object]) -> None:
    """Each of Reference.fmu's parameters by its variable's type."""
    for name, value in parameters.items():
        kind = fmu.types[name]
        if kind == "Integer":
            script.integer(slot, fmu.vr[name], int(value))
        elif kind == "Boolean":
            script.boolean(slot, fmu.vr[name], bool(value))
        elif kind == "String":
            script.string(slot, fmu.vr[name], str(value))
        else:
            script.real(slot, fmu.vr[name], float(value))


EPS = 2.0 ** -52
ULPS_PER_STEP = 16


def _open_loop(script: Script, fmu: Fmu, steps: int) -> None:
    """``fmu`` alone: inputs on a staircase, outputs after every step; then its first input NaN."""
    instances = [None] if fmu.name != "Reference" else [None, *_reference_signals()]
    for slot, signal in enumerate(instances):
        script.load(slot, fmu.guid, f"{fmu.name}{slot}", fmu.library(script.platform))
        if signal is not None:
            _set_parameters(script, slot, fmu, signal)
        script.init(slot)
        label = f"open {fmu.name} {steps}"
        script.get(slot, [fmu.vr[o] for o in fmu.outputs], label)
        for k in range(steps):
            for j, name in enumerate(fmu.inputs):
                script.real(slot, fmu.vr[name], _staircase(k, j))
            script.step(slot, k * H, H)
            script.get(slot, [fmu.vr[o] for o in fmu.outputs], label)
        if fmu.inputs:
            script.real(slot, fmu.vr[fmu.inputs[0]], math.nan)
            script.step(slot, steps * H, H)  # refused: "! fmi2DoStep <slot> 2" (fmi2Discard)
        script.free(slot)


def _closed_loop(script: Script, fmus: dict[str, Fmu], controller: str, steps: int) -> None:
    """Robot + controller + Saturation (active: +-0.02) + a cone reference on r1; r2 = 0.05."""
    robot, ctrl, sat, ref = fmus["DiamondRobot"], fmus[controller], fmus["Saturation"], fmus["Reference"]
    slots = {"robot": 0, "ctrl": 1, "sat": 2, "ref": 3}
    for key, fmu in (("robot", robot), ("ctrl", ctrl), ("sat", sat), ("ref", ref)):
        script.load(slots[key], fmu.guid, key, fmu.library(script.platform))
    _set_parameters(script, slots["ref"], ref, _reference_signals()[0])
    for limit in ("1", "2"):
        script.real(slots["sat"], sat.vr[f"lower{limit}"], -0.02)
        script.real(slots["sat"], sat.vr[f"upper{limit}"], 0.02)
    script.real(slots["ctrl"], ctrl.vr["r2"], 0.05)
    for key in slots:
        script.init(slots[key])
    for k in range(steps):
        script.copy(slots["ref"], ref.vr["r"], slots["ctrl"], ctrl.vr["r1"])
        for y in ("y1", "y2"):
            script.copy(slots["robot"], robot.vr[y], slots["ctrl"], ctrl.vr[y])
        script.step(slots["ctrl"], k * H, H)
        for i in ("1", "2"):
            script.copy(slots["ctrl"], ctrl.vr[f"u{i}"], slots["sat"], sat.vr[f"in{i}"])
        script.step(slots["sat"], k * H, H)
        for i in ("1", "2"):
            script.copy(slots["sat"], sat.vr[f"out{i}"], slots["robot"], robot.vr[f"u{i}"])
        script.step(slots["robot"], k * H, H)
        script.step(slots["ref"], k * H, H)
        script.get(slots["robot"], [robot.vr[o] for o in robot.outputs], f"loop {controller} {steps}")
        script.get(slots["ctrl"], [ctrl.vr["u1"], ctrl.vr["u2"]], f"loop {controller} {steps}")
    for slot in slots.values():
        script.free(slot)


def _script(platform_name: str, fmus: dict[str, Fmu]) -> Script:
    script = Script(platform_name)
    for name in NAMES:
        _open_loop(script, fmus[name], 200)
    for controller in CONTROLLERS:
        _closed_loop(script, fmus, controller, 300)
    return script


@pytest.fixture(scope="module")
def linux64_output(shipped, hosts) -> list[str]:
    return hosts.run("linux64", _script("linux64", shipped))


def _exact_on(platform_name: str, label: str) -> bool:
    """Whether the values of ``label`` must be bit-identical on ``platform_name`` (module doc)."""
    kind, name, _ = label.split()
    return platform_name != "win64" or (kind == "open" and name == "Saturation")


def _compare(platform_name: str, labels: list[str], ours: list[str], theirs: list[str]) -> float:
    """Fail at the first value outside its bound; returns the largest difference seen."""
    assert len(theirs) == len(ours)
    labels = iter(labels)
    worst = 0.0
    for index, (mine, their) in enumerate(zip(ours, theirs, strict=True)):
        if not mine.startswith("="):
            assert mine == their, f"{platform_name} line {index}: {their!r}; linux64 {mine!r}"
            continue
        label = next(labels)
        if mine == their:
            continue
        assert not _exact_on(platform_name, label), \
            f"{platform_name} differs from linux64 in {label!r} (must be bit-identical), line {index}: {their!r} vs {mine!r}"
        steps = int(label.split()[2])
        for a, b in zip(mine.split()[2:], their.split()[2:], strict=True):
            assert (a == "!") == (b == "!"), f"{platform_name} line {index}: {their!r} vs {mine!r}"
            if a == b:
                continue
            x, y = from_bits(a), from_bits(b)
            bound = steps * ULPS_PER_STEP * EPS * max(1.0, abs(x))
            assert abs(x - y) <= bound, f"{platform_name} {label!r} line {index}: {y!r} vs {x!r} > {bound:.2g}"
            worst = max(worst, abs(x - y))
    return worst


def test_every_shipped_fmu_carries_three_checked_binaries(shipped):
    """binaries/linux64/<id>.so, win64/<id>.dll, aarch64-linux/<id>.so: right format and machine,
    only libc/libm (KERNEL32 and msvcrt on win64) imported, only fmi2* exported."""
    for fmu in shipped.values():
        with zipfile.ZipFile(fmu.archive) as archive:
            names = set(archive.namelist())
            for platform in PLATFORMS:
                member = binary_member(platform, fmu.name)
                if member not in names:
                    skip_or_fail(f"{fmu.archive} has no {member} (built without the {platform.name} compiler)")
                assert binary_problems(platform, member, archive.read(member)) == []
        assert "sources/buildDescription.xml" in names


def test_the_dll_import_table_read_by_objdump_is_kernel32_and_msvcrt_only(shipped):
    """The DLLs' import and export tables as binutils' objdump -p reads them (not our reader)."""
    import shutil

    objdump = shutil.which("x86_64-w64-mingw32-objdump") or shutil.which("objdump")
    if objdump is None:
        skip_or_fail("no objdump")
    for fmu in shipped.values():
        text = subprocess.run([objdump, "-p", str(fmu.library("win64"))], capture_output=True, text=True,
                              check=True).stdout
        dlls = sorted(line.split(":", 1)[1].strip().lower() for line in text.splitlines() if "DLL Name:" in line)
        assert dlls == ["kernel32.dll", "msvcrt.dll"], (fmu.name, dlls)
        table = text.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
        exported = [line.split("]", 1)[1].strip() for line in table.splitlines() if "]" in line]
        assert exported and all(e.startswith("fmi2") for e in exported), (fmu.name, exported)
        assert "fmi2DoStep" in exported


@pytest.mark.parametrize("platform_name", OTHER_PLATFORMS)
def test_each_platform_s_binaries_give_the_linux64_numbers(platform_name, shipped, hosts, linux64_output):
    """Every FMU through its inputs and the five closed loops, in one host process per platform:
    every status and every number (as its 64 bits) equals linux64's -- on win64 within the libm
    bound where sin, cos, acos or pow are involved (module doc)."""
    why = unavailable(platform_name)
    if why:
        skip_or_fail(why)
    refused = [line for line in linux64_output if line.startswith("!")]
    assert len(linux64_output) > 5000 and len(refused) == len(NAMES) - 1  # the NaN steps (Reference has no input)
    assert all(line.startswith("! fmi2DoStep") and line.endswith(" 2") for line in refused), refused
    script = _script(platform_name, shipped)
    worst = _compare(platform_name, script.labels, linux64_output, hosts.run(platform_name, script))
    print(f"{platform_name}: largest difference to linux64 {worst:.3g}")
