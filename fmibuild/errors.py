"""Errors of the FMU build tooling."""
from __future__ import annotations

__all__ = ["FmuBuildError"]


class FmuBuildError(ValueError):
    """Building an FMU failed; the message names the FMU and what is wrong."""
