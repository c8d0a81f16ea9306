"""Controller design (identification, weights, H-infinity, mu/D-K, reduction, PID) and controller FMUs.

Design modules use numpy/scipy/control; ``controller_fmu.runtime`` is standard-library only, because it
runs inside the FMUs.
"""

__all__: list[str] = []
