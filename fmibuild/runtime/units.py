"""The SI units our FMUs use, as FMI 2.0 `UnitDefinitions` base-unit exponents.

Kept FMU-side (stdlib only) because the slave base writes the model description itself.
"""
from __future__ import annotations

__all__ = ["UNIT_EXPONENTS"]

# unit name -> exponents of the SI base units (FMI 2.0 <BaseUnit> attributes). "1" is dimensionless.
UNIT_EXPONENTS: dict[str, dict[str, int]] = {
    "1": {},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "m": {"m": 1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
}

