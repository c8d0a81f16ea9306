"""Both flavours of our FMUs for the native-flavour tests, built once per test session.

`build_both(dest)` builds the pythonfmu flavour into ``dest/python`` and the native C flavour
into ``dest`` (as `eyecosim build` does) for DiamondRobot, Saturation, Reference and the
controllers MuReduced (order 4), MuFull (order 14), Hinf and PID from ``designs/paper``, plus a
small hand-made LTI controller with output limits and a static-gain channel.
"""
from __future__ import annotations

import json
from pathlib import Path

__all__ = ["build_both", "DESIGNS", "NATIVE_NAMES", "LIMITED_SPEC"]

DESIGNS = Path(__file__).resolve().parent.parent / "designs" / "paper"
NATIVE_NAMES = ("DiamondRobot", "Saturation", "Reference", "MuReduced", "MuFull", "Hinf", "PID", "Limited")

# A controller with limits on channel 1 (anti-windup) and a static gain on channel 2 (order 0).
LIMITED_SPEC = {
    "format": "eyecosim-controller", "format_version": 1, "name": "Limited", "kind": "lti",
    "method": "hand-made test controller", "preset": "test", "design": {},
    "package_version": "0.1.0", "created": "2026-12-17T00:00:00Z",
    "channels": [
        {"name": "phi", "A": [[0.0, 1.0], [-4.0, -0.5]], "B": [[0.0], [1.0]], "C": [[3.0, 0.7]],
         "D": [[0.1]], "u_min": -0.05, "u_max": 0.04},
        {"name": "gamma", "A": [], "B": [], "C": [], "D": [[1.5]]},
    ],
}


def build_both(dest: Path) -> dict[str, dict[str, Path]]:
    """{"python": {name: path}, "native": {name: path}} for `NATIVE_NAMES`."""
    from controller_fmu.fmu_build import (
        build_controller_fmu,
        build_native_controller_fmu,
        build_native_saturation_fmu,
        build_saturation_fmu,
    )
    from orchestrator.reference_fmu.build import build_native_reference_fmu, build_reference_fmu
    from plant_fmu.build import build_native_plant_fmu, build_plant_fmu

    dest = Path(dest)
    python_dir = dest / "python"
    python_dir.mkdir(parents=True, exist_ok=True)
    limited = dest / "Limited.json"
    limited.write_text(json.dumps(LIMITED_SPEC))
    builders = {
        "DiamondRobot": (build_plant_fmu, build_native_plant_fmu),
        "Saturation": (build_saturation_fmu, build_native_saturation_fmu),
        "Reference": (build_reference_fmu, build_native_reference_fmu),
    }
    specs = {name: DESIGNS / f"{name}.json" for name in ("MuReduced", "MuFull", "Hinf", "PID")}
    specs["Limited"] = limited
    for name, spec in specs.items():
        builders[name] = (lambda folder, spec=spec, name=name: build_controller_fmu(spec, folder, name),
                          lambda python_fmu, folder, spec=spec, name=name:
                          build_native_controller_fmu(spec, python_fmu, folder, name))
    built: dict[str, dict[str, Path]] = {"python": {}, "native": {}}
    for name in NATIVE_NAMES:
        python_builder, native_builder = builders[name]
        built["python"][name] = python_builder(python_dir)
        built["native"][name] = native_builder(built["python"][name], dest)
    return built
