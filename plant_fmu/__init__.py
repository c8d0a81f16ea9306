"""The ARAS-Diamond robot: data sheet, kinematics, dynamics, IDC inner loop, and its FMU.

The model modules import only the standard library and each other (relative imports), so they can be
shipped inside an FMU under any package name.
"""

__all__: list[str] = []
