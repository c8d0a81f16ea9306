"""Median time of one `Plant.do_step` (h = 1 ms) of the shipped robot, in microseconds.

Run: .venv/bin/python benchmarks/plant_model.py [--substeps N] [--steps N] [--repeats N]

Budget (docs/model.md): <= 25 us per step with substeps = 1, so that 3 s of robot time at h = 1 ms
(3000 steps) stays within 150 ms wall including the FMI overhead of ~15-20 us a step. Each case is
timed `repeats` times over `steps` steps of a step-plus-sine input; the median per-step time is
printed as wall time (perf_counter) and as CPU time of this process (process_time), the latter less
disturbed by other work on a shared machine. "+ outputs" also reads all 13 outputs after every step,
as an FMU host that records them does.
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

from plant_fmu.runtime.robot import OUTPUT_INFO, Plant, PlantConfig
from plant_fmu.variants import plant_variants

__all__ = ["step_times", "main"]


def step_times(config: PlantConfig, steps: int = 3000, h: float = 1e-3, repeats: int = 7,
               read_outputs: bool = False) -> tuple[float, float]:
    """(median wall, median CPU) seconds per `do_step` over `repeats` runs of `steps` steps."""
    walls, cpus = [], []
    names = tuple(OUTPUT_INFO)
    for _ in range(repeats):
        plant = Plant(config)
        do_step = plant.do_step
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for k in range(steps):
            do_step(h, 0.05, 0.05 * math.sin(2.0 * k * h), 0.0, 0.0)
            if read_outputs:
                for name in names:
                    getattr(plant, name)
        walls.append((time.perf_counter() - wall0) / steps)
        cpus.append((time.process_time() - cpu0) / steps)
    return statistics.median(walls), statistics.median(cpus)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--substeps", type=int, default=1)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    perturbed = dict(plant_variants()[1][1])
    n = args.substeps
    cases = [
        ("nominal, setpoint", PlantConfig(substeps=n), False),
        ("pert01, setpoint", PlantConfig(substeps=n, **perturbed), False),
        ("pert01, setpoint + outputs", PlantConfig(substeps=n, **perturbed), True),
        ("pert01, setpoint, friction + limits", PlantConfig(
            substeps=n, viscous1=1e-3, viscous2=1e-3, coulomb1=1e-3, coulomb2=1e-3, tau_max1=2.0,
            tau_max2=2.0, **perturbed), False),
        ("pert01, torque mode", PlantConfig(substeps=n, input_mode=1, gravity_on=False, **perturbed), False),
    ]
    for name, config, read_outputs in cases:
        wall, cpu = step_times(config, steps=args.steps, repeats=args.repeats, read_outputs=read_outputs)
        print(f"{name:38s} substeps={n}: {wall * 1e6:6.2f} us/step wall, {cpu * 1e6:6.2f} us/step CPU "
              f"({wall * 3000 * 1e3:5.1f} ms wall per 3 s of robot time)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
