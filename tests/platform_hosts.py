"""Run native FMU binaries of every platform in our small C host (tests/fmi_host.c).

`Hosts` compiles fmi_host.c for linux64 (the host's cc), win64 (MinGW-w64, run under wine in one
temporary WINEPREFIX per session, headless, WINEDEBUG=-all) and aarch64-linux (the cross gcc, run
under ``qemu-aarch64 -L /usr/aarch64-linux-gnu``); `Hosts.run(platform, script)` runs one script
(the commands of fmi_host.c) in one host process and returns its stdout lines. `Script` writes
those commands; numbers cross as the 16 hex digits of their IEEE-754 bits, so equal text is equal
bits. `unavailable` says why a platform cannot run here; `skip_or_fail` skips, or fails in CI
(CI=true), where every platform must run.
"""
from __future__ import annotations

import os
import shutil
import struct
import subprocess
import tempfile
from pathlib import Path

import pytest

__all__ = ["HOST_SOURCE", "Hosts", "Script", "bits", "from_bits", "skip_or_fail", "unavailable"]

HOST_SOURCE = Path(__file__).resolve().parent / "fmi_host.c"
QEMU_SYSROOT = "/usr/aarch64-linux-gnu"
RUNNERS = {"linux64": (), "win64": ("wine",), "aarch64-linux": ("qemu-aarch64",)}


def bits(value: float) -> str:
    """The 16 hex digits of a double's bits (fmi_host.c's number format)."""
    return struct.pack(">d", value).hex()


def from_bits(text: str) -> float:
    return struct.unpack(">d", bytes.fromhex(text))[0]


def skip_or_fail(reason: str) -> None:
    """Skip the test, or fail it when CI=true (a skip there hides a platform that was not tested)."""
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"CI=true: {reason}", pytrace=False)
    pytest.skip(reason)


def unavailable(platform_name: str) -> str | None:
    """Why ``platform_name``'s binaries cannot be run here, or None."""
    from fmibuild.native.platforms import PLATFORMS, platform_compiler

    platform = next(p for p in PLATFORMS if p.name == platform_name)
    if platform_compiler(platform) is None:
        return f"no compiler for {platform_name} (scripts/setup.sh installs {platform.package})"
    runner = RUNNERS[platform_name]
    if runner and shutil.which(runner[0]) is None:
        return f"no {runner[0]} on PATH to run {platform_name} binaries (scripts/setup.sh installs it)"
    if platform_name == "aarch64-linux" and not Path(QEMU_SYSROOT, "lib").is_dir():
        return f"no {QEMU_SYSROOT}/lib for qemu-aarch64 -L (libc6-arm64-cross)"
    return None


class Script:
    """The command lines of one fmi_host.c run."""

    def __init__(self, platform_name: str):
        self.platform = platform_name
        self.lines: list[str] = []
        self.labels: list[str] = []  # one per `get`, in the order of the host's "=" lines

    def path(self, path: Path) -> str:
        """``path`` as the host sees it (wine maps / to drive Z:)."""
        path = Path(path).resolve()
        return "Z:" + str(path).replace("/", "\\") if self.platform == "win64" else str(path)

    def load(self, slot: int, guid: str, name: str, library: Path) -> None:
        self.lines.append(f"load {slot} {guid} {name} {self.path(library)}")

    def real(self, slot: int, vr: int, value: float) -> None:
        self.lines.append(f"real {slot} {vr} {bits(value)}")

    def string(self, slot: int, vr: int, text: str) -> None:
        assert "\n" not in text
        self.lines.append(f"str {slot} {vr} {text}")

    def integer(self, slot: int, vr: int, value: int) -> None:
        self.lines.append(f"int {slot} {vr} {int(value)}")

    def boolean(self, slot: int, vr: int, value: bool) -> None:
        self.lines.append(f"bool {slot} {vr} {1 if value else 0}")

    def init(self, slot: int, start: float = 0.0) -> None:
        self.lines.append(f"init {slot} {bits(start)}")

    def step(self, slot: int, t: float, h: float) -> None:
        self.lines.append(f"step {slot} {bits(t)} {bits(h)}")

    def copy(self, slot: int, vr: int, to_slot: int, to_vr: int) -> None:
        self.lines.append(f"copy {slot} {vr} {to_slot} {to_vr}")

    def get(self, slot: int, vrs, label: str = "") -> None:
        self.lines.append(f"get {slot} " + " ".join(str(v) for v in vrs))
        self.labels.append(label)

    def free(self, slot: int) -> None:
        self.lines.append(f"free {slot}")

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


class Hosts:
    """fmi_host.c compiled for each platform in ``folder``, and how to run it (one WINEPREFIX)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.executables: dict[str, Path] = {}
        self.wineprefix = Path(tempfile.mkdtemp(prefix="wineprefix-", dir=self.folder))

    def executable(self, platform_name: str) -> Path:
        if platform_name not in self.executables:
            self.executables[platform_name] = self._compile(platform_name)
        return self.executables[platform_name]

    def _compile(self, platform_name: str) -> Path:
        from fmibuild.native import fmi_headers
        from fmibuild.native.build import C_FLAGS
        from fmibuild.native.platforms import PLATFORMS, platform_compiler

        include = self.folder / "include"
        include.mkdir(exist_ok=True)
        for name, data in fmi_headers().items():
            (include / name).write_bytes(data)
        platform = next(p for p in PLATFORMS if p.name == platform_name)
        target = self.folder / f"fmi_host-{platform_name}{'.exe' if platform_name == 'win64' else ''}"
        libraries = [] if platform_name == "win64" else ["-ldl"]
        subprocess.run([platform_compiler(platform), *C_FLAGS, "-I", str(include), "-o", str(target),
                        str(HOST_SOURCE), *libraries], check=True, capture_output=True, timeout=300)
        return target

    def environment(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
        env.update(WINEPREFIX=str(self.wineprefix), WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
        return env

    def command(self, platform_name: str) -> list[str]:
        runner = list(RUNNERS[platform_name])
        if platform_name == "aarch64-linux":
            runner += ["-L", QEMU_SYSROOT]
        return [*runner, str(self.executable(platform_name))]

    def run(self, platform_name: str, script: Script, timeout: float = 600) -> list[str]:
        """The host's stdout lines for ``script``; AssertionError with its stderr if it fails."""
        done = subprocess.run(self.command(platform_name), input=script.text(), capture_output=True,
                              text=True, env=self.environment(), timeout=timeout)
        assert done.returncode == 0, (f"fmi_host ({platform_name}) exit {done.returncode}: "
                                      f"{done.stderr.strip()[-2000:]}")
        return done.stdout.splitlines()

    def close(self) -> None:
        """End the wineserver of our prefix (only ours: it is keyed by WINEPREFIX)."""
        if shutil.which("wineserver") and any(self.wineprefix.iterdir()):
            subprocess.run(["wineserver", "-k"], env=self.environment(), capture_output=True, timeout=60)
