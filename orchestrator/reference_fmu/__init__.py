"""Reference.fmu: a reference signal (`orchestrator.cosim.references` kinds) as a thin pythonfmu slave.

An SSP has no signal generators, so `orchestrator.interop.ssp` exports every reference of a run as an
instance of this FMU. Its runtime (`signals.py`, `slave.py`) uses the standard library only.
"""
__all__: list[str] = []
