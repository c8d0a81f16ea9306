"""The robot model that runs inside DiamondRobot.fmu (the pythonfmu flavour): data sheet,
kinematics, dynamics, IDC + PD inner loop, integrator and `Plant`.

Standard library only, relative imports only, so `plant_fmu.build` ships these modules inside the
FMU under any package name (``model``), beside ``plant_fmu/slave.py``.
"""

__all__: list[str] = []
