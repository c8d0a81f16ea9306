"""Third-party co-simulation engines that run our runs: libcosim (`libcosim`) and ecos (`ecos`).

Both run the system of `orchestrator.ssp.as_components` (blocks and references as Saturation and
Reference FMU instances, exactly what an exported .ssp holds) with a fixed-step Jacobi-like master,
and return the same `RunResult` as `orchestrator.master.simulate`.
"""
__all__: list[str] = []
