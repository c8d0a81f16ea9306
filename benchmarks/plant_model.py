"""Median wall time of one `Plant.do_step` (h = 1 ms) for the shipped robot, in microseconds.

Run: .venv/bin/python benchmarks/plant_model.py [--substeps N] [--steps N]
Budget (docs/model.md): <= 25 us per step with substeps = 1, so 3 s of robot time at h = 1 ms costs
<= 75 ms in the model, leaving room for the FMI overhead within 150 ms.
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

from plant_fmu.robot import Plant, PlantConfig
from plant_fmu.variants import plant_variants

__all__ = ["median_step_time", "main"]


def median_step_time(config: PlantConfig, steps: int = 3000, h: float = 1e-3, repeats: int = 5) -> float:
    """Median over `repeats` runs of the mean time per step [s] of `steps` steps of a step input."""
    per_step = []
    for _ in range(repeats):
        plant = Plant(config)
        do_step = plant.do_step
        start = time.perf_counter()
        for k in range(steps):
            do_step(h, 0.05, 0.05 * math.sin(2.0 * k * h), 0.0, 0.0)
        per_step.append((time.perf_counter() - start) / steps)
    return statistics.median(per_step)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--substeps", type=int, default=1)
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args(argv)
    perturbed = dict(plant_variants()[1][1])
    cases = [
        ("nominal, setpoint", PlantConfig(substeps=args.substeps)),
        ("pert01, setpoint", PlantConfig(substeps=args.substeps, **perturbed)),
        ("pert01, setpoint, friction + limits",
         PlantConfig(substeps=args.substeps, viscous1=1e-3, viscous2=1e-3, coulomb1=1e-3, coulomb2=1e-3,
                     tau_max1=2.0, tau_max2=2.0, **perturbed)),
        ("pert01, torque mode", PlantConfig(substeps=args.substeps, input_mode=1, gravity_on=False,
                                            **perturbed)),
    ]
    for name, config in cases:
        seconds = median_step_time(config, steps=args.steps)
        print(f"{name:40s} substeps={args.substeps}: {seconds * 1e6:7.2f} us/step "
              f"({seconds * 3000 * 1e3:6.1f} ms per 3 s of robot time)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
