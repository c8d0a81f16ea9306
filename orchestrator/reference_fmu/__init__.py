"""Reference.fmu: a reference signal (`orchestrator.cosim.references` kinds) as a thin pythonfmu slave.

An SSP has no signal generators, so `orchestrator.interop.ssp` exports every reference of a run as an
instance of this FMU. Its runtime (`slave.py`, `tables.py` and the shared formulas
`orchestrator.cosim.reference_formulas`) uses the standard library only; ``native/`` is the same in C.
`parameters.py` turns a reference into the FMU's typed parameters and back.
"""
__all__: list[str] = []
