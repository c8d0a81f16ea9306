"""Many runs: preparing a scenario's runs, executing them (local processes, Dask), the resumable store.

The steps of a sweep, for callers that want them one by one (`orchestrator.run_sweep` is all of them):
``from orchestrator.sweep import prepare, execute, SweepResult`` (`pipeline`), imported on first use.
"""
from __future__ import annotations

import importlib

#: public name -> the module of this package that owns it
_API = {"prepare": "pipeline", "execute": "pipeline", "SweepResult": "pipeline"}

__all__ = sorted(_API)


def __getattr__(name: str):
    """The sweep steps, imported from `pipeline` on first use (``import orchestrator.sweep.run`` stays light)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'orchestrator.sweep' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value
