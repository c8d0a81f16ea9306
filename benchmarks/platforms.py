"""What the win64 and aarch64-linux binaries add to `eyecosim build`: the native flavour of all eight
FMUs built with linux64 only ($EYECOSIM_PLATFORMS=linux64) and with all three platforms, alternately.

Run: .venv/bin/python benchmarks/platforms.py [--repeats N]
(after `eyecosim build`: fmus/python/ holds the pythonfmu flavour the native builds read; the designs
in designs/paper/). Builds into a temporary folder; prints, per mode, the median wall time of the
eight native builds and the CPU time of the compilers (user + sys of the child processes), and the
load average before and after. The python flavour and the design are the same in both modes, so the
difference is what the two cross platforms add to `eyecosim build`.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _builders():
    from controller_fmu.fmu_build import build_native_controller_fmu, build_native_saturation_fmu
    from orchestrator.reference_fmu.build import build_native_reference_fmu
    from plant_fmu.build import build_native_plant_fmu

    designs = ROOT / "designs" / "paper"
    builders = {"DiamondRobot": build_native_plant_fmu, "Saturation": build_native_saturation_fmu,
                "Reference": build_native_reference_fmu}
    for name in ("Hinf", "MuFull", "MuReduced", "MuPaper", "PID"):
        builders[name] = (lambda python_fmu, out, name=name:
                          build_native_controller_fmu(designs / f"{name}.json", python_fmu, out, name))
    return builders


def _once(platforms: str, out: Path) -> tuple[float, float]:
    """Wall time of the eight native builds and the CPU time of their compilers."""
    os.environ["EYECOSIM_PLATFORMS"] = platforms
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    for name, build in _builders().items():
        build(ROOT / "fmus" / "python" / f"{name}.fmu", out)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    modes = {"linux64": "linux64", "all three": "linux64,win64,aarch64-linux"}
    results = {mode: [] for mode in modes}
    print(f"load average before: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for mode, platforms in modes.items():
                results[mode].append(_once(platforms, Path(tmp) / mode.replace(" ", "_")))
    print(f"load average after: {os.getloadavg()}")
    for mode, runs in results.items():
        walls, cpus = [w for w, _ in runs], [c for _, c in runs]
        print(f"{mode:10s}: wall median {statistics.median(walls):.2f} s (runs {', '.join(f'{w:.2f}' for w in walls)}); "
              f"compiler CPU median {statistics.median(cpus):.2f} s")
    added = statistics.median(w for w, _ in results["all three"]) - statistics.median(w for w, _ in results["linux64"])
    print(f"added by win64 + aarch64-linux: {added:.2f} s wall")


if __name__ == "__main__":
    main()
