"""Our master against libcosim (and ecos) on the same closed loop and identical FMUs: wall time.

Run: .venv/bin/python benchmarks/engines.py [--controller MuReduced] [--fmu-dir fmus] [--stop-time 3]

The loop is the paper's: DiamondRobot.fmu at (90 deg, 50 deg) in setpoint mode, a controller FMU,
the command saturated at +-1.5 rad, a 0.1 rad step on r1 at t = 0 (Sec. V), h = 1 ms. All engines
run the same component system (`orchestrator.interop.ssp.as_components`: Saturation.fmu and Reference.fmu
instances, so every engine runs exactly the same FMUs) with a Jacobi master; our master also runs
the original run (saturation as a master block, references evaluated by the master) for reference.
FMUs come from --fmu-dir when built there (``eyecosim build``); otherwise they are built into a
temporary folder: the robot, Saturation.fmu, the controller from designs/paper/<controller>.json
(or MuPaper, the paper's printed controllers, when there is no design).
Each engine runs once (one warm-up run of each first, so FMU extraction and imports are not timed);
the ratio is our wall time / libcosim's (goal <= 1.05). The largest difference between the engines'
trajectories is printed too, as a check that they ran the same thing.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

__all__ = ["paper_loop", "main"]

_ROBOT = {"input_mode": 0, "phi0": 1.5707963267948966, "gamma0": 0.8726646259971648}


def _fmus(fmu_dir: Path, controller: str, scratch: Path) -> dict[str, Path]:
    from controller_fmu.fmu_build import build_controller_fmu, build_saturation_fmu
    from orchestrator.reference_fmu.build import build_reference_fmu
    from plant_fmu.build import build_plant_fmu

    found = {name: fmu_dir / f"{name}.fmu" for name in ("DiamondRobot", "Saturation", controller)}
    out = {"robot": found["DiamondRobot"] if found["DiamondRobot"].is_file() else build_plant_fmu(scratch),
           "Saturation": found["Saturation"] if found["Saturation"].is_file() else build_saturation_fmu(scratch),
           "Reference": build_reference_fmu()}
    design = ROOT / "designs" / "paper" / f"{controller}.json"
    if found[controller].is_file():
        out["controller"] = found[controller]
    elif design.is_file():
        out["controller"] = build_controller_fmu(design, scratch)
    elif controller == "MuPaper":
        from controller_fmu.printed import printed_controller
        from controller_fmu.spec import write_spec

        spec = write_spec(scratch / "MuPaper.json", "MuPaper", "lti",
                          {"phi": printed_controller("phi"), "gamma": printed_controller("gamma")},
                          method="the paper's printed reduced mu controllers (Eq. 15-16)", preset="paper",
                          created="2026-01-01T00:00:00Z")
        out["controller"] = build_controller_fmu(spec, scratch)
    else:
        raise SystemExit(f"benchmarks/engines.py: no {found[controller]}; build it (eyecosim build) or use "
                         f"--controller MuPaper")
    return out


def paper_loop(fmus: dict[str, Path], stop_time: float):
    """The RunConfig of the benchmark loop (Jacobi)."""
    from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig, SaturationConfig

    return RunConfig(
        run_id="bench", fmus=(FmuInstance("plant", str(fmus["robot"]), dict(_ROBOT)),
                              FmuInstance("controller", str(fmus["controller"]))),
        connections=(Connection(("controller", "u1"), ("plant", "u1"), SaturationConfig(-1.5, 1.5)),
                     Connection(("controller", "u2"), ("plant", "u2"), SaturationConfig(-1.5, 1.5)),
                     Connection(("plant", "y1"), ("controller", "y1")),
                     Connection(("plant", "y2"), ("controller", "y2"))),
        references=(ReferenceConfig(("controller", "r1"), "step", {"amplitude": 0.1, "time": 0.0}),
                    ReferenceConfig(("controller", "r2"), "constant", {"value": 0.0})),
        start_time=0.0, stop_time=stop_time, step_size=1e-3, algorithm="jacobi",
        order=("plant", "controller"),
        record=(("plant", "y1"), ("plant", "y2"), ("plant", "tau1"), ("plant", "tau2"),
                ("controller", "u1"), ("controller", "u2")))


def _timed(fn):
    tic = time.perf_counter()
    result = fn()
    return time.perf_counter() - tic, result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="MuReduced")
    parser.add_argument("--fmu-dir", default=str(ROOT / "fmus"))
    parser.add_argument("--stop-time", type=float, default=3.0)
    args = parser.parse_args(argv)

    import numpy as np

    from orchestrator.cosim.master import simulate
    from orchestrator.interop.engines.ecos import simulate_ecos
    from orchestrator.interop.engines.libcosim import simulate_libcosim
    from orchestrator.interop.ssp import as_components

    with tempfile.TemporaryDirectory(prefix="eyecosim_bench_engines_") as scratch:
        controller = args.controller
        if (not (Path(args.fmu_dir) / f"{controller}.fmu").is_file() and controller != "MuPaper"
                and not (ROOT / "designs" / "paper" / f"{controller}.json").is_file()):
            print(f"(neither {Path(args.fmu_dir) / (controller + '.fmu')} nor designs/paper/{controller}.json: "
                  f"using MuPaper)", file=sys.stderr)
            controller = "MuPaper"
        fmus = _fmus(Path(args.fmu_dir), controller, Path(scratch))
        run = paper_loop(fmus, args.stop_time)
        system = as_components(run, fmus["Saturation"], fmus["Reference"])
        engines = {
            "ours (Jacobi, components)": lambda: simulate(system),
            "ours (Jacobi, blocks)": lambda: simulate(run),
            "libcosim": lambda: simulate_libcosim(run, saturation_fmu=fmus["Saturation"],
                                                  reference_fmu=fmus["Reference"]),
            "ecos": lambda: simulate_ecos(run, saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"]),
        }
        for fn in engines.values():  # warm-up: extraction, imports, first loads
            fn()
        times, results = {}, {}
        for name, fn in engines.items():
            times[name], results[name] = _timed(fn)
        n_steps = round(args.stop_time / 1e-3)
        print(f"closed loop: DiamondRobot + {controller} + Saturation (+-1.5 rad) + step r1 = 0.1 rad, "
              f"{n_steps} steps of 1 ms")
        reference = results["ours (Jacobi, components)"]
        for name in engines:
            diffs = {k: float(np.max(np.abs(results[name].signals[k] - reference.signals[k])))
                     for k in reference.signals}
            worst = max(diffs, key=diffs.get)
            print(f"  {name:28s} {times[name]:7.3f} s   {times[name] / n_steps * 1e6:7.1f} us/step   "
                  f"max |difference| to ours (components) {diffs[worst]:.3g} ({worst}; "
                  f"plant.y1 {diffs['plant.y1']:.3g})")
        ratio = times["ours (Jacobi, components)"] / times["libcosim"]
        print(f"ratio ours / libcosim = {ratio:.3f} (goal <= 1.05)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
