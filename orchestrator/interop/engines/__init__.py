"""Third-party co-simulation engines that run our runs: libcosim (`libcosim`) and ecos (`ecos`).

Both run the system of `orchestrator.interop.ssp.as_components` (blocks and references as Saturation and
Reference FMU instances, exactly what an exported .ssp holds) with a fixed-step Jacobi-like master,
and return the same `RunResult` as `orchestrator.cosim.master.simulate`. `common.EngineError` names the
engine, instance and variable; ``isolated=True`` runs an engine in a child process, since both can
kill their host process on some FMU failures. `ecos.simulate_ecos_cli` runs the ``ecos`` program,
a host without Python. What differs from our master is in docs/interop.md.
"""
__all__: list[str] = []
