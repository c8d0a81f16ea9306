"""The stored DiamondRobot run of tests/test_robot_stored_run.py: its cases and its writer.

Written once from the code before the plain-C rewrite (issue 19 item 3, main at eaa7583):
    git worktree add /tmp/eaa7583 eaa7583
    PYTHONPATH=/tmp/eaa7583 python3 tests/robot_stored_run.py tests/data/robot_stored_run.json
The Python `Plant` is the reference the native C equals bit for bit (tests/test_native_robot.py),
so these bits are those of both flavours at eaa7583. Numbers are stored as float.hex (exact).
"""
from __future__ import annotations

import json
import sys

H = 1e-3
EVERY = 25  # store the outputs every 25 steps

#: (name, PlantConfig overrides, steps, inputs (u1, u2, tau_cmd1, tau_cmd2))
CASES = (
    ("paper step", {}, 600, (0.0, 0.05, 0.0, 0.0)),
    ("perturbed, friction, limits", {"mass_factor_distal_1": 1.3, "inertia_factor_proximal_2": 0.8,
                                     "viscous1": 0.02, "coulomb2": 0.01, "tau_max1": 0.5, "tau_max2": 0.4},
     400, (0.03, -0.04, 0.0, 0.0)),
    ("torque mode", {"input_mode": 1, "gravity_on": False}, 300, (0.0, 0.0, 0.002, -0.001)),
)


def run(plant_cls, config_cls, outputs, overrides, steps, inputs):
    """[[output hex, ...] every EVERY steps] of one case."""
    plant = plant_cls(config_cls(**overrides))
    rows = [[float(getattr(plant, n)).hex() for n in outputs]]
    for k in range(1, steps + 1):
        plant.do_step(H, *inputs)
        if k % EVERY == 0:
            rows.append([float(getattr(plant, n)).hex() for n in outputs])
    return rows


def main(path: str) -> None:
    try:
        from plant_fmu.runtime.robot import OUTPUT_INFO, Plant, PlantConfig
    except ImportError:  # the layout before issue 19 (eaa7583)
        from plant_fmu.robot import OUTPUT_INFO, Plant, PlantConfig

    data = {"h": H, "every": EVERY, "outputs": list(OUTPUT_INFO),
            "cases": {name: run(Plant, PlantConfig, list(OUTPUT_INFO), o, n, u) for name, o, n, u in CASES}}
    with open(path, "w", encoding="utf-8") as out:
        json.dump(data, out, indent=0)
        out.write("\n")


if __name__ == "__main__":
    main(sys.argv[1])
